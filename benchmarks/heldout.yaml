# Held-out seeds 100-109 of the standard suite's cases (the dead end 100-104), for checking a
# change tuned on seeds 0-9 on episodes it was not tuned on; the variants compare carving off
# and on (docs/results.md):
#
#   mononav bench benchmarks/heldout.yaml --out runs/heldout --workers 2
name: heldout
description: standard cases on held-out seeds 100-109 (dead end 100-104), carving off vs on
base: ../configs/default.yaml
seeds: {start: 100, count: 10}
cases:
  - {family: straight-hallway, world: {random_obstacles: 2, obstacles: []}}
  - {family: t-intersection, world: {random_obstacles: 2, obstacles: []}}
  - {family: left-turn, world: {random_obstacles: 2, obstacles: []}}
  - {family: right-turn, world: {random_obstacles: 2, obstacles: []}}
  - {family: curved-hallway, world: {random_obstacles: 2, obstacles: []}}
  - {family: open-hall-columns, world: {random_obstacles: 2, obstacles: []}}
  - {family: dead-end, world: {obstacles: []}, seeds: {start: 100, count: 5}, expect: stop}
variants:
  carve-off: ["map.carve_contradicted=false"]
  default: []
