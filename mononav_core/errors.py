"""Errors that reach the user as one line (the CLI prints them without a traceback)."""

from __future__ import annotations

from contextlib import contextmanager
from typing import Iterator, Optional

__all__ = ["MonoNavError", "ConfigError", "PluginError", "InputError", "PluginFailure", "plugin_call", "first_line"]


class MonoNavError(Exception):
    """Base of user-facing errors: the message is the whole story."""

    exit_code = 1


class ConfigError(MonoNavError):
    """A config file, key or value is wrong; exit status 2."""

    exit_code = 2


class PluginError(MonoNavError):
    """A plugin is missing, broken or of the wrong kind."""

    exit_code = 2


class InputError(MonoNavError):
    """Bad input data (a file, an image, a pose): names it and says what was expected."""

    exit_code = 2


class PluginFailure(MonoNavError):
    """A plugin raised or broke its contract mid-run; the message names the plugin (and frame).

    ``kind`` / ``name``: the plugin (e.g. "depth", "oracle"); ``frame``: the frame index, if any.
    The loop turns it into outcome ``error`` after hovering, landing and saving."""

    def __init__(self, message: str, kind: str = "", name: str = "", frame: Optional[int] = None) -> None:
        super().__init__(message)
        self.kind, self.name, self.frame = kind, name, frame


@contextmanager
def plugin_call(kind: str, name: str, frame: Optional[int] = None, what: str = "") -> Iterator[None]:
    """Run a plugin call; any failure becomes ONE :class:`PluginFailure` naming the plugin.

    ``kind``: depth | map | planner | vehicle | recovery | hook; ``what``: the call, for hooks
    (e.g. "mononav_step"). MonoNav errors pass unchanged; Ctrl-C and signals pass; a plugin's
    ``sys.exit()`` is a failure like any other (the loop must still land and save), and so is a
    KeyboardInterrupt the plugin raised itself while a SignalGuard turns real signals into
    ``RunInterrupted`` (it is not the user's Ctrl-C)."""
    try:
        yield
    except MonoNavError:
        raise
    except GeneratorExit:
        raise
    except KeyboardInterrupt as exc:
        from .signals import RunInterrupted, guard_active

        if isinstance(exc, RunInterrupted) or not guard_active():
            raise
        where = f" on frame {frame}" if frame is not None else ""
        doing = f" in {what}" if what else ""
        raise PluginFailure(f"{kind} plugin {name!r}{doing} raised KeyboardInterrupt{where} (not a signal: "
                            "no Ctrl-C was pressed)", kind=kind, name=name, frame=frame) from exc
    except BaseException as exc:  # SystemExit from a plugin included: never skip the safe ending
        doing = f" in {what}" if what else ""
        where = f" on frame {frame}" if frame is not None else ""
        if isinstance(exc, SystemExit):
            message = f"{kind} plugin {name!r}{doing}{where} called sys.exit({exc.code!r})"
        else:
            message = f"{kind} plugin {name!r}{doing} failed{where}: {type(exc).__name__}: {exc}"
        raise PluginFailure(message, kind=kind, name=name, frame=frame) from exc


def first_line(exc: BaseException) -> str:
    """An exception as one line for a message: our own errors' text, anything else prefixed with
    its type, cut to its first non-blank line (a traceback or Ray's multi-line dump never spills)."""
    text = str(exc) if isinstance(exc, MonoNavError) else f"{type(exc).__name__}: {exc}"
    lines = [ln for ln in text.strip().splitlines() if ln.strip()]
    return lines[0] if lines else type(exc).__name__
