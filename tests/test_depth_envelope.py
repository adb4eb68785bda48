"""Depth estimators declare their error envelope (mononav_core.depth_envelope); map carving and
the collision monitor read it, and readings outside the declared range are dropped."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from core_helpers import write_toy_config
from mononav_core.assembly import build_components
from mononav_core.collision_monitor import CollisionMonitor, CollisionMonitorSettings
from mononav_core.config import load_config
from mononav_core.depth_envelope import UNDECLARED_ENVELOPE, DepthErrorEnvelope
from mononav_core.errors import ConfigError
from mononav_core.interfaces import Context, DepthEstimator, Params
from mononav_core.runner import execute_run
from mononav_core.testing.maps import CAMERA, EYE_Z, camera_pose, wall_depth
from mononav_core.types import DepthImage

REPO = Path(__file__).resolve().parents[1]
ZOE_LIKE = DepthErrorEnvelope(log_sigma=0.172, near_knee_m=2.01, near_exponent=0.353, near_max_factor=3.41,
                              max_depth_m=10.0, source="test")
EXACT = DepthErrorEnvelope(log_sigma=0.0, source="test: exact")


@pytest.mark.parametrize("envelope", [ZOE_LIKE, EXACT, DepthErrorEnvelope(log_sigma=0.12, source="no law")])
@pytest.mark.parametrize("sigmas", [3.0, 4.0])
def test_both_sides_bound_every_reading_inside_the_envelope(envelope, sigmas):
    """Brute force over true depths and scale errors within `sigmas`: the monitor's nearest
    surface is never beyond the truth, carving's largest reading never below the reading. (With
    a near-field law the monitor inverts the law at its mean by default, depth_law_margin 1, a
    documented trade-off: inverted with the full scale factor, as here, it bounds every reading.)"""
    rng = np.random.default_rng(0)
    g = rng.uniform(0.05, 9.0, 20000)
    s = np.exp(rng.uniform(-1, 1, g.size) * sigmas * envelope.log_sigma)
    if envelope.has_near_law:
        k = envelope.near_knee_m
        law = np.where(g < k, np.minimum(k * (g / k) ** envelope.near_exponent, envelope.near_max_factor * g), g)
    else:
        law = g
    d = s * law
    full = envelope.scale_factor(sigmas)
    assert np.all(envelope.nearest_surface_m(d, sigmas, law_margin=full) <= g * (1 + 1e-9))
    if not envelope.has_near_law:
        assert np.all(envelope.nearest_surface_m(d, sigmas) <= g * (1 + 1e-9))
    assert np.all(envelope.largest_reading_m(g, sigmas) >= d * (1 - 1e-9))


def test_a_bad_envelope_is_refused_with_the_field_named():
    for kwargs, word in [({"log_sigma": -0.1}, "log_sigma"), ({"log_sigma": math.nan}, "log_sigma"),
                         ({"log_sigma": 0.1, "near_exponent": 1.5}, "near_exponent"),
                         ({"log_sigma": 0.1, "min_depth_m": 5.0, "max_depth_m": 1.0}, "max_depth_m")]:
        with pytest.raises(ValueError, match=word):
            DepthErrorEnvelope(**kwargs)


def _components(*overrides):
    from mononav_core.plugins import PluginRegistry

    registry = PluginRegistry()
    config = load_config(REPO / "configs" / "default.yaml", registry, overrides=list(overrides))
    return build_components(config)


def test_every_first_party_estimator_declares_its_envelope(tmp_path):
    from mononav_depth.compact.estimator import CompactDepthEstimator, CompactParams
    from mononav_depth.multiview import MultiViewStereoDepth
    from mononav_depth.oracle import OracleDepth

    zoe = OracleDepth(OracleDepth.Params(noise="zoedepth"), Context()).error_envelope
    exact = OracleDepth(OracleDepth.Params(noise="none"), Context()).error_envelope
    assert zoe.has_near_law and zoe.log_sigma == pytest.approx(0.172, abs=0.001) and zoe.max_depth_m == 10.0
    assert exact.log_sigma == 0 and not exact.has_near_law
    mv = MultiViewStereoDepth(None, Context()).error_envelope
    assert not mv.has_near_law and (mv.min_depth_m, mv.max_depth_m) == (0.3, 7.0)
    compact = CompactDepthEstimator(CompactParams(backend="torch", warmup_runs=0, cache_dir=str(tmp_path)),
                                    Context()).error_envelope
    assert (compact.min_depth_m, compact.max_depth_m) == (0.1, 15.0)
    for env in (zoe, exact, mv, compact):
        assert env.source and env != UNDECLARED_ENVELOPE and "undeclared" not in env.source
        assert "provisional" not in env.source


def test_switching_the_estimator_changes_the_carve_and_the_monitor():
    zoe = _components("depth.noise=zoedepth")
    exact = _components("depth.noise=none")
    try:
        z, e = zoe.map.stats()["carve_envelope"], exact.map.stats()["carve_envelope"]
        assert z["scale_margin"] == pytest.approx(math.exp(3 * 0.1724), abs=0.002) and z["exponent"] == 0.353
        assert e["scale_margin"] == 1.0 and e["exponent"] == 1.0
        laws = [CollisionMonitor(CollisionMonitorSettings(), np.eye(4), depth_envelope=c.depth_envelope).law
                for c in (zoe, exact)]
        assert laws[0].k == pytest.approx(1.99, abs=0.01) and laws[0].knee_m == 2.01 and laws[0].from_estimator
        assert laws[1].k == 1.0 and laws[1].knee_m == 0.0
        by_hand = CollisionMonitor(CollisionMonitorSettings(depth_near_factor=1.6, depth_near_knee_m=0),
                                   np.eye(4), depth_envelope=zoe.depth_envelope).law
        assert (by_hand.k, by_hand.knee_m, by_hand.from_estimator) == (1.6, 0.0, False)
    finally:
        zoe.close()
        exact.close()


def test_a_phantom_the_exact_estimator_contradicts_is_carved_but_a_network_reading_is_not():
    """A wall fused 1.5 m ahead, then readings of 2.5 m through it: exact depth cannot read 2.5 m
    off a surface at 1.5 m, so the cells get free votes; a ZoeD_N-like network can (near field
    too far), so they stay."""
    from mononav_maps.tsdf import TSDFMap

    cam = CAMERA.scaled(192, 144)

    def fly(envelope):
        m = TSDFMap(TSDFMap.Params(block_count=1500, carve_contradicted=True), Context(depth_envelope=envelope))
        for x in np.arange(0.0, 0.31, 0.1):
            pose = camera_pose(x, 0, EYE_Z, 0)
            m.integrate(DepthImage(wall_depth(cam, pose, 2.0).astype(np.float32), cam), pose)
        for x in np.arange(0.3, 0.51, 0.05):
            pose = camera_pose(x, 0, EYE_Z, 0)
            m.integrate(DepthImage(wall_depth(cam, pose, 3.0).astype(np.float32), cam), pose)
        return m.stats()["carved_votes"]

    assert fly(EXACT) > 0
    assert fly(ZOE_LIKE) == 0


class AbsurdDepth(DepthEstimator):
    """Finite depth of 3e38 m everywhere (a broken network): declares a 10 m range."""

    Params = Params

    @property
    def error_envelope(self):
        return DepthErrorEnvelope(log_sigma=0.1, max_depth_m=10.0, source="test")

    def estimate(self, view, history=()):
        return DepthImage(np.full(view.camera.shape, 3e38, np.float32), view.camera)


def test_finite_but_absurd_depth_is_blind_flight_not_open_space(tmp_path, registry):
    registry.register("depth", "absurd", AbsurdDepth)
    cfg = load_config(write_toy_config(tmp_path, depth={"type": "absurd"}, run={"blind_frames_max": 3}), registry, [])
    summary, run = execute_run(cfg, registry, tmp_path / "run")
    assert summary["outcome"] == "stopped" and summary["stop_code"] == "blind_flight", summary["reason"]
    assert run.pipeline.out_of_range_pixels > 0
    quality = summary["depth_quality"]
    assert quality["out_of_range_pixels"] == run.pipeline.out_of_range_pixels
    assert quality["depth_envelope"]["max_depth_m"] == 10.0 and quality["depth_envelope"]["source"] == "test"


def test_a_run_hands_the_estimators_envelope_to_the_monitor(tmp_path, registry):
    """The loop builds its monitor from the run's declared envelope (not the core's assumption)."""
    registry.register("depth", "absurd", AbsurdDepth)
    cfg = load_config(write_toy_config(tmp_path, depth={"type": "absurd"}, run={"blind_frames_max": 3}), registry, [])
    summary, run = execute_run(cfg, registry, None)
    law = summary["collision_monitor"]["depth_law"]
    assert law["from"] == "estimator" and law["k"] == pytest.approx(math.exp(4 * 0.1), abs=1e-3)
    assert summary["collision_monitor"]["depth_envelope_source"] == "test"


class BrokenEnvelope(AbsurdDepth):
    @property
    def error_envelope(self):
        return {"log_sigma": 0.1}


def test_an_envelope_of_the_wrong_type_is_a_one_line_config_error(tmp_path, registry):
    registry.register("depth", "broken-envelope", BrokenEnvelope)
    cfg = load_config(write_toy_config(tmp_path, depth={"type": "broken-envelope"}), registry, [])
    with pytest.raises(ConfigError, match="error_envelope must be a DepthErrorEnvelope, got dict"):
        build_components(cfg)
