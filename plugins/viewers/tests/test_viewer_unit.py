"""Pieces of the Rerun viewer that need no flight: params, modes, colours, PLY, read-back."""

from __future__ import annotations

import numpy as np
import pytest
from pydantic import ValidationError

from mononav_core.plyio import write_ply_points
from mononav_rerun.logger import candidate_colors, height_colors, thin
from mononav_rerun.offline import read_ply_points
from mononav_rerun.readback import verify
from mononav_rerun.settings import RerunParams, has_display, resolve_mode


def test_auto_mode_saves_without_a_display_and_spawns_with_one():
    auto = RerunParams()
    assert resolve_mode(auto, environ={}, platform="linux") == "save"
    assert resolve_mode(auto, environ={"DISPLAY": ":0"}, platform="linux") == "spawn"
    assert resolve_mode(auto, environ={"WAYLAND_DISPLAY": "wayland-0"}, platform="linux") == "spawn"
    assert has_display({}, "darwin")
    assert resolve_mode(RerunParams(mode="save"), environ={"DISPLAY": ":0"}) == "save"


@pytest.mark.parametrize("kwargs, words", [
    ({"mode": "save", "address": "rerun+http://h:9876/proxy"}, "only modes connect"),
    ({"mode": "serve", "address": "http://x"}, "port number"),
    ({"mode": "connect", "address": "localhost:9876"}, "expected a URL"),
    ({"image_scale": 0}, "greater than 0"),
    ({"file_name": "../flight.rrd"}, "pattern"),
    ({"colour": "red"}, "Extra inputs"),
])
def test_params_refuse_what_cannot_work(kwargs, words):
    with pytest.raises(ValidationError, match=words):
        RerunParams(**kwargs)


def test_height_colours_run_from_blue_at_the_floor_to_red_at_the_ceiling():
    c = height_colors(np.array([-1.0, 0.0, 1.25, 2.5, 9.0]))
    assert c.dtype == np.uint8 and c.shape == (5, 3)
    assert (c[0] == c[1]).all() and (c[3] == c[4]).all()  # clipped
    assert c[1][2] > c[1][0] and c[3][0] > c[3][2]  # blue floor, red ceiling


def test_candidates_are_green_when_feasible_darker_near_the_margin_and_red_when_blocked():
    c = candidate_colors(np.array([True, True, False]), np.array([1.0, 0.55, 0.1]), required_m=0.5)
    assert c[0][1] > c[0][0] and c[1][1] > c[1][0]  # green
    assert c[0][1] > c[1][1]  # more clearance, brighter
    assert c[2][0] > c[2][1]  # red


def test_thinning_caps_the_count_and_is_deterministic():
    p = np.arange(3000, dtype=float).reshape(-1, 3)
    assert len(thin(p, 100)) <= 100 and (thin(p, 100) == thin(p, 100)).all()
    assert len(thin(p, 0)) == 0 and thin(p, 5000) is p


def test_the_map_ply_reads_back(tmp_path):
    pts = np.random.default_rng(0).normal(size=(50, 3)).astype(np.float32)
    write_ply_points(tmp_path / "m.ply", pts, colors=np.zeros((50, 3), np.uint8))
    assert np.allclose(read_ply_points(tmp_path / "m.ply"), pts)
    (tmp_path / "bad.ply").write_bytes(b"not a ply\n")
    from mononav_core.errors import InputError

    with pytest.raises(InputError, match="not a PLY"):
        read_ply_points(tmp_path / "bad.ply")


def test_readback_fails_on_a_file_that_is_not_a_recording(tmp_path):
    bad = tmp_path / "flight.rrd"
    bad.write_bytes(b"RRF2" + b"\x00garbage" * 50)
    with pytest.raises(RuntimeError, match="rrd verify"):
        verify(bad)


def test_the_world_mesh_is_drawn_by_its_outline_without_the_diagonals_of_flat_faces():
    from mononav_rerun.logger import mesh_edges

    square = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float)
    assert len(mesh_edges(square, np.array([[0, 1, 2], [0, 2, 3]]))) == 4
    cube = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], float)
    faces = []
    for axis in range(3):
        for side in (0, 1):
            quad = [i for i, p in enumerate(cube) if p[axis] == side]  # 4 corners, in bit order
            a, b, c, d = quad
            faces += [[a, b, d], [a, d, c]]
    segments = mesh_edges(cube, np.array(faces))
    assert len(segments) == 12  # a box's 12 edges, no face diagonals
    assert np.allclose(np.linalg.norm(segments[:, 0] - segments[:, 1], axis=1), 1.0)


def test_connect_to_a_viewer_that_is_not_there_still_writes_the_file_and_ends(tmp_path):
    import socket

    from mononav_rerun.logger import FlightLogger
    from mononav_rerun.readback import entity_rows
    from mononav_rerun.stream import close_stream, finish_stream, open_stream

    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    params = RerunParams(mode="connect", address=f"rerun+http://127.0.0.1:{port}/proxy")
    stream = open_stream(params, "connect", tmp_path / "flight.rrd", views=1)
    assert stream.served is None and not stream.live and "no viewer at" in stream.problem
    lg = FlightLogger(stream.rec, params)
    lg.at(0.5, 3)
    lg.event("hello")
    lg.timings({"plan_ms": 1.5})
    assert finish_stream(stream.rec, "connect") is None  # only the file: nothing to fail
    close_stream(stream)
    verify(tmp_path / "flight.rrd")
    rows = entity_rows(tmp_path / "flight.rrd")
    assert rows["/events"] == 1 and rows["/plots/timing_ms/plan_ms"] == 1 and rows["/viewport"] == 1
