"""The hydrographer's adaptive line planning: each line placed from the swath actually measured.

The practice of autonomous multibeam surveys (Manda et al., "Adaptive path planning for
multibeam bathymetric surveys", UNH 2016), not the paper's: the first line runs along the area's
long side; each next line is placed so that its swath overlaps, by the configured share, the
outer edge of the seabed the beams have actually reached so far (the footprint, not a depth
assumption), with the next swath's width predicted from the depth measured at that edge. The
line bends with the edge where the vehicle can follow it (the highest line under the ideal one
whose sideways slope stays below ``MAX_LATERAL_SLOPE``, so the smoothing never opens a gap) and
the survey ends when the edge reaches the far
side of the area. Over deeper seabed the lines open up, where the lawn-mower's spacing, fixed by
the shallowest depth, overlaps far more than it says.
"""

from __future__ import annotations

import math

import numpy as np

from bathyplan.planners.base import Plan, PlanningContext
from bathyplan.planners.lawnmower import LawnmowerConfig, line_spacing
from bathyplan.world.area import SurveyArea
from bathyplan.world.bathymetry import Bathymetry
from bathyplan.world.sonar import SwathGeometry
from bathyplan.world.vehicle import DubinsPath, DubinsSpace, Pose, VehicleConfig

BIN_M = 5.0
"""Along-track bins in which the measured swath edge is taken, m."""

MAX_LATERAL_SLOPE = 0.25
"""Steepest sideways drift of a line per metre along it (about 14 degrees off the line's axis):
gentle enough for a Dubins vehicle to follow between waypoints two turning radii apart."""


class AdaptiveLinePlanner:
    """Lines along the long axis, each placed from the previous swaths' measured outer edge.

    Args:
        bathymetry: the chart, used only for the first line (its shallowest depth, as the
            lawn-mower does).
        area: the survey area.
        vehicle: speed and turning radius.
        swath: the sonar's swath geometry.
        config: the overlap (the lawn-mower's setting).
    """

    name = "adaptive"
    needs_map = False

    def __init__(self, bathymetry: Bathymetry, area: SurveyArea, vehicle: VehicleConfig,
                 swath: SwathGeometry, config: LawnmowerConfig | None = None) -> None:
        self.config = config or LawnmowerConfig()
        self.area = area
        self.turning_radius = vehicle.turning_radius
        self.swath = swath
        self.along_y = area.long_axis == "y"
        x0, y0, x1, y1 = area.bounds
        self.lo, self.hi = (x0, x1) if self.along_y else (y0, y1)
        self.start, self.end = (y0, y1) if self.along_y else (x0, x1)
        first_spacing = line_spacing(bathymetry, area, swath, self.config.overlap)
        self._first_offset = self.lo + 0.5 * first_spacing
        self._bins = np.arange(self.start, self.end + BIN_M, BIN_M)
        self._line = 0
        self._previous: np.ndarray | None = None
        self._beams_at_last_plan = 0
        self.fallbacks = 0
        self.stalled = False

    def nominal_length(self, start: Pose) -> None:
        """Unknown in advance: it depends on the seabed the lines find."""
        return None

    # --- geometry -----------------------------------------------------------------------
    def _across_along(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return (x, y) if self.along_y else (y, x)

    def _pose(self, across: float, along: float, forward: bool) -> Pose:
        if self.along_y:
            return Pose(across, along, math.pi / 2 if forward else -math.pi / 2)
        return Pose(along, across, 0.0 if forward else math.pi)

    def _measured_edge(self, context: PlanningContext) -> tuple[np.ndarray, np.ndarray] | None:
        """Per along-track bin, the farthest across-track beam so far and the seabed's
        elevation there; ``None`` without beams.

        The plan is asked for before the current line ends, so its last bins hold only the
        earlier lines' edge: there the current line's edge is carried on from the nearest bin
        it has reached (else every line would start one spacing behind at that end).
        """
        beams = context.beams
        if beams is None or len(beams) == 0:
            return None
        across, along = self._across_along(beams.field("x"), beams.field("y"))
        z = beams.field("z")
        index = np.clip(np.digitize(along, self._bins) - 1, 0, len(self._bins) - 1)
        edge = _bin_max(index, across, len(self._bins))
        recent = slice(self._beams_at_last_plan, None)
        current = _bin_max(index[recent], across[recent], len(self._bins))
        reached = np.isfinite(current)
        if reached.any():
            edge = np.maximum(edge, _carry_nearest(current, reached))
        seen = np.isfinite(edge)
        if not seen.any():
            return None
        # The elevation at the edge: of the beams within a metre of it in each bin.
        near = across >= edge[index] - 1.0
        sums = np.bincount(index[near], weights=z[near], minlength=len(edge))
        counts = np.bincount(index[near], minlength=len(edge))
        depth = np.full(len(edge), np.nan)
        depth[counts > 0] = sums[counts > 0] / counts[counts > 0]
        return _carry_nearest(edge, seen), _carry_nearest(depth, np.isfinite(depth))

    def _next_centres(self, context: PlanningContext) -> np.ndarray | None:
        """Across-track centre of the next line per along-track bin (``None``: area covered)."""
        measured = self._measured_edge(context)
        if self._line == 0 or measured is None:
            if self._line > 0:
                self.fallbacks += 1  # no beams to place a line from: the chart's spacing
            return np.full(len(self._bins), self._first_offset + self._line * 2 *
                           (self._first_offset - self.lo))
        edge, elevation = measured
        if np.all(edge >= self.hi):
            return None
        altitude = np.clip(self.swath.sonar_z - elevation, 1.0, None)
        half_width = self.swath.half_width(altitude)
        centre = edge + half_width * (1.0 - 2.0 * self.config.overlap)
        return np.minimum(_slope_limited_envelope(centre, BIN_M, MAX_LATERAL_SLOPE), self.hi)

    def plan(self, context: PlanningContext) -> Plan | None:
        """The transit to the next line and the line, or ``None`` when the area is covered."""
        centres = self._next_centres(context)
        if centres is None:
            return None
        if self._previous is not None and np.all(centres <= self._previous + 1.0):
            self.stalled = True  # the measured edge no longer moves: nothing more to gain
            return None
        self._previous = centres
        self._beams_at_last_plan = len(context.beams) if context.beams is not None else 0
        forward = self._line % 2 == 0
        step = max(2.0 * self.turning_radius, BIN_M)
        along = np.arange(self.start, self.end + 1e-9, step)
        if along[-1] < self.end:
            along = np.append(along, self.end)
        if not forward:
            along = along[::-1]
        across = np.interp(along, self._bins, centres)
        waypoints = [self._pose(float(a), float(b), forward) for a, b in zip(across, along,
                                                                             strict=True)]
        # Headings along the bent line, so the Dubins legs between waypoints stay short.
        for k in range(len(waypoints)):
            prev, nxt = waypoints[max(k - 1, 0)], waypoints[min(k + 1, len(waypoints) - 1)]
            waypoints[k] = Pose(waypoints[k].x, waypoints[k].y,
                                math.atan2(nxt.y - prev.y, nxt.x - prev.x))
        space = DubinsSpace(self.turning_radius)
        path = DubinsPath([context.start, *waypoints], self.turning_radius)
        record = {"planner": self.name, "line": self._line,
                  "offset_m": round(float(np.mean(centres)), 3),
                  "offset_range_m": round(float(np.ptp(centres)), 3),
                  "transit_m": round(space.distance(context.start, waypoints[0]), 3),
                  "fallbacks": self.fallbacks}
        self._line += 1
        return Plan(path, record)


def _bin_max(index: np.ndarray, values: np.ndarray, bins: int) -> np.ndarray:
    """(bins,) maximum of ``values`` per bin, ``-inf`` where a bin is empty."""
    out = np.full(bins, -np.inf)
    np.maximum.at(out, index, values)
    return np.where(np.isfinite(out), out, np.nan)


def _carry_nearest(values: np.ndarray, known: np.ndarray) -> np.ndarray:
    """``values`` with every unknown entry replaced by the nearest known one."""
    if not known.any():
        return values
    positions = np.flatnonzero(known)
    nearest = positions[np.abs(np.arange(len(values))[:, None] - positions[None, :]).argmin(1)]
    return values[nearest]


def _slope_limited_envelope(centre: np.ndarray, step: float, slope: float) -> np.ndarray:
    """The highest line under ``centre`` whose sideways slope is at most ``slope``: where the
    measured edge dips, the line dips with it and comes back as steeply as the vehicle can
    follow, so it never leaves a gap and a dip does not spread along the whole line."""
    offsets = np.arange(len(centre)) * step
    return np.min(centre[None, :] + slope * np.abs(offsets[:, None] - offsets[None, :]), axis=1)
