"""``mononav record-training-data``: what train-depth reads back is exact ground truth at the
written pose, in the requested view camera, from free-space poses of training seeds only; the
command resumes and refuses mistakes with one line."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from mononav_core.camera import KINECT, PinholeCamera
from mononav_core.cli import _registry, main
from mononav_core.config import load_config
from mononav_core.datasets.mononav import depth_to_millimetres, read_mononav
from mononav_core.retarget import Retargeter
from mononav_vehicles.sim import SimVehicle
from mononav_vehicles.training_data import (CLEARANCE_M, HEIGHT_RANGE_M, MANIFEST, TILT_DEG, WorldJob, artifacts_for,
                                            world_simulator)

ROOT = Path(__file__).resolve().parents[3]
CONFIG = ROOT / "configs" / "training-data.yaml"
SMALL = PinholeCamera(width=160, height=120, fx=131.25, fy=131.25, cx=79.5, cy=59.5)
SMALL_JSON = json.dumps({"width": 160, "height": 120, "fx": 131.25, "fy": 131.25, "cx": 79.5, "cy": 59.5})


def record(out: Path, *extra: str, seeds="3", families="t-intersection", frames="5") -> int:
    return main(["record-training-data", str(CONFIG), "--out", str(out), "--seeds", seeds, "--families", families,
                 "--frames-per-world", frames, *extra])


def sim_of(family: str, seed: int, artifacts: bool) -> SimVehicle:
    """The simulator the command used for that world (the training config's vehicle)."""
    params = load_config(CONFIG, _registry()).components["vehicle"].params
    return world_simulator(params, WorldJob(family, seed, artifacts))


@pytest.fixture(scope="module")
def small_recording(tmp_path_factory):
    out = tmp_path_factory.mktemp("training") / "data"
    assert record(out, "--view-camera", SMALL_JSON, "--artifacts", "mixed", seeds="3-4", frames="6") == 0
    return out


def test_depth_is_exact_ground_truth_at_the_written_pose(small_recording):
    for name, family, seed in (("t-intersection-seed0003", "t-intersection", 3), ("t-intersection-seed0004", "t-intersection", 4)):
        info = json.loads((small_recording / name / "world.json").read_text())
        recording = read_mononav(small_recording / name)
        assert recording.depth_camera == SMALL and len(recording.frames) == 6
        sim = sim_of(family, seed, info["artifacts"])
        retargeter = Retargeter(sim.camera, SMALL)
        for frame in recording.frames:
            stored = np.load(frame.depth_path)
            fresh = sim.render_depth(SMALL, frame.T_world_camera)
            assert stored.dtype == np.uint16 and stored.shape == (120, 160)
            assert np.array_equal(stored, depth_to_millimetres(fresh))  # the same millimetres, 0 where no hit
            assert (stored > 0).mean() > 0.99  # closed worlds: depth nearly everywhere (0 = none)
            # the view image is the raw frame retargeted as the pipeline does (both stored as JPEG)
            raw = sim.render_frame(frame.T_world_camera, frame.index)
            expected = retargeter.remap(raw)
            view = cv2.imread(str(frame.depth_image_path))[:, :, ::-1]
            assert np.mean(np.abs(view.astype(int) - expected.astype(int))) < 4


def test_poses_are_free_and_shaped_like_flight(small_recording):
    sim = sim_of("t-intersection", 3, False)
    recording = read_mononav(small_recording / "t-intersection-seed0003")
    for frame in recording.frames:
        T_world_body = frame.T_world_camera @ np.linalg.inv(sim.T_body_camera)
        position = T_world_body[:3, 3]
        assert sim.scene.free_space_problem(position, CLEARANCE_M) is None
        assert HEIGHT_RANGE_M[0] - 1e-9 <= position[2] <= HEIGHT_RANGE_M[1] + 1e-9
        up = T_world_body[:3, 2]
        assert np.degrees(np.arccos(np.clip(up[2], -1, 1))) <= np.hypot(TILT_DEG, TILT_DEG) + 1e-6


def test_manifest_and_folders(small_recording):
    manifest = json.loads((small_recording / MANIFEST).read_text())
    assert manifest["seeds"] == [3, 4] and manifest["families"] == ["t-intersection"]
    assert manifest["frames_per_world"] == 6 and manifest["randomized"] is True
    assert manifest["view_camera"]["width"] == 160 and manifest["artifacts"] == "mixed"
    assert manifest["mononav_version"] and "record-training-data" in manifest["command"]
    assert sorted(manifest["worlds"]) == ["t-intersection-seed0003", "t-intersection-seed0004"]
    # mixed: one of the two seeds with artifacts, one without
    assert {w["artifacts"] for w in manifest["worlds"].values()} == {True, False}
    assert (small_recording / "t-intersection-seed0003" / "kinect-intrinsics.json").is_file()
    assert not (small_recording / ".partial").exists()


def test_mixed_artifacts_cover_half_of_every_family():
    from mononav_vehicles.sim.params import WORLD_FAMILIES

    for family in WORLD_FAMILIES:
        on = [artifacts_for("mixed", family, s) for s in range(10)]
        assert sum(on) == 5
    assert artifacts_for("on", "dead-end", 3) and not artifacts_for("off", "dead-end", 4)


def test_families_of_one_seed_get_their_own_artifacts():
    gray = np.full((480, 640, 3), 128, np.uint8)
    a, b = (sim_of(f, 5, True).artifacts for f in ("dead-end", "left-turn"))
    assert a.active and not np.array_equal(a.apply(gray, 2), b.apply(gray, 2))
    assert np.array_equal(a.apply(gray, 2), sim_of("dead-end", 5, True).artifacts.apply(gray, 2))
    assert not sim_of("dead-end", 5, False).artifacts.active


def test_kinect_default_writes_no_kinect_intrinsics(tmp_path):
    assert record(tmp_path / "k", "--artifacts", "off", frames="1") == 0
    world = tmp_path / "k" / "t-intersection-seed0003"
    assert not (world / "kinect-intrinsics.json").exists()
    recording = read_mononav(world)
    assert recording.depth_camera == KINECT
    assert np.load(recording.frames[0].depth_path).shape == (480, 640)


def test_resume_skips_complete_worlds_and_redoes_partial_ones(tmp_path, capsys):
    out = tmp_path / "r"
    assert record(out, "--view-camera", SMALL_JSON, seeds="0-1", frames="2") == 0
    done = out / "t-intersection-seed0000" / "kinect-depth-images" / "kinect_frame-000000.depth.npy"
    stamp = done.stat().st_mtime_ns
    (out / ".partial").mkdir()
    (out / "t-intersection-seed0001").rename(out / ".partial" / "t-intersection-seed0001")  # as if interrupted
    capsys.readouterr()
    assert record(out, "--view-camera", SMALL_JSON, seeds="0-2", frames="2") == 0
    printed = capsys.readouterr().out
    assert "1 already complete" in printed and "t-intersection-seed0000" not in printed.split("\n", 1)[1]
    assert done.stat().st_mtime_ns == stamp
    assert sorted(p.name for p in out.iterdir()) == [MANIFEST, "t-intersection-seed0000", "t-intersection-seed0001",
                                                     "t-intersection-seed0002"]
    assert json.loads((out / MANIFEST).read_text())["seeds"] == [0, 1, 2]
    # other settings in the same folder: refused, nothing written
    assert record(out, "--view-camera", SMALL_JSON, seeds="5", frames="3") == 2
    assert "frames_per_world" in capsys.readouterr().err
    assert not (out / "t-intersection-seed0005").exists()


def test_parallel_workers_write_the_same_data(tmp_path):
    assert record(tmp_path / "serial", "--view-camera", SMALL_JSON, seeds="7-8", frames="2") == 0
    assert record(tmp_path / "parallel", "--view-camera", SMALL_JSON, "--workers", "2", seeds="7-8", frames="2") == 0
    for world in ("t-intersection-seed0007", "t-intersection-seed0008"):
        for f in sorted((tmp_path / "serial" / world / "kinect-depth-images").iterdir()):
            assert f.read_bytes() == (tmp_path / "parallel" / world / "kinect-depth-images" / f.name).read_bytes()
        for f in sorted((tmp_path / "serial" / world / "crazyflie-poses").iterdir()):
            assert f.read_bytes() == (tmp_path / "parallel" / world / "crazyflie-poses" / f.name).read_bytes()


@pytest.mark.slow
def test_workers_end_when_the_command_is_killed(tmp_path):
    """SIGKILL leaves the pool no chance to shut down: its spawned workers must still end
    (they watch their parent), not wait on a dead queue for ever."""
    import signal
    import subprocess
    import sys
    import time

    import psutil

    cmd = [sys.executable, "-m", "mononav_core.cli", "record-training-data", str(CONFIG), "--out", str(tmp_path / "d"),
           "--seeds", "0-99", "--frames-per-world", "2", "--view-camera", SMALL_JSON, "--workers", "2"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        line = ""
        while not line.startswith("[1/"):  # the first finished world: the pool is up and working
            line = proc.stdout.readline()
            assert line, "the command ended before it finished a world"
        workers = psutil.Process(proc.pid).children(recursive=True)
        assert len([w for w in workers if w.is_running()]) >= 2
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    gone, alive = psutil.wait_procs(workers, timeout=60)  # the watch polls every second
    assert not alive, [w.pid for w in alive]


def one_line_error(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    return err


@pytest.mark.parametrize("seeds", ["1000", "990-1005"])
def test_held_out_seeds_are_refused(tmp_path, capsys, seeds):
    assert record(tmp_path / "h", seeds=seeds) == 2
    err = one_line_error(capsys)
    assert "held out for evaluation" in err and "--seeds" in err
    assert not (tmp_path / "h").exists()


@pytest.mark.parametrize("args, words", [
    (["--seeds", "zero"], "--seeds"),
    (["--seeds", "5-2"], "--seeds"),
    (["--families", "hallway"], "--families"),
    (["--frames-per-world", "0"], "--frames-per-world"),
    (["--frames-per-world", "many"], "--frames-per-world"),
    (["--workers", "-1"], "--workers"),
    (["--jpeg-quality", "101"], "--jpeg-quality"),
    (["--artifacts", "sometimes"], "--artifacts"),
    (["--view-camera", "nokia"], "--view-camera"),
    (["--view-camera", "{width: 3"], "--view-camera"),
    (["--view-camera", '{"width": 160}'], "--view-camera"),
])
def test_bad_arguments_give_one_line(tmp_path, capsys, args, words):
    out = tmp_path / "bad"
    code = main(["record-training-data", str(CONFIG), "--out", str(out), *args])
    assert code == 2
    assert words in one_line_error(capsys)
    assert not out.exists()


def test_out_inside_a_recording_or_a_foreign_folder_is_refused(tmp_path, capsys):
    dataset = tmp_path / "flight"
    (dataset / "crazyflie-rgb-images").mkdir(parents=True)
    assert record(dataset / "train") == 2
    assert "inside the recording" in one_line_error(capsys)
    foreign = tmp_path / "photos"
    foreign.mkdir()
    (foreign / "holiday.jpg").write_bytes(b"x")
    assert record(foreign) == 2
    assert "without manifest.json" in one_line_error(capsys)
    assert sorted(p.name for p in foreign.iterdir()) == ["holiday.jpg"]


def test_a_config_without_the_simulator_is_refused(tmp_path, capsys):
    cfg = tmp_path / "crazyflie.yaml"
    cfg.write_text("vehicle: {type: crazyflie}\ndepth: {type: oracle}\nmap: {type: tsdf}\nplanner: {type: horizon}\n")
    code = main(["record-training-data", str(cfg), "--out", str(tmp_path / "o")])
    assert code == 2
    assert "renders the simulator" in one_line_error(capsys)


def test_eval_depth_runs_on_a_randomised_held_out_world(capsys):
    # the documented evaluation of a trained model on worlds training never saw (seeds >= 1000)
    code = main(["eval-depth", str(CONFIG), "--set", "seed=1000", "--set", "vehicle.world.family=left-turn",
                 "--frames", "2", "--json"])
    assert code == 0
    report = json.loads(capsys.readouterr().out)
    assert report["views_evaluated"] == 2 and report["metrics"]["coverage"] > 0.9
