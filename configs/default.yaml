# MonoNav default run: the built-in simulator, no robot and no GPU needed.
#
#   mononav run configs/default.yaml
#
# A fish-eye camera (the demo flight's Wolfwhoop WT05 calibration) renders a textured hallway;
# frames are retargeted to the Kinect camera ZoeD_N was trained on; the oracle depth estimator
# returns ground truth corrupted by an error model calibrated to the paper's Table 1 figures for
# ZoeDepth on this camera; depth is fused into a TSDF. The planner is `horizon`: a receding-
# horizon search over sequences of two 1 s segments (0.5 and 0.25 m/s, turns, yaw in place),
# guided by a route through the observed free space, keeping c = 0.5 m; when it stops, the
# recoveries below are tried in order before the vehicle lands. The paper's planner and its
# stop-and-land are configs/paper.yaml.
# `mononav config show configs/default.yaml` prints every parameter with its default.
seed: 0

vehicle:
  type: sim
  world:
    family: straight-hallway     # straight-hallway, t-intersection, left-turn, right-turn, curved-hallway, open-hall-columns, dead-end
    obstacles:                   # a box against the left wall, 6 m ahead: the vehicle must swerve right
      - {kind: box, center_xy_m: [6.0, 0.85], size_m: [0.6, 0.8, 1.2]}
    random_obstacles: 0          # seeded boxes and columns along the corridor

depth:
  type: oracle                   # weight-free alternatives: multiview; learned: zoedepth, depth-anything
  noise: zoedepth

map:
  type: tsdf                     # or occupancy (knows explored from unexplored space)
  # Also keep clear of the head-on obstacles seen over the last 2 m of flight: odometry drift and
  # the near-range depth error move a long-fused wall (docs/maps.md, "Recent obstacles").
  recent_obstacles_path_m: 2.0
  recent_obstacles_cone_deg: 20
  recent_obstacles_min_z_m: 0.25
  # Clear fused obstacles a new reading shows no surface can be in (beyond the depth error's
  # envelope and 0.5 m of drift): a far wall pulled in by the far-field error otherwise leaves
  # phantom cells across the corridor that the truncation band never reaches again (docs/maps.md).
  carve_contradicted: true

planner:
  type: horizon                  # or primitives (the paper's, see configs/paper.yaml), rrtstar (OMPL)
  min_clearance_m: 0.5

recoveries:                      # tried in order when the planner stops (docs/planners.md)
  - {type: escape-margin}        # a start inside the margin: climb the clearance to c
  - {type: yaw-scan}             # look to the sides (the view is 62 degrees) and face the open way
  - {type: back-off}             # retrace the flown (known free) path

retarget:
  camera: auto                   # the depth estimator's input camera (Kinect for oracle / ZoeDepth)
  views_yaw_deg: [0]             # e.g. [-30, 0, 30]: three virtual Kinect views of the fish-eye frame

run:
  goal_m: vehicle                # the world's default goal; or [x, y, z] in metres
  goal_tolerance_m: 1.0
  warm_start_plans: 3            # the paper flew 3 straight primitives before planning
  max_time_s: 60

output:
  dir: ../runs                   # relative to this file: <repo>/runs
