"""``mononav primitives``: draw a config's motion-primitive library (paths and yaw-rate profiles)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mononav_core.errors import ConfigError, InputError

from .primitive_library import PrimitiveLibrary, yaw_rate_rad_s


def primitives_params_from_config(config_path: Path, overrides: list[str], registry=None):
    """The validated ``planner`` section of a run config, which must select the primitives planner
    (or a subclass of it), read with the core's public ``load_section``."""
    from mononav_core.config import load_section
    from mononav_core.plugins import PluginRegistry

    from .primitives import MotionPrimitivePlanner

    spec = load_section(config_path, "planner", registry if registry is not None else PluginRegistry(), overrides)
    if not issubclass(spec.cls, MotionPrimitivePlanner):
        raise ConfigError(f"{config_path}: planner.type: is {spec.name!r}; 'mononav primitives' draws the "
                          "'primitives' planner's library")
    return spec.params


def plot_library(library: PrimitiveLibrary, min_clearance_m: float, out_path: Path, title: str = "") -> Path:
    """Two panels: body-frame paths (flown solid, checked extension dashed) and yaw-rate profiles
    (the commanded sinusoid and the piecewise-constant setpoints that are flown)."""
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    out_path = Path(out_path)
    if not out_path.parent.exists():
        raise InputError(f"--plot {out_path}: folder {out_path.parent} does not exist")
    fig, (ax_path, ax_rate) = plt.subplots(1, 2, figsize=(13, 5.5), dpi=100)
    colours = plt.cm.coolwarm(np.linspace(0, 1, library.count))
    f = library.flown_points
    t_fine = np.linspace(0, library.duration_s, 200)
    boundaries = np.concatenate([[0.0], np.cumsum(library.setpoint_durations_s)])
    colours[library.straight_index] = (0.0, 0.0, 0.0, 1.0)  # the diverging map's middle is too pale
    for k, amplitude in enumerate(library.amplitudes_rad_s):
        pts = library.points_body_m[k]
        label = f"A = {amplitude:+.2f} rad/s"
        ax_path.plot(pts[:f, 0], pts[:f, 1], "-", color=colours[k], lw=2, label=label)
        ax_path.plot(pts[f - 1:, 0], pts[f - 1:, 1], "--", color=colours[k], lw=1)
        ax_path.plot(pts[:, 0], pts[:, 1], ".", color=colours[k], ms=4)
        ax_rate.plot(t_fine, yaw_rate_rad_s(amplitude, library.duration_s, t_fine), "-", color=colours[k], lw=1, alpha=0.6)
        rates = library.setpoint_yaw_rates_rad_s[k]
        ax_rate.step(boundaries, np.append(rates, rates[-1]), where="post", color=colours[k], lw=1.5)
    straight = library.points_body_m[library.straight_index]
    for p in straight[[f - 1, -1]]:
        ax_path.add_patch(plt.Circle(p[:2], min_clearance_m, fill=False, ls=":", color="grey"))
    ax_path.plot(0, 0, "ko", ms=6)
    ax_path.set_aspect("equal", adjustable="datalim")
    ax_path.set_xlabel("body x (m, forward)")
    ax_path.set_ylabel("body y (m, left)")
    ax_path.set_title(f"paths: flown (solid) + checked extension (dashed); circles: c = {min_clearance_m} m")
    ax_path.grid(True, alpha=0.3)
    ax_path.legend(fontsize=7, loc="upper left")
    ax_rate.set_xlabel("t (s)")
    ax_rate.set_ylabel("yaw rate (rad/s, + = left)")
    ax_rate.set_title("A sin(pi t / T) (thin) and the flown setpoints (steps)")
    ax_rate.grid(True, alpha=0.3)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(out_path)
    plt.close(fig)
    return out_path


def run_primitives_command(args) -> int:
    from .primitives import MotionPrimitivePlanner

    params = primitives_params_from_config(args.config, args.overrides)
    planner = MotionPrimitivePlanner(params)
    lib = planner.library
    title = (
        f"{lib.count} primitives ({params.preset}): T {lib.duration_s} s, V {lib.speed_m_s} m/s, "
        f"A_max {params.max_yaw_rate_rad_s} rad/s, extension {params.extension_m} m, {params.setpoint_rate_hz:g} Hz setpoints"
    )
    out = plot_library(lib, params.min_clearance_m, args.plot, title)
    print(f"wrote {out}: {title}")
    return 0
