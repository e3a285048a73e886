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

Written by hand: the tour is a handful of points, for which a nearest-neighbour order is as good
as a solver's and costs microseconds; no maintained library plans Dubins tours over gaps.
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
        arrivals = []
        for k in left:
            x, y = float(points[k, 0]), float(points[k, 1])
            arrivals.append(Pose(x, y, math.atan2(y - pose.y, x - pose.x)))
        distances = np.array([space.distance(pose, arrival) for arrival in arrivals])
        if worth is None:
            best = int(np.argmin(distances))
        else:
            best = int(np.argmax(worth[left] / np.maximum(distances, 1e-9)))
        length += float(distances[best])
        pose = arrivals[best]
        order.append(left.pop(best))
    return np.array(order, dtype=np.int64), length
