"""A default-config flight with ``viewer: {type: rerun, mode: save}`` and ``mononav view``,
read back with Rerun's own CLI (``rerun rrd verify`` / ``rrd print``)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from mononav_core.cli import main
from mononav_core.config import load_config
from mononav_core.errors import ConfigError
from mononav_core.plugins import PluginRegistry
from mononav_core.runner import execute_run
from mononav_rerun import entities as E
from mononav_rerun.readback import entity_rows, verify

REPO = Path(__file__).resolve().parents[3]
DEFAULT = REPO / "configs" / "default.yaml"
DEMO = REPO.parent / "shared" / "datasets" / "mononav-demo-hallway"

EXPECTED = [E.WORLD, E.WORLD_MESH, E.GOAL, E.VEHICLE, E.CAMERA, E.PATH_ESTIMATED, E.PATH_TRUE, E.MAP_OCCUPIED,
            E.MAP_KNOWN, E.CANDIDATES, E.CHOSEN, E.FISHEYE, E.view_image(0), E.view_depth(0), E.EVENTS,
            f"{E.PLOT_TIMING}/retarget_ms", f"{E.PLOT_TIMING}/depth_ms", f"{E.PLOT_TIMING}/integrate_ms",
            f"{E.PLOT_TIMING}/plan_ms", f"{E.PLOT_VALID}/view0", f"{E.PLOT_CLEARANCE}/required", E.PLOT_PROGRESS]


def rows_of(path) -> dict:
    return {k.lstrip("/"): v for k, v in entity_rows(path).items()}


def events_text(path) -> str:
    out = subprocess.run([sys.executable, "-m", "rerun", "rrd", "print", "-vvv", "--entity", "/events", str(path)],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    return out.stdout


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    """One 5 s default-config episode recorded by the viewer in save mode."""
    registry = PluginRegistry()
    config = load_config(DEFAULT, registry, ["run.max_time_s=5", "output.progress=off",
                                             "viewer={type: rerun, mode: save}"])
    out = tmp_path_factory.mktemp("flight") / "run"
    with pytest.MonkeyPatch.context() as mp:  # module scope: the autouse fixture has not run yet
        mp.setenv("CI", "1")
        summary, _ = execute_run(config, registry, out)
    return summary, out


@pytest.mark.slow
def test_a_saved_flight_has_every_stream_and_one_row_per_frame_and_replan(flight):
    summary, out = flight
    rrd = out / "flight.rrd"
    assert "verified without error" in verify(rrd)
    rows = rows_of(rrd)
    missing = [e for e in EXPECTED if e not in rows]
    assert not missing, f"entities missing from flight.rrd: {missing}"
    frames, replans = summary["frames"], summary["replans"]
    assert frames > 5 and replans > 2
    for entity in (E.FISHEYE, E.view_image(0), E.view_depth(0), f"{E.PLOT_TIMING}/depth_ms", f"{E.PLOT_VALID}/view0"):
        assert rows[entity] == frames, entity
    plans = replans + sum(summary["recoveries"].values())  # recoveries' plans are drawn too
    assert rows[E.CANDIDATES] == plans and rows[E.CHOSEN] == plans
    assert rows[f"{E.PLOT_TIMING}/plan_ms"] == replans
    assert rows[E.WORLD_MESH] == 1  # the simulator's true world, once
    assert "viewport" in rows  # the saved blueprint travels in the file


@pytest.mark.slow
def test_the_stop_reason_and_outcome_are_text_events(flight):
    summary, out = flight
    text = events_text(out / "flight.rrd")
    assert f"run ended: {summary['outcome']}" in text
    assert summary["reason"] in text


@pytest.mark.slow
def test_mononav_view_rebuilds_a_recording_from_the_run_folder(flight, tmp_path, capsys):
    summary, out = flight
    rrd = tmp_path / "rebuilt.rrd"
    assert main(["view", str(out), "--mode", "save", "--output", str(rrd)]) == 0
    assert str(rrd) in capsys.readouterr().out
    verify(rrd)
    rows = rows_of(rrd)
    recorded = len(list((out / "recording" / "crazyflie-rgb-images").glob("*.jpg")))
    assert rows[E.FISHEYE] == recorded == summary["frames"]
    assert rows[E.MAP_OCCUPIED] == 1 and rows[E.PATH_TRUE] > 1 and rows[E.PLOT_PROGRESS] > 1
    assert f"run ended: {summary['outcome']}" in events_text(rrd)
    # Again without --overwrite: refused in one line.
    assert main(["view", str(out), "--mode", "save", "--output", str(rrd)]) == 2
    assert "exists" in capsys.readouterr().err


@pytest.mark.slow
def test_mononav_view_on_a_run_folder_keeps_the_runs_own_recording(flight, capsys):
    _, out = flight
    before = (out / "flight.rrd").stat().st_mtime_ns
    assert main(["view", str(out), "--mode", "save"]) == 0
    assert "the run's own recording" in capsys.readouterr().out
    assert (out / "flight.rrd").stat().st_mtime_ns == before


@pytest.mark.shared_data
def test_mononav_view_on_the_demo_flight(tmp_path, capsys):
    if not DEMO.is_dir():
        pytest.skip(f"demo flight not present at {DEMO} (the shared datasets folder)")
    rrd = tmp_path / "demo.rrd"
    assert main(["view", str(DEMO), "--mode", "save", "--stride", "10", "--output", str(rrd)]) == 0
    verify(rrd)
    rows = rows_of(rrd)
    assert rows[E.FISHEYE] == 10 == rows[E.CAMERA]  # 91 frames, every 10th
    assert rows[E.PATH_ESTIMATED] >= 1
    assert not any(p.suffix == ".rrd" for p in DEMO.iterdir())  # the dataset is left untouched


def test_without_a_viewer_section_nothing_is_recorded(tmp_path):
    registry = PluginRegistry()
    config = load_config(DEFAULT, registry, ["run.max_time_s=1", "output.progress=off"])
    assert config.viewer is None
    execute_run(config, registry, tmp_path / "run")
    assert (tmp_path / "run" / "summary.json").is_file() and not (tmp_path / "run" / "flight.rrd").exists()


def test_a_bad_mode_is_one_config_line():
    with pytest.raises(ConfigError, match=r"viewer\.mode: .*'save'"):
        load_config(DEFAULT, PluginRegistry(), ["viewer={type: rerun, mode: sav}"])


def test_the_plugin_is_switched_off_like_any_other(tmp_path, monkeypatch, capsys):
    off = PluginRegistry(disabled={"mononav-rerun"})
    assert off.infos("viewers") == [] and all(i.distribution != "mononav-rerun" for i in off.infos("hooks"))
    # --disable-plugin: the viewer cannot be selected, and `mononav view` is gone.
    status = main(["--disable-plugin", "mononav-rerun", "run", str(DEFAULT), "--viewer", "rerun:save",
                   "--output", str(tmp_path / "r1")])
    assert status == 2 and "viewer" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:  # argparse: "invalid choice: 'view'"
        main(["--disable-plugin", "mononav-rerun", "view", str(tmp_path)])
    assert exc.value.code == 2 and "invalid choice: 'view'" in capsys.readouterr().err
    # MONONAV_DISABLE_PLUGINS, by entry-point name: listed as disabled.
    monkeypatch.setenv("MONONAV_DISABLE_PLUGINS", "rerun")
    assert main(["plugins", "--json", "--kind", "viewers"]) == 0
    listed = json.loads(capsys.readouterr().out)
    assert {(r["name"], r["status"]) for r in listed if r["distribution"] == "mononav-rerun"} == {("rerun", "disabled")}


@pytest.mark.slow
def test_the_served_web_viewer_shows_the_flight_headless(flight, tmp_path):
    """Rerun's web viewer, served here and opened by headless Chromium (software WebGL), lays
    the flight out: the loading screen is one colour (>= 99 % of its pixels), the viewer's
    panels are not. Needs Debian's chromium and websocket-client (not in CI's install)."""
    from mononav_rerun.screenshot import missing, screenshot

    why = missing()
    if why:
        pytest.skip(f"no headless browser here: {why}")
    import imageio.v3 as iio
    import numpy as np

    def modal_share(png_bytes) -> float:
        pixels = iio.imread(png_bytes)[..., :3].reshape(-1, 3)
        _, counts = np.unique(pixels, axis=0, return_counts=True)
        return counts.max() / len(pixels)

    _, out = flight
    # Software rendering on a loaded machine: look every few seconds, for up to two minutes.
    png = screenshot(out / "flight.rrd", tmp_path / "viewer.png", wait_s=15,
                     ready=lambda data: modal_share(data) < 0.95, max_wait_s=120)
    assert iio.imread(png).shape[:2] == (1000, 1600)
    assert modal_share(png.read_bytes()) < 0.95, "the page still shows Rerun's loading screen after 2 min"


def test_mononav_view_on_a_tum_recording_shows_its_frames_depth_and_track(tmp_path):
    from tum_fixture import write_tum  # the core tests' generated TUM RGB-D folder

    write_tum(tmp_path / "tum", n=6)
    rrd = tmp_path / "tum.rrd"
    assert main(["view", str(tmp_path / "tum"), "--mode", "save", "--output", str(rrd)]) == 0
    rows = rows_of(rrd)
    assert rows[E.FISHEYE] == 6 and rows[E.view_depth(0)] == 6 and rows[f"{E.PLOT_VALID}/view0"] == 6
    assert rows[E.VEHICLE] == 6 and rows[E.PATH_ESTIMATED] >= 1
