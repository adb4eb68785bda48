"""Navigation metrics of the paper."""

from __future__ import annotations

from typing import Optional

import numpy as np
from numpy.typing import ArrayLike

__all__ = ["progress_to_goal"]


def progress_to_goal(start_m: ArrayLike, final_m: ArrayLike, goal_m: Optional[ArrayLike]) -> float:
    """The paper's progress: 1 - |x_T - x_g| / |x_0 - x_g| (1 = at the goal, 0 = no closer).

    Negative when the vehicle ended farther from the goal than it started.
    """
    start, final, goal = (np.asarray(v, dtype=np.float64) for v in (start_m, final_m, goal_m))
    d0 = np.linalg.norm(start - goal)
    if d0 == 0:
        return 1.0
    return float(1.0 - np.linalg.norm(final - goal) / d0)
