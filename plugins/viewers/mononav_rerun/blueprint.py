"""The saved layout: a new user opens flight.rrd and sees every stage without clicking.

    +--------------------------+-----------------+
    |                          | fish-eye frame  |
    |   3D world: map, paths,  +--------+--------+
    |   candidates, camera     | view 0 | depth 0|
    |                          +--------+--------+
    |                          | events (text)   |
    +-------------+------------+--------+--------+
    | timings ms  | clearance  | progress | valid|
    +-------------+------------+----------+------+
"""

from __future__ import annotations

from . import entities as E


def eye_for(start_world_m, goal_world_m):
    """A 3D camera behind and above the start, looking at the middle of the way to the goal."""
    import numpy as np

    if goal_world_m is None:
        return None
    start = np.asarray(start_world_m if start_world_m is not None else (0.0, 0.0, 0.0), dtype=float)
    goal = np.asarray(goal_world_m, dtype=float)
    ahead = goal[:2] - start[:2]
    n = float(np.linalg.norm(ahead))
    if n < 1e-6:
        return None
    ahead /= n
    mid = (start + goal) / 2
    eye = [start[0] - 0.3 * n * ahead[0], start[1] - 0.3 * n * ahead[1], start[2] + 0.6 * n]
    return eye, mid.tolist()


def flight_blueprint(views: int = 1, eye=None, playback_speed=None):
    """``eye``: (position, look target) in the world frame for the 3D panel, or None (Rerun picks);
    ``playback_speed``: the time panel's (None: the viewer's 1x)."""
    import rerun.blueprint as rrb

    view_panels = []
    for i in range(max(1, views)):
        view_panels += [
            rrb.Spatial2DView(name=f"view {i}", origin=f"views/{i}", contents=[E.view_image(i)]),
            rrb.Spatial2DView(name=f"depth {i}", origin=f"views/{i}", contents=[E.view_depth(i)]),
        ]
    right = rrb.Vertical(
        rrb.Spatial2DView(name="fish-eye frame", origin=E.FISHEYE),
        rrb.Grid(*view_panels),
        rrb.TextLogView(name="events: stops, recoveries, outcome", origin=E.EVENTS),
        row_shares=[3, 3, 2],
    )
    controls = rrb.EyeControls3D(position=eye[0], look_target=eye[1], eye_up=[0, 0, 1]) if eye else None
    world = rrb.Spatial3DView(name="world: map, paths, candidates", origin=E.WORLD, eye_controls=controls)
    plots = rrb.Horizontal(
        rrb.TimeSeriesView(name="stage timings (ms)", origin=E.PLOT_TIMING),
        rrb.TimeSeriesView(name="clearance (m)", origin=E.PLOT_CLEARANCE),
        rrb.TimeSeriesView(name="progress to goal", origin=E.PLOT_PROGRESS),
        rrb.TimeSeriesView(name="valid depth share", origin=E.PLOT_VALID),
        rrb.TimeSeriesView(name="feasible candidates", origin=E.PLOT_FEASIBLE),
    )
    layout = rrb.Vertical(rrb.Horizontal(world, right, column_shares=[3, 2]), plots, row_shares=[3, 1])
    return rrb.Blueprint(layout, rrb.TimePanel(timeline=E.TIME, playback_speed=playback_speed), collapse_panels=True)
