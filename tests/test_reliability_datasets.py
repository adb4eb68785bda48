"""Datasets and simulator inputs, hostile or broken (issue 24: N9, N14, N24, N25, N26, N27).

Every reader refuses with one line naming the file (and frame, key or bound) instead of a
traceback, a hang, an out-of-memory, an implausible pose or a quote of some other file."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from mononav_core.errors import ConfigError, InputError

REPO = Path(__file__).resolve().parents[1]
SECRET = "root:x:0:0:root:/root:/bin/bash"  # what /etc/passwd's first line looks like


def mononav_sample(tmp_path, n=4, kinect=False):
    from mononav_fixture import write_sample

    folder = tmp_path / "rec"
    write_sample(folder, n=n, kinect=kinect)
    return folder


def pose_file(folder, i):
    return folder / "crazyflie-poses" / f"crazyflie_frame-{i:06d}.pose.txt"


def move_pose(folder, i, offset_m):
    """Shift frame i's camera position (MonoNav pose files: RDF world, translation in column 4)."""
    path = pose_file(folder, i)
    pose = np.loadtxt(path)
    pose[:3, 3] += offset_m
    np.savetxt(path, pose, fmt="%.18e")
    return path


# -- N9: the simulator's frame_jitter fault writes a recording its readers take back ------------
def test_frame_jitter_recording_round_trips(tmp_path, registry):
    from reliability_helpers import check_safe_ending, csv_rows, fly, sim_config

    from mononav_core.datasets.mononav import read_mononav

    # std 1 s at 4 frames/s: without ordering, stamps went back in time and below zero
    data = sim_config(vehicle_faults=[{"kind": "frame_jitter", "std_s": 1.0}], run={"max_time_s": 3})
    summary, out = fly(tmp_path, registry, data)
    check_safe_ending(out, summary)  # reads the recording strictly
    rec = read_mononav(out / "recording")
    stamps = [f.timestamp_s for f in rec]
    assert len(stamps) >= 5 and all(b > a for a, b in zip(stamps, stamps[1:])) and min(stamps) >= 0.0
    recorded = [float(r["timestamp_s"]) for r in csv_rows(out / "frames.csv")]
    assert recorded == pytest.approx(stamps, abs=1e-4)  # the loop saw the same increasing times


def test_jittered_stamps_keep_delivery_order_within_three_std():
    from mononav_core.config import validate_model
    from mononav_core.interfaces import Context
    from mononav_core.types import Setpoint
    from mononav_vehicles.sim.vehicle import SimVehicle

    def stamps(faults):
        data = {"world": {"family": "straight-hallway"}, "faults": faults,
                "camera": {"intrinsics": {"model": "pinhole", "width": 32, "height": 24, "fx": 20.0, "fy": 20.0,
                                          "cx": 15.5, "cy": 11.5}, "render_scale": 1.0}}
        v = SimVehicle(validate_model(SimVehicle.Params, data, "vehicle", "."), Context(seed=0, config_dir=".", output_dir=None))
        v.start()
        out = {}
        for _ in range(40):
            v.apply(Setpoint(0.3, 0.0, 0.0, 0.4, 0.1))
            frame = v.observe().frame
            if frame is not None:
                out[frame.index] = frame.timestamp_s
        return out

    std = 0.5
    plain, jittered = stamps([]), stamps([{"kind": "frame_jitter", "std_s": std}])
    times = [jittered[i] for i in sorted(jittered)]
    assert all(b > a for a, b in zip(times, times[1:]))
    assert all(abs(jittered[i] - plain[i]) <= 3 * std + 1e-9 for i in jittered)
    assert any(abs(jittered[i] - plain[i]) > 0.01 for i in jittered)  # still jittered


# -- N14: implausible poses -----------------------------------------------------------------------
def test_a_pose_jump_in_a_mononav_recording_is_refused_naming_file_and_frame(tmp_path):
    from mononav_core.datasets.mononav import read_mononav
    from mononav_core.datasets.recording import DatasetWarning

    folder = mononav_sample(tmp_path)
    path = move_pose(folder, 2, [1e12, 0.0, 0.0])
    with pytest.raises(InputError) as info:
        read_mononav(folder)
    message = str(info.value)
    assert "\n" not in message
    assert message.startswith(f"{path}: frame 2: the camera is 1e+12 m from the world's origin, beyond the bound of 1e+06 m")
    with pytest.warns(DatasetWarning, match="frame 2"):
        assert [f.index for f in read_mononav(folder, lenient=True)] == [0, 1, 3]


def test_the_pose_step_bound_is_the_stated_speed_times_the_time_step(tmp_path):
    from mononav_core.datasets.mononav import read_mononav
    from mononav_core.datasets.recording import MAX_SPEED_M_S, POSE_STEP_SLACK_M

    folder = mononav_sample(tmp_path)  # frames 0.25 s apart, 0.3 m steps
    allowed = POSE_STEP_SLACK_M + MAX_SPEED_M_S * 0.25  # 26 m
    # frame 3 alone moved (it is the last): its step from frame 2 is ~ the offset
    path = move_pose(folder, 3, [allowed - 1.0, 0.0, 0.0])
    assert len(read_mononav(folder)) == 4
    move_pose(folder, 3, [2.0, 0.0, 0.0])
    with pytest.raises(InputError, match=rf"^{path}: frame 3: the camera jumps 2[5-7](\.\d)? m in 0\.25 s from frame 2, "
                                         rf"beyond the bound of 1 m \+ 100 m/s x the time step \(26 m\)"):
        read_mononav(folder)


def test_a_pose_jump_in_a_tum_recording_names_groundtruth_and_frame(tmp_path):
    from tum_fixture import write_tum

    from mononav_core.datasets.tum import read_tum

    folder = tmp_path / "tum"
    write_tum(folder, n=6)
    lines = (folder / "groundtruth.txt").read_text().splitlines()
    out = []
    for line in lines:
        parts = line.split()
        if not line.startswith("#") and float(parts[0]) > 1305031102.175304 + 0.09:  # from frame 3 on
            parts[1] = f"{float(parts[1]) + 1e12:.6f}"
        out.append(" ".join(parts))
    (folder / "groundtruth.txt").write_text("\n".join(out) + "\n")
    with pytest.raises(InputError, match=rf"^{folder / 'groundtruth.txt'} \(the pose at t=\d+\.\d+\): frame 3: "
                                         r"the camera (is|jumps) 1e\+12 m"):
        read_tum(folder)


def test_a_pose_jump_in_a_ros_bag_is_refused(tmp_path):
    pytest.importorskip("rosbags")
    import rosbag_fixture as rf

    from mononav_core.datasets.mononav import read_mononav
    from mononav_core.datasets.rosbag import read_rosbag

    rec = read_mononav(mononav_sample(tmp_path, n=4, kinect=True))
    frames = list(rec.frames)
    T = frames[2].T_world_camera.copy()
    T[:3, 3] += [0.0, 1e12, 0.0]
    frames[2] = replace(frames[2], T_world_camera=T)
    bag = rf.write_bag(replace(rec, frames=tuple(frames)), tmp_path / "flight", storage="sqlite3")
    with pytest.raises(InputError, match=rf"^{bag}: /odom .*: frame 2: the camera is 1e\+12 m from the world's origin"):
        read_rosbag(bag)


def test_a_simulated_pose_jump_is_bounded_in_the_config():
    from mononav_core.config import validate_model
    from mononav_vehicles.sim.vehicle import SimVehicle

    with pytest.raises(ConfigError, match=r"^vehicle\.faults\.0\.pose_jump\.offset_m: .*each component must be within "
                                          r"\+-1000 m \(the bound on a simulated pose jump\)"):
        validate_model(SimVehicle.Params, {"faults": [{"kind": "pose_jump", "offset_m": [1e9, 0, 0]}]}, "vehicle", ".")


def test_a_far_estimate_is_one_planner_error_not_a_149_gib_allocation():
    # A 1e9 m jump of the estimate made the horizon planner sample the line to the goal every
    # 5 cm (2e10 points, 149 GiB). 2e5 m (64 MB unbounded) shows the bound without the risk.
    from mononav_core.interfaces import Context
    from mononav_core.testing.planners import empty_map, state_at
    from mononav_planners.horizon import HorizonParams, HorizonPlanner

    planner = HorizonPlanner(HorizonParams(), Context(seed=0))
    with pytest.raises(ValueError, match=r"^the goal is 2e\+05 m from the estimated position, beyond the 100000 m "
                                         r"this planner guides over"):
        planner.plan(state_at(2e5, 0.0, 0.4), np.array([0.0, 0.0, 0.4]), empty_map())


# -- N24: a zero-byte image -----------------------------------------------------------------------
def test_a_zero_byte_image_is_one_line_naming_the_file(tmp_path):
    from mononav_core.datasets.mononav import read_mononav
    from mononav_core.datasets.recording import DatasetWarning, image_problem, read_rgb

    folder = mononav_sample(tmp_path)
    jpg = folder / "crazyflie-rgb-images" / "crazyflie_frame-000001.rgb.jpg"
    jpg.write_bytes(b"")
    expected = f"{jpg}: empty image file (0 bytes); expected a JPEG or PNG image"
    with pytest.raises(InputError) as info:  # was cv2.error (an OpenCV assertion traceback)
        read_rgb(jpg)
    assert str(info.value) == expected
    assert image_problem(jpg) == expected
    with pytest.warns(DatasetWarning, match="empty image file"):
        assert [f.index for f in read_mononav(folder, lenient=True)] == [0, 2, 3]


def test_an_empty_compressed_image_message_is_one_line():
    from types import SimpleNamespace

    from mononav_core.datasets.rosbag import COMPRESSED_IMAGE, decode_image

    msg = SimpleNamespace(format="jpeg", data=np.zeros(0, np.uint8))
    with pytest.raises(InputError, match=r"^bag: /camera at 1 s: empty CompressedImage \(0 bytes of data\)$"):
        decode_image(msg, COMPRESSED_IMAGE, "bag: /camera at 1 s")


# -- N25: files that are not files ----------------------------------------------------------------
# Each case runs in a child process with a memory and time limit: before the fix /dev/zero was
# read until memory ran out and a FIFO blocked for ever.
CHILD = textwrap.dedent("""
    import json, resource, sys
    resource.setrlimit(resource.RLIMIT_AS, (3 << 30, 3 << 30))
    sys.path[:0] = [sys.argv[3]]
    from mononav_core.errors import InputError
    kind, folder = sys.argv[1], sys.argv[2]
    try:
        if kind == "mononav":
            from mononav_core.datasets.mononav import read_mononav
            rec = read_mononav(folder)
            rec[1].load_image()
        elif kind == "tum":
            from mononav_core.datasets.tum import read_tum
            read_tum(folder)
        elif kind == "rosbag":
            from mononav_core.datasets.rosbag import read_rosbag
            read_rosbag(folder)
        print(json.dumps({"ok": True}))
    except (InputError, ValueError) as exc:
        print(json.dumps({"error": str(exc), "type": type(exc).__name__}))
""")


def read_in_child(kind: str, folder: Path) -> dict:
    try:
        proc = subprocess.run([sys.executable, "-c", CHILD, kind, str(folder), str(REPO)], capture_output=True,
                              text=True, timeout=60)
    except subprocess.TimeoutExpired:
        pytest.fail(f"reading {folder} blocked for 60 s")
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "Traceback" not in proc.stderr, proc.stderr[-2000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


def fifo(path: Path) -> str:
    path.unlink(missing_ok=True)
    os.mkfifo(path)
    return "a named pipe (FIFO), not a regular file"


def dev_zero(path: Path) -> str:
    path.unlink(missing_ok=True)
    path.symlink_to("/dev/zero")
    return "a character device, not a regular file"


@pytest.mark.skipif(not os.path.exists("/dev/zero") or not hasattr(os, "mkfifo"), reason="needs /dev/zero and FIFOs")
@pytest.mark.parametrize("make", [fifo, dev_zero], ids=["fifo", "dev-zero"])
@pytest.mark.parametrize("member, what", [
    ("crazyflie-poses/crazyflie_frame-000001.pose.txt", "pose file"),
    ("crazyflie-rgb-images/crazyflie_frame-000001.rgb.jpg", "image file"),
    ("crazyflie-timestamps.txt", "timestamps file"),
    ("intrinsics.json", None),
])
def test_mononav_files_that_are_not_regular_files_are_refused(tmp_path, make, member, what):
    folder = mononav_sample(tmp_path)
    path = folder / member
    kind = make(path)
    result = read_in_child("mononav", folder)
    if what is None:  # intrinsics.json: the camera loader's own wording
        assert result["error"] == f"{path}: not a MonoNav intrinsics.json (is {kind})"
    else:
        assert result["error"] == f"{path}: {what} is {kind}"


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="needs FIFOs")
@pytest.mark.parametrize("member", ["rgb.txt", "groundtruth.txt", "depth.txt"])
def test_tum_lists_that_are_fifos_are_refused(tmp_path, member):
    from tum_fixture import write_tum

    folder = tmp_path / "tum"
    write_tum(folder, n=3)
    kind = fifo(folder / member)
    assert read_in_child("tum", folder)["error"] == f"{folder / member}: list file is {kind}"


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="needs FIFOs")
def test_a_bag_that_is_a_fifo_is_refused(tmp_path):
    pytest.importorskip("rosbags")
    bag = tmp_path / "flight.bag"
    kind = fifo(bag)
    assert read_in_child("rosbag", bag)["error"] == f"{bag}: bag file is {kind}"


def test_a_file_far_larger_than_its_kind_is_refused_unread(tmp_path):
    from mononav_core.datasets.mononav import read_mononav

    folder = mononav_sample(tmp_path)
    path = pose_file(folder, 1)
    with open(path, "r+b") as f:
        f.truncate(1 << 20)  # a sparse 1 MiB "pose file" (an 8 GiB one was read whole before the bound)
    with pytest.raises(InputError, match=rf"^{path}: pose file is 1\.0 MiB, more than the 65536 bytes such a file may hold$"):
        read_mononav(folder)


def linked_secret(tmp_path: Path, target: Path) -> None:
    secret = tmp_path / "passwd"
    secret.write_text(SECRET + "\ndaemon:x:1:1:daemon:/usr/sbin:/usr/sbin/nologin\n")
    target.unlink(missing_ok=True)
    target.symlink_to(secret)


@pytest.mark.parametrize("member", ["crazyflie-poses/crazyflie_frame-000001.pose.txt", "crazyflie-timestamps.txt"])
def test_a_mononav_file_linked_to_another_file_is_not_quoted(tmp_path, member):
    from mononav_core.datasets.mononav import read_mononav

    folder = mononav_sample(tmp_path)
    path = folder / member
    linked_secret(tmp_path, path)
    with pytest.raises(InputError) as info:
        read_mononav(folder)
    message = str(info.value)
    assert message.startswith(f"{path}:1: expected ") and "\n" not in message
    said = message.removeprefix(f"{path}:1: ")
    assert "root" not in said and "bin" not in said, message


@pytest.mark.parametrize("member", ["rgb.txt", "groundtruth.txt"])
def test_a_tum_list_linked_to_another_file_is_not_quoted(tmp_path, member):
    from tum_fixture import write_tum

    from mononav_core.datasets.tum import read_tum

    folder = tmp_path / "tum"
    write_tum(folder, n=3)
    linked_secret(tmp_path, folder / member)
    with pytest.raises(InputError) as info:
        read_tum(folder)
    message = str(info.value)
    assert message.startswith(f"{folder / member}:1: expected 2 fields, got 1" if member == "rgb.txt"
                              else f"{folder / member}:1: expected 8 fields, got 1")
    assert "root" not in message.removeprefix(str(folder / member)), message


@pytest.mark.skipif(not os.path.isfile("/etc/passwd"), reason="no /etc/passwd")
def test_a_pose_file_linked_to_etc_passwd_does_not_leak_it(tmp_path):
    from mononav_core.datasets.mononav import read_mononav

    folder = mononav_sample(tmp_path)
    path = pose_file(folder, 2)
    path.unlink()
    path.symlink_to("/etc/passwd")
    first_line = Path("/etc/passwd").read_text().splitlines()[0]
    with pytest.raises(InputError) as info:
        read_mononav(folder)
    assert str(info.value).startswith(f"{path}:1: expected 4 numbers, got ")
    said = str(info.value).removeprefix(f"{path}:1: ")
    assert first_line[:8] not in said and first_line.split(":")[0] not in said, said


# -- N26: huge cameras ----------------------------------------------------------------------------
CAMERA = {"model": "pinhole", "width": 64, "height": 48, "fx": 40.0, "fy": 40.0, "cx": 31.5, "cy": 23.5}


@pytest.mark.parametrize("change, expected", [
    ({"width": 1_000_000}, r"width 1000000 px is beyond the bound of 16384 px per side"),
    ({"height": 10**12}, r"height 1000000000000 px is beyond the bound of 16384 px per side"),
    ({"width": 10000, "height": 10000}, r"width x height = 10000 x 10000 = 100\.0 MP is beyond the bound of 50 MP"),
    ({"fx": 1e300}, r"fx 1e\+300 px is beyond the bound of 1e\+06 px"),
    ({"cy": 1e9}, r"cy 1e\+09 px is beyond the bound of \|cy\| <= 1e\+06 px"),
    ({"model": "radtan", "k1": 1e20}, r"k1 1e\+20 is beyond the bound of \|k1\| <= 10000"),
], ids=["width", "height", "pixels", "fx", "cy", "k1"])
def test_huge_cameras_are_one_config_line_naming_key_and_bound(tmp_path, registry, change, expected):
    from core_helpers import write_toy_config

    from mononav_core.config import load_config

    path = write_toy_config(tmp_path, retarget={"camera": {**CAMERA, **change}})
    with pytest.raises(ConfigError) as info:
        load_config(path, registry)
    message = str(info.value)
    assert info.value.exit_code == 2 and "\n" not in message
    assert message.startswith(f"{path}: retarget.camera: ")
    assert __import__("re").search(expected, message), message


def test_a_huge_camera_in_intrinsics_json_names_the_file_and_bound(tmp_path):
    from mononav_core.datasets.mononav import read_mononav

    folder = mononav_sample(tmp_path)
    data = json.loads((folder / "intrinsics.json").read_text())
    data["Width"] = 10**9
    (folder / "intrinsics.json").write_text(json.dumps(data))
    with pytest.raises(InputError, match=rf"^{folder / 'intrinsics.json'}: not a MonoNav intrinsics.json \(width "
                                         r"1000000000 px is beyond the bound of 16384 px per side\)$"):
        read_mononav(folder)


def test_a_huge_camera_exits_2_from_the_cli(tmp_path):
    from core_helpers import write_toy_config
    from reliability_helpers import cli_env

    path = write_toy_config(tmp_path, retarget={"camera": {**CAMERA, "width": 10**6, "height": 10**6}})
    proc = subprocess.run([sys.executable, "-m", "mononav_core.cli", "run", str(path), "--output", str(tmp_path / "out")],
                          capture_output=True, text=True, env=cli_env(), timeout=120)
    assert proc.returncode == 2, proc.stderr  # was 1, "out of memory while preparing the run"
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "retarget.camera" in lines[0] and "beyond the bound of 16384 px" in lines[0], proc.stderr


# -- N27: views that see nothing, absurd goals ----------------------------------------------------
def test_views_that_see_nothing_name_the_config_file(tmp_path, registry):
    from reliability_helpers import fly, sim_config

    with pytest.raises(ConfigError) as info:
        fly(tmp_path, registry, sim_config(retarget={"views_yaw_deg": [0, 180], "camera": CAMERA}))
    assert str(info.value).startswith(f"{tmp_path / 'cfg.yaml'}: retarget.views_yaw_deg[1]: the view at yaw 180")


@pytest.mark.parametrize("section, key", [("run", "goal_m"), ("vehicle", "world")])
def test_an_absurd_goal_is_one_line_naming_the_key_without_numpy_warnings(tmp_path, registry, section, key):
    from reliability_helpers import sim_config, write_config

    from mononav_core.config import load_config

    data = sim_config()
    if section == "run":
        data["run"]["goal_m"] = [1e300, 0.0, 1.0]
        where = "run.goal_m: expected three numbers [x, y, z] in metres, each within +-1e+06 m"
    else:
        data["vehicle"]["world"]["goal_m"] = [1e300, 0.0, 1.0]
        where = "vehicle.world.goal_m: each coordinate must be within +-10000 m"
    path = write_config(tmp_path, data)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a NumPy overflow warning fails the test
        with pytest.raises(ConfigError) as info:
            load_config(path, registry)
    assert str(info.value).startswith(f"{path}: {where}"), str(info.value)


def test_the_simulator_refuses_a_far_goal_without_numpy_warnings():
    from mononav_core.config import validate_model
    from mononav_core.interfaces import Context
    from mononav_vehicles.sim.vehicle import SimVehicle

    v = SimVehicle(validate_model(SimVehicle.Params, {"world": {"family": "straight-hallway"}}, "vehicle", "."),
                   Context(seed=0, config_dir=".", output_dir=None))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(ValueError, match=r"^goal \[1e\+300, 0, 1\] m cannot be reached in the straight-hallway "
                                             r"world: it is beyond \+-10000 m"):
            v.validate_goal(np.array([1e300, 0.0, 1.0]))
