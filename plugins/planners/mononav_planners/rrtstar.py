"""``rrtstar``: sampling-based planning with OMPL (RRT* by default, any OMPL geometric planner by name).

Each replan solves one query from the state to the goal in a box around both, in 2D at the
flight height or in 3D. A state is valid when the map's clearance there is at least c (under
the map's unknown policy, which ``clearance`` applies) and, with ``stay_in_seen`` (the
default), when it also lies in observed space (``map.known``) or within ``body_radius_m`` of
the vehicle's start or of the path it has flown (:mod:`own_space`): a path never leaves the
seen space for space where a wall may hide unmapped. Motions are checked state by state at
``check_resolution_m``, so edges follow the same rule. The solution path is turned into
setpoints for one replanning period by :mod:`path_follower`.

A goal that is itself invalid (inside an obstacle, unseen, or in unknown space the map counts
as occupied) is replaced by the nearest valid point, and then an approximate solution (the
reachable point OMPL found closest to it) is accepted. A valid goal without an exact solution
is a Stop: the planner does not fly half-way into a dead end it cannot get out of.
"""

from __future__ import annotations

from typing import Literal, Optional

import numpy as np
from pydantic import Field, field_validator, model_validator

from mononav_core.interfaces import Context, MapBackend, Params, Planner
from mononav_core.types import Plan, Stop, StopCode, VehicleState

from .clearance_cache import ClearanceValidity
from .ompl_solver import OMPL_PLANNERS, SolveResult, solve
from .own_space import FlownPath
from .path_follower import PolylinePath, follow_path
from .planning_frame import checked_goal, checked_state

# Paths shorter than this make no progress worth flying.
MIN_PROGRESS_M = 0.05
# Finer motion-check resolutions tried when the exact swept check rejects a solution.
EXACT_RETRIES = 2


class RRTStarParams(Params):
    """``planner: {type: rrtstar, ...}``."""

    planner: str = Field("RRTstar", description=f"OMPL geometric planner: one of {', '.join(OMPL_PLANNERS)}.")
    dimensions: Literal[2, 3] = Field(2, description="2: plan in the plane at the flight height; 3: plan in x, y, z.")
    min_clearance_m: float = Field(0.5, ge=0, description="Clearance c a valid state keeps from occupied cells.")
    stay_in_seen: bool = Field(
        True, description="A valid state must also lie in observed space (map.known) or within body_radius_m of the "
        "start or the flown path; false: unseen space is as the map's unknown policy says (free by default)."
    )
    body_radius_m: float = Field(
        0.25, ge=0, le=2.0, description="With stay_in_seen: space this close to the start and the flown path counts "
        "as seen (the vehicle was there; a forward camera does not see beside or below itself)."
    )
    time_budget_s: float = Field(
        5.0, gt=0, description="Wall-clock safety cap per replan; the search normally ends on max_state_checks first "
        "(reproducible). When the cap ends it, Plan.info / Stop.info say time_cap_fired."
    )
    max_state_checks: Optional[int] = Field(
        10000, ge=1, description="The deterministic budget: stop after this many state checks (reproducible for a seed; "
        "not PRM/PRMstar); null: the time cap only."
    )
    substitute_standoff_m: float = Field(
        0.5, ge=0, description="A stand-in for an unseen or blocked goal keeps c plus this from occupied cells (as far as "
        "the map's max_clearance_m resolves), where some grid point does: pressing up to c against a mapped wall "
        "puts the vehicle where drift and near-range depth error hide the wall (docs/planners.md).")
    speed_m_s: float = Field(0.5, gt=0, description="Speed along the path.")
    replan_period_s: float = Field(1.0, gt=0, description="How long the setpoints of one plan fly.")
    setpoint_rate_hz: float = Field(10.0, gt=0, le=100)
    max_yaw_rate_rad_s: float = Field(1.0, gt=0, description="Yaw-rate limit of the path follower.")
    lookahead_m: float = Field(0.3, ge=0, description="The follower turns toward the path point this far ahead.")
    turn_in_place_rad: Optional[float] = Field(
        0.5, gt=0, description="Where the path turns more than this from the heading, the follower yaws in place first "
        "(null: it slides sideways while its yaw rate is capped, out of the camera's view, which the collision monitor "
        "stops: dead end seed 4, docs/results.md).")
    height_m: Optional[float] = Field(None, gt=0, description="Flight height (2D); null holds the state's height.")
    z_range_m: tuple[float, float] = Field((0.2, 2.0), description="Height bounds of the 3D search [low, high].")
    bounds_margin_m: float = Field(2.0, gt=0, description="The search box extends this far around start and goal.")
    goal_tolerance_m: float = Field(0.1, gt=0, description="A path ending this close to the goal is exact.")
    exploration_distance_m: float = Field(3.0, gt=0, description="Without a goal, plan toward a point this far ahead.")
    check_resolution_m: Optional[float] = Field(
        None, gt=0, description="Spacing of state checks along motions; null: min(voxel size, c / 2)."
    )
    simplify: bool = Field(True, description="Shortcut and smooth the solution (OMPL PathSimplifier).")
    collision_check: Literal["sampled", "exact"] = Field(
        "sampled", description="'exact': also check the solution's swept volume with fcl capsules."
    )

    @field_validator("planner")
    @classmethod
    def _known_planner(cls, v: str) -> str:
        if v not in OMPL_PLANNERS:
            from mononav_core.suggest import did_you_mean

            raise ValueError(f"unknown OMPL planner {v!r}{did_you_mean(v, OMPL_PLANNERS)} (valid: {', '.join(OMPL_PLANNERS)})")
        return v

    @model_validator(mode="after")
    def _z_range(self):
        low, high = self.z_range_m
        if not (np.isfinite(low) and np.isfinite(high) and low < high):
            raise ValueError(f"z_range_m must be [low, high] with low < high, got {list(self.z_range_m)}")
        return self


class RRTStarPlanner(Planner[RRTStarParams]):
    """OMPL sampling-based planner with a path follower."""

    Params = RRTStarParams

    def __init__(self, params: Optional[RRTStarParams] = None, context: Optional[Context] = None):
        super().__init__(params, context)
        self._queries = 0
        self._flown = FlownPath()

    @property
    def required_clearance_m(self) -> float:
        return float(self.params.min_clearance_m)

    # -- helpers ------------------------------------------------------------------------------
    def _query_seed(self) -> int:
        """A positive OMPL seed from the run seed and the query count (a run replays exactly)."""
        seq = np.random.SeedSequence([int(self.context.seed), 0x5252542A, self._queries])
        self._queries += 1
        return int(seq.generate_state(1, dtype=np.uint32)[0] % (2**31 - 2)) + 1

    def _height(self, state: VehicleState) -> float:
        return state.height_m if self.params.height_m is None else float(self.params.height_m)

    def _to_world(self, q: np.ndarray, height: float) -> np.ndarray:
        """Planning coordinates (N, dims) -> world points (N, 3)."""
        q = np.asarray(q, dtype=np.float64).reshape(-1, self.params.dimensions)
        if self.params.dimensions == 3:
            return q.copy()
        return np.column_stack([q, np.full(len(q), height)])

    def _follow(self, path_world: np.ndarray, state: VehicleState, height: float) -> tuple:
        p = self.params
        fixed = height if p.dimensions == 2 else None
        followed = follow_path(
            path_world, state.yaw_rad, p.speed_m_s, p.replan_period_s, p.setpoint_rate_hz,
            p.max_yaw_rate_rad_s, p.lookahead_m, fixed_height_m=fixed, turn_in_place_rad=p.turn_in_place_rad,
        )
        rest = PolylinePath(path_world).remainder_after(followed.arc_length_m)
        full = np.concatenate([followed.boundary_points_world_m, rest]) if len(rest) else followed.boundary_points_world_m
        return followed, full

    def _nearest_valid(self, goal_q, lower, upper, step, validity: ClearanceValidity, map: MapBackend,
                       height: float) -> tuple[Optional[np.ndarray], bool]:
        """The valid grid point of the search box closest to ``goal_q`` (batched map queries), and
        whether any grid point had the clearance (so that only the seen rule left none valid).

        Under the seen rule the substitute must lie in *observed* space: a target in the vehicle's
        own space around the start would let it creep into unseen space one replan at a time.
        Points with the stand-off (``substitute_standoff_m`` beyond c) are preferred: in a dead end
        the nearest valid point to a goal behind the wall is c in front of the mapped wall, and the
        mapped wall can sit farther than the real one by more than c."""
        axes = [np.arange(lo, hi + 1e-9, step) for lo, hi in zip(lower, upper)]
        grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, len(lower))
        clear = validity.clearance_ok(grid)
        ok = clear.copy()
        ok[clear] = validity.seen_ok(grid[clear], own_space=False)
        if not np.any(ok):
            return None, bool(np.any(clear))
        valid = grid[ok]
        if self.params.substitute_standoff_m > 0:
            want = min(validity.c + self.params.substitute_standoff_m, map.max_clearance_m)
            roomy = map.clearance(self._to_world(valid, height)) >= want
            if np.any(roomy):
                valid = valid[roomy]
        return valid[np.argmin(np.linalg.norm(valid - goal_q, axis=1))], True

    # -- Planner ------------------------------------------------------------------------------
    def straight_plan(self, state: VehicleState) -> Plan:
        checked_state(state)
        self._flown.record(state)
        p = self.params
        height = self._height(state)
        length = p.speed_m_s * p.replan_period_s
        heading = np.array([np.cos(state.yaw_rad), np.sin(state.yaw_rad), 0.0])
        end = np.array([*state.position_m[:2], height]) + length * heading
        path = np.stack([state.position_m, end])
        followed, full = self._follow(path, state, height)
        return Plan(followed.setpoints, full, flown_points=len(followed.boundary_points_world_m), info={"warm_start": True})

    def plan(self, state: VehicleState, goal_world_m: Optional[np.ndarray], map: MapBackend) -> Plan | Stop:
        p = self.params
        goal = checked_goal(goal_world_m)
        checked_state(state)
        self._flown.record(state)
        seed = self._query_seed()
        height = self._height(state)
        c = p.min_clearance_m
        dims = p.dimensions
        info: dict = {"planner": p.planner, "seed": seed, "collision_check": p.collision_check}

        if goal is None:
            ahead = np.array([np.cos(state.yaw_rad), np.sin(state.yaw_rad), 0.0]) * p.exploration_distance_m
            goal = state.position_m + ahead
            info["exploration_goal_world_m"] = goal.tolist()
        start_q = state.position_m[:dims].copy()
        goal_q = goal[:dims].copy()
        if dims == 3:
            start_q[2] = np.clip(start_q[2], *p.z_range_m)
            goal_q[2] = np.clip(goal_q[2], *p.z_range_m)
        lower = np.minimum(start_q, goal_q) - p.bounds_margin_m
        upper = np.maximum(start_q, goal_q) + p.bounds_margin_m
        if dims == 3:
            lower[2], upper[2] = p.z_range_m

        # Grid spacing of the validity cache: fine enough that few states fall in the
        # undecided band (|clearance - c| < spacing * sqrt(dims) / 2).
        # In exact mode the swept check measures to cell *boxes*; searching with c plus half a
        # cell diagonal makes the states it accepts pass that check (the gaps between state
        # checks are then handled by the retries at finer resolution).
        c_search = c + (0.5 * np.sqrt(3.0) * map.voxel_size_m if p.collision_check == "exact" else 0.0)
        own_space = self._flown.own_space(start_q, p.body_radius_m, lower, upper) if p.stay_in_seen else None
        validity = ClearanceValidity(map, c_search, lower, max(c / 4, 0.02), lambda q: self._to_world(q, height),
                                     own_space=own_space, plane_height_m=height if dims == 2 else None)
        clearance_ok = validity.clearance_ok
        is_valid = validity
        seen_rule = validity.own_space is not None
        info["stay_in_seen"] = seen_rule

        if not clearance_ok(start_q[None])[0]:
            clearance = float(map.clearance(self._to_world(start_q, height))[0])
            return Stop(f"the start is within {c_search:.3f} m of an occupied cell (clearance {clearance:.3f} m)",
                        code=StopCode.START_OCCUPIED, info=info)
        goal_clear = bool(clearance_ok(goal_q[None])[0])
        goal_unseen = goal_clear and not bool(validity.seen_ok(goal_q[None])[0])
        goal_substituted = not goal_clear or goal_unseen
        info["goal_unseen"] = goal_unseen
        if goal_substituted:
            step = max(c / 2, map.voxel_size_m, 0.05) if dims == 2 else max(c, 2 * map.voxel_size_m, 0.1)
            nearest, any_clear = self._nearest_valid(goal_q, lower, upper, step, validity, map, height)
            if nearest is None:
                if seen_rule and any_clear:
                    return Stop(f"everything toward the goal is unseen: no observed point with clearance {c_search:.3f} m "
                                "in the search box", code=StopCode.GOAL_UNSEEN, info=info)
                return Stop(f"no valid point with clearance {c_search:.3f} m anywhere in the search box",
                            code=StopCode.NO_VALID_PATH, info=info)
            info["requested_goal_world_m"] = self._to_world(goal_q, height)[0].tolist()
            if goal_unseen and np.linalg.norm(nearest - start_q) <= step:
                return Stop("the goal is unseen and the vehicle is already at the observed point closest to it "
                            f"(to the {step:.2f} m search grid): everything toward the goal is unseen",
                            code=StopCode.GOAL_UNSEEN, info=info)
            goal_q = nearest
        info["goal_world_m"] = self._to_world(goal_q, height)[0].tolist()
        info["goal_substituted"] = goal_substituted

        resolution = p.check_resolution_m or max(min(map.voxel_size_m, c / 2 if c > 0 else map.voxel_size_m), 1e-3)
        result: Optional[SolveResult] = None
        path_world = None
        for attempt in range(EXACT_RETRIES + 1 if p.collision_check == "exact" else 1):
            result = solve(
                p.planner, lower, upper, start_q, goal_q, is_valid, resolution, p.time_budget_s,
                p.max_state_checks, seed, p.goal_tolerance_m, p.simplify,
            )
            if len(result.points) == 0:
                break
            path_world = self._to_world(result.points, height)
            path_world[0] = state.position_m  # the plan starts exactly at the state
            if p.collision_check != "exact":
                break
            from .swept_volume import SweptVolumeCheck

            check = SweptVolumeCheck(map.occupied_points(), map.voxel_size_m, c, path_world[None])
            if not check.polyline_collides(path_world):
                break
            info["exact_rejections"] = attempt + 1
            path_world = None
            resolution /= 2
        assert result is not None
        info.update(
            status=result.status, state_checks=result.checks, planning_time_s=result.time_s, exact_solution=result.exact,
            stopped_by=result.stopped_by,
            grid_nodes=validity.nodes_computed, direct_queries=validity.direct_queries,
            known_queries=validity.known_queries, time_cap_fired=result.stopped_by == "time",
        )
        if path_world is None:
            if len(result.points) and p.collision_check == "exact":
                return Stop(f"{p.planner}: every solution touched an occupied cell in the exact swept-volume check",
                            code=StopCode.NO_VALID_PATH, info=info)
            through = " through seen space" if seen_rule else ""
            timed_out = result.stopped_by == "time"
            budget = f"within the {p.time_budget_s} s time cap" if timed_out else f"in {result.checks} state checks"
            return Stop(f"{p.planner} found no path{through} ({result.status}) {budget}",
                        code=StopCode.TIMEOUT if timed_out else StopCode.NO_VALID_PATH, info=info)
        if not result.exact and not goal_substituted:
            through = " through seen space" if seen_rule else ""
            timed_out = result.stopped_by == "time"
            cap = f", ended by the {p.time_budget_s} s time cap" if timed_out else ""
            return Stop(f"{p.planner} found no collision-free path{through} to the goal ({result.status}{cap})",
                        code=StopCode.TIMEOUT if timed_out else StopCode.NO_VALID_PATH, info=info)
        length = PolylinePath(path_world).length_m
        info["path_length_m"] = length
        if length < MIN_PROGRESS_M:
            if goal_unseen:
                return Stop("the goal is unseen and the vehicle is already at the reachable seen point closest to it: "
                            "everything ahead toward it is unseen", code=StopCode.GOAL_UNSEEN, info=info)
            return Stop("already at the reachable point closest to the goal", code=StopCode.NO_PROGRESS, info=info)
        followed, full = self._follow(path_world, state, height)
        return Plan(
            setpoints=followed.setpoints,
            path_world_m=full,
            flown_points=len(followed.boundary_points_world_m),
            candidates=full[None],
            feasible=np.array([True]),
            chosen_index=0,
            info=info,
        )
