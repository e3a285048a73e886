"""The endgame: the gaps still left, flown as one tour once the remaining budget comes into
view (docs/design.md, "The endgame").

A planner that ranks places by value per metre puts off what is worth little per metre of the
path that reaches it: a far corner, the area's edge strip, a hole between crossing lines. Each
plan such a gap loses to a richer place nearer by, until the budget no longer reaches it, and
then it holds the survey's largest errors (on the procedural seabeds, the non-myopic planner's
whole final-RMSE deficit against the lawn-mower lies in the 10 m strip along the area's edge).
The tree cannot see this: its horizon is a few edges and its values assume the survey goes on.

So the planner keeps, beside its tree, the tour it would need to close every gap: the gaps are
the connected groups of unswept cells at least ``min_distance`` from every beam (nearer
holes are the map's interpolation, which campaign after campaign shows as good as the
lawn-mower's), each visited at its deepest cell (the one farthest from the beams), in
nearest-neighbour order by Dubins distance (or, with ``endgame_order = "worth"``, each next
the gap of most area per metre of the leg to it). Once that tour, times a safety margin, is as long
as the remaining budget, the planner flies the tour instead of the tree.

With ``endgame_route = "shortest"`` the gap flown to next is the first of a shorter route
(:func:`budget_route`): the gaps the ordered tour reaches within the budget, flown in the
shortest order a local search finds (2-opt and moves of one gap, by Dubins length), and then
any other gap that still fits. The order by worth decides which gaps the budget is spent on;
the route decides the order they are flown in, so no leg crosses swept seabed that a shorter
route would not (the long transits that the issue's 200 m windows count).

Written by hand: the tour is a handful of points, for which a nearest-neighbour order and a
local search are as good as a solver's and cost milliseconds; the legs' lengths depend on the
order (each arrival heading is the bearing from the gap before), which the TSP solvers in
maintained Python libraries do not model, and no maintained library plans Dubins tours over
gaps.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.ndimage import distance_transform_edt, find_objects, label

from bathyplan.planners.swept import SweptCells
from bathyplan.world.vehicle import DubinsSpace, Pose


@dataclass(frozen=True)
class Gap:
    """A group of unswept seabed far from every beam.

    Attributes:
        x, y: its deepest cell's centre (the one farthest from every beam), local metres.
        area: the group's area, m².
        depth: the deepest cell's distance to the nearest beam, m.
    """

    x: float
    y: float
    area: float
    depth: float


def find_gaps(swept: SweptCells, min_distance: float) -> list[Gap]:
    """The gaps of a coverage belief: 8-connected groups of the cells inside the area whose
    centre lies ``min_distance`` m or more from the centre of every cell a beam reached.
    Largest first. Before any beam there are none (the whole area is one unknown, not a gap).
    """
    inside = np.ones_like(swept.mask) if swept.outside is None else ~swept.outside
    beams = swept.mask & inside
    if not beams.any():
        return []
    distance = distance_transform_edt(~beams, sampling=swept.cell)
    groups, count = label(inside & ~swept.mask & (distance >= min_distance),
                          structure=np.ones((3, 3), dtype=bool))
    if count == 0:
        return []
    gaps = []
    for index, window in enumerate(find_objects(groups), start=1):
        member = groups[window] == index
        # The first deepest cell in row-major order (ties are common on a grid).
        depth = np.where(member, distance[window], -1.0)
        row, col = np.unravel_index(int(np.argmax(depth)), depth.shape)
        row, col = row + window[0].start, col + window[1].start
        gaps.append(Gap(float((col + swept.i0 + 0.5) * swept.cell),
                        float((row + swept.j0 + 0.5) * swept.cell),
                        float(np.count_nonzero(member) * swept.cell**2),
                        float(distance[row, col])))
    return sorted(gaps, key=lambda gap: -gap.area)


ROUTE_EVALUATIONS = 4000
"""Routes the local search of :func:`shorten_route` may measure: a bound on its time (each
costs one Dubins distance per gap) that keeps a plan's outcome independent of the clock."""


def _arrival(pose: Pose, point: np.ndarray) -> Pose:
    """``point`` reached on the bearing from ``pose``."""
    x, y = float(point[0]), float(point[1])
    return Pose(x, y, math.atan2(y - pose.y, x - pose.x))


def route_length(start: Pose, points: np.ndarray, order: list[int] | np.ndarray,
                 space: DubinsSpace) -> float:
    """Length (m) of the route from ``start`` through ``points`` (k, 2) in ``order``, arriving
    at each on the bearing from the one before, as :func:`greedy_tour` counts it."""
    length, pose = 0.0, start
    for k in order:
        arrival = _arrival(pose, points[k])
        length += space.distance(pose, arrival)
        pose = arrival
    return length


def greedy_tour(start: Pose, points: np.ndarray, turning_radius: float,
                worth: np.ndarray | None = None) -> tuple[np.ndarray, float]:
    """A tour from ``start`` through every point (k, 2), arriving at each on the bearing from
    the previous one: (order (k,), length, m). Each next point is the nearest by Dubins
    distance, or, given each point's ``worth`` (k,), the one of most worth per metre of the
    leg to it (so a large far gap is not left to the end behind small near ones)."""
    space = DubinsSpace(turning_radius)
    left = list(range(len(points)))
    order, length, pose = [], 0.0, start
    while left:
        arrivals = [_arrival(pose, points[k]) for k in left]
        distances = np.array([space.distance(pose, arrival) for arrival in arrivals])
        if worth is None:
            best = int(np.argmin(distances))
        else:
            best = int(np.argmax(worth[left] / np.maximum(distances, 1e-9)))
        length += float(distances[best])
        pose = arrivals[best]
        order.append(left.pop(best))
    return np.array(order, dtype=np.int64), length


def _neighbours(order: list[int]) -> list[list[int]]:
    """The routes one move from ``order``: every segment reversed (2-opt on an open route),
    then every point moved to every other place."""
    n = len(order)
    moves = [order[:i] + order[i:j + 1][::-1] + order[j + 1:]
             for i in range(n - 1) for j in range(i + 1, n)]
    for i in range(n):
        rest = order[:i] + order[i + 1:]
        moves.extend([*rest[:j], order[i], *rest[j:]] for j in range(n) if j != i)
    return moves


def shorten_route(start: Pose, points: np.ndarray, order: list[int] | np.ndarray,
                  turning_radius: float, evaluations: int = ROUTE_EVALUATIONS
                  ) -> tuple[list[int], float, int]:
    """A route through the same points no longer than ``order``'s: local search by 2-opt
    (segment reversals) and moves of one point, taking the first shorter neighbour, until
    none is shorter or ``evaluations`` routes have been measured.

    Returns:
        (the route's order, its length in m, the routes measured).
    """
    space = DubinsSpace(turning_radius)
    best = [int(k) for k in order]
    best_length = route_length(start, points, best, space)
    measured, improved = 0, True
    while improved and measured < evaluations:
        improved = False
        for candidate in _neighbours(best):
            if measured >= evaluations:
                break
            measured += 1
            length = route_length(start, points, candidate, space)
            if length < best_length - 1e-6:
                best, best_length, improved = candidate, length, True
                break
    return best, best_length, measured


def _reached(start: Pose, points: np.ndarray, order: list[int], space: DubinsSpace,
             budget: float) -> int:
    """How many points of ``order`` its route reaches within ``budget`` m (at least one):
    the legs summed in order, as :func:`route_length` sums them."""
    length, pose = 0.0, start
    for count, k in enumerate(order):
        arrival = _arrival(pose, points[k])
        length += space.distance(pose, arrival)
        if length > budget:
            return max(count, 1)
        pose = arrival
    return len(order)


def budget_route(start: Pose, points: np.ndarray, turning_radius: float, ordered: np.ndarray,
                 worth: np.ndarray, budget: float) -> tuple[list[int], float, int]:
    """The route the endgame flies: the points of the tour ``ordered`` (k,) that it reaches
    within ``budget`` m (at least its first), in the shortest order :func:`shorten_route`
    finds, then, while the route fits the budget, the other point of most ``worth`` (k,) per
    metre it adds, each put where it adds least and the route shortened again.

    Returns:
        (the route's order, its length in m, the routes measured).
    """
    space = DubinsSpace(turning_radius)
    priority = [int(k) for k in ordered]
    taken = _reached(start, points, priority, space, budget)
    route, length, measured = shorten_route(start, points, priority[:taken], turning_radius)
    left = priority[taken:]
    while left and measured < ROUTE_EVALUATIONS:
        best: tuple[float, list[int], int] | None = None
        for k in left:
            for place in range(len(route) + 1):
                candidate = [*route[:place], k, *route[place:]]
                measured += 1
                added = route_length(start, points, candidate, space)
                if added <= budget:
                    rate = float(worth[k]) / max(added - length, 1e-9)
                    if best is None or rate > best[0]:
                        best = (rate, candidate, k)
        if best is None:
            break
        _, grown, k = best
        left.remove(k)
        route, length, more = shorten_route(start, points, grown, turning_radius,
                                            max(ROUTE_EVALUATIONS - measured, 0))
        measured += more
    return route, length, measured
