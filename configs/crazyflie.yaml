# MonoNav on the paper's hardware: a Crazyflie 2.1 with a Flow deck v2 and a Wolfwhoop WT05
# analog FPV camera, whose video reaches this computer through a USB video receiver.
#
#   mononav run configs/crazyflie.yaml
#
# Before the first flight read docs/crazyflie.md (checklist, keys, what was and was not tested).
# Keys in the terminal: g start autonomy, w / a / d fly a straight / left / right primitive,
# c stop and land, q EMERGENCY STOP (motors off at once, the vehicle falls).

seed: 0

vehicle:
  type: crazyflie
  # CHANGE: your Crazyflie's radio URI (cfclient shows it), or udp://127.0.0.1:19850 for CrazySim.
  uri: radio://0/80/2M/E7E7E7E7E7
  # false (as shipped): everything runs (link, estimator, camera, depth, map, planner) but no motor
  # setpoint is sent; carry the vehicle by hand. Fly only after that dry run checks out
  # (docs/crazyflie.md): set true here or run with --set vehicle.fly=true.
  fly: false
  height_m: 1.0                 # flight height above the floor (the original's 1.0 m)
  setpoint_rate_hz: 20          # hover setpoints per second (the firmware wants >= 10)
  # The original's open-loop compensation "tuned for Crazyflie"; re-tune for another airframe:
  yvel_gain: 0.015              # lateral velocity toward the turn, m/s per deg/s of yaw rate
  yawrate_gain: 1.25            # yaw-rate scale
  takeoff_duration_s: 2.0
  takeoff_hold_s: 2.0
  land_duration_s: 2.0
  hold_last_setpoint_s: 0.5     # keep flying the last setpoint this long while depth runs, then hover
  # CHANGE: the capture device of your video receiver (0, 1, 2 ...; python -c "import cv2;
  # print(cv2.VideoCapture(1).read()[0])"), or a video file / stream URL to dry-run.
  camera_source: 0
  # CHANGE: your camera's calibration (mononav calibrate writes one). Without it the paper's
  # WT05 calibration (camera_name) is used.
  intrinsics_path: null
  camera_name: wolfwhoop-wt05
  camera_timeout_s: 1.0         # no new frame for this long -> hover and land
  camera_pitch_down_deg: 0.0    # CHANGE if your camera is tilted down
  keyboard: auto                # keys from this terminal; 'off' needs autonomy_at_start: true
  autonomy_at_start: false      # true: fly autonomously right after takeoff (no 'g' needed)
  manual_speed_m_s: 0.5         # w / a / d primitives: V, A, T (utils/generate_primitives.py)
  manual_yaw_rate_rad_s: 0.7
  manual_duration_s: 1.0
  battery_min_v: 3.1            # land when the battery stays below this for battery_low_duration_s
  battery_low_duration_s: 1.0
  # CHANGE: a box around your flying area, world frame (x forward from the takeoff heading, y left,
  # z up, origin at the takeoff spot); leaving it -> hover and land.
  geofence_min_m: [-2.0, -10.0, 0.0]
  geofence_max_m: [15.0, 10.0, 2.0]
  toc_cache_dir: cache/crazyflie-toc   # cflib's TOC cache: faster reconnects

depth:
  type: zoedepth                # ZoeD_N, as in the paper
  device: auto                  # CUDA when present; on a CPU expect about a second per frame
  warmup_runs: 5                # the original ran ZoeDepth 5 times before flying

map:
  type: tsdf                    # Open3D VoxelBlockGrid with the original's settings
  device: "CPU:0"               # "CUDA:0" with an Open3D CUDA build

planner:
  type: primitives
  preset: paper-hardware        # 7 primitives, V 0.5 m/s, A 0.7 rad/s, T 1 s, 0.5 m clearance

retarget:
  camera: auto                  # undistort + re-project into the depth model's camera (Kinect)

run:
  goal_m: [10.0, 5.0, 0.4]      # CHANGE: the goal in the world frame (10 m ahead, 5 m left)
  goal_tolerance_m: 1.0
  warm_start_plans: 3           # straight plans before planning (the paper flew 3)
  max_time_s: 120

output:
  dir: ../runs                  # one run folder per flight, frames and poses in the MonoNav layout
  record_frames: true
