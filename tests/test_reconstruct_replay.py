"""``mononav reconstruct`` and ``mononav replay`` against a live simulator run.

The live run records its frames, poses and (``output.record_views``) the depth it fused; the
offline commands fed with that recording must give back the live map and the live choices.
The simulator is set up so that recorded frames carry the planning state exactly: a new frame
at every setpoint step (10 Hz, no latency), exact odometry and no body tilt.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from mononav_core.cli import main
from mononav_core.config import resolve_config
from mononav_core.hooks import hookimpl
from mononav_core.plugins import PluginRegistry
from mononav_core.runner import execute_run

SIM_CONFIG = {
    "seed": 5,
    "vehicle": {
        "type": "sim",
        "world": {"family": "left-turn"},
        "camera": {"frame_rate_hz": 10.0, "latency_s": 0.0, "render_scale": 0.25, "artifacts": {"noise_std": 0.0}},
        "odometry": {"enabled": False},
        "dynamics": {"tilt_with_acceleration": False},
    },
    "depth": {"type": "oracle", "noise": "none"},
    # A narrow clearance band and a small block pool (the run touches ~150 blocks) keep the test fast.
    "map": {"type": "tsdf", "max_clearance_m": 0.5, "block_count": 600, "on_full": "error"},
    "planner": {"type": "primitives", "min_clearance_m": 0.3, "duration_s": 0.5},
    "retarget": {"camera": "kinect"},
    "run": {"warm_start_plans": 0, "max_time_s": 2.4},  # >= 15 frames at 10 Hz, a monitor stop's hover included
    "output": {"record_views": True, "plot": False},
}


class PlanCapture:
    """Records, for every live plan, the last fused frame and the chosen primitive."""

    def __init__(self):
        self.last_frame = None
        self.plans: list[tuple[int, object]] = []

    @hookimpl
    def mononav_frame_processed(self, run, record):
        self.last_frame = record.observation.frame.index

    @hookimpl
    def mononav_plan_computed(self, run, state, result):
        self.plans.append((self.last_frame, getattr(result, "chosen_index", None)))


@pytest.fixture(scope="module")
def live_run(tmp_path_factory):
    folder = tmp_path_factory.mktemp("live")
    registry = PluginRegistry()
    config = resolve_config(SIM_CONFIG, registry, source="<sim>", config_dir=folder)
    capture = PlanCapture()
    summary, _ = execute_run(config, registry, folder / "run", extra_plugins=[capture], load_installed_hooks=False)
    assert summary["frames"] >= 15 and summary["replans"] >= 3, summary
    return folder / "run", summary, capture.plans


def _voxel_keys(points, voxel):
    return {tuple(k) for k in np.floor(np.asarray(points) / voxel + 0.5).astype(int)}


@pytest.mark.slow
def test_reconstruct_reproduces_the_live_map(live_run, tmp_path, capsys):
    run_dir, summary, _ = live_run
    from mononav_maps.tsdf import TSDFMap

    out = tmp_path / "rec"
    status = main(["reconstruct", str(run_dir / "recording"), "--config", str(run_dir / "config.yaml"),
                   "--use-recorded-depth", "--output", str(out)])
    assert status == 0, capsys.readouterr().err
    report = json.loads((out / "reconstruct.json").read_text())
    assert report["frames"] == summary["frames"] and report["plugins"]["depth"] == "recorded"
    assert (out / "top_down.png").stat().st_size > 0
    assert any(p.endswith(".ply") for p in report["artifacts"]["ply"])
    live = TSDFMap.load(Path(summary["artifacts"]["map"]))
    offline = TSDFMap.load(Path(report["artifacts"]["map"]))
    a, b = _voxel_keys(live.occupied_points(), live.voxel_size_m), _voxel_keys(offline.occupied_points(), live.voxel_size_m)
    assert len(a) > 1000
    # Depth went through uint16 millimetres and the view through JPEG: the surface may move by
    # a fraction of a millimetre, which flips only cells right at the weight/sign threshold.
    assert len(a & b) / len(a | b) > 0.97
    rng = np.random.default_rng(0)
    queries = live.occupied_points()[rng.choice(len(a), 200)] + rng.normal(0, 0.3, (200, 3))
    assert np.max(np.abs(live.clearance(queries) - offline.clearance(queries))) < live.voxel_size_m


@pytest.mark.slow
def test_replay_reproduces_the_live_choices(live_run, tmp_path, capsys):
    run_dir, summary, plans = live_run
    out = tmp_path / "replay"
    status = main(["replay", str(run_dir), "--use-recorded-depth", "--every", "6", "--output", str(out)])
    assert status == 0, capsys.readouterr().err
    report = json.loads((out / "replay.json").read_text())
    assert report["steps"] == summary["frames"] and report["mode"] == "incremental"
    assert report["goal_world_m"] == summary["goal_world_m"]  # the live run's goal
    choices = report["choices_by_frame"]
    live = [(frame, chosen) for frame, chosen in plans]
    assert len(live) >= 3
    assert [choices[str(frame)] for frame, _ in live] == [chosen for _, chosen in live]
    pngs = sorted((out / "frames").glob("replay-*.png"))
    assert len(pngs) == -(-summary["frames"] // 6)
    assert (out / "replay.mp4").stat().st_size > 1000
    rows = (out / "replay.csv").read_text().splitlines()
    assert rows[0].startswith("step,frame,time_s") and len(rows) == summary["frames"] + 1


@pytest.mark.slow
def test_replay_over_the_saved_final_map(live_run, tmp_path, capsys):
    run_dir, summary, _ = live_run
    out = tmp_path / "final"
    status = main(["replay", str(run_dir), "--final-map", "--use-run-map", "--no-draw", "--output", str(out)])
    assert status == 0, capsys.readouterr().err
    report = json.loads((out / "replay.json").read_text())
    assert report["mode"] == "final" and report["map_source"] == summary["artifacts"]["map"]
    assert report["steps"] == summary["frames"] and report["plans"] + report["stops"] == report["steps"]
    assert not (out / "frames").exists()


# -- generated recordings and errors -------------------------------------------------------------


def _tum_with_wall(folder: Path):
    """A TUM fixture (see test_datasets_tum) facing a flat wall: recorded depth fuses into a plane."""
    import tum_fixture

    tum_fixture.write_tum(folder, n=5)
    return tum_fixture


def test_reconstruct_tum_with_recorded_depth(tmp_path, capsys):
    _tum_with_wall(tmp_path / "tum")
    out = tmp_path / "out"
    status = main(["reconstruct", str(tmp_path / "tum"), "--use-recorded-depth", "--output", str(out),
                   "--set", "map.type=occupancy", "--set", "retarget.camera=auto"])
    captured = capsys.readouterr()
    assert status == 0, captured.err
    assert "frames=5 depth=recorded map=occupancy" in captured.out
    report = json.loads((out / "reconstruct.json").read_text())
    assert report["format"] == "tum" and report["occupied_points"] > 0
    assert sorted(p.name for p in (out / "kinect-depth-images").iterdir())[0] == "kinect_frame-000000.depth.npy"


def test_reconstruct_errors(tmp_path, capsys):
    assert main(["reconstruct", str(tmp_path / "missing")]) == 2
    assert "dataset folder not found" in capsys.readouterr().err
    import mononav_fixture

    rec = tmp_path / "rec"
    mononav_fixture.write_sample(rec, n=3, kinect=False)
    assert main(["reconstruct", str(rec), "--use-recorded-depth", "--output", str(tmp_path / "o")]) == 2
    assert "images: kinect needs the recorded depth" in capsys.readouterr().err
    assert main(["reconstruct", str(rec), "--set", "depth.type=nope"]) == 2
    assert "depth.type: unknown depth plugin 'nope'" in capsys.readouterr().err
    assert main(["reconstruct", str(rec), "--stride", "0"]) == 2
    assert "--stride: expected a positive integer" in capsys.readouterr().err
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)  # refused even for root, who could write there
    try:
        assert main(["reconstruct", str(rec), "--output", str(ro / "x")]) == 2
        assert "cannot write there (read-only)" in capsys.readouterr().err
        assert not (ro / "x").exists()
        rec.chmod(0o555)  # an output inside the dataset is refused (the default is a new folder in runs/)
        assert main(["reconstruct", str(rec), "--output", str(rec / "out")]) == 2
        assert "lies inside the input" in capsys.readouterr().err
        assert main(["replay", str(rec), "--output", str(ro / "y")]) == 2
        assert "cannot write there (read-only)" in capsys.readouterr().err
    finally:
        ro.chmod(0o755)
        rec.chmod(0o755)


def test_replay_errors(tmp_path, capsys):
    assert main(["replay", str(tmp_path / "missing")]) == 2
    assert "run or dataset folder not found" in capsys.readouterr().err
    _tum_with_wall(tmp_path / "tum")
    bad_map = tmp_path / "bad.npz"
    bad_map.write_bytes(b"not a map")
    assert main(["replay", str(tmp_path / "tum"), "--map", str(bad_map), "--no-draw", "--output", str(tmp_path / "r"),
                 "--set", "depth.type=oracle"]) == 2
    assert "bad.npz: cannot load as a tsdf map" in capsys.readouterr().err
    assert main(["replay", str(tmp_path / "tum"), "--fps", "0"]) == 2
    assert "--fps: expected a positive number" in capsys.readouterr().err


def test_replay_of_a_failing_planner_names_plugin_and_frame(live_run, tmp_path, capsys):
    # Replay runs on the live run's machinery: a planner failure is the same one line, frame included.
    run_dir, _, _ = live_run
    recorded = sorted(int(p.name.split("-")[1].split(".")[0]) for p in (run_dir / "recording" / "crazyflie-rgb-images").glob("*.jpg"))
    failing = recorded[4]
    code = main(["replay", str(run_dir), "--use-recorded-depth", "--no-draw", "--output", str(tmp_path / "r"),
                 "--set", f"faults=[{{target: planner, kind: raise, at_frame: {failing}}}]"])
    err = capsys.readouterr().err
    assert code == 1, err
    assert f"planner plugin 'primitives' failed on frame {failing}: InjectedFault" in err and "Traceback" not in err
    rows = (tmp_path / "r" / "replay.csv").read_text().splitlines()
    assert [int(r.split(",")[1]) for r in rows[1:]] == recorded[:4]  # every step before the failure was logged
