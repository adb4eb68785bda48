"""Run a validated config: build components, attach hooks, execute, clean up."""

from __future__ import annotations

import datetime as _dt
from pathlib import Path
from typing import Iterable, Optional

from .config import RunConfig
from .hooks import make_plugin_manager
from .loop import Run, build_components
from .plugins import PluginRegistry
from .progress import ProgressDisplay
from .recorder import RunRecorder


def new_run_dir(config: RunConfig) -> Path:
    """``output.dir/<timestamp>-<config name>``, made unique with a counter."""
    stem = Path(config.source).stem if config.source and not config.source.startswith("<") else "run"
    base = Path(config.output.dir) / f"{_dt.datetime.now().strftime('%Y%m%d-%H%M%S')}-{stem}"
    path, n = base, 1
    while path.exists():
        n += 1
        path = base.with_name(f"{base.name}-{n}")
    return path


def execute_run(
    config: RunConfig,
    registry: PluginRegistry,
    output_dir: Optional[Path] = None,
    extra_plugins: Iterable = (),
    progress: bool = False,
    ground_truth_views: bool = False,
    load_installed_hooks: bool = True,
) -> tuple[dict, Run]:
    """Fly one episode. ``output_dir`` None runs without writing anything."""
    pm = make_plugin_manager(registry, load_installed=load_installed_hooks)
    if output_dir is not None:
        pm.register(RunRecorder(Path(output_dir)), name="mononav-recorder")
    if progress:
        pm.register(ProgressDisplay(), name="mononav-progress")
    for i, plugin in enumerate(extra_plugins):
        pm.register(plugin, name=f"extra-{i}")
    components = build_components(config, Path(output_dir) if output_dir is not None else None)
    run = Run(config, components, pm, Path(output_dir) if output_dir is not None else None, ground_truth_views)
    try:
        summary = run.execute()
    finally:
        components.close()
    return summary, run
