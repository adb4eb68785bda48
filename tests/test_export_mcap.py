"""``mononav export RUN --format mcap``: every stream of a run folder in one MCAP file that the
``mcap`` reader (with its ROS 2 decoder) and ``rosbags`` both decode, with the values the run
folder holds."""

from __future__ import annotations

import csv
import hashlib
import json
from pathlib import Path

import numpy as np
import pytest
import yaml

pytest.importorskip("mcap", reason="the rosbag extra is not installed (pip install 'mononav[rosbag]')")
pytest.importorskip("rosbags", reason="the rosbag extra is not installed (pip install 'mononav[rosbag]')")

from mononav_core.cli import main  # noqa: E402
from mononav_core.datasets.foxglove_mcap import FOXGLOVE_MSGS, read_ply_points  # noqa: E402
from mononav_core.datasets.mononav import read_mononav  # noqa: E402
from mononav_core.datasets.ros_frames import quaternion_xyzw_to_matrix  # noqa: E402
from mononav_core.geometry import pose_2d  # noqa: E402

SIM = {
    "seed": 3,
    "vehicle": {"type": "sim", "world": {"family": "left-turn"},
                "camera": {"frame_rate_hz": 10.0, "render_scale": 0.25}},
    "depth": {"type": "oracle", "noise": "none"},
    "map": {"type": "tsdf", "max_clearance_m": 0.5, "block_count": 600},
    "planner": {"type": "primitives", "min_clearance_m": 0.3, "duration_s": 0.5},
    "retarget": {"camera": "kinect"},
    "run": {"warm_start_plans": 0, "max_time_s": 2.5},
    "output": {"record_views": True, "plot": False, "progress": False},
}


@pytest.fixture(scope="module")
def sim_config(tmp_path_factory):
    path = tmp_path_factory.mktemp("cfg") / "sim.yaml"
    path.write_text(yaml.safe_dump(SIM))
    return path


@pytest.fixture(scope="module")
def run_dir(sim_config, tmp_path_factory):
    out = tmp_path_factory.mktemp("run") / "run"
    assert main(["run", str(sim_config), "--output", str(out)]) == 0
    return out


def _mcap_messages(path: Path) -> dict[str, list]:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    out: dict[str, list] = {}
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for schema, channel, message, decoded in reader.iter_decoded_messages(log_time_order=True):
            out.setdefault(channel.topic, []).append((schema.name, message.log_time, decoded))
    return out


def _steps(run_dir: Path) -> list[dict]:
    with open(run_dir / "steps.csv", newline="") as f:
        return list(csv.DictReader(f))


def _matrix(pose) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = quaternion_xyzw_to_matrix(pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w)
    T[:3, 3] = (pose.position.x, pose.position.y, pose.position.z)
    return T


@pytest.mark.slow
def test_export_holds_every_stream_with_the_run_folders_values(run_dir, tmp_path, capsys):
    out = tmp_path / "run.mcap"
    assert main(["export", str(run_dir), "--format", "mcap", "--output", str(out)]) == 0, capsys.readouterr().err
    messages = _mcap_messages(out)
    recording = read_mononav(run_dir / "recording")
    steps = _steps(run_dir)
    n_frames, n_steps = len(recording), len(steps)
    assert n_frames >= 5 and n_steps >= 5
    expected = {"/camera/image": n_frames, "/camera/calibration": n_frames, "/view/image": n_frames,
                "/view/depth": n_frames, "/view/calibration": n_frames, "/pose/estimated": n_steps,
                "/pose/true": n_steps, "/goal": 1, "/map": 1}
    assert {k: len(messages.get(k, [])) for k in expected} == expected
    assert {m[0] for m in messages["/camera/image"]} == {"foxglove_msgs/msg/CompressedImage"}
    assert {m[0] for m in messages["/view/depth"]} == {"foxglove_msgs/msg/RawImage"}

    # Camera frames: the recorded JPEG bytes, at the recorded times, posed by /tf world -> camera.
    camera_tf = [m[2] for m in messages["/tf"] if m[2].child_frame_id == "camera"]
    assert len(camera_tf) == n_frames
    for f, (_, log_ns, image), (_, _, depth), tf in zip(recording, messages["/camera/image"], messages["/view/depth"], camera_tf):
        assert log_ns == round(f.timestamp_s * 1e9) and image.format == "jpeg" and image.frame_id == "camera"
        assert bytes(image.data) == Path(f.image_path).read_bytes()
        d = np.frombuffer(bytes(depth.data), "<f4").reshape(depth.height, depth.width)
        np.testing.assert_array_equal(d, f.load_depth())
        T = np.eye(4)
        T[:3, :3] = quaternion_xyzw_to_matrix(tf.rotation.x, tf.rotation.y, tf.rotation.z, tf.rotation.w)
        T[:3, 3] = (tf.translation.x, tf.translation.y, tf.translation.z)
        np.testing.assert_allclose(T, f.T_world_camera, atol=1e-9)
    calib = messages["/camera/calibration"][0][2]
    assert (calib.width, calib.height, calib.distortion_model) == (recording.camera.width, recording.camera.height, "plumb_bob")
    np.testing.assert_allclose(np.reshape(calib.k, (3, 3)), recording.camera.K)

    # Poses: estimated and true, as steps.csv has them.
    for row, (_, _, est), (_, _, true) in zip(steps, messages["/pose/estimated"], messages["/pose/true"]):
        np.testing.assert_allclose(_matrix(est.pose), pose_2d(*(float(row[k]) for k in ("x_m", "y_m", "z_m", "yaw_rad"))), atol=1e-9)
        np.testing.assert_allclose(_matrix(true.pose)[:3, 3], [float(row[k]) for k in ("true_x_m", "true_y_m", "true_z_m")], atol=1e-9)
    flown = messages["/path/flown"][-1][2]
    assert len(flown.poses) == n_steps and flown.frame_id == "world"
    np.testing.assert_allclose(_matrix(flown.poses[-1])[:3, 3], [float(steps[-1][k]) for k in ("x_m", "y_m", "z_m")], atol=1e-9)

    # The map: the occupied points of map_occupied.ply as float32 x y z.
    cloud = messages["/map"][0][2]
    points = np.frombuffer(bytes(cloud.data), "<f4").reshape(-1, 3)
    assert cloud.point_stride == 12 and [(f.name, f.offset, f.type) for f in cloud.fields] == [("x", 0, 7), ("y", 4, 7), ("z", 8, 7)]
    np.testing.assert_array_equal(points, read_ply_points(run_dir / "map_occupied.ply").astype(np.float32))
    assert len(points) > 100
    goal = messages["/goal"][0][2]
    assert [goal.pose.position.x, goal.pose.position.y, goal.pose.position.z] == \
        json.loads((run_dir / "summary.json").read_text())["goal_world_m"]


@pytest.mark.slow
def test_rosbags_reads_the_export(run_dir, tmp_path):
    from rosbags.highlevel import AnyReader

    out = tmp_path / "run.mcap"
    assert main(["export", str(run_dir), "--output", str(out)]) == 0
    by_mcap = {k: len(v) for k, v in _mcap_messages(out).items()}
    counts: dict[str, int] = {}
    with AnyReader([out]) as reader:
        assert {c.topic: c.msgtype for c in reader.connections}["/map"] == "foxglove_msgs/msg/PointCloud"
        for connection, _, raw in reader.messages():
            msg = reader.deserialize(raw, connection.msgtype)
            counts[connection.topic] = counts.get(connection.topic, 0) + 1
            if connection.topic == "/camera/image":
                assert msg.format == "jpeg" and len(msg.data) > 100
    assert counts == by_mcap


@pytest.mark.slow
def test_export_leaves_the_run_folder_alone_and_refuses_to_overwrite(run_dir, capsys):
    def snapshot():
        return {str(p.relative_to(run_dir)): hashlib.sha256(p.read_bytes()).hexdigest()
                for p in sorted(run_dir.rglob("*")) if p.is_file()}

    before = snapshot()
    default = run_dir.parent / f"{run_dir.name}.mcap"
    assert main(["export", str(run_dir)]) == 0
    assert f"outputs: {default}" in capsys.readouterr().out and default.stat().st_size > 0
    assert snapshot() == before
    assert main(["export", str(run_dir)]) == 2
    err = capsys.readouterr().err.strip()
    assert err == f"mononav: error: {default}: exists; pass --overwrite to replace it or choose another --output"
    assert main(["export", str(run_dir), "--overwrite"]) == 0


def test_export_of_a_folder_that_is_no_run_is_one_line(tmp_path, capsys):
    assert main(["export", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "not a run folder (expected config.yaml" in err
    assert main(["export", str(tmp_path / "missing")]) == 2
    assert "run folder not found" in capsys.readouterr().err
    assert not list(tmp_path.glob("*.mcap"))


@pytest.mark.slow
def test_fly_exports_at_run_end_with_every_plan_and_a_growing_map(sim_config, tmp_path, capsys):
    out = tmp_path / "flight.mcap"
    status = main(["export", str(sim_config), "--fly", "--run-output", str(tmp_path / "run"), "--output", str(out),
                   "--map-period-s", "1.0"])
    assert status == 0, capsys.readouterr().err
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    messages = _mcap_messages(out)
    plans = messages["/plan/path"]
    assert 1 <= len(plans) <= summary["replans"]
    assert all(len(m[2].poses) >= 2 for m in plans)
    assert len(messages["/map"]) >= 2  # snapshots during the flight, then the final map
    times = [m[1] for m in messages["/map"]]
    assert times == sorted(times) and len(set(times)) == len(times)
    assert len(messages["/camera/image"]) == summary["frames"]


def test_foxglove_definitions_match_the_published_schemas():
    """Our ROS 2 definitions carry the field names of Foxglove's published protobuf schemas
    (lower case: ROS 2 field names may not hold capitals, so CameraCalibration's D K R P are d k r p
    in the ROS 2 schemas)."""
    pb = pytest.importorskip("foxglove_schemas_protobuf", reason="foxglove-schemas-protobuf not installed (test extra)")
    import importlib

    for name, text in FOXGLOVE_MSGS.items():
        short = name.rsplit("/", 1)[1]
        module = importlib.import_module(f"{pb.__name__}.{short}_pb2")
        published = [f.name.lower() for f in getattr(module, short).DESCRIPTOR.fields]
        ours = [line.split()[1] for line in text.strip().splitlines() if "=" not in line]
        assert sorted(ours) == sorted(published), name


def test_without_the_rosbag_extra_export_says_what_to_install(tmp_path, monkeypatch, capsys):
    (tmp_path / "run").mkdir()
    (tmp_path / "run" / "config.yaml").write_text("seed: 0\n")
    (tmp_path / "run" / "steps.csv").write_text("step,time_s,x_m,y_m,z_m,yaw_rad\n1,0.1,0,0,0.4,0\n")
    monkeypatch.setitem(__import__("sys").modules, "mcap.writer", None)
    assert main(["export", str(tmp_path / "run")]) == 2
    assert "writing MCAP needs the mcap and rosbags packages; install them with: pip install 'mononav[rosbag]'" in capsys.readouterr().err
    assert not (tmp_path / "run.mcap").exists()
