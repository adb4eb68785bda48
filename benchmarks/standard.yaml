# The standard navigation suite: six navigable world families x 10 seeds, two seeded random
# obstacles each, with the default config's depth / map / planner; plus the dead-end world x 5
# seeds, where the right outcome is a stop without collision (reported apart: it has no
# progress to make).
#
#   mononav bench benchmarks/standard.yaml --out runs/bench-standard
#   mononav bench benchmarks/standard.yaml --out runs/bench-standard-rrt \
#       --variant default --variant "rrtstar:planner={type: rrtstar}"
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
