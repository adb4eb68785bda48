"""The one "did you mean" helper for user-facing messages (config keys, plugin names, hooks)."""

from __future__ import annotations

import difflib
from typing import Optional, Iterable

__all__ = ["did_you_mean", "closest"]


def closest(word: object, options: Iterable[str], cutoff: float = 0.5) -> Optional[str]:
    """The option closest to ``word`` (difflib ratio >= ``cutoff``), or None."""
    close = difflib.get_close_matches(str(word), [str(o) for o in options], n=1, cutoff=cutoff)
    return close[0] if close else None


def did_you_mean(word: object, options: Iterable[str], cutoff: float = 0.5) -> str:
    """``"; did you mean 'x'?"`` for the closest option, or ``""`` when none is close."""
    best = closest(word, options, cutoff)
    return f"; did you mean {best!r}?" if best is not None else ""
