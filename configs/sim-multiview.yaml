# The default simulator run with weight-free depth: plane-sweep multi-view stereo (multiview).
#
#   mononav run configs/sim-multiview.yaml
#   mononav eval-depth configs/sim-multiview.yaml
#   mononav eval-depth configs/sim-multiview.yaml --set vehicle.world.texture=white-walls
#
# Same map, planner and run settings as configs/default.yaml; the world is its straight
# hallway without the two seeded obstacles (with them, seed 0 puts a box at x = 2.1-2.6 m that
# leaves less than the preset's 0.5 m clearance to pass: the oracle depth of default.yaml stops
# there too; try --set vehicle.world.random_obstacles=2). Only the depth estimator differs. multiview needs no weights and no GPU: it matches the current frame against earlier
# frames of the same view, using the odometry poses. Its input camera is the vehicle camera
# undistorted to a pinhole with its own focal length (retarget.camera: auto), computed at
# 320x240. The first frames (no history yet) have no depth at all, which the three straight
# warm-start plans cover. docs/multiview.md has the parameters and the measured figures.
seed: 0

vehicle:
  type: sim
  world:
    family: straight-hallway
    random_obstacles: 0          # the plain straight hallway (see below for the default world's 2 obstacles)
    texture: textured            # white-walls: low texture (multiview then finds much less depth)

depth:
  type: multiview
  resolution: [320, 240]
  hypotheses: 64
  min_depth_m: 0.3
  max_depth_m: 7.0
  source_views: 2
  history_frames: 8

map:
  type: tsdf

planner:
  type: primitives
  preset: paper-hardware

retarget:
  camera: auto
  views_yaw_deg: [0]

run:
  goal_m: vehicle
  goal_tolerance_m: 1.0
  warm_start_plans: 3
  max_time_s: 60

output:
  dir: ../runs
