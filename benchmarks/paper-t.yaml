# The paper's T-intersection goal: (10, 5, 0.4) m, 10 m ahead then 5 m into the left arm
# (Simon & Majumdar, ISER 2023). No obstacles: the difficulty is the left arm, seen late
# through the narrow view left after undistortion.
#
#   mononav bench benchmarks/paper-t.yaml --out runs/bench-paper-t
#   mononav bench benchmarks/paper-t.yaml --out runs/bench-paper-t-prims --variant primitives
name: paper-t
description: t-intersection, the paper's goal (10, 5, 0.4) m, primitives vs RRT* vs exact depth
base: ../configs/default.yaml
seeds: 10
cases:
  - name: t-intersection
    family: t-intersection
    world: {random_obstacles: 0, obstacles: []}
    set: {run.goal_m: [10.0, 5.0, 0.4]}
variants:
  primitives: []                         # the default config (paper-hardware primitives, c = 0.5 m)
  rrtstar: {planner: {type: rrtstar}}    # a whole section replaced
  exact-depth: [depth.noise=none]        # the oracle without its ZoeDepth error profile
