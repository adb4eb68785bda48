"""``mononav primitives``: draw a config's motion-primitive library (paths and yaw-rate profiles)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mononav_core.errors import ConfigError, InputError

from .primitive_library import PrimitiveLibrary, yaw_rate_rad_s


def primitives_params_from_config(config_path: Path, overrides: list[str], registry=None):
    """The validated ``planner`` section of a run config, which must select the primitives planner
    (or a subclass of it), read with the core's public ``load_section``."""
    from .primitives import MotionPrimitivePlanner

    spec = _planner_spec(config_path, overrides, registry)
    if not issubclass(spec.cls, MotionPrimitivePlanner):
        raise ConfigError(f"{config_path}: planner.type: is {spec.name!r}; 'mononav primitives' draws the "
                          "'primitives' planner's library")
    return spec.params


def _planner_spec(config_path: Path, overrides: list[str], registry=None):
    from mononav_core.config import load_section
    from mononav_core.plugins import PluginRegistry

    return load_section(config_path, "planner", registry if registry is not None else PluginRegistry(), overrides)


def planner_with_library(config_path: Path, overrides: list[str], registry=None):
    """(planner name, params, planner) of a config whose planner flies a library of motion
    primitives: ``primitives`` (a :class:`PrimitiveLibrary`), ``horizon`` (a
    :class:`SegmentLibrary`) or any planner built on either; one line otherwise."""
    from .segment_library import SegmentLibrary

    spec = _planner_spec(config_path, overrides, registry)
    planner = spec.cls(spec.params)
    if not isinstance(getattr(planner, "library", None), (PrimitiveLibrary, SegmentLibrary)):
        raise ConfigError(f"{config_path}: planner.type: is {spec.name!r}, which has no motion-primitive library; "
                          "'mononav primitives' draws the libraries of primitives, horizon and planners built on them")
    return spec.name, spec.params, planner


def plot_segment_library(library, params, out_path: Path, title: str = "") -> Path:
    """Two panels for a receding-horizon planner: every segment in the body frame (colour: yaw
    amplitude, line: speed; the checked extension dashed; yaw-in-place segments as arcs at the
    start) over every sequence of ``depth`` segments (grey: the tree one replan searches), and
    the segments' yaw-rate schedules (the piecewise-constant setpoints that are flown)."""
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    out_path = Path(out_path)
    if not out_path.parent.exists():
        raise InputError(f"--plot {out_path}: folder {out_path.parent} does not exist")
    poses = library.poses_body  # (K, S + 1, 3)
    K = library.count
    moving = [k for k in range(K) if library.kinds[k] == "move"]
    yawing = [k for k in range(K) if library.kinds[k] == "yaw"]
    speeds = sorted({float(v) for v in library.speeds_m_s[moving]}, reverse=True)
    amp = np.array([float(np.mean(library.yaw_rates_rad_s[k])) for k in range(K)])
    scale = max(float(np.abs(amp[moving]).max()) if moving else 1.0, 1e-9)
    cmap = plt.cm.coolwarm
    fig, (ax_path, ax_rate) = plt.subplots(1, 2, figsize=(14, 6), dpi=100, gridspec_kw={"width_ratios": [1.25, 1]})
    depth = int(getattr(params, "depth", 1))
    if depth >= 2 and moving:  # the tree of one replan: every segment after every segment (depth 2 drawn)
        for k in range(K):
            x, y, yaw = poses[k, -1]
            c, s_ = np.cos(yaw), np.sin(yaw)
            R = np.array([[c, -s_], [s_, c]])
            for j in moving:
                q = poses[j, :, :2] @ R.T + (x, y)
                ax_path.plot(q[:, 0], q[:, 1], "-", color="0.82", lw=0.6, zorder=1)
        ax_path.plot([], [], "-", color="0.82", lw=0.6, label=f"second segment of a sequence (depth {depth}: {K}^{depth} sequences)")
    styles = ["-", "--", ":", "-."]
    extension = float(getattr(params, "extension_m", 0.0))
    for k in moving:
        pts = poses[k]
        colour = cmap(0.5 + 0.5 * amp[k] / scale)
        if abs(amp[k]) < 1e-9:
            colour = (0, 0, 0, 1)
        ls = styles[speeds.index(float(library.speeds_m_s[k])) % len(styles)]
        ax_path.plot(pts[:, 0], pts[:, 1], ls, color=colour, lw=2, zorder=3)
        ax_path.plot(pts[:, 0], pts[:, 1], ".", color=colour, ms=3, zorder=3)
        if extension > 0:
            x, y, yaw = pts[-1]
            ax_path.plot([x, x + extension * np.cos(yaw)], [y, y + extension * np.sin(yaw)], ":", color=colour, lw=1, zorder=2)
    for v, ls in zip(speeds, styles):
        ax_path.plot([], [], ls, color="black", lw=2, label=f"{v:g} m/s for {library.duration_s:g} s")
    if extension > 0:
        ax_path.plot([], [], ":", color="black", lw=1, label=f"checked extension {extension:g} m (not flown)")
    for n, k in enumerate(yawing):
        turn = float(poses[k, -1, 2])
        r = 0.08 + 0.03 * n
        a = np.linspace(0, turn, 30)
        ax_path.plot(r * np.cos(a), r * np.sin(a), "-", color="tab:green", lw=2, zorder=4)
        ax_path.annotate("", xy=(r * np.cos(turn), r * np.sin(turn)), xytext=(r * np.cos(turn * 0.9), r * np.sin(turn * 0.9)),
                         arrowprops=dict(arrowstyle="->", color="tab:green", lw=2), zorder=4)
    if yawing:
        ax_path.plot([], [], "-", color="tab:green", lw=2, label=f"yaw in place ({len(yawing)}: "
                     f"{', '.join(f'{np.degrees(poses[k, -1, 2]):+.0f} deg' for k in yawing)})")
    c = float(getattr(params, "min_clearance_m", 0.0))
    straight = [k for k in moving if abs(amp[k]) < 1e-9]
    if c > 0 and straight:
        end = poses[straight[0], -1, :2]
        ax_path.add_patch(plt.Circle(end, c, fill=False, ls=":", color="grey"))
        ax_path.plot([], [], ":", color="grey", label=f"clearance c = {c:g} m at the straight end")
    ax_path.plot(0, 0, "ko", ms=6)
    ax_path.set_aspect("equal", adjustable="datalim")
    ax_path.set_xlabel("body x (m, forward)")
    ax_path.set_ylabel("body y (m, left)")
    ax_path.set_title("segments in the body frame (colour: yaw amplitude, blue right ... red left)", fontsize=10)
    ax_path.grid(True, alpha=0.3)
    ax_path.legend(fontsize=7, loc="upper left")
    boundaries = np.concatenate([[0.0], np.cumsum(library.durations_s)])
    for k in range(K):
        rates = library.yaw_rates_rad_s[k]
        colour = "tab:green" if library.kinds[k] == "yaw" else ((0, 0, 0, 1) if abs(amp[k]) < 1e-9 else cmap(0.5 + 0.5 * amp[k] / scale))
        ls = "-" if library.kinds[k] == "yaw" else styles[speeds.index(float(library.speeds_m_s[k])) % len(styles)]
        ax_rate.step(boundaries, np.append(rates, rates[-1]), where="post", color=colour, lw=1.5, ls=ls)
    ax_rate.set_xlabel("t (s)")
    ax_rate.set_ylabel("yaw rate (rad/s, + = left)")
    ax_rate.set_title(f"flown setpoints: {len(library.durations_s)} x {float(library.durations_s[0]):g} s per segment", fontsize=10)
    ax_rate.grid(True, alpha=0.3)
    if title:
        fig.suptitle(title, fontsize=11)
    fig.tight_layout()
    fig.savefig(out_path)
    plt.close(fig)
    return out_path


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
    from .segment_library import SegmentLibrary

    name, params, planner = planner_with_library(args.config, args.overrides)
    lib = planner.library
    if isinstance(lib, SegmentLibrary):
        moving = sum(1 for k in lib.kinds if k == "move")
        title = (f"{name}: {lib.count} segments ({moving} moving at {', '.join(f'{v:g}' for v in params.speeds_m_s)} m/s, "
                 f"{lib.count - moving} yaw in place), {lib.duration_s:g} s each, sequences of {params.depth}, "
                 f"A_max {params.max_yaw_rate_rad_s} rad/s, c {params.min_clearance_m} m")
        out = plot_segment_library(lib, params, args.plot, title)
    else:
        title = (
            f"{lib.count} primitives ({params.preset}): T {lib.duration_s} s, V {lib.speed_m_s} m/s, "
            f"A_max {params.max_yaw_rate_rad_s} rad/s, extension {params.extension_m} m, {params.setpoint_rate_hz:g} Hz setpoints"
        )
        out = plot_library(lib, params.min_clearance_m, args.plot, title)
    print(f"wrote {out}: {title}")
    return 0
