"""The industry baseline: a lawn-mower pattern with full coverage.

Lines run along the area's long side. Their spacing is ``(1 - overlap)`` times the swath width at
the area's SHALLOWEST depth, where the swath is narrowest, so that neighbouring swaths overlap by
at least ``overlap`` everywhere. The first line lies half a spacing inside the area's edge and the
lines are spread symmetrically, so both edges are covered. Each line spans the area's full extent
along it; Dubins paths join the end of one line to the start of the next (OMPL's shortest Dubins
path handles spacings below twice the turning radius with a bulb turn) and the starting pose to the
first line.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry import LineString

from bathyplan.errors import ConfigError
from bathyplan.planners.base import Plan, PlanningContext
from bathyplan.world.area import SurveyArea
from bathyplan.world.bathymetry import Bathymetry
from bathyplan.world.sonar import SwathGeometry
from bathyplan.world.vehicle import DubinsPath, DubinsSpace, Pose, VehicleConfig


@dataclass(frozen=True)
class LawnmowerConfig:
    """Lawn-mower pattern.

    Attributes:
        overlap: minimum overlap between neighbouring swaths at the area's shallowest depth.
    """

    overlap: float = 0.1

    def __post_init__(self) -> None:
        if not (isinstance(self.overlap, int | float) and 0.0 <= self.overlap < 1.0):
            raise ConfigError(f"LawnmowerConfig.overlap must be in [0, 1), got {self.overlap!r}")


def line_spacing(
    bathymetry: Bathymetry, area: SurveyArea, swath: SwathGeometry, overlap: float,
) -> float:
    """Spacing in m between lawn-mower lines for ``overlap`` at the area's shallowest point."""
    shallowest = float(np.nanmax(bathymetry.elevation[area.cell_mask(bathymetry)]))
    altitude = swath.sonar_z - shallowest
    if altitude <= 0:
        raise ConfigError(f"the seabed at {shallowest:.1f} m reaches the vehicle's depth")
    return (1.0 - overlap) * (2.0 * float(swath.half_width(np.asarray(altitude))))


def lawnmower_lines(area: SurveyArea, spacing: float) -> list[tuple[Pose, Pose]]:
    """The pattern's survey lines as (start, end) poses, alternating direction.

    Returns:
        Lines across the area's long side, the first one at the low edge of the short axis.
    """
    x0, y0, x1, y1 = area.bounds
    along_y = area.long_axis == "y"
    lo, hi = (x0, x1) if along_y else (y0, y1)
    width = hi - lo
    n_lines = max(1, math.ceil(width / spacing))
    # As few lines as the maximum spacing allows, spread evenly: every swath overlaps its
    # neighbours by at least the minimum and both edges get the same margin.
    offsets = lo + (np.arange(n_lines) + 0.5) * (width / n_lines)
    lines = []
    for k, c in enumerate(offsets):
        # Clip each line to the polygon's extent along it (the area may be a polygon).
        probe = LineString([(c, y0 - 1), (c, y1 + 1)] if along_y else [(x0 - 1, c), (x1 + 1, c)])
        inside = area.polygon.intersection(probe)
        if inside.is_empty:
            continue
        coords = np.asarray(shapely.get_coordinates(inside))
        axis = 1 if along_y else 0
        a, b = float(coords[:, axis].min()), float(coords[:, axis].max())
        if b - a <= 0:
            continue
        forward = k % 2 == 0
        if along_y:
            yaw = math.pi / 2 if forward else -math.pi / 2
            p, q = (Pose(c, a, yaw), Pose(c, b, yaw)) if forward else (Pose(c, b, yaw), Pose(c, a, yaw))
        else:
            yaw = 0.0 if forward else math.pi
            p, q = (Pose(a, c, yaw), Pose(b, c, yaw)) if forward else (Pose(b, c, yaw), Pose(a, c, yaw))
        lines.append((p, q))
    return lines


class LawnmowerPlanner:
    """Plans one survey line at a time: the Dubins transit to the line, then the line itself.

    Args:
        bathymetry: used only for the area's shallowest depth (as a survey planner would use a
            prior chart).
        area: the survey area.
        vehicle: speed and turning radius.
        swath: the sonar's swath geometry.
        config: the overlap.
    """

    name = "lawnmower"
    needs_map = False

    def __init__(
        self,
        bathymetry: Bathymetry,
        area: SurveyArea,
        vehicle: VehicleConfig,
        swath: SwathGeometry,
        config: LawnmowerConfig | None = None,
    ) -> None:
        self.config = config or LawnmowerConfig()
        self.spacing = line_spacing(bathymetry, area, swath, self.config.overlap)
        self.lines = lawnmower_lines(area, self.spacing)
        centres = [(p.x if area.long_axis == "y" else p.y) for p, _ in self.lines]
        self.line_offset_step = float(np.diff(centres).mean()) if len(centres) > 1 else 0.0
        self.turning_radius = vehicle.turning_radius
        self._next_line = 0

    def nominal_length(self, start: Pose) -> float:
        """The pattern's whole length from ``start``, m (the :class:`Planner` interface)."""
        return self.pattern_length(start)

    def pattern_length(self, start: Pose) -> float:
        """Total length in m of the whole pattern flown from ``start``."""
        space = DubinsSpace(self.turning_radius)
        total, pose = 0.0, start
        for k, (entry, exit_) in enumerate(self.lines):
            if k == 0:
                entry = self._first_entry(start, entry, exit_)
            total += space.distance(pose, entry) + space.distance(entry, exit_)
            pose = exit_
        return total

    def _first_entry(self, start: Pose, entry: Pose, exit_: Pose) -> Pose:
        """Where to join the first line from the starting pose.

        Joining it at its very start from a nearby pose would need a full loop; joining it a few
        turning radii further along with an S-curve is shorter, and the swath of the S-curve
        covers the part of the line it skips. Chooses the join point that minimises the transit's
        extra length over the skipped part.
        """
        space = DubinsSpace(self.turning_radius)
        line_length = space.distance(entry, exit_)
        direction = np.array([math.cos(entry.yaw), math.sin(entry.yaw)])
        skips = np.arange(0.0, min(4 * self.turning_radius, 0.5 * line_length), 1.0)
        candidates = [Pose(entry.x + d * direction[0], entry.y + d * direction[1], entry.yaw)
                      for d in skips]
        costs = np.array([space.distance(start, c) for c in candidates]) - skips
        # The extra length keeps shrinking slowly with the skip; take the first join point
        # within 0.1 m of the best rather than skipping more of the line for millimetres.
        return candidates[int(np.argmax(costs <= costs.min() + 0.1))]

    def plan(self, context: PlanningContext) -> Plan | None:
        """The transit to the next line and the line, or ``None`` after the last line."""
        if self._next_line >= len(self.lines):
            return None
        k = self._next_line
        self._next_line += 1
        entry, exit_ = self.lines[k]
        if k == 0:
            entry = self._first_entry(context.start, entry, exit_)
        path = DubinsPath([context.start, entry, exit_], self.turning_radius)
        record = {
            "planner": self.name,
            "line": k,
            "lines": len(self.lines),
            "max_spacing_m": round(self.spacing, 3),
            "spacing_m": round(self.line_offset_step, 3),
            "transit_m": round(float(path.segment_lengths[0]), 3),
            "line_m": round(float(path.segment_lengths[1]), 3),
        }
        return Plan(path, record)
