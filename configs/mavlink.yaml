# MonoNav on a MAVLink multicopter: ArduPilot (GUIDED) or PX4 (OFFBOARD), through pymavlink.
#
#   mononav run configs/mavlink.yaml
#
# As shipped it flies the built-in autopilot stand-in (real MAVLink 2 packets over 127.0.0.1,
# ArduPilot flavour) with the simulator's straight hallway rendered at the pose the autopilot
# reports (the default pipeline of configs/default.yaml, flown over MAVLink), so it runs on any
# machine and never arms a real aircraft. For a real vehicle delete `standin:` and `sim_camera:`,
# set `connection`, `camera_source`, `intrinsics_path`, the geofence and the goal, and read
# docs/mavlink.md first (setup, parameters, pre-flight checklist); for ArduPilot SITL delete only
# `standin:` and set `connection` (the hallway is then rendered at SITL's pose).
#   --set vehicle.standin.flavour=px4     the PX4 flavour of the stand-in
#   --set vehicle.fly=false               dry run: never arms, changes mode or sends a setpoint (on the
#                                         stand-in the vehicle stays on the floor, where the rendered view
#                                         has no depth: the blind-flight watchdog ends it after 8 frames)
seed: 0

vehicle:
  type: mavlink
  standin: {flavour: ardupilot}         # DELETE for a real autopilot, then set `connection`:
  # connection: udpin:0.0.0.0:14550     # telemetry radio / MAVProxy / SITL output, or tcp:127.0.0.1:5760, /dev/ttyACM0
  # autopilot: auto                     # or ardupilot / px4: refuse to fly anything else
  fly: true
  height_m: 0.4                         # flight height above the takeoff spot (the default sim run's)
  setpoint_rate_hz: 20                  # velocity setpoints per second (PX4 leaves OFFBOARD below 2 Hz)
  max_speed_m_s: 1.0                    # command limits (the planner's setpoints must fit: checked == flown)
  max_yaw_rate_deg_s: 90
  max_vertical_speed_m_s: 0.5
  heartbeat_timeout_s: 2.5              # no autopilot HEARTBEAT this long -> land
  state_timeout_s: 0.5                  # no pose telemetry this long -> land
  battery_min_v: 0.0                    # CHANGE: e.g. 14.0 for a 4S pack (0 disables the voltage check)
  battery_min_percent: 20               # land below this remaining charge
  # CHANGE: a box around your flying area in the world frame (origin at the takeoff spot, x along
  # the takeoff heading, y left, z up); leaving it -> hover and land.
  geofence_min_m: [-2.0, -10.0, 0.0]
  geofence_max_m: [25.0, 10.0, 2.0]
  sim_camera:                           # DELETE for a real camera, then set:
    world:                              # configs/default.yaml's world: a box 6 m ahead on the left
      family: straight-hallway
      obstacles: [{kind: box, center_xy_m: [6.0, 0.85], size_m: [0.6, 0.8, 1.2]}]
      random_obstacles: 0
    camera: {frame_rate_hz: 4.0}
  # camera_source: 0                    # OpenCV: device index, video file, rtsp://..., or a GStreamer pipeline
  # intrinsics_path: intrinsics.json    # mononav calibrate writes one
  # camera_latency_s: 0.0               # measured capture-to-arrival delay (docs/mavlink.md)
  # camera_pitch_down_deg: 0.0

depth:
  type: oracle                          # the stand-in's sim camera knows the true depth (as configs/default.yaml);
  noise: zoedepth                       # on hardware: zoedepth (weights) or multiview (weight-free stereo)

map:
  type: tsdf                            # as configs/default.yaml (docs/maps.md)
  recent_obstacles_path_m: 2.0
  recent_obstacles_cone_deg: 20
  recent_obstacles_min_z_m: 0.25
  carve_contradicted: true

planner:
  type: horizon                         # the default planner
  min_clearance_m: 0.5

recoveries:
  - {type: escape-margin}
  - {type: yaw-scan}
  - {type: back-off}

retarget:
  camera: auto
  views_yaw_deg: [0]

run:
  goal_m: vehicle                       # the sim world's goal; CHANGE on hardware: [x, y, z] in metres
  goal_tolerance_m: 1.0
  warm_start_plans: 3
  max_time_s: 180                       # wall-clock s from takeoff: the stand-in flies in real time (109 s at load 10 on 2 cores)

output:
  dir: ../runs
