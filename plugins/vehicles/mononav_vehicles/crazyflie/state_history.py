"""A short, thread-safe history of Crazyflie state estimates, queried at any time.

Log packets arrive on cflib's receive thread; camera frames on the capture thread. A frame's
pose is the body pose at its capture time, interpolated between the two state samples around
it (linear in position, spherical in rotation), or the nearest sample outside the history.
"""

from __future__ import annotations

import bisect
import threading
from collections import deque
from dataclasses import dataclass
from typing import Optional

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from mononav_vehicles.crazyflie.frames import crazyflie_state_to_T_world_body


@dataclass(frozen=True)
class StateSample:
    """One state-estimate log record as the Crazyflie reports it (host receive time, vehicle clock)."""

    time_s: float
    x_m: float
    y_m: float
    z_m: float
    roll_deg: float
    pitch_deg: float
    yaw_deg: float

    @property
    def T_world_body(self) -> np.ndarray:
        return crazyflie_state_to_T_world_body(
            self.x_m, self.y_m, self.z_m, self.roll_deg, self.pitch_deg, self.yaw_deg
        )


class StateHistory:
    """The last ``max_samples`` state samples, in arrival order."""

    def __init__(self, max_samples: int = 500):
        self._samples: deque[StateSample] = deque(maxlen=max_samples)
        self._lock = threading.Lock()

    def add(self, sample: StateSample) -> None:
        with self._lock:
            if self._samples and sample.time_s < self._samples[-1].time_s:
                return  # out of order: keep the history sorted
            self._samples.append(sample)

    def latest(self) -> Optional[StateSample]:
        with self._lock:
            return self._samples[-1] if self._samples else None

    def __len__(self) -> int:
        with self._lock:
            return len(self._samples)

    def T_world_body_at(self, time_s: float) -> Optional[np.ndarray]:
        """Body pose at ``time_s``: interpolated inside the history, nearest sample outside it."""
        with self._lock:
            samples = list(self._samples)
        if not samples:
            return None
        times = [s.time_s for s in samples]
        i = bisect.bisect_left(times, time_s)
        if i == 0:
            return samples[0].T_world_body
        if i >= len(samples):
            return samples[-1].T_world_body
        a, b = samples[i - 1], samples[i]
        span = b.time_s - a.time_s
        w = 0.0 if span <= 0 else (time_s - a.time_s) / span
        Ta, Tb = a.T_world_body, b.T_world_body
        rotations = Rotation.from_matrix(np.stack([Ta[:3, :3], Tb[:3, :3]]))
        T = np.eye(4)
        T[:3, :3] = Slerp([0.0, 1.0], rotations)(w).as_matrix()
        T[:3, 3] = (1 - w) * Ta[:3, 3] + w * Tb[:3, 3]
        return T
