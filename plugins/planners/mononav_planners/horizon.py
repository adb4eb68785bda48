"""``horizon``: receding-horizon search over sequences of segments, guided by a route.

Each replan grows a tree of segment sequences from the state (:mod:`segment_library`: several
speeds, the paper's sinusoidal yaw-rate family, yaw in place), ``depth`` segments deep. Every
node's checked points are the exact integral of the setpoints that would be sent, placed at the
state pose; all the points of a level go to the map in ONE batched clearance query, and a node
is feasible when its points and its parent's keep ``min_clearance_m`` plus half the spacing of the
checked points (so the whole flown arc keeps c, the clearance being 1-Lipschitz).

Feasible leaves are scored by the cost-to-go at their end point (the straight distance to the
goal when the straight line to it runs through observed free space, else the :mod:`route`
field, which leads through observed space or to the observed frontier nearest the goal), plus
a clearance cost (below ``soft_clearance_m``) and a heading cost (the final heading against the
direction to the route point ``lookahead_m`` ahead). Only the first segment of the best leaf is
flown; then the planner is asked again. The rest of the sequence is in the plan's path as
checked-but-not-flown points.
"""

from __future__ import annotations

import time
from typing import Callable, Optional

import numpy as np
from pydantic import Field, field_validator, model_validator

from mononav_core.interfaces import Context, MapBackend, Params, Planner
from mononav_core.types import Deadline, Plan, Setpoint, Stop, StopCode, VehicleState

from .own_space import FlownPath
from .planning_frame import checked_goal, checked_state, level_rotation
from .route import Route, plan_route
from .segment_library import SegmentLibrary, build_segment_library

MAX_GUIDED_DISTANCE_M = 1.0e5  # goal distance bound of the straight-line check (2e6 samples at most)

# Scores within this are equal; ties go to the lower node index (deterministic).
TIE_TOLERANCE = 1e-9


class HorizonParams(Params):
    """``planner: {type: horizon, ...}``."""

    speeds_m_s: list[float] = Field([0.5, 0.25], min_length=1, description="Forward speeds of the moving segments.")
    max_yaw_rate_rad_s: float = Field(1.2, ge=0, description="Largest amplitude A of the sinusoidal yaw-rate profile.")
    amplitude_count: int = Field(7, ge=1, description="Odd number of amplitudes in [-A_max, A_max] per speed.")
    yaw_in_place_rate_rad_s: float = Field(0.8, ge=0, description="Yaw rate of the yaw-in-place segments (0: none).")
    segment_duration_s: float = Field(1.0, gt=0, description="Duration of one segment: what one plan flies.")
    setpoint_rate_hz: float = Field(10.0, gt=0, le=100, description="Setpoints per second; the checked points are their boundaries.")
    depth: int = Field(2, ge=1, le=3, description="Segments per sequence (the tree's depth).")
    beam_width: int = Field(8, ge=1, description="Nodes of a level expanded into the next (best scores first).")
    min_clearance_m: float = Field(0.5, ge=0, description="Clearance c the whole flown sequence keeps from occupied cells.")
    extension_m: float = Field(0.5, ge=0, description="Straight extension past every moving segment's end, checked "
                               "(clearance c), never flown: room ahead to stop and turn (the paper's primitives: 1.0 m).")
    extension_samples: int = Field(3, ge=1, description="Checked points along the extension.")
    soft_clearance_m: float = Field(0.8, ge=0, description="Below this, a sequence pays clearance_weight per metre missing.")
    clearance_weight: float = Field(1.0, ge=0, description="Metres of progress one metre of clearance below soft_clearance_m is worth.")
    heading_weight_m_per_rad: float = Field(0.3, ge=0, description="Cost of the final heading's angle to the way ahead.")
    height_m: Optional[float] = Field(None, gt=0, description="Flight height; null holds the state's height at plan time.")
    stay_in_seen: bool = Field(True, description="Moving segments stay in observed space (map.known) or within "
                               "body_radius_m of the start and flown path; false: unobserved space is as the map's "
                               "unknown policy says.")
    seen_margin_m: Optional[float] = Field(
        None, ge=0, description="With stay_in_seen: moving segments also need observed space this far to their left and "
        "right (and diagonally ahead), since an unobserved wall within the margin is not in the map; "
        "null: min_clearance_m - 0.05; 0: off.")
    route: bool = Field(True, description="Guide by a route through observed free space (false: the straight distance).")
    route_cell_m: float = Field(0.1, gt=0, description="Cell of the route grid.")
    route_margin_m: float = Field(2.0, ge=0, description="The route grid extends this far around vehicle and goal.")
    route_max_cells: int = Field(20000, ge=16, description="Above this the route grid is coarsened.")
    unseen_penalty_m: float = Field(1.0, ge=0, description="Extra cost-to-go of an end point in unobserved space.")
    route_goal_radius_m: float = Field(
        0.5, ge=0, description="When the goal itself is not reachable (it may lie within c of an obstacle), a reachable "
        "observed point this close to it is the route's goal (keep it below run.goal_tolerance_m minus arrived_m).")
    route_every_replans: int = Field(3, ge=1, description="Recompute the route every this many replans (1: every replan); "
                                     "the local search runs every replan on the current map.")
    lookahead_m: float = Field(1.5, gt=0, description="Heading target: the route point this far ahead.")
    arrived_m: float = Field(0.5, gt=0, description="With no reachable frontier, stop (no_progress) this close to the "
                             "reachable observed point nearest the goal.")
    body_radius_m: float = Field(0.25, ge=0, description="Space this close to the start and flown path counts as observed.")
    yaw_reversal_cost_m: float = Field(
        0.0, ge=0, description="Extra cost of a sequence whose first segment yaws in place back against the yaw in place "
        "the previous plan flew: the receding-horizon choice otherwise dithers left and right on the spot when the body "
        "lags the planned yaw (seen on the standard suite: 10 s of alternating yaw segments).")
    stall_replans: int = Field(15, ge=1, description="Stop (no_progress) after this many replans without getting stall_progress_m closer.")
    stall_progress_m: float = Field(0.25, gt=0, description="What counts as getting closer to the goal (straight distance).")
    exploration_distance_m: float = Field(3.0, gt=0, description="Without a goal, aim this far ahead of the start heading.")

    @field_validator("amplitude_count")
    @classmethod
    def _odd(cls, v: int) -> int:
        if v % 2 != 1:
            raise ValueError("must be odd so that the straight segment exists")
        return v

    @field_validator("speeds_m_s")
    @classmethod
    def _positive(cls, v: list[float]) -> list[float]:
        if any(not np.isfinite(s) or s <= 0 for s in v):
            raise ValueError(f"every speed must be a finite number > 0, got {v}")
        return v

    @model_validator(mode="after")
    def _consistent(self):
        if self.amplitude_count > 1 and self.max_yaw_rate_rad_s <= 0:
            raise ValueError("max_yaw_rate_rad_s must be > 0 when amplitude_count > 1 (the segments would coincide)")
        return self


class HorizonPlanner(Planner[HorizonParams]):
    """Receding-horizon segment-sequence search with a route through observed space."""

    Params = HorizonParams

    def __init__(self, params: Optional[HorizonParams] = None, context: Optional[Context] = None):
        super().__init__(params, context)
        p = self.params
        self.library: SegmentLibrary = build_segment_library(
            p.speeds_m_s, p.max_yaw_rate_rad_s, p.amplitude_count, p.yaw_in_place_rate_rad_s,
            p.segment_duration_s, p.setpoint_rate_hz,
        )
        # Half the largest step between a segment's checked points: the flown arc between two of
        # them stays this close to one, so asking c + this at the points keeps c along the whole
        # arc (clearance is 1-Lipschitz). Yaw in place does not move: it needs c only.
        steps = np.linalg.norm(np.diff(self.library.poses_body[:, :, :2], axis=1), axis=2)
        self.required_m = self.params.min_clearance_m + 0.5 * steps.max(axis=1)
        self._moving = steps.max(axis=1) > 0
        self._flown = FlownPath()
        self._best_distance_m = np.inf
        self._stalled_replans = 0
        self._last_time_s: Optional[float] = None
        # The route is the slow, global part: kept for route_every_replans replans.
        self._route: Optional[Route] = None
        self._route_age = 0
        self._route_goal: Optional[np.ndarray] = None
        self._routes_computed = 0
        self._unreachable = False  # the last fresh route said the goal cannot be reached
        # Sign of the yaw rate of the previous plan's yaw-in-place first segment (0: it moved).
        self._last_yaw_sign = 0.0
        yaw = np.asarray(self.library.yaw_rates_rad_s)[:, 0]
        self._in_place_sign = np.where(self._moving, 0.0, np.sign(yaw))

    @property
    def required_clearance_m(self) -> float:
        return float(self.params.min_clearance_m)

    # -- geometry -------------------------------------------------------------------------------
    def _height(self, state: VehicleState) -> float:
        return state.height_m if self.params.height_m is None else float(self.params.height_m)

    def _children(self, parent_pose: np.ndarray) -> np.ndarray:
        """(P, 3) world x, y, yaw -> (P, K, S + 1, 3) world x, y, yaw of every segment from each."""
        lib = self.library.poses_body
        out = np.empty((len(parent_pose),) + lib.shape)
        for n, (x, y, yaw) in enumerate(parent_pose):
            R = level_rotation(yaw)
            out[n, ..., :2] = lib[..., :2] @ R.T + (x, y)
            out[n, ..., 2] = lib[..., 2] + yaw
        return out

    # Directions (relative to the heading) in which the margin beside a moving segment must be seen.
    _MARGIN_ANGLES = (np.pi / 2, -np.pi / 2, np.pi / 4, -np.pi / 4)

    @property
    def _margin_m(self) -> float:
        p = self.params
        if not p.stay_in_seen:
            return 0.0
        return max(0.0, p.min_clearance_m - 0.05) if p.seen_margin_m is None else float(p.seen_margin_m)

    def _beside(self, points: np.ndarray, yaw: np.ndarray, angle_rad: float) -> np.ndarray:
        """(n, M, 3) points moved ``_margin_m`` along heading + ``angle_rad`` (same height)."""
        out = points.copy()
        out[..., 0] += self._margin_m * np.cos(yaw + angle_rad)
        out[..., 1] += self._margin_m * np.sin(yaw + angle_rad)
        return out

    def _extension(self, end_pose: np.ndarray, height_m: float) -> np.ndarray:
        """(P, K, 3) end poses -> (P, K, E, 3) points along the final heading of moving segments
        (yaw segments: E copies of the end point, which is checked already)."""
        p = self.params
        E = p.extension_samples if p.extension_m > 0 else 0
        d = p.extension_m * np.arange(1, E + 1) / max(E, 1)
        d = np.where(self._moving[None, :, None], d[None, None, :], 0.0)  # (1, K, E)
        out = np.empty(end_pose.shape[:2] + (E, 3))
        out[..., 0] = end_pose[..., None, 0] + d * np.cos(end_pose[..., None, 2])
        out[..., 1] = end_pose[..., None, 1] + d * np.sin(end_pose[..., None, 2])
        out[..., 2] = height_m
        return out

    def _setpoints(self, k: int, height_m: float) -> tuple[Setpoint, ...]:
        lib = self.library
        return tuple(
            Setpoint(float(lib.speeds_m_s[k]), 0.0, float(w), float(height_m), float(dt))
            for w, dt in zip(lib.yaw_rates_rad_s[k], lib.durations_s)
        )

    # -- scoring --------------------------------------------------------------------------------
    def _guidance(self, state: VehicleState, goal: np.ndarray, map: MapBackend, height: float, c: float):
        """('straight', None) when the straight line to the goal runs through observed free space,
        else ('route:' + route kind, Route); ('straight', None) also when routing is off or impossible."""
        if not self.params.route:
            return "straight", None
        p = self.params
        start = state.position_m[:2]
        own_xy = np.concatenate([self._flown.positions()[:, :2], start[None]])
        length = float(np.linalg.norm(goal[:2] - start))
        if length > MAX_GUIDED_DISTANCE_M:  # sampled every half cell, a 1e9 m line asked for 149 GiB (issue 24 N14)
            raise ValueError(f"the goal is {length:.3g} m from the estimated position, beyond the {MAX_GUIDED_DISTANCE_M:g} m "
                             "this planner guides over (an implausible pose estimate or goal)")
        n = max(2, int(np.ceil(length / (0.5 * p.route_cell_m))) + 1)
        line = start + np.linspace(0.0, 1.0, n)[:, None] * (goal[:2] - start)
        line = line[np.linalg.norm(line - start, axis=1) > p.body_radius_m]  # the camera never sees its own spot
        pts = np.column_stack([line, np.full(len(line), height)])
        if np.all(np.asarray(map.known(pts), dtype=bool)) and np.all(np.asarray(map.clearance(pts)) >= c):
            return "straight", None
        if self._route is not None and self._route_age < p.route_every_replans and self._route_goal is not None \
                and np.array_equal(self._route_goal, goal):
            self._route_age += 1
            return f"route:{self._route.kind}", self._route
        route = plan_route(map, start, goal[:2], height, c, p.route_cell_m, p.route_margin_m, p.route_max_cells,
                           p.unseen_penalty_m, own_xy, p.body_radius_m, goal_radius_m=p.route_goal_radius_m)
        self._route, self._route_age, self._route_goal = route, 1, goal.copy()
        self._routes_computed += 1
        if route is None:
            return "straight", None
        return f"route:{route.kind}", route

    def _scores(self, end_pose: np.ndarray, min_clear: np.ndarray, goal: np.ndarray, route: Optional[Route]) -> np.ndarray:
        p = self.params
        xy = end_pose[:, :2]
        if route is None:
            cost = np.linalg.norm(xy - goal[:2], axis=1)
            ahead = np.repeat(goal[None, :2], len(xy), axis=0)
        else:
            cost = route.cost_to_go(xy)
            # Close to the route's end, face the goal itself: beyond a frontier, that is where to look.
            ahead = route.carrot_xy_m(xy, p.lookahead_m) if route.length_m >= p.lookahead_m \
                else np.repeat(goal[None, :2], len(xy), axis=0)
        direction = ahead - xy
        want = np.arctan2(direction[:, 1], direction[:, 0])
        far = np.linalg.norm(direction, axis=1) > 1e-6
        angle = np.abs(np.angle(np.exp(1j * (end_pose[:, 2] - want))))
        cost = cost + p.heading_weight_m_per_rad * np.where(far, angle, 0.0)
        cost = cost + p.clearance_weight * np.maximum(0.0, p.soft_clearance_m - min_clear)
        return cost

    # -- stall ----------------------------------------------------------------------------------
    def _stalled(self, state: VehicleState, goal: np.ndarray) -> bool:
        t = float(state.time_s)
        if self._last_time_s is not None and t < self._last_time_s:  # a new run
            self._best_distance_m, self._stalled_replans = np.inf, 0
            self._route, self._route_age, self._unreachable = None, 0, False
            self._last_yaw_sign = 0.0
        self._last_time_s = t
        d = float(np.linalg.norm(state.position_m[:2] - goal[:2]))
        if d < self._best_distance_m - self.params.stall_progress_m or not np.isfinite(self._best_distance_m):
            self._best_distance_m, self._stalled_replans = d, 0
            return False
        self._stalled_replans += 1
        if self._stalled_replans >= self.params.stall_replans:
            self._best_distance_m, self._stalled_replans = d, 0  # another window after a recovery
            return True
        return False

    # -- Planner --------------------------------------------------------------------------------
    def straight_plan(self, state: VehicleState) -> Plan:
        checked_state(state)
        self._flown.record(state)
        lib = self.library
        k = int(np.argmax(np.where(np.abs(lib.yaw_rates_rad_s).max(axis=1) == 0, lib.speeds_m_s, -1.0)))
        height = self._height(state)
        poses = self._children(np.array([[*state.position_m[:2], state.yaw_rad]]))[0, k]
        path = np.column_stack([poses[:, :2], np.full(len(poses), height)])
        path[0] = state.position_m
        return Plan(self._setpoints(k, height), path, flown_points=len(path), chosen_index=k,
                    info={"warm_start": True, "segment": lib.label(k)})

    def plan(self, state: VehicleState, goal_world_m: Optional[np.ndarray], map: MapBackend,
             deadline: Optional[Deadline] = None,
             admissible: Optional[Callable[[Setpoint], bool]] = None) -> Plan | Stop:
        t0 = time.perf_counter()
        p = self.params
        goal = checked_goal(goal_world_m)
        checked_state(state)
        self._flown.record(state)
        height = self._height(state)
        if goal is None:
            ahead = np.array([np.cos(state.yaw_rad), np.sin(state.yaw_rad), 0.0]) * p.exploration_distance_m
            goal = state.position_m + ahead
        c = p.min_clearance_m
        info: dict = {"min_clearance_m": c, "checked_clearance_m": float(self.required_m.max())}

        start_clear = float(np.asarray(map.clearance(np.array([[*state.position_m[:2], height]])))[0])
        if start_clear < c:
            return Stop(f"the start is within {c:.3f} m of an occupied cell (clearance {start_clear:.3f} m)",
                        code=StopCode.START_OCCUPIED, info={**info, "start_clearance_m": start_clear})
        if self._stalled(state, goal):
            return Stop(f"no progress: not {p.stall_progress_m} m closer to the goal in {p.stall_replans} replans",
                        code=StopCode.NO_PROGRESS, info=info)

        computed = self._routes_computed
        if self._unreachable:
            self._route_age = p.route_every_replans  # decide on a fresh route while given up
        kind, route = self._guidance(state, goal, map, height, c)
        info["guidance"] = kind
        info["route_computed"] = self._routes_computed > computed
        if route is not None:
            info["route_length_m"] = route.length_m
            info["route_target_world_m"] = [*route.target_xy_m.tolist(), height]
            here = float(np.linalg.norm(route.target_xy_m - state.position_m[:2]))
            if route.kind == "nearest" and (here <= p.arrived_m or self._unreachable):
                # Latched until the map shows a way (a frontier or the goal): after a recovery the
                # vehicle must not fly back into the corner it has already given up on.
                self._unreachable = True
                return Stop(f"the goal is not reachable through observed free space: the vehicle is {here:.2f} m from "
                            "the reachable observed point nearest to it, and no observed frontier is reachable",
                            code=StopCode.NO_PROGRESS, info=info)
        if not kind.startswith("route:nearest"):
            self._unreachable = False
        t_route = time.perf_counter()

        own = None
        if p.stay_in_seen:
            reach = p.depth * float(np.abs(self.library.poses_body[:, -1, :2]).max()) + p.body_radius_m
            start_xy = state.position_m[:2]
            own = self._flown.own_space(start_xy, p.body_radius_m, start_xy - reach, start_xy + reach)
        # Level by level: every child of the expanded nodes, one batched clearance query per level.
        # A child is feasible when its parent is and every one of its checked points (its start,
        # the parent's end, included) keeps the segment's required clearance.
        K = self.library.count
        parents = np.array([[*state.position_m[:2], state.yaw_rad]])
        parent_clear = np.array([start_clear])
        parent_first = np.array([-1])
        levels = []  # per level: (points (P, K, N, 3), feasible (P, K), rows expanded next or None)
        leaves = None
        for level in range(p.depth):
            if deadline is not None and level > 0 and deadline.expired():
                info["deadline_cut_depth"] = level
                break
            poses = self._children(parents)  # (P, K, N, 3) x, y, yaw
            P, _, N, _ = poses.shape
            pts = np.concatenate([poses[..., :2], np.full((P, K, N, 1), height)], axis=-1)
            ext = self._extension(poses[:, :, -1], height)  # (P, K, E, 3): checked, never flown
            E = ext.shape[2]
            both = np.concatenate([pts, ext], axis=2).reshape(-1, 3)
            clear = np.asarray(map.clearance(both), dtype=np.float64).reshape(P, K, N + E)
            seg_clear = clear[:, :, :N].min(axis=2)
            feasible = seg_clear >= self.required_m[None, :]
            if E:
                # A moving segment must also leave c free along the extension ahead of its end:
                # room to stop and turn when what lies ahead is mapped closer than it looked.
                ext_ok = clear[:, :, N:].min(axis=2) >= p.min_clearance_m
                feasible &= ext_ok | ~self._moving[None, :]
            if own is not None:
                # Moving segments stay in observed space (or the vehicle's own): unobserved space
                # has no obstacles in the map, so its clearance says nothing. The space within the
                # margin beside them must be observed too, or a wall never seen could be there.
                moving = self._moving[None, :] & feasible
                if np.any(moving):
                    cand = pts[moving][:, 1:]  # (n, N-1, 3): point 0 is the parent's end, checked already
                    if self._margin_m > 0:
                        yaw = poses[..., 2][moving][:, 1:]
                        cand = np.concatenate([cand] + [self._beside(cand, yaw, a) for a in self._MARGIN_ANGLES], axis=1)
                    flat = cand.reshape(-1, 3)
                    seen = np.asarray(map.known(flat), dtype=bool)
                    if not np.all(seen):
                        seen[~seen] = own.contains(flat[~seen, :2])
                    ok = seen.reshape(cand.shape[:2]).all(axis=1)
                    idx = np.argwhere(moving)
                    feasible[idx[~ok, 0], idx[~ok, 1]] = False
            if level == 0 and admissible is not None:
                # After a collision-monitor stop: a first segment whose first setpoint the monitor
                # would stop again is no candidate (a yaw in place or a slower one may be).
                vetoed = [k for k in np.flatnonzero(feasible[0]) if not admissible(self._setpoints(int(k), height)[0])]
                feasible[0, vetoed] = False
                info["monitor_vetoed_first_segments"] = len(vetoed)
            node_clear = np.minimum(seg_clear, parent_clear[:, None])
            first = np.where(parent_first[:, None] >= 0, parent_first[:, None], np.arange(K)[None, :])
            levels.append([pts, feasible, None, ext])
            if not np.any(feasible):
                break
            end = poses[:, :, -1].reshape(-1, 3)
            score = self._scores(end, node_clear.reshape(-1), goal, route)
            score[~feasible.reshape(-1)] = np.inf
            leaves = (level, score, first.reshape(-1), node_clear.reshape(-1))
            if level + 1 < p.depth:
                order = np.lexsort((np.arange(len(score)), score))
                keep = order[np.isfinite(score[order])][: p.beam_width]
                parents = end[keep]
                parent_clear = node_clear.reshape(-1)[keep]
                parent_first = first.reshape(-1)[keep]
                levels[-1][2] = keep
        info["planning_time_s"] = time.perf_counter() - t0
        info["route_time_s"] = t_route - t0
        first_pts, first_feasible = levels[0][0][0], levels[0][1][0]
        candidates = first_pts.copy()
        candidates[:, 0] = state.position_m
        if leaves is None or leaves[0] + 1 < len(levels):
            vetoed = info.get("monitor_vetoed_first_segments")
            return Stop(f"no feasible sequence: every sequence of {len(levels)} segments comes closer than "
                        f"{float(self.required_m.max()):.3f} m to an occupied cell (start clearance {start_clear:.3f} m)"
                        + (f" or starts with a setpoint the collision monitor would stop ({vetoed} such)" if vetoed else ""),
                        code=StopCode.NO_VALID_PATH, candidates=candidates, feasible=first_feasible, info=info)
        leaf_level, score, first, leaf_clear = leaves
        if self._last_yaw_sign != 0 and p.yaw_reversal_cost_m > 0:
            score = score + p.yaw_reversal_cost_m * (self._in_place_sign[first] == -self._last_yaw_sign)
        best = int(np.lexsort((np.arange(len(score)), score))[0])
        k = int(first[best])
        self._last_yaw_sign = float(self._in_place_sign[k])
        path, sequence = self._sequence_path(levels[: leaf_level + 1], best, state)
        info.update(segment=self.library.label(k), sequence=sequence, score=float(score[best]), sequence_clearance_m=float(leaf_clear[best]),
                    depth_searched=leaf_level + 1, feasible_first_segments=int(first_feasible.sum()))
        return Plan(
            setpoints=self._setpoints(k, height),
            path_world_m=path,
            flown_points=self.library.poses_body.shape[1],
            candidates=candidates,
            feasible=first_feasible,
            chosen_index=k,
            info=info,
        )

    def _sequence_path(self, levels, leaf: int, state: VehicleState) -> tuple[np.ndarray, list[int]]:
        """The checked points of the chosen sequence, first segment first (the flown part), and
        its segment indices."""
        K = self.library.count
        nodes = []  # (parent row, child k) per level, from the leaf up
        index = leaf
        for level in range(len(levels) - 1, -1, -1):
            row, k = divmod(index, K)
            nodes.append((level, row, k))
            if level > 0:
                index = int(levels[level - 1][2][row])
        segments = []
        for level, row, k in reversed(nodes):
            pts = levels[level][0][row, k]
            segments.append(pts if not segments else pts[1:])
        level, row, k = nodes[0]
        if self._moving[k] and levels[level][3].shape[2]:
            segments.append(levels[level][3][row, k])  # the last segment's extension (checked, not flown)
        path = np.concatenate(segments)
        path[0] = state.position_m
        return path, [int(k) for _, _, k in reversed(nodes)]
