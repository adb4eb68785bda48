# The default simulator run with depth from the camera's pixels: the compact network shipped with
# mononav-depth (compact-hallway-v1, trained on simulated worlds none of the suites use).
#
#   mononav run configs/sim-compact.yaml
#   mononav eval-depth configs/sim-compact.yaml --frames 40
#
# Same world, map, planner and recoveries as configs/default.yaml; only the depth estimator
# differs: views are retargeted into the network's camera (the Kinect's field of view at 160x120).
seed: 0

vehicle:
  type: sim
  world:
    family: straight-hallway
    obstacles:
      - {kind: box, center_xy_m: [6.0, 0.85], size_m: [0.6, 0.8, 1.2]}
    random_obstacles: 0

depth:
  type: compact                  # backend auto: openvino when installed, else onnxruntime, else torch

map:
  type: tsdf
  recent_obstacles_path_m: 2.0
  recent_obstacles_cone_deg: 20
  recent_obstacles_min_z_m: 0.25
  carve_contradicted: true

planner:
  type: horizon
  min_clearance_m: 0.5

recoveries:
  - {type: escape-margin}
  - {type: yaw-scan}
  - {type: back-off}

retarget:
  camera: auto

run:
  # The collision monitor's depth envelope, matched to this network's measured error instead of
  # the default (the oracle's ZoeDepth near-field law: a reading under 2 m may be 3.4x too far,
  # which stalls this network's runs: goal 0.35 on the standard suite). On held-out worlds of
  # the suites' look, 98.7 % of its pixels (98.9 % under 2 m) are within 1.5625x of the truth
  # (delta2, docs/perception.md), so a reading d stands for a surface anywhere in [d/1.6, 1.6 d].
  # Not valid for looks unlike its training (randomised worlds: 89 %; real frames): keep the
  # default envelope there.
  collision_monitor: {depth_near_factor: 1.6, depth_near_knee_m: 0}
  goal_m: vehicle
  goal_tolerance_m: 1.0
  warm_start_plans: 3
  max_time_s: 60

output:
  dir: ../runs
