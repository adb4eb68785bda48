"""Poses over time in a bag: the /tf and /tf_static tree looked up at a stamp, and pose interpolation."""

from __future__ import annotations

from typing import Optional

import numpy as np

from ..geometry import invert, make_transform

__all__ = ["TfTree", "interpolate_pose"]


class TfTree:
    """Transforms of /tf (time series per edge) and /tf_static (constant), looked up parent -> child."""

    def __init__(self) -> None:
        self.parent_of: dict[str, str] = {}
        self.static: dict[str, np.ndarray] = {}  # child -> T_parent_child
        self.dynamic: dict[str, list[tuple[int, np.ndarray]]] = {}
        self._series: dict[str, tuple[np.ndarray, list[np.ndarray]]] = {}

    def add(self, parent: str, child: str, stamp_ns: int, T: np.ndarray, static: bool) -> None:
        parent, child = parent.lstrip("/"), child.lstrip("/")
        self.parent_of[child] = parent
        if static:
            self.static[child] = T
        else:
            self.dynamic.setdefault(child, []).append((stamp_ns, T))

    def finish(self) -> None:
        """Sort each edge's samples by stamp (the first of repeated stamps kept) for lookups."""
        self._series = {}
        for child, samples in self.dynamic.items():
            samples.sort(key=lambda s: s[0])
            stamps = np.array([s[0] for s in samples], dtype=np.int64)
            keep = np.concatenate([[True], np.diff(stamps) > 0])
            self._series[child] = (stamps[keep], [s[1] for s, k in zip(samples, keep) if k])

    def _chain(self, frame: str) -> list[str]:
        chain = [frame]
        while chain[-1] in self.parent_of and len(chain) < 64:
            chain.append(self.parent_of[chain[-1]])
        return chain

    def has_static_chain(self, parent: str, child: str) -> bool:
        return self.lookup(parent, child, None, 0.0) is not None

    def lookup(self, parent: str, child: str, t_ns: Optional[int], tolerance_s: float) -> Optional[np.ndarray]:
        """T_parent_child at ``t_ns`` (None: static edges only), or None when not connected / not in time."""
        parent, child = parent.lstrip("/"), child.lstrip("/")
        up_child, up_parent = self._chain(child), self._chain(parent)
        common = next((f for f in up_child if f in up_parent), None)
        if common is None:
            return None

        def to_ancestor(chain: list[str]) -> Optional[np.ndarray]:
            T = np.eye(4)
            for frame in chain[: chain.index(common)]:
                edge = self._edge(frame, t_ns, tolerance_s)
                if edge is None:
                    return None
                T = edge @ T
            return T

        T_common_child, T_common_parent = to_ancestor(up_child), to_ancestor(up_parent)
        if T_common_child is None or T_common_parent is None:
            return None
        return invert(T_common_parent) @ T_common_child

    def _edge(self, child: str, t_ns: Optional[int], tolerance_s: float) -> Optional[np.ndarray]:
        if child in self.static:
            return self.static[child]
        series = self._series.get(child)
        if series is None or t_ns is None:
            return None
        return interpolate_pose(series[0], series[1], t_ns, tolerance_s)


def interpolate_pose(stamps_ns: np.ndarray, poses: list[np.ndarray], t_ns: int, tolerance_s: float) -> Optional[np.ndarray]:
    """Pose at ``t_ns``: between the two samples around it when both lie within the tolerance
    (linear position, slerp rotation), else the nearest within it, else None."""
    from scipy.spatial.transform import Rotation, Slerp

    tol_ns = tolerance_s * 1e9
    i = int(np.searchsorted(stamps_ns, t_ns))
    if i < len(stamps_ns) and stamps_ns[i] == t_ns:
        return poses[i]
    if 0 < i < len(stamps_ns) and t_ns - stamps_ns[i - 1] <= tol_ns and stamps_ns[i] - t_ns <= tol_ns:
        a, b = poses[i - 1], poses[i]
        w = (t_ns - stamps_ns[i - 1]) / (stamps_ns[i] - stamps_ns[i - 1])
        R = Slerp([0.0, 1.0], Rotation.from_matrix([a[:3, :3], b[:3, :3]]))([w]).as_matrix()[0]
        return make_transform(R, (1 - w) * a[:3, 3] + w * b[:3, 3])
    candidates = [j for j in (i - 1, i) if 0 <= j < len(stamps_ns)]
    if not candidates:
        return None
    j = min(candidates, key=lambda k: abs(int(stamps_ns[k]) - t_ns))
    return poses[j] if abs(int(stamps_ns[j]) - t_ns) <= tol_ns else None
