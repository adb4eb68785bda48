"""The run-end hooks: each hook plugin sees the summary so far and extends it through ``extras``.

Explicit input: the run (its hook caller, typed ``result``, signals and ``hook_errors``). Each
``mononav_run_end`` implementation is called on its own, in pluggy's order (the recorder, marked
``trylast``, writes summary.json last): it gets ``result.to_dict()``; keys it adds that are not
RunSummary fields are kept under ``result.extras[<its plugin name>]`` (``summary["extras"]`` may
also be written directly); changes to declared fields are ignored (the typed result decides). A
failure, or a hook abandoned after a deferred signal's grace period, goes to ``hook_errors``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Optional

from ..errors import PluginFailure, plugin_call
from ..signals import EndingEscalated
from ..summary import RunSummary

if TYPE_CHECKING:
    from pluggy import HookImpl

    from ..loop import Run

__all__ = ["call_run_end_hooks"]

_FIELDS = RunSummary.field_names()


def call_run_end_hooks(run: Run) -> None:
    assert run.result is not None  # the loop builds the summary before the run-end hooks
    impls: list[Optional[HookImpl]] = list(run.hook.mononav_run_end.get_hookimpls())
    if any(getattr(i, "hookwrapper", False) or getattr(i, "wrapper", False) for i in impls):
        impls = [None]  # hook wrappers: one call through pluggy
    for impl in reversed(impls):
        who = "(hook wrappers)" if impl is None else impl.plugin_name
        run.summary = mapping = run.result.to_dict()
        try:
            with run.signals.abandonable(), plugin_call("hook", who, what="mononav_run_end"):
                if impl is None:
                    run.hook.mononav_run_end(run=run, summary=mapping)
                else:
                    impl.function(*({"run": run, "summary": mapping}[a] for a in impl.argnames))
        except PluginFailure as exc:
            run.hook_errors.append(str(exc))
        except EndingEscalated as exc:
            run.hook_errors.append(f"hook plugin {who!r} in mononav_run_end abandoned after {exc.signal_name} "
                                   f"and the {exc.grace_s:g} s grace period")
        _absorb_extras(run.result, who, mapping)
        run.result.hook_errors = list(run.hook_errors) or None
    run.summary = run.result.to_dict()


def _absorb_extras(result: RunSummary, plugin: str, mapping: dict[str, Any]) -> None:
    extras = mapping.get("extras")
    if isinstance(extras, dict):
        for key, value in extras.items():
            result.extras[key] = value
    added = {k: v for k, v in mapping.items() if k not in _FIELDS}
    if added:
        own = result.extras.setdefault(plugin, {})
        if isinstance(own, dict):
            own.update(added)
