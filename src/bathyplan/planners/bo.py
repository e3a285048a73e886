"""The Bayesian-optimisation planners: myopic (UCB, no tree) and non-myopic (two layers).

Both plan from ``context.start``, the exact pose where the next segment begins, on the frozen map
``context.map``, and return one Dubins segment to the chosen viewpoint with the BO-chosen arrival
heading (layer 2).

Fail-safes (the paper's §III-D), in order, when the full tree cannot be had:
``partial tree`` (the anytime tree's best root child at the deadline), ``myopic fallback`` (the
myopic UCB optimum, computed first, if it converged), ``random fallback`` (a uniform viewpoint in
the horizon region). When no time is left for layer 2, the heading points from the start to the
viewpoint. Before the map holds any beam, the first segment runs straight ahead (``initial``).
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
from bathyplan.planners.heading import optimise_heading
from bathyplan.planners.settings import BOConfig
from bathyplan.planners.tree import Expansion, Node, TreeSearch
from bathyplan.planners.value import SwathModel, mean_sigma_around, path_values, swath_points
from bathyplan.world.area import SurveyArea
from bathyplan.world.vehicle import DubinsPath, Pose


def _bearing(a: Pose, x: float, y: float) -> float:
    return math.atan2(y - a.y, x - a.x)


class _BOPlanner:
    """What the myopic and non-myopic planners share."""

    name = "bo"
    use_tree = False

    def __init__(self, area: SurveyArea, swath: SwathModel, turning_radius: float,
                 config: BOConfig | None = None, seed: int = 0) -> None:
        self.area = area
        self.swath = swath
        self.turning_radius = turning_radius
        self.config = config or BOConfig()
        self._rng = np.random.default_rng(seed)
        x0, y0, x1, y1 = area.bounds
        m = self.config.border_margin
        self._region = (x0 + m, y0 + m, x1 - m, y1 - m) if x1 - x0 > 2 * m and y1 - y0 > 2 * m \
            else (x0, y0, x1, y1)

    # --- regions and values -------------------------------------------------------------
    def horizon_bounds(self, pose: Pose) -> np.ndarray:
        """[[x_min, y_min], [x_max, y_max]]: the search box around ``pose`` inside the region."""
        h = self.config.horizon_radius
        rx0, ry0, rx1, ry1 = self._region
        lo = [max(rx0, pose.x - h), max(ry0, pose.y - h)]
        hi = [min(rx1, pose.x + h), min(ry1, pose.y + h)]
        if lo[0] >= hi[0] or lo[1] >= hi[1]:
            lo, hi = [rx0, ry0], [rx1, ry1]
        return np.array([lo, hi])

    def reachable(self, start: Pose, xy: np.ndarray) -> np.ndarray:
        """``xy`` moved, if needed, to at least ``min_viewpoint_distance`` from ``start``.

        An optimum on the vehicle's own position (UCB often peaks at a box corner the vehicle
        has just reached) would give an empty path and an endless replanning loop; such a point
        is pushed along its bearing (or, on top of the start, towards the region's centre).
        """
        d_min = self.config.min_viewpoint_distance
        offset = np.asarray(xy, dtype=float) - [start.x, start.y]
        distance = float(np.hypot(*offset))
        if distance >= d_min:
            return np.asarray(xy, dtype=float)
        rx0, ry0, rx1, ry1 = self._region
        if distance < 1e-6:
            offset = np.array([(rx0 + rx1) / 2 - start.x, (ry0 + ry1) / 2 - start.y])
            distance = float(np.hypot(*offset)) or 1.0
        moved = np.array([start.x, start.y]) + offset / distance * d_min
        return np.clip(moved, [rx0, ry0], [rx1, ry1])

    def _edge(self, start: Pose, x: float, y: float, heading: float | None = None) -> DubinsPath:
        yaw = _bearing(start, x, y) if heading is None else heading
        return DubinsPath([start, Pose(float(x), float(y), float(yaw))], self.turning_radius)

    def _values(self, posterior: SparsePosterior, paths: list[DubinsPath]):
        c = self.config
        return path_values(posterior, paths, self.swath, c.beta, self._rng, c.value_step,
                           c.value_across, allowed=self.area, margin=c.path_margin)

    def _seed(self) -> int:
        return int(self._rng.integers(0, 2**31 - 1))

    # --- layer 2 ------------------------------------------------------------------------
    def _heading(self, posterior: SparsePosterior, start: Pose, x: float, y: float
                 ) -> tuple[float, dict[str, Any]]:
        def objective(thetas: np.ndarray) -> np.ndarray:
            paths = [self._edge(start, x, y, float(t)) for t in thetas]
            values = self._values(posterior, paths)
            return values.per_metre - 1e3 * values.outside

        c = self.config
        result = optimise_heading(objective, c.heading_initial, c.heading_iterations,
                                  c.heading_beta, offset=_bearing(start, x, y))
        return result.heading, {"heading_value": round(result.value, 6),
                                "heading_evaluations": len(result.evaluations)}

    # --- the plan -----------------------------------------------------------------------
    def _random_viewpoint(self, start: Pose) -> np.ndarray:
        lo, hi = self.horizon_bounds(start)
        return self._rng.uniform(lo, hi)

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
                           "timing": {"total_s": 0.0}})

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
        record: dict[str, Any] = {"planner": self.name}

        t0 = time.perf_counter()
        try:
            myopic, _ = optimise_ucb(posterior, self.horizon_bounds(start), self.config.beta, 1,
                                     self._seed(), self.config.num_restarts,
                                     self.config.raw_samples, self.config.maxiter)
            myopic_xy: np.ndarray | None = myopic[0]
        except Exception as exc:  # BoTorch/scipy failures: fall back, never stop the vehicle
            myopic_xy = None
            record["myopic_error"] = f"{type(exc).__name__}: {exc}"[:200]
        timing["myopic_s"] = time.perf_counter() - t0

        viewpoint, outcome, nodes = None, None, 1
        if self.use_tree and time.perf_counter() < deadline:
            try:
                tree = TreeSearch(self._expand, self._condition, self.config.max_depth,
                                  self.config.exploration, self.config.gamma)
                result = tree.search(start, posterior, deadline)
                timing["optimise_q_s"] = result.optimise_s
                timing["condition_q_s"] = result.condition_s
                nodes = result.nodes
                if result.best is not None:
                    viewpoint = np.array([result.best.pose.x, result.best.pose.y])
                    outcome = "full tree" if result.complete else "partial tree"
            except Exception as exc:
                record["tree_error"] = f"{type(exc).__name__}: {exc}"[:200]
        if viewpoint is None and myopic_xy is not None:
            viewpoint = myopic_xy
            outcome = "myopic" if not self.use_tree else "myopic fallback"
        if viewpoint is None:
            viewpoint = self._random_viewpoint(start)
            outcome = "random fallback"

        x, y = (float(v) for v in self.reachable(start, viewpoint))
        t0 = time.perf_counter()
        heading = None
        if time.perf_counter() < deadline:
            try:
                heading, info = self._heading(posterior, start, x, y)
                record.update(info)
            except Exception as exc:
                record["heading_error"] = f"{type(exc).__name__}: {exc}"[:200]
        timing["heading_s"] = time.perf_counter() - t0
        path = self._edge(start, x, y, heading)
        timing["total_s"] = time.perf_counter() - t_start
        record.update({
            "outcome": outcome, "viewpoint": [round(x, 3), round(y, 3)],
            "heading": round(path.end.yaw, 5), "heading_optimised": heading is not None,
            "tree_nodes": nodes,
            "timing": {k: round(v, 4) for k, v in timing.items()},
        })
        return Plan(path, record)

    # --- tree callbacks -----------------------------------------------------------------
    def _expand(self, node: Node) -> Expansion:
        posterior = node.posterior
        assert posterior is not None
        c = self.config
        candidates, _ = optimise_ucb(posterior, self.horizon_bounds(node.pose), c.beta, c.q,
                                     self._seed(), c.num_restarts, c.raw_samples, c.maxiter,
                                     c.mc_samples)
        candidates = np.array([self.reachable(node.pose, c) for c in candidates])
        paths = [self._edge(node.pose, float(cx), float(cy)) for cx, cy in candidates]
        values = self._values(posterior, paths)
        # Value per metre over the swath width: the mean UCB swept, comparable with the rollout.
        rewards = values.per_metre / self._nominal_width(posterior, candidates) \
            - 1e3 * values.outside
        rollouts = math.sqrt(c.beta) * mean_sigma_around(posterior, candidates, c.rollout_radius,
                                                         c.rollout_samples, self._rng)
        return Expansion([p.end for p in paths], rewards, rollouts)

    def _nominal_width(self, posterior: SparsePosterior, points: np.ndarray) -> float:
        depth, _ = posterior.predict(points[:, 0], points[:, 1])
        half = np.maximum((self.swath.sonar_z - depth) * self.swath.half_swath_factor,
                          self.swath.min_half_width)
        return float(2 * np.nanmean(half)) if np.isfinite(half).any() else 1.0

    def _condition(self, parent: Node, child: Node) -> SparsePosterior:
        posterior = parent.posterior
        assert posterior is not None
        path = DubinsPath([parent.pose, child.pose], self.turning_radius)
        points = swath_points(posterior, path, self.swath, self.config.fantasy_step,
                              self.config.fantasy_across)
        mean, _ = posterior.predict_standardised(points[:, 0], points[:, 1])
        return posterior.condition(points[:, 0], points[:, 1], mean)


class MyopicPlanner(_BOPlanner):
    """Single-candidate analytic UCB over the horizon region, then the heading (no tree)."""

    name = "myopic"
    use_tree = False


class NonMyopicPlanner(_BOPlanner):
    """The paper's two-layer planner: qUCB tree search, then the heading."""

    name = "nonmyopic"
    use_tree = True
