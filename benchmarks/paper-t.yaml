# The paper's T-intersection goal: (10, 5, 0.4) m, 10 m ahead then 5 m into the left arm
# (Simon & Majumdar, ISER 2023). No obstacles: the difficulty is the left arm, seen late
# through the narrow view left after undistortion.
#
#   mononav bench benchmarks/paper-t.yaml --out runs/bench-paper-t
#   mononav bench benchmarks/paper-t.yaml --out runs/bench-paper-t-paper --variant paper
name: paper-t
description: t-intersection, the paper's goal (10, 5, 0.4) m; default config vs the paper's planner vs RRT*
base: ../configs/default.yaml
seeds: 10
cases:
  - name: t-intersection
    family: t-intersection
    world: {random_obstacles: 0, obstacles: []}
    set: {run.goal_m: [10.0, 5.0, 0.4]}
variants:
  default: []                            # the default config (its planner and recoveries)
  paper:                                 # the paper's planner: paper-hardware primitives, no recoveries
    planner: {type: primitives, preset: paper-hardware}
    recoveries: []
  rrtstar: {planner: {type: rrtstar}}    # a whole section replaced
