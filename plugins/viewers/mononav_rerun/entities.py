"""Entity paths and timelines of a MonoNav recording: one place, shared by the live logger,
the offline builder, the blueprint, the tests and docs/viewer.md."""

from __future__ import annotations

# Timelines. ``sim_time`` is the vehicle clock (simulated or wall); ``frame`` the camera frame index.
TIME = "sim_time"
FRAME = "frame"

WORLD = "world"  # 3D, z up (world frame of docs/conventions.md)
WORLD_MESH = "world/mesh"  # the simulator's true world (static)
GOAL = "world/goal"
VEHICLE = "world/vehicle"  # Transform3D of T_world_body (estimated)
CAMERA = "world/camera"  # Transform3D of the first view's T_world_camera + its Pinhole
PATH_ESTIMATED = "world/path/estimated"
PATH_TRUE = "world/path/true"
MAP_OCCUPIED = "world/map/occupied"
MAP_KNOWN = "world/map/known"
CANDIDATES = "world/plan/candidates"
CHOSEN = "world/plan/chosen"
COLLISION = "world/collision"

FISHEYE = "camera/fisheye"


def view_image(i: int) -> str:
    return f"views/{i}/image"


def view_depth(i: int) -> str:
    return f"views/{i}/depth"


EVENTS = "events"

# The recording property (Rerun shows it with the recording; stored at /__properties/mononav):
# where the recording came from, the keys of summary.json's provenance block.
PROVENANCE = "mononav"

PLOT_TIMING = "plots/timing_ms"  # children: retarget_ms, depth_ms, integrate_ms, plan_ms
PLOT_VALID = "plots/depth_valid_share"  # children: view0, view1, ...
PLOT_CLEARANCE = "plots/clearance_m"  # children: chosen, required
PLOT_PROGRESS = "plots/progress_to_goal"
PLOT_FEASIBLE = "plots/feasible_candidates"

# Entities a recorded run has one row per frame / per replan on (the tests count them).
PER_FRAME = (FISHEYE, f"{PLOT_TIMING}/depth_ms")
PER_REPLAN = (CANDIDATES, f"{PLOT_TIMING}/plan_ms")
