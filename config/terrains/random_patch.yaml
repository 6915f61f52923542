# Random control heights (seeded, so always the same patch); level at both x-ends.
name: random_patch
description: >-
  13 x 13 random control heights at 0.25 m (3 m x 3 m), peak |z| 0.05 m, the first three and
  last three rows along x at z = 0 and a 0.75 m raised-cosine taper inside them.
spacing: [0.25, 0.25]
generator:
  kind: random
  nx: 13
  ny: 13
  amplitude: 0.05
  seed: 1
