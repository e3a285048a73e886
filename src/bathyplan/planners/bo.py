"""The Bayesian-optimisation planners: myopic (UCB, no tree) and non-myopic (two layers).

Both plan from ``context.start``, the exact pose where the next segment begins, on the frozen map
``context.map``, and return one Dubins segment to the chosen viewpoint with the BO-chosen arrival
heading (layer 2).

Geometry (docs/design.md, "Planners"): viewpoints within ``exclusion_turning_radii`` turning radii
of a node are excluded from its search (a point there can only be reached by a loop); every tree
edge is valued with the best of ``edge_headings`` arrival headings, which becomes the child's pose,
and layer 2 starts its design from that heading, so the flown path is worth at least what the tree
valued. The root searches the whole area (``root_whole_area``), and the nearest cell of maximal
sigma is always one of its children, so no horizon box hides unmapped seabed.

Fail-safes (the paper's §III-D) catch only numerical failures
(:data:`~bathyplan.planners.failsafe.NUMERICAL_FAILURES`), in order: ``partial tree`` (the anytime
tree's best root child at the deadline), ``myopic fallback`` (the myopic UCB optimum, computed
first, if it converged), ``random fallback`` (a uniform viewpoint in the horizon region outside
the excluded disc). When no time is left for layer 2, the heading points from the start to the
viewpoint. Before the map holds any beam, the first segment runs straight ahead (``initial``).
Each plan records every layer's outcome under ``layers``.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np
import torch

from bathyplan.map.posterior import SparsePosterior
from bathyplan.planners.acquisition import optimise_ucb
from bathyplan.planners.base import Plan, PlanningContext
from bathyplan.planners.failsafe import NUMERICAL_FAILURES, PlanningFailure, describe
from bathyplan.planners.heading import optimise_heading
from bathyplan.planners.settings import BOConfig
from bathyplan.planners.tree import Expansion, Node, TreeSearch
from bathyplan.planners.value import (
    PathValues,
    SwathModel,
    ValueSettings,
    mean_sigma_around,
    path_values,
    swath_points,
)
from bathyplan.world.area import SurveyArea
from bathyplan.world.vehicle import DubinsPath, Pose, wrap_angle

_OUTSIDE_PENALTY = 1e3
_SIGMA_GRID = 5.0  # m: spacing of the grid searched for the area-wide sigma maximum


def _bearing(a: Pose, x: float, y: float) -> float:
    return math.atan2(y - a.y, x - a.x)


class _BOPlanner:
    """What the myopic and non-myopic planners share."""

    name = "bo"
    needs_map = True
    use_tree = False

    def __init__(self, area: SurveyArea, swath: SwathModel, turning_radius: float,
                 config: BOConfig | None = None, seed: int = 0) -> None:
        self.area = area
        self.swath = swath
        self.turning_radius = turning_radius
        self.config = config or BOConfig()
        c = self.config
        self._rng = np.random.default_rng(seed)
        self.exclusion_radius = c.exclusion_turning_radii * turning_radius
        self.value_settings = ValueSettings(c.objective, c.beta, c.value_step, c.value_across,
                                            c.value_cell, c.fantasy_step, c.fantasy_across)
        x0, y0, x1, y1 = area.bounds
        m = c.border_margin
        self._region = (x0 + m, y0 + m, x1 - m, y1 - m) if x1 - x0 > 2 * m and y1 - y0 > 2 * m \
            else (x0, y0, x1, y1)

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

    def _values(self, posterior: SparsePosterior, paths: list[DubinsPath]) -> PathValues:
        return path_values(posterior, paths, self.swath, self.value_settings, allowed=self.area,
                           margin=self.config.path_margin)

    def _score(self, values: PathValues) -> np.ndarray:
        """Layer-2 objective: value per metre, minus a penalty for leaving the area."""
        return values.per_metre - _OUTSIDE_PENALTY * values.outside

    def _seed(self) -> int:
        return int(self._rng.integers(0, 2**31 - 1))

    def _sigma_maximum(self, posterior: SparsePosterior, pose: Pose) -> np.ndarray | None:
        """The nearest point of (near-)maximal sigma in the region, outside the excluded disc."""
        rx0, ry0, rx1, ry1 = self._region
        xs = np.arange(rx0, rx1 + 1e-9, _SIGMA_GRID)
        ys = np.arange(ry0, ry1 + 1e-9, _SIGMA_GRID)
        xx, yy = (a.ravel() for a in np.meshgrid(xs, ys))
        distance = np.hypot(xx - pose.x, yy - pose.y)
        keep = distance >= self.exclusion_radius
        if not keep.any():
            return None
        _, sigma = posterior.predict_relative(xx[keep], yy[keep])
        best = sigma >= sigma.max() - 0.02
        k = int(np.argmin(np.where(best, distance[keep], np.inf)))
        return np.array([xx[keep][k], yy[keep][k]])

    # --- layer 2 ------------------------------------------------------------------------
    def _heading(self, posterior: SparsePosterior, start: Pose, x: float, y: float,
                 first: float | None) -> tuple[float, dict[str, Any]]:
        def objective(thetas: np.ndarray) -> np.ndarray:
            paths = [self._edge(start, x, y, float(t)) for t in thetas]
            return self._score(self._values(posterior, paths))

        c = self.config
        offset = _bearing(start, x, y) if first is None else first
        result = optimise_heading(objective, c.heading_initial, c.heading_iterations,
                                  c.heading_beta, offset=offset)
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
        posterior = context.map
        if posterior is None:
            return self._initial_plan(context)
        t_start = time.perf_counter()
        deadline = context.deadline
        start = context.start
        timing: dict[str, float] = {}
        layers: dict[str, str] = {}
        record: dict[str, Any] = {"planner": self.name}
        c = self.config

        t0 = time.perf_counter()
        myopic_xy: np.ndarray | None = None
        try:
            myopic, _ = optimise_ucb(posterior, self.horizon_bounds(start, root=True), c.beta, 1,
                                     self._seed(), c.num_restarts, c.raw_samples, c.maxiter,
                                     exclude=self._exclusion(start))
            if len(myopic) == 0:
                raise PlanningFailure("the UCB optimum lies inside the excluded disc")
            myopic_xy = myopic[0]
            layers["myopic"] = "ok"
        except NUMERICAL_FAILURES as exc:
            layers["myopic"] = "failed"
            record["myopic_error"] = describe(exc)
        timing["myopic_s"] = time.perf_counter() - t0

        viewpoint, outcome, nodes, tree_heading = None, None, 1, None
        if self.use_tree:
            if time.perf_counter() < deadline:
                try:
                    tree = TreeSearch(self._expand, self._condition, c.max_depth,
                                      c.exploration, c.gamma)
                    result = tree.search(start, posterior, deadline)
                    timing["optimise_q_s"] = result.optimise_s
                    timing["condition_q_s"] = result.condition_s
                    nodes = result.nodes
                    if result.best is None:
                        raise PlanningFailure("the root could not be expanded in time")
                    viewpoint = np.array([result.best.pose.x, result.best.pose.y])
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
        if viewpoint is None:
            viewpoint = self._random_viewpoint(start)
            outcome = "random fallback"

        x, y = (float(v) for v in viewpoint)
        t0 = time.perf_counter()
        heading = None
        if time.perf_counter() < deadline:
            try:
                heading, info = self._heading(posterior, start, x, y, tree_heading)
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
        record.update({
            "outcome": outcome, "viewpoint": [round(x, 3), round(y, 3)],
            "heading": round(path.end.yaw, 5), "heading_optimised": layers.get("heading") == "ok",
            "tree_nodes": nodes, "layers": layers,
            "length_ratio": round(path.length / max(straight, 1e-9), 4),
            "timing": {k: round(v, 4) for k, v in timing.items()},
        })
        return Plan(path, record)

    # --- tree callbacks -----------------------------------------------------------------
    def _expand(self, node: Node) -> Expansion:
        posterior = node.posterior
        assert posterior is not None
        c = self.config
        root = node.depth == 0
        candidates, _ = optimise_ucb(posterior, self.horizon_bounds(node.pose, root), c.beta, c.q,
                                     self._seed(), c.num_restarts, c.raw_samples, c.maxiter,
                                     c.mc_samples, exclude=self._exclusion(node.pose))
        if root and c.root_whole_area:
            frontier = self._sigma_maximum(posterior, node.pose)
            if frontier is not None:
                candidates = np.vstack([candidates, frontier[None]])
        if len(candidates) == 0:
            return Expansion([], np.zeros(0), np.zeros(0))
        poses, values = self._best_edges(posterior, node.pose, candidates)
        # Value per metre over the swath width: the mean objective swept, comparable with the
        # rollout (the expected objective around the child).
        rewards = values.per_metre / self._nominal_width(posterior, candidates) \
            - _OUTSIDE_PENALTY * values.outside
        if c.objective == "ucb":
            rollouts = math.sqrt(c.beta) * mean_sigma_around(
                posterior, candidates, c.rollout_radius, c.rollout_samples, self._rng)
        else:
            rollouts = mean_sigma_around(posterior, candidates, c.rollout_radius,
                                         c.rollout_samples, self._rng, power=2)
        return Expansion(poses, rewards, rollouts)

    def _best_edges(self, posterior: SparsePosterior, start: Pose, candidates: np.ndarray
                    ) -> tuple[list[Pose], PathValues]:
        """Each candidate's edge at the best of ``edge_headings`` arrival headings."""
        k = self.config.edge_headings
        paths = []
        for cx, cy in candidates:
            bearing = _bearing(start, float(cx), float(cy))
            for theta in wrap_angle(bearing + 2 * math.pi * np.arange(k) / k):
                paths.append(self._edge(start, float(cx), float(cy), float(theta)))
        values = self._values(posterior, paths)
        score = self._score(values).reshape(len(candidates), k)
        best = np.argmax(score, axis=1) + k * np.arange(len(candidates))
        chosen = PathValues(values.value[best], values.length[best], values.outside[best],
                            values.swept[best])
        return [paths[i].end for i in best], chosen

    def _nominal_width(self, posterior: SparsePosterior, points: np.ndarray) -> float:
        half = self.swath.half_width(posterior, points[:, 0], points[:, 1])
        return float(2 * np.mean(half))

    def _condition(self, parent: Node, child: Node) -> SparsePosterior:
        posterior = parent.posterior
        assert posterior is not None
        path = DubinsPath([parent.pose, child.pose], self.turning_radius)
        points = swath_points(posterior, path, self.swath, self.config.fantasy_step,
                              self.config.fantasy_across)
        mean, _ = posterior.predict_standardised(points[:, 0], points[:, 1])
        return posterior.condition(points[:, 0], points[:, 1], mean)


class MyopicPlanner(_BOPlanner):
    """Single-candidate analytic UCB over the search region, then the heading (no tree)."""

    name = "myopic"
    use_tree = False


class NonMyopicPlanner(_BOPlanner):
    """The paper's two-layer planner: qUCB tree search, then the heading."""

    name = "nonmyopic"
    use_tree = True
