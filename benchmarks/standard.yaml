# The standard navigation suite: six navigable world families x 10 seeds, two seeded random
# obstacles each, with the default config's depth / map / planner; plus the dead-end world x 5
# seeds, where the right outcome is a stop without collision (reported apart: it has no
# progress to make).
#
#   mononav bench benchmarks/standard.yaml --out runs/bench-standard
#   mononav bench benchmarks/standard.yaml --out runs/bench-standard-rrt \
#       --variant default --variant "rrtstar:planner={type: rrtstar}"
#   mononav bench benchmarks/standard.yaml --out runs/bench-compact --workers 2 \
#       --variant "compact:depth={type: compact}"
#   mononav bench benchmarks/standard.yaml --out runs/bench-compact-artifacts --workers 2 \
#       --variant "compact-artifacts:depth={type: compact};vehicle.camera.artifacts={noise_std: 6, blobs_per_frame: 0.5, overexposure_probability: 0.05, line_glitch_probability: 0.05}"
#
# From pixels (issue 23): `compact` is depth from the camera's image (the compact network shipped
# with mononav-depth, trained on world seeds 200-719, none of this suite's); `compact-artifacts`
# the same with the analog camera's artifacts turned up. They are --variant lines, not entries
# below, so that the plain command still flies the 65 default episodes (docs/results.md).
name: standard
description: six navigable families x 10 seeds (2 random obstacles) + dead-end x 5, default config
base: ../configs/default.yaml
seeds: 10
cases:
  - {family: straight-hallway, world: {random_obstacles: 2, obstacles: []}}
  - {family: t-intersection, world: {random_obstacles: 2, obstacles: []}}
  - {family: left-turn, world: {random_obstacles: 2, obstacles: []}}
  - {family: right-turn, world: {random_obstacles: 2, obstacles: []}}
  - {family: curved-hallway, world: {random_obstacles: 2, obstacles: []}}
  - {family: open-hall-columns, world: {random_obstacles: 2, obstacles: []}}
  - {family: dead-end, world: {obstacles: []}, seeds: 5, expect: stop}
variants:
  default: []
