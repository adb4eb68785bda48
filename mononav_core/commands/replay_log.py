"""What a replay writes step by step: ``replay.csv`` (one row a plan), the picture of each step
(:class:`ReplayDrawer`: the map, the path, every candidate, the choice, the goal) as PNG frames and
an MP4; the video is written to a temporary name and named ``replay.mp4`` only when whole
(:func:`mp4_incomplete`, issue 24 N5).
"""

from __future__ import annotations

import csv
import errno
import sys
import textwrap
from pathlib import Path
from typing import TYPE_CHECKING, Any, Optional, TextIO, Union

import numpy as np
from numpy.typing import ArrayLike

from ..hooks import hookimpl
from ..types import Plan, Stop

if TYPE_CHECKING:  # imported where used, as before: matplotlib, imageio and tqdm load only for a replay
    from imageio.core.format import Format
    from matplotlib.axes import Axes
    from tqdm import tqdm

    from ..atomic import AtomicFile
    from ..datasets.recording import Recording
    from ..loop import Run
    from ..pipeline import FrameRecord
    from ..types import VehicleState

CSV_COLUMNS = ["step", "frame", "time_s", "x_m", "y_m", "z_m", "yaw_rad", "result", "chosen_index",
               "feasible", "candidates", "reason"]


class ReplayDrawer:
    """Draws one replay step into a fixed-size figure (fixed limits so the video does not jump)."""

    def __init__(self, extent_xy: tuple[np.ndarray, np.ndarray], size_px: int = 800) -> None:
        import matplotlib

        matplotlib.use("Agg", force=True)
        import matplotlib.pyplot as plt

        self.plt = plt
        self.fig, self.ax = plt.subplots(figsize=(size_px / 100, size_px / 100), dpi=100)
        self.lo, self.hi = extent_xy
        self._inset: Optional[Axes] = None  # the candidates' zoom of the last frame

    def draw(self, occupied: ArrayLike, path: np.ndarray, state: VehicleState, goal: Optional[np.ndarray],
             result: Union[Plan, Stop], title: str) -> np.ndarray:
        from ..plotting import draw_top_down

        ax = self.ax
        if self._inset is not None:
            self._inset.remove()
        ax.clear()
        draw_top_down(ax, np.zeros((0, 3)), {"recorded path": path}, path[0] if len(path) else None, goal)
        occ = np.asarray(occupied, dtype=float).reshape(-1, 3)
        if len(occ) > 60_000:  # thin for drawing only
            occ = occ[np.random.default_rng(0).choice(len(occ), 60_000, replace=False)]
        if len(occ):  # above the candidates, so the obstacles that block them stay visible
            ax.scatter(occ[:, 0], occ[:, 1], c=occ[:, 2], s=4, cmap="viridis", marker="s", linewidths=0, zorder=4, label="occupied")
        candidates, feasible = result.candidates, result.feasible
        chosen = result.chosen_index if isinstance(result, Plan) else None
        if candidates is not None:
            cands = np.asarray(candidates, dtype=float)
            ok = np.asarray(feasible, dtype=bool) if feasible is not None else np.ones(len(cands), bool)
            for k, c in enumerate(cands):
                if k != chosen:
                    ax.plot(c[:, 0], c[:, 1], "-", color="tab:green" if ok[k] else "tab:red", lw=0.9, alpha=0.8)
            ax.plot([], [], "-", color="tab:green", label="feasible")
            ax.plot([], [], "-", color="tab:red", label="infeasible")
        if isinstance(result, Plan):
            if chosen is not None and candidates is not None:
                c = np.asarray(candidates, dtype=float)[chosen]
                ax.plot(c[:, 0], c[:, 1], "-", color="tab:blue", lw=3, label=f"chosen #{chosen}")
            else:
                p = np.asarray(result.path_world_m, dtype=float).reshape(-1, 3)
                ax.plot(p[:, 0], p[:, 1], "-", color="tab:blue", lw=3, label="planned path")
        p, yaw = state.position_m, state.yaw_rad
        ax.arrow(p[0], p[1], 0.4 * np.cos(yaw), 0.4 * np.sin(yaw), width=0.04, color="black", zorder=5)
        ax.set_xlim(self.lo[0], self.hi[0])
        ax.set_ylim(self.lo[1], self.hi[1])
        ax.set_aspect("equal", adjustable="box")
        from ..plotting import draw_candidates_inset  # zoomed: short candidates are sub-pixel at map scale

        # Its candidates a sequence of (M, 3) paths (none: no inset).
        self._inset = draw_candidates_inset(ax, [] if candidates is None else list(candidates), feasible, chosen, p, yaw, occ,
                                            avoid_xy=path)
        ax.set_title(textwrap.fill(title, 90), fontsize=9, color="tab:red" if isinstance(result, Stop) else "black")
        ax.legend(loc="upper left", fontsize=7)
        self.fig.canvas.draw()
        # The Agg canvas (chosen above) has buffer_rgba; matplotlib's stubs type fig.canvas as the base class.
        return np.asarray(self.fig.canvas.buffer_rgba())[..., :3].copy()  # type: ignore[attr-defined]

    def close(self) -> None:
        self.plt.close(self.fig)


def _extent(positions: np.ndarray, goal: Optional[ArrayLike], margin_m: float = 2.5) -> tuple[np.ndarray, np.ndarray]:
    pts = positions[:, :2]
    if goal is not None:
        pts = np.vstack([pts, np.asarray(goal)[None, :2]])
    lo, hi = pts.min(axis=0) - margin_m, pts.max(axis=0) + margin_m
    centre, half = (lo + hi) / 2, max(hi - lo) / 2  # square, to match the square figure
    return centre - half, centre + half


class ReplayLog:
    """The replay's hook plugin: at every plan a CSV row, the choice, and (with a drawer) a
    picture of the step; a progress bar over the recording."""

    def __init__(self, output: Path, recording: Recording, goal_world_m: Optional[np.ndarray], planner_name: str, draw: bool,
                 video: bool, fps: float, every: int, progress: bool, stream: Optional[TextIO] = None) -> None:
        from tqdm import tqdm

        self.output, self.goal, self.planner_name, self.every = output, goal_world_m, planner_name, every
        self.rows: list[dict[str, Any]] = []
        self.choices: dict[int, Optional[int]] = {}
        self.path: list[np.ndarray] = []
        self.drawer: Optional[ReplayDrawer] = None
        self.writer: Optional[Format.Writer] = None  # the video encoder
        self._video: Optional[AtomicFile] = None
        self.write_error: Optional[OSError] = None
        if draw:
            self.drawer = ReplayDrawer(_extent(recording.positions_world_m(), goal_world_m))
            (output / "frames").mkdir(exist_ok=True)
            if video:
                import imageio.v2 as imageio

                from ..atomic import AtomicFile

                # The encoder writes a hidden temporary file, named replay.mp4 only once whole (24 N5).
                self._video = AtomicFile(output / "replay.mp4")
                self.writer = imageio.get_writer(str(self._video.tmp), fps=fps, codec="libx264", quality=7,
                                                 macro_block_size=16, ffmpeg_log_level="quiet")
        self._csv_file = open(output / "replay.csv", "w", newline="")
        self._csv = csv.writer(self._csv_file)
        self._csv.writerow(CSV_COLUMNS)
        self._bar: tqdm[Any] = tqdm(total=len(recording), unit="step", desc="replay", disable=not progress, file=stream or sys.stderr)

    @hookimpl
    def mononav_plan_computed(self, run: Run, state: VehicleState, result: Union[Plan, Stop]) -> None:
        try:
            self._log_plan(run, state, result)
        except OSError as exc:  # an output could not be written (a full disk): the replay's failure, said as such
            self.write_error = exc
            raise

    def _log_plan(self, run: Run, state: VehicleState, result: Union[Plan, Stop]) -> None:
        frame = run.current_frame_index
        assert frame is not None  # a replay plans at a recorded frame
        step = len(self.rows)
        self.path.append(np.array(state.position_m, dtype=float))
        feasible, candidates = result.feasible, result.candidates
        chosen = result.chosen_index if isinstance(result, Plan) else None
        reason = result.reason if isinstance(result, Stop) else ""
        row = [step, frame, round(state.time_s, 4), *np.round(state.position_m, 4), round(state.yaw_rad, 4),
               "plan" if isinstance(result, Plan) else "stop", "" if chosen is None else int(chosen),
               "" if feasible is None else int(np.sum(feasible)), "" if candidates is None else int(len(candidates)), reason]
        self._csv.writerow(row)
        self._csv_file.flush()
        self.rows.append(dict(zip(CSV_COLUMNS, row)))
        self.choices[int(frame)] = None if chosen is None else int(chosen)
        if self.drawer is not None and step % self.every == 0:
            what = f"chosen #{chosen}" if chosen is not None else ("path" if isinstance(result, Plan) else f"STOP: {reason}")
            n_ok = "" if feasible is None else f", {int(np.sum(feasible))}/{len(feasible)} feasible"
            image = self.drawer.draw(run.components.map.occupied_points(), np.array(self.path), state, self.goal, result,
                                     f"frame {frame}  t={state.time_s:.1f}s  {self.planner_name}: {what}{n_ok}")
            import imageio.v2 as imageio

            from ..atomic import write_with_atomic

            # Complete or absent (24 N5); one of many a replay: not fsynced one by one.
            write_with_atomic(self.output / "frames" / f"replay-{frame:06d}.png",
                              lambda tmp: imageio.imwrite(tmp, image), durable=False)
            if self.writer is not None:
                self.writer.append_data(image)
        self._bar.update(1)

    def close(self, keep: bool = False) -> None:
        """End the CSV, the video and the drawer; the video is named ``replay.mp4`` only with
        ``keep`` (a replay that ended as it should) and when it is whole, else it is removed."""
        self._csv_file.close()
        self._bar.close()
        try:
            if self.writer is not None:
                writer, self.writer = self.writer, None
                assert self._video is not None  # the encoder writes into it
                try:
                    writer.close()
                except Exception as exc:  # the encoder failed (ffmpeg on a full disk): a short OSError
                    raise OSError(errno.EIO, f"the video encoder failed ({_first_line(exc)})", str(self._video.path)) from None
                if keep:
                    self._video.commit(check=mp4_incomplete)
        finally:
            if self._video is not None and not self._video.done:
                self._video.discard()
            if self.drawer is not None:
                self.drawer.close()


def _first_line(exc: BaseException) -> str:
    lines = [ln for ln in str(exc).splitlines() if ln.strip()]
    return f"{type(exc).__name__}: {lines[0][:200]}" if lines else type(exc).__name__


def mp4_incomplete(path: Path) -> Optional[str]:
    """Why an MP4 file is not whole (None when it is): its top-level boxes must tile the file
    exactly and include ``moov`` (the index ffmpeg writes last); ISO/IEC 14496-12 box layout."""
    size = Path(path).stat().st_size
    seen, at = set(), 0
    with open(path, "rb") as f:
        while at < size:
            f.seek(at)
            head = f.read(16)
            if len(head) < 8:
                return f"a box header cut short at byte {at}"
            length, kind = int.from_bytes(head[:4], "big"), head[4:8]
            if length == 1 and len(head) == 16:
                length = int.from_bytes(head[8:16], "big")
            elif length == 0:
                length = size - at
            if length < 8 or at + length > size:
                return f"box {kind!r} at byte {at} runs past the end ({size} bytes)"
            seen.add(kind)
            at += length
    return None if b"moov" in seen else f"no moov box in {size} bytes"


class _FrameCounter:
    """Progress of the map rebuild (final mode)."""

    def __init__(self, bar: tqdm[Any]) -> None:
        self.bar = bar

    @hookimpl
    def mononav_frame_processed(self, run: Run, record: FrameRecord) -> None:
        self.bar.update(1)
