"""Run a validated config: build components, attach hooks, execute, clean up."""

from __future__ import annotations

import datetime as _dt
import logging
from pathlib import Path
from typing import Any, Iterable, Optional

from .config import RunConfig
from .errors import ConfigError
from .interfaces import Context
from .hooks import make_plugin_manager, refuse_unknown_hooks, register_checked
from .assembly import build_components
from .loop import Run
from .plugins import PluginRegistry
from .progress import ProgressDisplay
from .recorder import RunRecorder, unique_run_folder
from .signals import SignalGuard

__all__ = ["execute_run", "new_run_dir"]


def new_run_dir(config: RunConfig, overrides: Iterable[str] = (), name: Optional[str] = None) -> Path:
    """A new, empty ``output.dir/<timestamp>-<what ran>[-N]``, claimed with an atomic ``mkdir``
    (:func:`~mononav_core.recorder.unique_run_folder`), so concurrent runs of one config never
    share a folder. What ran: ``name`` (``--name``), else the config's stem plus the overridden
    keys (:func:`~mononav_core.output_folders.run_folder_name`), one safe path component."""
    from .output_folders import run_folder_name

    parent = Path(config.output.dir)
    if parent.exists() and not parent.is_dir():
        raise ConfigError(f"{config.source}: output.dir: {parent} is a file, expected a folder")
    what = run_folder_name(config.source, overrides, name)
    return unique_run_folder(parent / f"{_dt.datetime.now().strftime('%Y%m%d-%H%M%S')}-{what}")


def execute_run(
    config: RunConfig,
    registry: PluginRegistry,
    output_dir: Optional[Path] = None,
    extra_plugins: Iterable[Any] = (),
    progress: bool = False,
    ground_truth_views: bool = False,
    load_installed_hooks: bool = True,
    signals: Optional[SignalGuard] = None,
    overwrite: bool = False,
) -> tuple[dict[str, Any], Run]:
    """Fly one episode. ``output_dir`` None runs without writing anything; an existing non-empty
    ``output_dir`` is refused unless ``overwrite`` (the previous run's files are then removed).
    ``signals``: the CLI's :class:`~mononav_core.signals.SignalGuard`, so the safe ending is
    shielded."""
    pm = make_plugin_manager(registry, load_installed=load_installed_hooks)
    # Every hook plugin goes through the same check, whatever registers it (issue 25 item 4):
    # a misspelt hook of an extra plugin or a viewer is one line, never a silently uncalled function.
    extra_plugins = list(extra_plugins)
    for i, plugin in enumerate(extra_plugins):
        refuse_unknown_hooks(plugin, f"extra-{i}")
    if output_dir is not None:
        register_checked(pm, RunRecorder(Path(output_dir), overwrite=overwrite), "mononav-recorder")
    if progress:
        register_checked(pm, ProgressDisplay(), "mononav-progress")
    for i, plugin in enumerate(extra_plugins):
        register_checked(pm, plugin, f"extra-{i}")
    viewer = _build_viewer(config, output_dir)
    if viewer is not None:
        assert config.viewer is not None  # the viewer was built from this section
        try:
            register_checked(pm, viewer, f"viewer-{config.viewer.name}", f"viewer plugin {config.viewer.name!r}")
        except BaseException:
            viewer.close()
            _remove_if_empty(output_dir)
            raise
    try:
        components = build_components(config, Path(output_dir) if output_dir is not None else None)
    except BaseException:
        if viewer is not None:
            viewer.close()
        _remove_if_empty(output_dir)  # nothing flew: leave no empty run folder behind
        raise
    try:
        run = Run(config, components, pm, Path(output_dir) if output_dir is not None else None, ground_truth_views,
                  signals=signals)
        summary = run.execute()
    except BaseException:
        _remove_if_empty(output_dir)  # refused before the start (e.g. a bad goal): no empty folder
        raise
    finally:
        components.close()
        if viewer is not None:
            try:
                viewer.close()
            except Exception as exc:  # the run is saved; a viewer that fails to close is reported
                logging.getLogger(__name__).warning("closing viewer %r failed: %s: %s", getattr(config.viewer, "name", None),
                                                    type(exc).__name__, exc)
    return summary, run


def _remove_if_empty(folder: Optional[Path]) -> None:
    if folder is None:
        return
    try:
        Path(folder).rmdir()  # only succeeds on an empty folder
    except OSError:
        pass


def _build_viewer(config: RunConfig, output_dir: Optional[Path]) -> Any:
    """The config's viewer (a hook plugin with params), or None when the run has none."""
    spec = config.viewer
    if spec is None:
        return None
    context = Context(seed=config.seed, config_dir=config.config_dir, output_dir=Path(output_dir) if output_dir is not None else None)
    try:
        return spec.cls(spec.params, context)
    except (ValueError, TypeError, OSError) as exc:
        raise ConfigError(f"{config.source}: viewer ({spec.name}): {exc}") from None
