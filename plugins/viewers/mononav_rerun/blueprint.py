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


def flight_blueprint(views: int = 1):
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
    world = rrb.Spatial3DView(name="world: map, paths, candidates", origin=E.WORLD)
    plots = rrb.Horizontal(
        rrb.TimeSeriesView(name="stage timings (ms)", origin=E.PLOT_TIMING),
        rrb.TimeSeriesView(name="clearance (m)", origin=E.PLOT_CLEARANCE),
        rrb.TimeSeriesView(name="progress to goal", origin=E.PLOT_PROGRESS),
        rrb.TimeSeriesView(name="valid depth share", origin=E.PLOT_VALID),
        rrb.TimeSeriesView(name="feasible candidates", origin=E.PLOT_FEASIBLE),
    )
    layout = rrb.Vertical(rrb.Horizontal(world, right, column_shares=[3, 2]), plots, row_shares=[3, 1])
    return rrb.Blueprint(layout, rrb.TimePanel(timeline=E.TIME), collapse_panels=True)
