# The default simulator run with depth from the camera's pixels: the compact network shipped with
# mononav-depth (compact-hallway-v2, trained on simulated worlds none of the suites use).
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
  # The collision monitor and map carving take this network's error from its declared envelope
  # (model.json error_envelope: log sigma 0.160 measured on held-out worlds, no near-field law;
  # docs/perception.md). Looks unlike its training (randomised worlds, real frames) read worse
  # than it declares: widen it there with run.collision_monitor.depth_near_factor.
  goal_m: vehicle
  goal_tolerance_m: 1.0
  warm_start_plans: 3
  max_time_s: 60

output:
  dir: ../runs
