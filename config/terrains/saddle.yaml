# A saddle (horse-saddle) patch: rises in x about its centre, falls in y; level at both x-ends.
name: saddle
description: >-
  Saddle z = A' (u^2 - v^2) w(x) over 3 m x 3 m, peak |z| 0.15 m, tapered to z = 0 over 0.75 m
  at the x-start and x-end edges; negative Gaussian curvature at its centre.
spacing: [0.25, 0.25]
generator:
  kind: saddle
  size: [3.0, 3.0]
  amplitude: 0.15
  ramp: 0.75
