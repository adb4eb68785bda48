# The paper-faithful configuration (MonoNav, Simon & Majumdar, ISER 2023), kept unchanged for
# comparison with configs/default.yaml:
#
#   mononav run configs/paper.yaml
#
# The built-in simulator with a fish-eye camera (the demo flight's Wolfwhoop WT05 calibration);
# frames are retargeted to the Kinect camera ZoeD_N was trained on; the oracle depth estimator
# returns ground truth corrupted by an error model calibrated to the paper's Table 1 figures for
# ZoeDepth on this camera; depth is fused into a TSDF and the paper's motion primitives
# (paper-hardware preset: 0.5 m/s, 7 primitives, 0.5 m clearance, one step then replan) pick the
# way to the goal; when no primitive is feasible the vehicle stops and lands (no recoveries).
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

planner:
  type: primitives               # or rrtstar (OMPL)
  preset: paper-hardware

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
