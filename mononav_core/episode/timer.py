"""The stage timer: per-stage wall-clock totals, means and (for planning) the median."""

from __future__ import annotations

import statistics
from dataclasses import dataclass, field
from typing import Any, Optional

__all__ = ["StageTimer"]


@dataclass
class StageTimer:
    totals_ms: dict[str, Any] = field(default_factory=dict)
    counts: dict[str, Any] = field(default_factory=dict)
    samples_ms: dict[str, Any] = field(default_factory=dict)

    def add(self, timings_ms: dict[str, Any]) -> None:
        for k, v in timings_ms.items():
            self.totals_ms[k] = self.totals_ms.get(k, 0.0) + v
            self.counts[k] = self.counts.get(k, 0) + 1
            if k == "plan_ms":
                self.samples_ms.setdefault(k, []).append(v)

    def means(self) -> dict[str, Any]:
        return {k: round(self.totals_ms[k] / self.counts[k], 3) for k in sorted(self.totals_ms)}

    def median(self, key: str) -> Optional[float]:
        values = self.samples_ms.get(key)
        return round(statistics.median(values), 3) if values else None
