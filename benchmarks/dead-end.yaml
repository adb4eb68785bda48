# The dead end for each first-party planner, collision monitor on and off (issue 30): the right
# outcome is a stop without collision. Pair a planner with its monitor-off twin:
#
#   mononav bench benchmarks/dead-end.yaml --workers 0 --out runs/bench-dead-end-horizon --variant horizon --variant horizon-monitor-off
#   mononav bench benchmarks/dead-end.yaml --workers 0 --out runs/bench-dead-end-primitives --variant primitives --variant primitives-monitor-off
#   mononav bench benchmarks/dead-end.yaml --workers 0 --out runs/bench-dead-end-rrtstar --variant rrtstar --variant rrtstar-monitor-off
name: dead-end
description: dead-end x 5 seeds, default config, horizon / primitives / rrtstar with the collision monitor on and off
base: ../configs/default.yaml
seeds: 5
cases:
  - {family: dead-end, world: {obstacles: []}, expect: stop}
variants:
  horizon: []
  horizon-monitor-off: [run.collision_monitor=off]
  primitives: ["planner={type: primitives}"]
  primitives-monitor-off: ["planner={type: primitives}", run.collision_monitor=off]
  rrtstar: ["planner={type: rrtstar}"]
  rrtstar-monitor-off: ["planner={type: rrtstar}", run.collision_monitor=off]
