"""Choosing a primitive: MonoNav's eq. (2) and the undirected fallback.

Eq. (2) (Simon & Majumdar 2023): among the primitives whose every checked point keeps at least
c from every occupied cell, take the one whose closest point comes nearest the goal. Without a
goal, take the primitive with the largest clearance: the original's exploration mode in
spirit, not exactly (utils.choose_primitive of the MonoNav release): there the clearance is the
raw distance to the nearest obstacle voxel, uncapped, and ties keep the first primitive found;
here it is the map's clearance, capped at ``map.max_clearance_m`` (1.0 m by default), so in open
space every primitive ties at the cap and the tie-break below (gentlest turn) decides. The
original also requires a distance strictly above c where eq. (2) here takes >= c.

Ties are broken deterministically: scores within ``TIE_TOLERANCE`` of the best are equal, and
among equals the gentlest turn (smallest |amplitude|) wins, then the lower index (rightmost).
That makes an open corridor fly straight and a symmetric scene not depend on rounding.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

TIE_TOLERANCE = 1e-9


@dataclass(frozen=True)
class Selection:
    """``index`` of the chosen primitive (None when none is feasible) and the per-primitive numbers."""

    index: Optional[int]
    feasible: np.ndarray  # (K,) bool
    min_clearance_m: np.ndarray  # (K,)
    goal_distance_m: Optional[np.ndarray]  # (K,) closest approach to the goal, None without a goal


def _pick(score: np.ndarray, feasible: np.ndarray, amplitudes: np.ndarray) -> Optional[int]:
    """Lowest score among the feasible; ties -> smallest |amplitude|, then lowest index."""
    if not np.any(feasible):
        return None
    best = np.min(score[feasible])
    tied = np.flatnonzero(feasible & (score <= best + TIE_TOLERANCE))
    order = np.lexsort((tied, np.abs(amplitudes[tied])))
    return int(tied[order[0]])


def select_primitive(
    paths_world_m: np.ndarray,
    clearance_m: np.ndarray,
    min_clearance_m: float,
    amplitudes_rad_s: np.ndarray,
    goal_world_m: Optional[np.ndarray],
    extra_infeasible: Optional[np.ndarray] = None,
) -> Selection:
    """Apply eq. (2) to (K, M, 3) paths with (K, M) point clearances.

    ``extra_infeasible``: (K,) flags from another check (the exact swept volume) that also rule
    a primitive out.
    """
    min_clear = clearance_m.min(axis=1)
    feasible = min_clear >= min_clearance_m
    if extra_infeasible is not None:
        feasible &= ~np.asarray(extra_infeasible, dtype=bool)
    if goal_world_m is None:
        return Selection(_pick(-min_clear, feasible, amplitudes_rad_s), feasible, min_clear, None)
    goal_distance = np.linalg.norm(paths_world_m - goal_world_m, axis=2).min(axis=1)
    return Selection(_pick(goal_distance, feasible, amplitudes_rad_s), feasible, min_clear, goal_distance)
