"""The Bayesian-optimisation planners: myopic (UCB, no tree) and non-myopic (two layers).

Both plan from ``context.start``, the exact pose where the next segment begins, on the frozen map
``context.map``, and return one Dubins segment to the chosen viewpoint with the BO-chosen arrival
heading (layer 2).

Geometry (docs/design.md, "Planners"): viewpoints within ``exclusion_turning_radii`` turning radii
of a node are excluded from its search (a point there can only be reached by a loop); every tree
edge is valued with the best of ``edge_headings`` arrival headings, which becomes the child's pose,
and layer 2 starts its design from that heading, so the flown path is worth at least what the tree
valued. The root searches the whole area (``root_whole_area``), and every node's candidates
include the nearest point of maximal sigma in the whole area and the nearest centre of the
densest unseen seabed, so no horizon box hides unmapped seabed. By default they are added to
the q qUCB points (q + 2 children per node); with ``frontier_in_batch`` they take two of the q
places, below the root or at every node, and qUCB fills the rest beside them (docs/design.md,
"Planners").

Coverage (``unswept_as_unseen``): the planners keep a :class:`~bathyplan.planners.swept.SweptCells`
belief from the beams recorded so far (at their estimated positions), extended along each tree
edge, and value seabed no beam has reached as unseen (relative sigma at least 1), so the gaps a
stationary map interpolates across confidently are still worth a pass, and more beside steep
seabed (``unswept_sigma``). The myopic planner picks,
among its UCB optimum and those two frontier points, the one whose path is worth most per metre.

Endgame (``endgame``, on by default since campaign-v17): once the tour through the gaps still
left, times a margin, is as long as the remaining budget, either planner flies that tour (by
area per metre of the leg, or nearest gap first, ``endgame_order``) instead of its tree or UCB
optimum (outcome ``endgame``; :mod:`bathyplan.planners.endgame`).

Fail-safes (the paper's §III-D) catch only numerical failures
(:data:`~bathyplan.planners.failsafe.NUMERICAL_FAILURES`), in order: ``partial tree`` (the anytime
tree's best root child at the deadline), ``myopic fallback`` (the myopic UCB optimum, computed
first, if it converged), ``frontier fallback`` (without a UCB optimum, as when it lies inside the
excluded disc: the frontier point worth most per metre), ``random fallback`` (a uniform
viewpoint in the horizon region outside the excluded disc). When no time is left for layer 2,
the heading points from the start to the viewpoint. Before the map holds any beam, the first
segment runs straight ahead (``initial``).
Each plan records every layer's outcome under ``layers``, and what the optimisers' own
fail-safes did (BoTorch's retries) under ``optimiser``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from scipy.ndimage import uniform_filter

from bathyplan.errors import ConfigError
from bathyplan.map.base import MapPosterior, standardised_mean
from bathyplan.map.posterior import PointSet, SparsePosterior
from bathyplan.planners.acquisition import UCBProblem, optimise_qucb_together, optimise_ucb
from bathyplan.planners.base import Plan, PlanningContext
from bathyplan.planners.endgame import Gap, budget_route, find_gaps, greedy_tour
from bathyplan.planners.failsafe import (
    NUMERICAL_FAILURES,
    OptimiserLog,
    PlanningFailure,
    describe,
)
from bathyplan.planners.heading import optimise_heading
from bathyplan.planners.opening import opening_path
from bathyplan.planners.settings import BOConfig
from bathyplan.planners.swept import SweptCells, effective_sigma
from bathyplan.planners.tree import Expansion, Node, TreeSearch
from bathyplan.planners.value import (
    EdgeCells,
    PathValues,
    SwathModel,
    ValueSettings,
    covered_points,
    mean_sigma_around,
    path_values,
    swath_points,
    swept_seabed_sigma,
)
from bathyplan.world.area import SurveyArea
from bathyplan.world.vehicle import DubinsPath, Pose, wrap_angle

_OUTSIDE_PENALTY = 1e3
_SIGMA_GRID = 5.0  # m: spacing of the grid searched for the area-wide sigma maximum
_ENDGAME_TRIES = 2  # passes at one gap before the endgame gives it up


def _bearing(a: Pose, x: float, y: float) -> float:
    return math.atan2(y - a.y, x - a.x)


@dataclass(frozen=True)
class Belief:
    """What a tree node knows: its map, and which seabed beams (real or fantasised) reached."""

    posterior: MapPosterior
    swept: SweptCells | None = None


@dataclass(frozen=True)
class _Tour:
    """The endgame's tour: the gaps, their viewpoints (k, 2), the visiting order (k,), and the
    length (m) the triggers weigh (``endgame_length``: this order's, or the nearest-neighbour
    tour's)."""

    gaps: list[Gap]
    points: np.ndarray
    order: np.ndarray
    length: float


class _BOPlanner:
    """What the myopic and non-myopic planners share."""

    name = "bo"
    needs_map = True
    use_tree = False
    default_opening = "none"
    """What ``[bo] opening = "auto"`` means for this planner."""
    default_closed_form_gradient = False
    """What ``[bo] closed_form_gradient = "auto"`` means for this planner."""
    default_batch_siblings = False
    """What ``[bo] batch_siblings = "auto"`` means for this planner, where the batch can be
    formed (:attr:`BOConfig.can_batch_siblings`)."""

    def __init__(self, area: SurveyArea, swath: SwathModel, turning_radius: float,
                 config: BOConfig | None = None, seed: int = 0,
                 opening_inset: float | None = None) -> None:
        """``opening_inset``: the perimeter opening's inset, m, needed where the planner flies
        the opening (:meth:`opening_for`; :func:`bathyplan.planners.opening.opening_inset`
        gives it, as the registry does).

        Raises:
            ConfigError: the opening is to be flown and no inset is given.
        """
        self.config = config or BOConfig()
        flies_round = self.opening_for(self.config) == "perimeter"
        if flies_round and opening_inset is None:
            raise ConfigError(f"the {self.name} planner flies the perimeter opening ([bo] "
                              f"opening = {self.config.opening!r}) and needs its "
                              "opening_inset; give one, or set [bo] opening = 'none'")
        self.area = area
        self.swath = swath
        self.turning_radius = turning_radius
        c = self.config
        self._rng = np.random.default_rng(seed)
        self._closed_form = self.closed_form_gradient_for(c)
        self._batch_siblings = self.use_tree and self.batch_siblings_for(c)
        self.exclusion_radius = c.exclusion_turning_radii * turning_radius
        self.value_settings = ValueSettings(c.objective, c.beta, c.value_step, c.value_across,
                                            c.value_cell, c.fantasy_step, c.fantasy_across,
                                            c.unswept_prior_mean, c.mean_term,
                                            c.value_outside_area)
        x0, y0, x1, y1 = area.bounds
        m = c.border_margin
        self._region = (x0 + m, y0 + m, x1 - m, y1 - m) if x1 - x0 > 2 * m and y1 - y0 > 2 * m \
            else (x0, y0, x1, y1)
        self._swept = SweptCells.for_area(area, c.coverage_cell) if c.unswept_as_unseen else None
        gx0, gy0, gx1, gy1 = area.bounds if c.frontier_to_area_edge else self._region
        # One grid for every plan: the tree's maps share their kernel rows (PointSet).
        self._frontier_grid = PointSet(*np.meshgrid(np.arange(gx0, gx1 + 1e-9, _SIGMA_GRID),
                                                    np.arange(gy0, gy1 + 1e-9, _SIGMA_GRID)))
        self._frontier_inside = area.contains(self._frontier_grid.x.ravel(),
                                              self._frontier_grid.y.ravel()
                                              ).reshape(self._frontier_grid.x.shape)
        self._beams_seen = 0
        self._swept_seabed_sigma = 0.0  # the current plan's (``rollout_after_edge``)
        self._log = OptimiserLog()  # the current plan's; the tree's callbacks add to it
        self._endgame_tries: list[tuple[float, float]] = []  # every gap an endgame plan chose
        self._endgame_current: tuple[float, float] | None = None  # the one this plan flies to
        self._endgame_flying: tuple[float, float] | None = None  # the one the last plan did
        self._opening_inset = opening_inset if flies_round else None

    @classmethod
    def opening_for(cls, config: BOConfig) -> str:
        """The opening this planner flies under ``config``: ``config.opening``, or the
        planner's ``default_opening`` where that is ``auto``."""
        return cls.default_opening if config.opening == "auto" else config.opening

    @classmethod
    def closed_form_gradient_for(cls, config: BOConfig) -> bool:
        """Whether this planner differentiates the joint posterior in closed form under
        ``config``: ``config.closed_form_gradient``, or the planner's default where ``auto``."""
        flag = config.closed_form_gradient
        return cls.default_closed_form_gradient if flag == "auto" else bool(flag)

    @classmethod
    def batch_siblings_for(cls, config: BOConfig) -> bool:
        """Whether this planner's tree optimises a node's children in one batch under
        ``config``: ``config.batch_siblings``, or, where ``auto``, the planner's default
        wherever the batch can be formed."""
        flag = config.batch_siblings
        if flag == "auto":
            return cls.default_batch_siblings and config.can_batch_siblings
        return bool(flag)

    def _update_swept(self, context: PlanningContext) -> None:
        """Add the beams recorded since the last plan to the coverage belief."""
        beams = context.beams
        if self._swept is None or beams is None or len(beams) <= self._beams_seen:
            return
        new = slice(self._beams_seen, len(beams))
        self._swept.add(beams.field("x")[new], beams.field("y")[new])
        self._beams_seen = len(beams)

    # --- regions and values -------------------------------------------------------------
    def horizon_bounds(self, pose: Pose, root: bool = False) -> np.ndarray:
        """[[x_min, y_min], [x_max, y_max]]: the search box around ``pose`` inside the region
        (the whole region for the root with ``root_whole_area``)."""
        rx0, ry0, rx1, ry1 = self._region
        if root and self.config.root_whole_area:
            return np.array([[rx0, ry0], [rx1, ry1]])
        h = self.config.horizon_radius
        lo = [max(rx0, pose.x - h), max(ry0, pose.y - h)]
        hi = [min(rx1, pose.x + h), min(ry1, pose.y + h)]
        if lo[0] >= hi[0] or lo[1] >= hi[1]:
            lo, hi = [rx0, ry0], [rx1, ry1]
        return np.array([lo, hi])

    def _exclusion(self, pose: Pose) -> tuple[float, float, float]:
        return (pose.x, pose.y, self.exclusion_radius)

    def _edge(self, start: Pose, x: float, y: float, heading: float | None = None) -> DubinsPath:
        yaw = _bearing(start, x, y) if heading is None else heading
        return DubinsPath([start, Pose(float(x), float(y), float(yaw))], self.turning_radius)

    def _values(self, belief: Belief, paths: list[DubinsPath],
                keep_cells: bool = False) -> PathValues:
        return path_values(belief.posterior, paths, self.swath, self.value_settings,
                           allowed=self.area, margin=self.config.path_margin, swept=belief.swept,
                           keep_cells=keep_cells)

    def _score(self, values: PathValues) -> np.ndarray:
        """Layer-2 objective: value per metre, minus a penalty for leaving the area."""
        return values.per_metre - _OUTSIDE_PENALTY * values.outside

    def _seed(self) -> int:
        return int(self._rng.integers(0, 2**31 - 1))

    def _frontier(self, belief: Belief, pose: Pose) -> np.ndarray:
        """Up to two points outside the excluded disc, from a grid over the whole region: the
        nearest point of (near-)maximal sigma, and the nearest point of (near-)maximal mean sigma
        within the rollout radius (the centre of the densest unseen seabed). (k, 2), k <= 2.

        With ``frontier_to_area_edge`` the grid covers the whole area, not only the search
        region (the area shrunk by ``border_margin``): the seabed between the region's edge and
        the area's is what the swaths of viewpoints on the region's edge reach, and a grid that
        stops at the region never sees it. Points outside the area count as known; a point
        found outside the region is moved onto it."""
        rx0, ry0, rx1, ry1 = self._region
        grid = self._frontier_grid
        xx, yy = grid.x, grid.y
        at_grid = getattr(belief.posterior, "predict_relative_at", None)
        _, sigma = at_grid(grid) if callable(at_grid) else belief.posterior.predict_relative(xx, yy)
        sigma = effective_sigma(belief.swept, xx, yy, sigma)
        if self.config.frontier_to_area_edge:
            sigma = np.where(self._frontier_inside, sigma, 0.0)
            xx, yy = np.clip(xx, rx0, rx1), np.clip(yy, ry0, ry1)
        width = round(2 * self.config.rollout_radius / _SIGMA_GRID) | 1
        dense = uniform_filter(sigma, size=width, mode="nearest")
        distance = np.hypot(xx - pose.x, yy - pose.y)
        keep = distance >= self.exclusion_radius
        points = []
        for surface in (sigma, dense):
            if not keep.any():
                break
            best = keep & (surface >= surface[keep].max() - 0.02)
            k = np.unravel_index(int(np.argmin(np.where(best, distance, np.inf))), xx.shape)
            points.append([xx[k], yy[k]])
        return np.unique(np.array(points, dtype=np.float64).reshape(-1, 2), axis=0)

    # --- layer 2 ------------------------------------------------------------------------
    def _heading(self, belief: Belief, start: Pose, x: float, y: float,
                 first: float | None) -> tuple[float, dict[str, Any]]:
        def objective(thetas: np.ndarray) -> np.ndarray:
            paths = [self._edge(start, x, y, float(t)) for t in thetas]
            return self._score(self._values(belief, paths))

        c = self.config
        offset = _bearing(start, x, y) if first is None else first
        result = optimise_heading(objective, c.heading_initial, c.heading_iterations,
                                  c.heading_beta, offset=offset, log=self._log)
        return result.heading, {"heading_value": round(result.value, 6),
                                "heading_evaluations": len(result.evaluations)}

    # --- the plan -----------------------------------------------------------------------
    def _random_viewpoint(self, start: Pose) -> np.ndarray:
        lo, hi = self.horizon_bounds(start)
        for _ in range(100):
            point = self._rng.uniform(lo, hi)
            if math.hypot(point[0] - start.x, point[1] - start.y) >= self.exclusion_radius:
                return point
        lo, hi = self.horizon_bounds(start, root=True)
        corners = np.array([[lo[0], lo[1]], [lo[0], hi[1]], [hi[0], lo[1]], [hi[0], hi[1]]])
        return corners[int(np.argmax(np.hypot(*(corners - [start.x, start.y]).T)))]

    def _initial_plan(self, context: PlanningContext) -> Plan:
        start = context.start
        h = self.config.horizon_radius
        rx0, ry0, rx1, ry1 = self._region
        x = float(np.clip(start.x + h * math.cos(start.yaw), rx0, rx1))
        y = float(np.clip(start.y + h * math.sin(start.yaw), ry0, ry1))
        path = self._edge(start, x, y)
        return Plan(path, {"planner": self.name, "outcome": "initial",
                           "viewpoint": [round(x, 3), round(y, 3)],
                           "heading": round(path.end.yaw, 5), "tree_nodes": 0,
                           "layers": {}, "timing": {"total_s": 0.0}})

    def _opening_plan(self, context: PlanningContext, inset: float) -> Plan | None:
        """The perimeter opening (:mod:`bathyplan.planners.opening`), or ``None`` where the
        round does not fit the budget."""
        t0 = time.perf_counter()
        path = opening_path(self.area, inset, self.turning_radius, context.start,
                            context.remaining_budget)
        if path is None:
            return None
        return Plan(path, {"planner": self.name, "outcome": "opening",
                           "viewpoint": [round(path.end.x, 3), round(path.end.y, 3)],
                           "heading": round(path.end.yaw, 5), "tree_nodes": 0, "layers": {},
                           "opening": {"inset_m": round(inset, 3),
                                       "length_m": round(path.length, 3)},
                           "timing": {"total_s": round(time.perf_counter() - t0, 4)}})

    def nominal_length(self, start: Pose) -> None:
        """Unknown in advance: it plans as it goes."""
        return None

    def plan(self, context: PlanningContext) -> Plan:
        """The next segment: viewpoint (layer 1 or a fail-safe), then heading (layer 2).

        BoTorch and GPyTorch draw from torch's generator in places that take no seed (model
        fitting retries, some initialisations), so each plan runs in a forked torch generator
        seeded from the planner's own: reproducible, and the caller's generator is untouched.
        """
        with torch.random.fork_rng():
            torch.manual_seed(self._seed())
            return self._plan(context)

    def _plan(self, context: PlanningContext) -> Plan:
        self._update_swept(context)
        if self._opening_inset is not None:
            opening = self._opening_plan(context, self._opening_inset)
            self._opening_inset = None  # one round, first or never
            if opening is not None:
                return opening
        posterior = context.map
        if posterior is None:
            return self._initial_plan(context)
        # Without the beams there is no coverage belief (not an empty one: that would make all
        # surveyed seabed look unseen).
        t_start, cpu_start = time.perf_counter(), time.process_time()
        self._log = OptimiserLog()
        swept = self._swept if context.beams is not None else None
        timing: dict[str, float] = {}
        if swept is not None and self.config.unswept_sigma != "unseen":
            swept = swept.with_slope_ceiling(posterior, self.config.unswept_sigma == "relief")
            timing["ceiling_s"] = time.perf_counter() - t_start
        belief = Belief(posterior, swept)
        if self.config.rollout_after_edge:
            self._swept_seabed_sigma = swept_seabed_sigma(posterior, swept)
        deadline = context.deadline
        start = context.start
        layers: dict[str, str] = {}
        record: dict[str, Any] = {"planner": self.name}
        c = self.config

        endgame, tour = self._endgame(context, record) if c.endgame and swept is not None \
            else (None, None)
        t0 = time.perf_counter()
        myopic_xy = None if endgame is not None else self._myopic_optimum(posterior, start,
                                                                          layers, record)
        timing["myopic_s"] = time.perf_counter() - t0

        viewpoint, outcome, nodes, tree_heading = None, None, 1, None
        if endgame is not None:
            viewpoint, outcome = endgame, "endgame"
            layers["endgame"] = "ok"
        elif self.use_tree:
            if time.perf_counter() < deadline:
                try:
                    tree = TreeSearch(self._expand, self._condition, c.max_depth,
                                      c.exploration, c.gamma,
                                      self._expand_siblings if self._batch_siblings else None)
                    result = tree.search(start, belief, deadline)
                    timing["optimise_q_s"] = result.optimise_s
                    timing["condition_q_s"] = result.condition_s
                    nodes = result.nodes
                    if result.best is None:
                        raise PlanningFailure("the root could not be expanded in time")
                    viewpoint = np.array([result.best.pose.x, result.best.pose.y])
                    record["candidates"] = [[round(c.pose.x, 3), round(c.pose.y, 3)]
                                            for c in result.root_children]
                    tree_heading = result.best.pose.yaw
                    outcome = "full tree" if result.complete else "partial tree"
                    layers["tree"] = "ok" if result.complete else "partial"
                except NUMERICAL_FAILURES as exc:
                    layers["tree"] = "failed"
                    record["tree_error"] = describe(exc)
            else:
                layers["tree"] = "timeout"
        if viewpoint is None and myopic_xy is not None:
            viewpoint = myopic_xy
            outcome = "myopic" if not self.use_tree else "myopic fallback"
            if not self.use_tree:
                viewpoint, tree_heading, record["myopic_choice"], record["candidates"] = \
                    self._myopic_choice(belief, start, myopic_xy)
        if viewpoint is None:
            viewpoint, tree_heading, outcome = self._fallback(belief, start, record, layers)
        if tour is not None and endgame is None:
            endgame = self._endgame_after_edge(belief, context, tour, viewpoint, tree_heading,
                                               record)
            if endgame is not None:
                viewpoint, tree_heading, outcome = endgame, None, "endgame"
                layers["endgame"] = "ok"

        x, y = (float(v) for v in viewpoint)
        t0 = time.perf_counter()
        heading = None
        if time.perf_counter() < deadline:
            try:
                heading, info = self._heading(belief, start, x, y, tree_heading)
                record.update(info)
                layers["heading"] = "ok"
            except NUMERICAL_FAILURES as exc:
                layers["heading"] = "failed"
                record["heading_error"] = describe(exc)
        else:
            layers["heading"] = "timeout"
        if heading is None:
            heading = tree_heading
        timing["heading_s"] = time.perf_counter() - t0
        path = self._edge(start, x, y, heading)
        straight = math.hypot(x - start.x, y - start.y)
        timing["total_s"] = time.perf_counter() - t_start
        # CPU time beside wall time: on a shared machine the wall time measures the load too.
        timing["total_cpu_s"] = time.process_time() - cpu_start
        record.update({
            "outcome": outcome, "viewpoint": [round(x, 3), round(y, 3)],
            "heading": round(path.end.yaw, 5), "heading_optimised": layers.get("heading") == "ok",
            "tree_nodes": nodes, "layers": layers, "optimiser": self._log.record(),
            "length_ratio": round(path.length / max(straight, 1e-9), 4),
            "timing": {k: round(v, 4) for k, v in timing.items()},
        })
        return Plan(path, record)

    def _myopic_optimum(self, posterior: MapPosterior, start: Pose, layers: dict[str, str],
                        record: dict[str, Any]) -> np.ndarray | None:
        """The analytic UCB optimum over the root's region outside the excluded disc (2,), or
        ``None`` when it failed (``layers["myopic"]`` says which)."""
        c = self.config
        try:
            myopic, _ = optimise_ucb(posterior, self.horizon_bounds(start, root=True), c.beta, 1,
                                     self._seed(), c.num_restarts, c.raw_samples, c.maxiter,
                                     exclude=self._exclusion(start), mean_term=c.mean_term,
                                     log=self._log, closed_form_gradient=self._closed_form)
            if len(myopic) == 0:
                raise PlanningFailure("the UCB optimum lies inside the excluded disc")
            layers["myopic"] = "ok"
            return myopic[0]
        except NUMERICAL_FAILURES as exc:
            layers["myopic"] = "failed"
            record["myopic_error"] = describe(exc)
            return None

    def _gap_tour(self, swept: SweptCells, start: Pose, info: dict[str, Any]) -> _Tour | None:
        """The tour from ``start`` through the gaps of ``swept`` still worth a visit, or
        ``None`` without any; ``info`` gets the counts (:mod:`bathyplan.planners.endgame`).

        The gap being flown to now is not one (the plan is asked for before the current path's
        last metres are flown, so its beams there are not in yet), nor is a gap chosen
        ``_ENDGAME_TRIES`` times already (its swath cannot reach it, as in a corner the turning
        radius rounds off), so the endgame never circles one place."""
        def near(gap: Gap, point: tuple[float, float]) -> bool:
            return math.hypot(gap.x - point[0], gap.y - point[1]) < self.turning_radius

        gaps, given_up = [], 0
        for gap in find_gaps(swept, self.config.endgame_gap):
            if self._endgame_flying is not None and near(gap, self._endgame_flying):
                continue
            if sum(near(gap, tried) for tried in self._endgame_tries) >= _ENDGAME_TRIES:
                given_up += 1
                continue
            gaps.append(gap)
        info.update({"gaps": len(gaps), "given_up": given_up})
        if not gaps:
            return None
        points = np.array([self._into_region(g.x, g.y) for g in gaps])
        worth = np.array([g.area for g in gaps]) if self.config.endgame_order == "worth" \
            else None
        order, length = greedy_tour(start, points, self.turning_radius, worth)
        info["gap_area_m2"] = round(sum(g.area for g in gaps), 1)
        if worth is not None and self.config.endgame_length == "nearest":
            info["ordered_tour_m"] = round(length, 1)
            length = greedy_tour(start, points, self.turning_radius)[1]
        info["tour_m"] = round(length, 1)
        return _Tour(gaps, points, order, length)

    def _endgame(self, context: PlanningContext, record: dict[str, Any]
                 ) -> tuple[np.ndarray | None, _Tour | None]:
        """(the endgame's viewpoint, or ``None`` while ``endgame_margin`` times the tour
        through the gaps left is shorter than the remaining budget; the tour). The plan's
        record gets the gaps, the tour and the budget either way."""
        assert self._swept is not None
        info: dict[str, Any] = {"remaining_m": round(context.remaining_budget, 1)}
        record["endgame"] = info
        self._endgame_flying, self._endgame_current = self._endgame_current, None
        tour = self._gap_tour(self._swept, context.start, info)
        if tour is None or self.config.endgame_margin * tour.length < context.remaining_budget:
            return None, tour
        info["trigger"] = "tour"
        return self._fly_tour(context, tour, info), tour

    def _endgame_after_edge(self, belief: Belief, context: PlanningContext, tour: _Tour,
                            viewpoint: np.ndarray, heading: float | None,
                            record: dict[str, Any]) -> np.ndarray | None:
        """The endgame's viewpoint if the edge the tree (or the UCB optimum) chose would leave
        the gaps out of reach: if, from the edge's end, ``endgame_margin`` times the tour
        through the gaps the edge does not sweep is longer than the budget left after the
        edge. Else ``None``, and the planner flies its own choice."""
        assert self._swept is not None
        edge = self._edge(context.start, float(viewpoint[0]), float(viewpoint[1]), heading)
        cover = covered_points(belief.posterior, edge, self.swath, self._swept.cell)
        after: dict[str, Any] = {}
        left = self._gap_tour(self._swept.with_points(cover[:, 0], cover[:, 1]), edge.end, after)
        info = record["endgame"]
        info["after_edge_tour_m"] = after.get("tour_m", 0.0)
        if left is None or (self.config.endgame_margin * left.length
                            < context.remaining_budget - edge.length):
            return None
        info["trigger"] = "after the edge"
        return self._fly_tour(context, tour, info)

    def _fly_tour(self, context: PlanningContext, tour: _Tour, info: dict[str, Any]
                  ) -> np.ndarray:
        """The viewpoint for the tour's first gap (with ``endgame_route = "shortest"``, the
        first of the route through the gaps the budget reaches), which becomes the gap being
        flown to.

        A gap nearer than the excluded disc is crossed on a straight line of the disc's
        radius, not circled to."""
        start = context.start
        first = int(tour.order[0])
        if self.config.endgame_route == "shortest":
            worth = np.array([g.area for g in tour.gaps])
            route, length, measured = budget_route(
                start, tour.points, self.turning_radius, tour.order, worth,
                context.remaining_budget / self.config.endgame_margin)
            first = route[0]
            info.update({"route_m": round(length, 1), "route_gaps": len(route),
                         "route_evaluations": measured})
        gap, target = tour.gaps[first], tour.points[first]
        self._endgame_current = (gap.x, gap.y)
        self._endgame_tries.append((gap.x, gap.y))
        info["gap"] = [round(gap.x, 3), round(gap.y, 3), round(gap.area, 1)]
        offset = math.hypot(target[0] - start.x, target[1] - start.y)
        if offset < self.exclusion_radius:
            bearing = start.yaw if offset < 1e-6 else _bearing(start, *target)
            target = self._into_region(start.x + self.exclusion_radius * math.cos(bearing),
                                       start.y + self.exclusion_radius * math.sin(bearing))
        return target

    def _into_region(self, x: float, y: float) -> np.ndarray:
        """The point (2,) moved onto the search region where it lies outside it."""
        rx0, ry0, rx1, ry1 = self._region
        return np.array([min(max(x, rx0), rx1), min(max(y, ry0), ry1)])

    def _fallback(self, belief: Belief, start: Pose, record: dict[str, Any],
                  layers: dict[str, str]) -> tuple[np.ndarray, float | None, str]:
        """Without a UCB optimum or a tree: the frontier point whose best edge is worth most per
        metre (``frontier fallback``), else a random viewpoint (``random fallback``).
        (viewpoint, arrival heading or None, outcome)."""
        try:
            frontier = self._frontier(belief, start)
            if len(frontier):
                k, heading, record["candidates"] = self._most_per_metre(belief, start, frontier)
                layers["frontier"] = "ok"
                return frontier[k], heading, "frontier fallback"
            layers["frontier"] = "empty"
        except NUMERICAL_FAILURES as exc:
            layers["frontier"] = "failed"
            record["frontier_error"] = describe(exc)
        return self._random_viewpoint(start), None, "random fallback"

    # --- tree callbacks -----------------------------------------------------------------
    def _myopic_choice(self, belief: Belief, start: Pose, ucb_optimum: np.ndarray
                       ) -> tuple[np.ndarray, float, str, list[list[float]]]:
        """Among the UCB optimum and the frontier points, the one whose best edge is worth most
        per metre: (viewpoint, arrival heading, which one, all the candidates)."""
        candidates = np.vstack([ucb_optimum[None], self._frontier(belief, start)])
        k, heading, listed = self._most_per_metre(belief, start, candidates)
        return candidates[k], heading, "ucb optimum" if k == 0 else "frontier", listed

    def _most_per_metre(self, belief: Belief, start: Pose, candidates: np.ndarray
                        ) -> tuple[int, float, list[list[float]]]:
        """The candidate (k, 2) whose best edge is worth most per metre: (its index, its
        arrival heading, the candidates rounded for the plan's record)."""
        poses, values = self._best_edges(belief, start, candidates)
        k = int(np.argmax(self._score(values)))
        return k, poses[k].yaw, [[round(float(a), 3), round(float(b), 3)] for a, b in candidates]

    def _expand(self, node: Node) -> Expansion:
        c = self.config
        pending, added = self._frontier_places(node)
        candidates, _ = optimise_ucb(node.belief.posterior,
                                     self.horizon_bounds(node.pose, node.depth == 0),
                                     c.beta, c.q - len(pending), self._seed(), c.num_restarts,
                                     c.raw_samples, c.maxiter, c.mc_samples,
                                     exclude=self._exclusion(node.pose), mean_term=c.mean_term,
                                     log=self._log, pending=pending, mc_ftol=c.mc_ftol,
                                     closed_form_gradient=self._closed_form)
        return self._expansion(node, np.vstack([pending, candidates, added]))

    def _expand_siblings(self, nodes: list[Node]) -> list[Expansion]:
        """:meth:`_expand` for several nodes, their qUCB optimised in one batch
        (``[bo] batch_siblings``; its settings exclude pending frontier points). A plug-in
        map's posteriors, which cannot be stacked, are expanded one by one."""
        c = self.config
        if not all(isinstance(node.belief.posterior, SparsePosterior) for node in nodes):
            return [self._expand(node) for node in nodes]
        places = [self._frontier_places(node) for node in nodes]
        problems = [UCBProblem(node.belief.posterior, self.horizon_bounds(node.pose),
                               self._exclusion(node.pose), self._seed()) for node in nodes]
        optimised = optimise_qucb_together(problems, c.beta, c.q, c.num_restarts,
                                           c.raw_samples, c.maxiter, c.mc_samples, c.mean_term,
                                           self._log, c.mc_ftol, self._closed_form)
        return [self._expansion(node, np.vstack([candidates, added]))
                for node, candidates, (_, added) in zip(nodes, optimised, places, strict=True)]

    def _frontier_places(self, node: Node) -> tuple[np.ndarray, np.ndarray]:
        """The frontier points that take places in the node's batch of q (pending, up to
        q - 1), and those added after its qUCB points: (k, 2) each."""
        c = self.config
        frontier = self._frontier(node.belief, node.pose) if c.root_whole_area \
            else np.zeros((0, 2))
        # In the batch, the frontier points take up to q - 1 of the q children, and qUCB places
        # the rest beside them; otherwise they are added after the q qUCB points.
        in_batch = c.frontier_in_batch == "always" or (
            c.frontier_in_batch == "below_root" and node.depth > 0)
        return (frontier[:c.q - 1], frontier[:0]) if in_batch else (frontier[:0], frontier)

    def _expansion(self, node: Node, candidates: np.ndarray) -> Expansion:
        """The node's children at ``candidates`` (k, 2): edges, rewards and rollouts."""
        belief: Belief = node.belief
        c = self.config
        if len(candidates) == 0:
            return Expansion([], np.zeros(0), np.zeros(0))
        poses, values = self._best_edges(belief, node.pose, candidates, c.rollout_after_edge)
        # Value per metre over the swath width: the mean objective swept, comparable with the
        # rollout (the expected objective around the child).
        rewards = values.per_metre / self._nominal_width(belief.posterior, candidates) \
            - _OUTSIDE_PENALTY * values.outside
        power = 1 if c.objective == "ucb" else 2
        edges = None if values.cells is None else EdgeCells(values.cells, c.value_cell,
                                                            self._swept_seabed_sigma)
        rollouts = mean_sigma_around(belief.posterior, candidates, c.rollout_radius,
                                     c.rollout_samples, self._rng, power, belief.swept, edges,
                                     None if c.value_outside_area else self.area)
        if c.objective == "ucb":
            rollouts = math.sqrt(c.beta) * rollouts
        return Expansion(poses, rewards, rollouts)

    def _best_edges(self, belief: Belief, start: Pose, candidates: np.ndarray,
                    keep_cells: bool = False) -> tuple[list[Pose], PathValues]:
        """Each candidate's edge at the best of ``edge_headings`` arrival headings (with the
        cells each sweeps, if ``keep_cells``)."""
        k = self.config.edge_headings
        paths = []
        for cx, cy in candidates.tolist():
            bearing = _bearing(start, float(cx), float(cy))
            for theta in np.asarray(wrap_angle(bearing + 2 * math.pi * np.arange(k) / k)):
                paths.append(self._edge(start, float(cx), float(cy), float(theta)))
        values = self._values(belief, paths, keep_cells)
        score = self._score(values).reshape(len(candidates), k)
        best = np.argmax(score, axis=1) + k * np.arange(len(candidates))
        return [paths[i].end for i in best], values.select(best)

    def _nominal_width(self, posterior: MapPosterior, points: np.ndarray) -> float:
        half = self.swath.half_width(posterior, points[:, 0], points[:, 1])
        return float(2 * np.mean(half))

    def _condition(self, parent: Node, child: Node) -> Belief:
        belief: Belief = parent.belief
        posterior = belief.posterior
        path = DubinsPath([parent.pose, child.pose], self.turning_radius)
        points = swath_points(posterior, path, self.swath, self.config.fantasy_step,
                              self.config.fantasy_across)
        mean = standardised_mean(posterior, points[:, 0], points[:, 1])
        swept = belief.swept
        if swept is not None:
            cover = covered_points(posterior, path, self.swath, swept.cell)
            swept = swept.with_points(cover[:, 0], cover[:, 1])
        return Belief(posterior.condition(points[:, 0], points[:, 1], mean), swept)


class MyopicPlanner(_BOPlanner):
    """Single-candidate analytic UCB over the search region, then the heading (no tree)."""

    name = "myopic"
    use_tree = False
    default_opening = "perimeter"  # campaign-v22m (docs/design.md, "The perimeter opening")


class NonMyopicPlanner(_BOPlanner):
    """The paper's two-layer planner: qUCB tree search, then the heading."""

    name = "nonmyopic"
    use_tree = True
    default_opening = "perimeter"  # campaign-v20 (docs/design.md, "The perimeter opening")
    # campaign-v26 (docs/design.md, "campaign-v26's verdict")
    default_closed_form_gradient = True
    default_batch_siblings = True
