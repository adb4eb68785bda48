# The standard suite's six navigable cases on seeds 0-2 only (18 episodes per variant): a reduced
# paired check for when the whole suite (benchmarks/standard.yaml, 65 per variant) does not fit.
# Its dead end is benchmarks/dead-end.yaml.
#
#   mononav bench benchmarks/standard-3.yaml --workers 0 --out runs/bench-standard-3-monitor \
#       --variant default --variant "monitor-off:run.collision_monitor=off"
name: standard-3
description: six navigable families x seeds 0-2 (2 random obstacles), default config
base: ../configs/default.yaml
seeds: 3
cases:
  - {family: straight-hallway, world: {random_obstacles: 2, obstacles: []}}
  - {family: t-intersection, world: {random_obstacles: 2, obstacles: []}}
  - {family: left-turn, world: {random_obstacles: 2, obstacles: []}}
  - {family: right-turn, world: {random_obstacles: 2, obstacles: []}}
  - {family: curved-hallway, world: {random_obstacles: 2, obstacles: []}}
  - {family: open-hall-columns, world: {random_obstacles: 2, obstacles: []}}
variants:
  default: []
