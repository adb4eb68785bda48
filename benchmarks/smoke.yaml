# Two short episodes (3 s of simulated flight each), for the tests and a quick check that a
# machine or cluster runs suites at all:  mononav bench benchmarks/smoke.yaml --out /tmp/smoke
name: smoke
description: two 3-second episodes (straight hallway with 2 random obstacles, dead end)
base: ../configs/default.yaml
set: [run.max_time_s=3, run.warm_start_plans=1]
seeds: [0]
cases:
  - {family: straight-hallway, world: {random_obstacles: 2, obstacles: []}}
  - {family: dead-end, world: {obstacles: []}, expect: stop}
variants:
  default: []
