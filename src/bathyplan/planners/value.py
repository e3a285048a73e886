"""Path value V(psi), the paper's Eq. 6: the swath-area integral of UCB along a path.

For each path, poses are sampled every ``step`` metres; at each pose the swath's half-width is
``altitude x tan(fan / 2)`` with the altitude from the map's predicted depth at nadir; ``across``
points are drawn across the swath (stratified, with a random offset: a Monte Carlo estimate), and
UCB = mu + sqrt(beta) sigma of the standardised map is averaged there. The integral is the sum
over poses of mean UCB x swath width x pose spacing. All paths' points go through one prediction.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from bathyplan.map.posterior import SparsePosterior
from bathyplan.world.area import SurveyArea
from bathyplan.world.sonar import starboard
from bathyplan.world.vehicle import DubinsPath


@dataclass(frozen=True)
class SwathModel:
    """How the sonar's footprint follows from the vehicle and the map.

    Attributes:
        sonar_z: sonar elevation (negative below the surface), m.
        half_swath_factor: half-swath width divided by altitude, tan(fan / 2).
        min_half_width: floor of the half-width, m (a map predicting a seabed above the vehicle).
    """

    sonar_z: float
    half_swath_factor: float
    min_half_width: float = 1.0


@dataclass
class PathValues:
    """Values of a set of paths.

    Attributes:
        value: (n,) V(psi) in standardised-UCB x m^2.
        length: (n,) path lengths, m.
        outside: (n,) share of each path's poses outside the allowed region.
    """

    value: np.ndarray
    length: np.ndarray
    outside: np.ndarray

    @property
    def per_metre(self) -> np.ndarray:
        """V / length: information per metre (the paper's Eq. 1)."""
        return self.value / np.maximum(self.length, 1e-9)


def path_values(
    posterior: SparsePosterior,
    paths: Sequence[DubinsPath],
    swath: SwathModel,
    beta: float,
    rng: np.random.Generator,
    step: float = 2.0,
    across: int = 12,
    allowed: SurveyArea | None = None,
    margin: float = 0.0,
) -> PathValues:
    """Monte Carlo estimate of V for each path, vectorised over all paths.

    Args:
        posterior: the map to value the paths on.
        paths: the candidate paths.
        swath: sonar geometry.
        beta: UCB exploration weight (standardised units).
        rng: draws the across-track offsets.
        step: spacing of the sampled poses along each path, m.
        across: points across the swath at each pose.
        allowed: region the path should stay in (the survey area), with ``margin`` m around it.
    """
    poses, owner, spacing = [], [], []
    for k, path in enumerate(paths):
        sampled = path.sample_every(step)
        poses.append(sampled)
        owner.append(np.full(len(sampled), k))
        spacing.append(np.full(len(sampled), path.length / max(len(sampled) - 1, 1)))
    pose = np.concatenate(poses)
    who = np.concatenate(owner)
    ds = np.concatenate(spacing)
    n_pose = len(pose)

    nadir, _ = posterior.predict(pose[:, 0], pose[:, 1])
    half = np.maximum((swath.sonar_z - nadir) * swath.half_swath_factor, swath.min_half_width)
    half = np.where(np.isfinite(half), half, swath.min_half_width)
    u = (np.arange(across)[None, :] + rng.uniform(size=(n_pose, 1))) / across * 2.0 - 1.0
    side = starboard(pose[:, 2])
    offset = (u * half[:, None])[..., None] * side[:, None, :]
    points = pose[:, None, :2] + offset  # (n_pose, across, 2)
    mu, sigma = posterior.predict_standardised(points[..., 0], points[..., 1])
    ucb = mu + np.sqrt(beta) * sigma
    contribution = ucb.mean(axis=1) * 2.0 * half * ds
    value = np.bincount(who, weights=contribution, minlength=len(paths))
    length = np.array([p.length for p in paths])
    if allowed is not None:
        x0, y0, x1, y1 = allowed.bounds
        out = ((pose[:, 0] < x0 - margin) | (pose[:, 0] > x1 + margin)
               | (pose[:, 1] < y0 - margin) | (pose[:, 1] > y1 + margin))
        outside = np.bincount(who, weights=out.astype(float), minlength=len(paths)) / np.maximum(
            np.bincount(who, minlength=len(paths)), 1)
    else:
        outside = np.zeros(len(paths))
    return PathValues(value, length, outside)


def mean_sigma_around(
    posterior: SparsePosterior, centres: np.ndarray, radius: float, samples: int,
    rng: np.random.Generator,
) -> np.ndarray:
    """Rollout value: E[sigma(X)] for X uniform in a disc around each centre (standardised).

    Args:
        centres: (n, 2) local points.

    Returns:
        (n,) mean posterior sigma.
    """
    r = radius * np.sqrt(rng.uniform(size=(len(centres), samples)))
    a = rng.uniform(0, 2 * np.pi, size=(len(centres), samples))
    x = centres[:, 0:1] + r * np.cos(a)
    y = centres[:, 1:2] + r * np.sin(a)
    _, sigma = posterior.predict_standardised(x, y)
    return sigma.mean(axis=1)


def swath_points(
    posterior: SparsePosterior, path: DubinsPath, swath: SwathModel, step: float, across: int
) -> np.ndarray:
    """Points the sonar would see along a path (a regular grid over its swath). (n, 2)."""
    pose = path.sample_every(step)
    nadir, _ = posterior.predict(pose[:, 0], pose[:, 1])
    half = np.maximum((swath.sonar_z - nadir) * swath.half_swath_factor, swath.min_half_width)
    half = np.where(np.isfinite(half), half, swath.min_half_width)
    u = (np.arange(across) + 0.5) / across * 2.0 - 1.0
    offset = (u[None, :] * half[:, None])[..., None] * starboard(pose[:, 2])[:, None, :]
    return (pose[:, None, :2] + offset).reshape(-1, 2)
