"""The perimeter opening: one round of the area, inset by half a swath, flown first
(docs/design.md, "The perimeter opening").

An informative planner values a path by the new seabed its swath sweeps inside the area, so a
line along the edge is worth half an inner one and waits until the end. But the strip along the
edge is where the map is worst: there it extrapolates from beams on one side only, towards
seabed it has no data beyond. Half way through campaign-v19's sh2007-10ha runs, the 10 m strip
along the edge (12.6 % of the area) held 34-51 % of the map's squared error, and its unswept
cells 20 m or more from the beams were 3 x as wrong as the interior's. The hydrographer's
answer is the perimeter line: fly round the area once, with the outer edge of the swath on the
boundary, and the edge strip becomes seabed the map interpolates between the perimeter and the
inner lines. The inset is half the swath at the chart's shallowest depth (the depth the lawn-mower's
spacing is set by), so the swath's outer edge reaches the boundary everywhere.

Written by hand: the round is the area's polygon shrunk by the inset (shapely), with each corner
cut by the turn's tangent length, so the Dubins legs between the sides are single arcs.
"""

from __future__ import annotations

import math

import numpy as np

from bathyplan.planners.lawnmower import line_spacing
from bathyplan.world.area import SurveyArea
from bathyplan.world.bathymetry import Bathymetry
from bathyplan.world.sonar import SwathGeometry
from bathyplan.world.vehicle import DubinsPath, Pose


def opening_inset(bathymetry: Bathymetry, area: SurveyArea, swath: SwathGeometry) -> float:
    """The round's inset from the boundary, m: half the swath at the chart's shallowest depth
    in the area, so the swath's outer edge reaches the boundary everywhere.

    Raises:
        ConfigError: the seabed reaches the vehicle's depth.
    """
    return 0.5 * line_spacing(bathymetry, area, swath, 0.0)


def perimeter_round(area: SurveyArea, inset: float, turning_radius: float,
                    start: Pose) -> list[Pose] | None:
    """The waypoints of one round of ``area`` inset by ``inset`` m, from the corner nearest
    ``start``, in the direction whose first side is nearest ``start``'s heading.

    Each side is a pair of poses on the inset polygon with the side's heading, cut back from
    each corner by the tangent length of the turn there (``turning_radius * tan(turn / 2)``,
    at most half the side), so the leg round a corner is an arc. The round ends where it began.

    Returns:
        The waypoints (2 per side, the first side's start repeated at the end), or ``None``
        where the inset polygon is empty or not one polygon (an area narrower than twice the
        inset).
    """
    ring = area.polygon.buffer(-inset, join_style="mitre")
    if ring.is_empty or ring.geom_type != "Polygon":
        return None
    ring = ring.simplify(1e-6)
    corners = np.asarray(ring.exterior.coords)[:-1]
    if len(corners) < 3:
        return None
    first = int(np.argmin(np.hypot(*(corners - [start.x, start.y]).T)))
    corners = np.roll(corners, -first, axis=0)
    backwards = np.concatenate([corners[:1], corners[:0:-1]])
    forward_yaw = _bearing(corners[0], corners[1])
    backward_yaw = _bearing(backwards[0], backwards[1])
    if abs(_wrap(backward_yaw - start.yaw)) < abs(_wrap(forward_yaw - start.yaw)):
        corners = backwards
    k = len(corners)
    sides = [(corners[i], corners[(i + 1) % k]) for i in range(k)]
    yaws = [_bearing(a, b) for a, b in sides]
    lengths = [float(np.hypot(*(b - a))) for a, b in sides]
    # The tangent length at the corner where side i begins (the turn from side i - 1).
    cut = [min(turning_radius * math.tan(abs(_wrap(yaws[i] - yaws[i - 1])) / 2),
               0.5 * lengths[i], 0.5 * lengths[i - 1]) for i in range(k)]
    waypoints = []
    for i, ((a, b), yaw) in enumerate(zip(sides, yaws, strict=True)):
        direction = np.array([math.cos(yaw), math.sin(yaw)])
        begin, end = a + cut[i] * direction, b - cut[(i + 1) % k] * direction
        waypoints += [Pose(float(begin[0]), float(begin[1]), yaw),
                      Pose(float(end[0]), float(end[1]), yaw)]
    return [*waypoints, waypoints[0]]


def opening_path(area: SurveyArea, inset: float, turning_radius: float, start: Pose,
                 budget: float) -> DubinsPath | None:
    """The path from ``start`` round the area (:func:`perimeter_round`), or ``None`` where
    there is no round or it is longer than half of ``budget`` m (the opening must leave the
    planner most of the survey)."""
    round_ = perimeter_round(area, inset, turning_radius, start)
    if round_ is None:
        return None
    path = DubinsPath([start, *round_], turning_radius)
    return path if path.length <= 0.5 * budget else None


def _bearing(a: np.ndarray, b: np.ndarray) -> float:
    return math.atan2(float(b[1] - a[1]), float(b[0] - a[0]))


def _wrap(angle: float) -> float:
    return (angle + math.pi) % (2 * math.pi) - math.pi
