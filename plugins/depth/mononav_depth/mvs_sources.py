"""Choosing the source views of a multi-view stereo estimate from the frame history.

A source is useful when it is far enough from the reference view to give parallax (baseline),
not so far that the scene looks different or leaves the field of view, and looks roughly the
same way (viewing angle). Among the usable ones, those whose baseline is closest to a target
baseline (in log scale: 0.15 m and 0.6 m are equally far from 0.3 m) win.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from mononav_core.geometry import invert, is_rigid
from mononav_core.types import View


@dataclass(frozen=True)
class SourceChoice:
    """A chosen source view and its pose relative to the reference view.

    ``T_source_reference`` takes reference-camera points into the source camera.
    """

    view: View
    T_source_reference: np.ndarray
    baseline_m: float
    view_angle_deg: float
    history_index: int


def relative_pose(reference: View, source: View) -> np.ndarray:
    """T_source_reference from the two views' (estimated) world poses."""
    return invert(source.T_world_camera) @ reference.T_world_camera


def rotation_angle_deg(R: np.ndarray) -> float:
    """Angle of a rotation matrix (degrees)."""
    c = (np.trace(R) - 1.0) / 2.0
    return float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))


def choose_sources(
    reference: View,
    history: Sequence[View],
    count: int,
    min_baseline_m: float,
    max_baseline_m: float,
    target_baseline_m: float,
    max_view_angle_deg: float,
) -> list[SourceChoice]:
    """Up to ``count`` sources from ``history`` (oldest first), best first; [] if none qualifies.

    Views with a non-rigid or non-finite pose are skipped rather than trusted.
    """
    if not is_rigid(reference.T_world_camera):
        return []
    scored = []
    for i, src in enumerate(history):
        if not is_rigid(src.T_world_camera):
            continue
        T = relative_pose(reference, src)
        baseline = float(np.linalg.norm(T[:3, 3]))
        angle = rotation_angle_deg(T[:3, :3])
        if not (min_baseline_m <= baseline <= max_baseline_m) or angle > max_view_angle_deg:
            continue
        # Log-ratio to the target baseline, plus a mild preference for small rotations
        # (less perspective change, more overlap).
        score = abs(np.log(baseline / target_baseline_m)) + angle / max(max_view_angle_deg, 1e-9)
        scored.append((score, -i, SourceChoice(src, T, baseline, angle, i)))
    scored.sort(key=lambda item: (item[0], item[1]))
    return [choice for _, _, choice in scored[:count]]
