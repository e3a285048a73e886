"""The multibeam echosounder: ray casting against the ground truth, georeferencing with the
estimated pose, and the uncertain-input covariance of each beam.

Each ping fires ``n_beams`` rays spread evenly over an across-track fan from the TRUE sonar pose.
Each ray is intersected with the bilinear-interpolated ground truth: the ray is sampled at about
one cell per step between the heights of the grid's highest and lowest cells, the first sample
below the seabed brackets the hit, and regula falsi refines it (exact on planar seabeds). Range
noise is added to the slant range, and the beam is georeferenced with the ESTIMATED pose, as a
real survey would be.

The uncertain input of beam j, Omega_j (2x2, xy), is the pose covariance propagated through the
georeferencing (first order, as in Torroba et al. 2022), plus the horizontal part of the range
noise: with ``s = r sin(alpha)`` the across-track offset, ``t`` the heading's unit vector and
``m`` the starboard unit vector,

    Omega = J P J^T + s_r^2 sin^2(alpha) m m^T,   J = [I_2 | s t],

where P is the 3x3 covariance of the (x, y, heading) error.

What the rest of the package relies on in a sonar is :class:`Sonar` (pinging) and
:class:`SwathGeometry` (how wide a swath is at an altitude); the lawn-mower's line spacing, the
planners' fantasised swaths and the coverage belief all read the geometry, never a fan angle.
Another sonar plugs in through :mod:`bathyplan.registry`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np

from bathyplan.errors import ConfigError
from bathyplan.validation import require_non_negative, require_positive
from bathyplan.world.bathymetry import Bathymetry
from bathyplan.world.navigation import NavigationSample

BEAM_FIELDS = ("x", "y", "z", "omega_xx", "omega_xy", "omega_yy")


@dataclass(frozen=True)
class SonarConfig:
    """Multibeam echosounder.

    Attributes:
        n_beams: beams per ping, spread evenly over the fan.
        fan_angle_deg: full across-track opening angle in degrees.
        ping_rate: pings per second.
        range_noise_std: 1-sigma range noise in m, added to the true slant range.
        model: the sonar model by its registry name (``multibeam``: :class:`Multibeam`; a plug-in
            may read the other fields as it sees fit).
    """

    n_beams: int = 64
    fan_angle_deg: float = 90.0
    ping_rate: float = 20.0
    range_noise_std: float = 0.05
    model: str = "multibeam"

    def __post_init__(self) -> None:
        if not isinstance(self.n_beams, int) or self.n_beams < 1:
            raise ConfigError(f"SonarConfig.n_beams must be a positive integer, got {self.n_beams!r}")
        require_positive(self, "fan_angle_deg", "ping_rate")
        require_non_negative(self, "range_noise_std")
        if self.fan_angle_deg >= 180.0:
            raise ConfigError("SonarConfig.fan_angle_deg must be below 180 degrees")

    def swath(self, vehicle_depth: float) -> FanSwath:
        """The fan's swath geometry with the sonar ``vehicle_depth`` m below the surface."""
        return FanSwath(-float(vehicle_depth), math.tan(math.radians(self.fan_angle_deg) / 2.0))


@runtime_checkable
class SwathGeometry(Protocol):
    """How much seabed a sonar sees across track."""

    @property
    def sonar_z(self) -> float:
        """Elevation of the sonar, m (negative below the surface)."""
        ...

    def half_width(self, altitude: np.ndarray) -> np.ndarray:
        """Across-track half-width of the swath, m, over a flat seabed ``altitude`` m below the
        sonar (0 where the altitude is not positive; NaN stays NaN). Any shape."""
        ...


@dataclass(frozen=True)
class FanSwath:
    """The swath of a symmetric across-track fan: half-width = altitude x tan(fan / 2).

    Attributes:
        sonar_z: elevation of the sonar, m.
        half_swath_factor: half-width divided by altitude, tan(fan / 2).
    """

    sonar_z: float
    half_swath_factor: float

    def half_width(self, altitude: np.ndarray) -> np.ndarray:
        return np.maximum(altitude, 0.0) * self.half_swath_factor



@dataclass
class Beams:
    """A batch of georeferenced beams (local frame; float32 for storage).

    Attributes:
        x, y, z: (n,) beam positions from the estimated pose, m (z elevation, positive up).
        omega: (n, 3) uncertain-input covariance entries [xx, xy, yy], m^2.
        true_xy: (n, 2) where the beam really hit (for coverage), float64.
        pings: (n,) index of each beam's ping within the batch.
    """

    x: np.ndarray
    y: np.ndarray
    z: np.ndarray
    omega: np.ndarray
    true_xy: np.ndarray
    pings: np.ndarray

    def __len__(self) -> int:
        return int(self.x.shape[0])


def starboard(yaw: np.ndarray) -> np.ndarray:
    """(..., 2) unit vectors to starboard of headings ``yaw`` (yaw 0 = east, counter-clockwise)."""
    return np.stack([np.sin(yaw), -np.cos(yaw)], axis=-1)


def cast_rays(
    bathymetry: Bathymetry,
    origins: np.ndarray,
    sonar_z: float,
    across: np.ndarray,
    angles: np.ndarray,
    refine_iterations: int = 4,
) -> np.ndarray:
    """Slant ranges from sonar origins along across-track beams to the seabed.

    Args:
        bathymetry: the ground truth.
        origins: (p, 2) sonar positions (x, y), m.
        sonar_z: sonar elevation in m (negative below the surface).
        across: (p, 2) unit vectors of the beam plane's horizontal direction (starboard).
        angles: (b,) beam angles from nadir in rad, positive to starboard, |angle| < pi/2.
        refine_iterations: regula-falsi steps after bracketing.

    Returns:
        (p, b) ranges in m, NaN where the beam finds no valid seabed.
    """
    z_low, z_high = bathymetry.elevation_range
    cos_a = np.cos(angles)
    sin_a = np.sin(angles)
    r_start = np.maximum(sonar_z - z_high, 0.0) / cos_a  # (b,)
    r_stop = (sonar_z - z_low + 0.5) / cos_a
    n_steps = max(2, math.ceil(float(np.max(r_stop - r_start)) * cos_a.min()
                               / bathymetry.cell_size) + 1)
    steps = np.linspace(0.0, 1.0, n_steps)
    ranges = r_start[:, None] + (r_stop - r_start)[:, None] * steps  # (b, s)

    def gap(r: np.ndarray) -> np.ndarray:
        """Height of the ray above the seabed at range r; r is (p, b, ...)."""
        extra = (None,) * (r.ndim - 2)
        off = r * sin_a[(None, slice(None), *extra)]
        x = origins[(slice(None), None, 0, *extra)] + off * across[(slice(None), None, 0, *extra)]
        y = origins[(slice(None), None, 1, *extra)] + off * across[(slice(None), None, 1, *extra)]
        return sonar_z - r * cos_a[(None, slice(None), *extra)] - bathymetry.sample(x, y)

    p = origins.shape[0]
    r_grid = np.broadcast_to(ranges, (p, *ranges.shape))
    g = gap(r_grid)  # (p, b, s)
    below = g <= 0.0  # NaN compares False: rays through no-data continue
    hit = below.any(axis=-1)
    first = np.argmax(below, axis=-1)  # (p, b)
    prev = np.maximum(first - 1, 0)
    lo = np.take_along_axis(r_grid, prev[..., None], -1)[..., 0]
    hi = np.take_along_axis(r_grid, first[..., None], -1)[..., 0]
    g_lo = np.take_along_axis(g, prev[..., None], -1)[..., 0]
    g_hi = np.take_along_axis(g, first[..., None], -1)[..., 0]
    valid = hit & np.isfinite(g_lo) & np.isfinite(g_hi)
    r = hi
    with np.errstate(invalid="ignore", divide="ignore"):
        for _ in range(refine_iterations):
            denom = g_lo - g_hi
            r = np.where(denom > 0, lo + (hi - lo) * g_lo / np.where(denom > 0, denom, 1.0), hi)
            g_r = gap(r)
            valid &= np.isfinite(g_r)
            above = g_r > 0
            lo = np.where(above, r, lo)
            g_lo = np.where(above, g_r, g_lo)
            hi = np.where(above, hi, r)
            g_hi = np.where(above, g_hi, g_r)
    return np.where(valid, r, np.nan)


@runtime_checkable
class Sonar(Protocol):
    """A sonar the survey loop can fly: what it sees from each pose, and its swath geometry."""

    @property
    def geometry(self) -> SwathGeometry:
        """The swath's width at an altitude (what planners and the lawn-mower use)."""
        ...

    def ping(self, navigation: NavigationSample, rng: np.random.Generator) -> Beams:
        """One ping per pose of ``navigation`` (true poses for the rays, estimated ones for the
        georeferencing); its noise drawn from ``rng``, the run's generator.

        Returns:
            The valid beams, in ping order and port to starboard within a ping (the coverage
            tracker joins neighbouring beams of a ping into the swath).
        """
        ...


class Multibeam:
    """A multibeam echosounder mounted on the vehicle (the :class:`Sonar` of the paper).

    Args:
        config: beams, fan and ping rate, range noise.
        bathymetry: the ground truth the rays hit.
        vehicle_depth: depth of the sonar below the surface, m.
    """

    def __init__(self, config: SonarConfig, bathymetry: Bathymetry, vehicle_depth: float) -> None:
        self.config = config
        self.bathymetry = bathymetry
        self.geometry = config.swath(vehicle_depth)
        self.sonar_z = self.geometry.sonar_z
        half = math.radians(config.fan_angle_deg) / 2.0
        self.angles = (np.linspace(-half, half, config.n_beams) if config.n_beams > 1
                       else np.zeros(1))

    def ping(self, navigation: NavigationSample, rng: np.random.Generator) -> Beams:
        """Fire one ping per pose of ``navigation`` and georeference the beams that hit.

        Returns:
            The valid beams, in ping order and port to starboard within a ping.
        """
        true = navigation.true
        ranges = cast_rays(self.bathymetry, true[:, :2], self.sonar_z, starboard(true[:, 2]),
                           self.angles)
        ping_idx, beam_idx = np.nonzero(np.isfinite(ranges))
        r_true = ranges[ping_idx, beam_idx]
        sin_a = np.sin(self.angles)[beam_idx]
        cos_a = np.cos(self.angles)[beam_idx]
        true_xy = true[ping_idx, :2] + (r_true * sin_a)[:, None] * starboard(true[ping_idx, 2])

        noise = self.config.range_noise_std
        r_meas = r_true + (rng.normal(0.0, noise, r_true.shape) if noise > 0 else 0.0)
        est = navigation.estimated[ping_idx]
        side = starboard(est[:, 2])
        offset = r_meas * sin_a
        xy = est[:, :2] + offset[:, None] * side
        z = self.sonar_z - r_meas * cos_a
        omega = beam_input_covariance(navigation.covariance[ping_idx], est[:, 2], offset,
                                      noise * np.abs(sin_a))
        return Beams(xy[:, 0].astype(np.float32), xy[:, 1].astype(np.float32),
                     z.astype(np.float32), omega.astype(np.float32), true_xy, ping_idx)


def beam_input_covariance(
    pose_cov: np.ndarray, yaw: np.ndarray, offset: np.ndarray, horizontal_range_std: np.ndarray
) -> np.ndarray:
    """Uncertain-input covariance of georeferenced beams.

    Args:
        pose_cov: (n, 3, 3) covariance of the (x, y, heading) error of each beam's ping.
        yaw: (n,) estimated heading.
        offset: (n,) signed across-track offset of the beam (starboard positive), m.
        horizontal_range_std: (n,) 1-sigma of the range noise projected on the horizontal, m.

    Returns:
        (n, 3) entries [xx, xy, yy] of each 2x2 Omega_j.
    """
    tx, ty = np.cos(yaw), np.sin(yaw)
    mx, my = np.sin(yaw), -np.cos(yaw)
    jx, jy = offset * tx, offset * ty  # d(beam)/d(heading)
    p = pose_cov
    xx = p[:, 0, 0] + 2 * jx * p[:, 0, 2] + jx * jx * p[:, 2, 2]
    yy = p[:, 1, 1] + 2 * jy * p[:, 1, 2] + jy * jy * p[:, 2, 2]
    xy = p[:, 0, 1] + jx * p[:, 1, 2] + jy * p[:, 0, 2] + jx * jy * p[:, 2, 2]
    var_r = horizontal_range_std**2
    return np.stack([xx + var_r * mx * mx, xy + var_r * mx * my, yy + var_r * my * my], axis=1)


class BeamStore:
    """All beams of a survey in geometrically growing float32 arrays (local frame).

    Appending is amortised O(1) per beam: capacity doubles when full, never one copy per beam.
    """

    def __init__(self, initial_capacity: int = 65_536) -> None:
        self._capacity = int(initial_capacity)
        self._size = 0
        self._arrays = {name: np.empty(self._capacity, np.float32) for name in BEAM_FIELDS}

    def __len__(self) -> int:
        return self._size

    @property
    def capacity(self) -> int:
        """Beams that fit before the next growth."""
        return self._capacity

    def append(self, beams: Beams) -> None:
        """Add a batch of beams."""
        self.extend(beams.x, beams.y, beams.z, beams.omega)

    def extend(self, x: np.ndarray, y: np.ndarray, z: np.ndarray, omega: np.ndarray) -> None:
        """Add beams given as (n,) x, y, z and (n, 3) omega [xx, xy, yy]."""
        n = len(x)
        if self._size + n > self._capacity:
            new_capacity = max(2 * self._capacity, self._size + n)
            for name, old in self._arrays.items():
                grown = np.empty(new_capacity, np.float32)
                grown[: self._size] = old[: self._size]
                self._arrays[name] = grown
            self._capacity = new_capacity
        end = self._size + n
        self._arrays["x"][self._size:end] = x
        self._arrays["y"][self._size:end] = y
        self._arrays["z"][self._size:end] = z
        for k, name in enumerate(("omega_xx", "omega_xy", "omega_yy")):
            self._arrays[name][self._size:end] = omega[:, k]
        self._size = end

    def field(self, name: str) -> np.ndarray:
        """A read-only view of one field over the stored beams. (n,) float32."""
        view = self._arrays[name][: self._size]
        view.flags.writeable = False
        return view

    def as_dict(self) -> dict[str, np.ndarray]:
        """All fields as views, keyed by name."""
        return {name: self.field(name) for name in BEAM_FIELDS}

    def save(self, path: str) -> None:
        """Write the beams as a compressed NumPy archive (one array per field)."""
        arrays: dict[str, Any] = self.as_dict()
        np.savez_compressed(path, **arrays)
