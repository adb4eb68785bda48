"""``mononav eval-depth``: the configured vehicle flies, the collector compares depth with ground truth."""

from __future__ import annotations

import argparse
import json

import numpy as np
import pytest

from mononav_core.commands import eval_depth
from mononav_core.errors import ConfigError, InputError

pytest.importorskip("mononav_vehicles.sim", reason="eval-depth needs a vehicle with ground truth (the sim plugin)")
pytest.importorskip("mononav_depth.oracle", reason="the oracle depth plugin is not installed")

CONFIG = """
seed: 2
vehicle: {type: sim, world: {family: straight-hallway}}
depth: {type: oracle, noise: NOISE}
map: {type: tsdf}
planner: {type: primitives}
retarget: {views_yaw_deg: [30, 0, -30]}
run: {max_time_s: 20}
"""


def run_eval(tmp_path, capsys, noise, *extra, frames=2):
    cfg = tmp_path / "eval.yaml"
    cfg.write_text(CONFIG.replace("NOISE", noise))
    parser = argparse.ArgumentParser()
    eval_depth.add_command(parser.add_subparsers())
    args = parser.parse_args(["eval-depth", str(cfg), "--frames", str(frames), "--json", *extra])
    assert args.func(args) == 0
    return json.loads(capsys.readouterr().out)


def test_exact_oracle_scores_perfectly_in_every_view(tmp_path, capsys):
    report = run_eval(tmp_path, capsys, "none")
    assert report["frames"] == 2 and report["views_evaluated"] == 6 and report["run_outcome"] == "frames limit"
    m = report["metrics"]
    assert m["delta1"] == 1.0 and m["rel"] == 0.0 and m["rmse_m"] == 0.0 and m["pcd_m"] == 0.0
    assert sorted(report["per_view"]) == ["0", "1", "2"]


def test_vehicle_without_ground_truth_is_refused(tmp_path):
    cfg = tmp_path / "bad.yaml"
    cfg.write_text("vehicle: {type: crazyflie}\ndepth: {type: oracle}\nmap: {type: tsdf}\nplanner: {type: primitives}\n")
    args = argparse.Namespace(config=cfg, overrides=[], frames=1, json=True, max_depth_m=None)
    with pytest.raises(ConfigError, match="does not provide ground-truth depth"):
        eval_depth._cmd(args)


def test_frames_must_be_positive(tmp_path):
    args = argparse.Namespace(config=tmp_path / "x.yaml", overrides=[], frames=0, json=True, max_depth_m=None)
    with pytest.raises(InputError, match="--frames"):
        eval_depth._cmd(args)


def test_ground_truth_beyond_ten_metres_is_left_out_by_default(tmp_path, capsys):
    # The straight hallway's far end lies beyond 10 m, which ZoeD_N cannot output: by default
    # (ZoeDepth's NYU protocol) those pixels are not scored; --max-depth-m inf scores them.
    capped = run_eval(tmp_path, capsys, "zoedepth", frames=1)
    everything = run_eval(tmp_path, capsys, "zoedepth", "--max-depth-m", "inf", frames=1)
    assert capped["max_depth_m"] == 10.0 and everything["max_depth_m"] is None
    assert capped["metrics"]["pixels"] < everything["metrics"]["pixels"]


def test_max_depth_must_be_positive(tmp_path):
    args = argparse.Namespace(config=tmp_path / "x.yaml", overrides=[], frames=1, json=True, max_depth_m=0.0)
    with pytest.raises(InputError, match="--max-depth-m"):
        eval_depth._cmd(args)


def test_near_and_far_split_the_evaluated_pixels_at_two_metres(tmp_path, capsys):
    report = run_eval(tmp_path, capsys, "zoedepth")
    near, far, whole = report["metrics_near"], report["metrics_far"], report["metrics"]
    assert report["near_m"] == 2.0
    assert near["pixels"] + far["pixels"] == whole["pixels"] and near["pixels"] > 0 and far["pixels"] > 0
    # the ZoeDepth-like error model over-reads the near field (docs/perception.md)
    assert near["rel"] > far["rel"]
