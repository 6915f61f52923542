# A valley along x with a ridge across it at mid-length; level at both x-ends.
name: valley_ridge
description: >-
  Valley 0.10 m deep (Gaussian profile in y, 0.8 m scale) crossed at mid-length by a ridge
  0.08 m high (0.4 m scale in x), over 3 m x 3 m, tapered to z = 0 over 0.5 m at both x-ends.
spacing: [0.2, 0.2]
generator:
  kind: valley_ridge
  size: [3.0, 3.0]
  depth: 0.10
  valley_width: 0.8
  ridge_height: 0.08
  ridge_width: 0.4
  ramp: 0.5
