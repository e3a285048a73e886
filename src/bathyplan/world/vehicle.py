"""The vehicle's motion: poses and Dubins paths (through OMPL's ``DubinsStateSpace``).

An AUV at constant speed and depth with a minimum turning radius moves along Dubins paths: the
shortest curves of bounded curvature between two poses. OMPL computes them exactly; this module
wraps its state space so that paths are built from waypoints and sampled at arc lengths in bulk.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from ompl import base as ob

from bathyplan.validation import require_non_negative, require_positive


@dataclass(frozen=True)
class VehicleConfig:
    """AUV kinematics (the paper's Lolo).

    Attributes:
        speed: constant surge speed in m/s.
        depth: constant depth below the surface in m.
        turning_radius: minimum turning radius of the Dubins paths in m.
    """

    speed: float = 0.8
    depth: float = 1.0
    turning_radius: float = 10.0

    def __post_init__(self) -> None:
        require_positive(self, "speed", "turning_radius")
        require_non_negative(self, "depth")


@dataclass(frozen=True)
class Pose:
    """A planar pose in the local frame: position in m, yaw in rad (0 = east, counter-clockwise)."""

    x: float
    y: float
    yaw: float

    def as_array(self) -> np.ndarray:
        """(3,) array [x, y, yaw]."""
        return np.array([self.x, self.y, self.yaw], dtype=np.float64)


def wrap_angle(angle: np.ndarray | float) -> np.ndarray | float:
    """Wrap angles to [-pi, pi)."""
    return (np.asarray(angle) + math.pi) % (2 * math.pi) - math.pi


class DubinsSpace:
    """OMPL's Dubins state space for one turning radius, with reusable state buffers."""

    def __init__(self, turning_radius: float) -> None:
        if not (math.isfinite(turning_radius) and turning_radius > 0):
            raise ValueError(f"turning radius must be positive, got {turning_radius!r}")
        self.turning_radius = float(turning_radius)
        self._space = ob.DubinsStateSpace(self.turning_radius)
        self._a, self._b, self._out = (self._space.allocState() for _ in range(3))

    def _set(self, state: ob.SE2StateType, pose: Pose) -> None:
        state.setXY(pose.x, pose.y)
        state.setYaw(pose.yaw)

    def distance(self, start: Pose, goal: Pose) -> float:
        """Length in m of the shortest Dubins path from ``start`` to ``goal``."""
        self._set(self._a, start)
        self._set(self._b, goal)
        return float(self._space.distance(self._a, self._b))

    def interpolate(self, start: Pose, goal: Pose, fractions: np.ndarray) -> np.ndarray:
        """Poses at the given fractions (0..1) of the Dubins path's length.

        Returns:
            (n, 3) array [x, y, yaw].
        """
        self._set(self._a, start)
        self._set(self._b, goal)
        out = np.empty((len(fractions), 3))
        space, a, b, state = self._space, self._a, self._b, self._out
        for k, t in enumerate(fractions):
            space.interpolate(a, b, float(t), state)
            out[k] = (state.getX(), state.getY(), state.getYaw())
        return out


class DubinsPath:
    """A path through waypoints, joined by the shortest Dubins path between consecutive ones.

    Args:
        waypoints: at least two poses; the path passes through each with its heading.
        turning_radius: minimum turning radius in m.
    """

    def __init__(self, waypoints: Sequence[Pose], turning_radius: float) -> None:
        if len(waypoints) < 2:
            raise ValueError("a path needs at least two waypoints")
        self.waypoints = tuple(waypoints)
        self.space = DubinsSpace(turning_radius)
        self.segment_lengths = np.array(
            [self.space.distance(a, b) for a, b in zip(self.waypoints[:-1], self.waypoints[1:],
                                                       strict=True)]
        )
        self.cumulative = np.concatenate([[0.0], np.cumsum(self.segment_lengths)])

    @property
    def turning_radius(self) -> float:
        """Minimum turning radius in m."""
        return self.space.turning_radius

    @property
    def length(self) -> float:
        """Total length in m."""
        return float(self.cumulative[-1])

    @property
    def start(self) -> Pose:
        """First waypoint."""
        return self.waypoints[0]

    @property
    def end(self) -> Pose:
        """Last waypoint: where the next path must begin."""
        return self.waypoints[-1]

    def sample(self, s: np.ndarray) -> np.ndarray:
        """Poses at arc lengths ``s`` (m, clipped to [0, length]).

        Args:
            s: (n,) arc lengths.

        Returns:
            (n, 3) array [x, y, yaw].
        """
        s = np.clip(np.asarray(s, dtype=np.float64), 0.0, self.length)
        segment = np.clip(np.searchsorted(self.cumulative, s, side="right") - 1,
                          0, len(self.segment_lengths) - 1)
        out = np.empty((len(s), 3))
        for k in np.unique(segment):
            idx = np.nonzero(segment == k)[0]
            seg_len = self.segment_lengths[k]
            a, b = self.waypoints[k], self.waypoints[k + 1]
            if seg_len <= 0:
                out[idx] = a.as_array()
                continue
            fractions = (s[idx] - self.cumulative[k]) / seg_len
            out[idx] = self.space.interpolate(a, b, fractions)
        return out

    def sample_every(self, step: float) -> np.ndarray:
        """Poses every ``step`` metres from the start, the end included. (n, 3)."""
        n = max(2, math.ceil(self.length / step) + 1)
        return self.sample(np.linspace(0.0, self.length, n))
