"""What the rest of the package relies on in a map: two protocols.

- :class:`MapPosterior`: a frozen posterior, the one thing planners may use (as BoTorch's
  acquisition functions use ``Model.posterior`` alone). :class:`~bathyplan.map.posterior.SparsePosterior`
  is the one the SVGP-UI map gives.
- :class:`MapModel`: the online map a survey feeds, trains, evaluates and saves.
  :class:`~bathyplan.map.svgp.OnlineMap` is the built-in one; another model plugs in through
  :mod:`bathyplan.registry` by giving both.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Protocol, runtime_checkable

import numpy as np

if TYPE_CHECKING:
    import torch


@runtime_checkable
class MapPosterior(Protocol):
    """A frozen map posterior, in the units planners use.

    "Relative" units: the anomaly from the prior mean and sigma, both divided by the prior sigma
    of unseen seabed (so unseen seabed is 0 and 1). Inputs are the local frame in metres;
    ``normalise`` maps them to the model's inputs, whose unit ``scale`` metres is also the
    ``lengthscale``'s.
    """

    lengthscale: float
    scale: float

    def predict(self, x: np.ndarray, y: np.ndarray, include_noise: bool = False
                ) -> tuple[np.ndarray, np.ndarray]:
        """Mean and sigma of the elevation in metres, the shape of ``x``."""
        ...

    def predict_relative(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Anomaly and sigma in relative units, the shape of ``x``."""
        ...

    def predict_standardised(self, x: np.ndarray, y: np.ndarray
                             ) -> tuple[np.ndarray, np.ndarray]:
        """Mean and latent sigma in the model's standardised output units (what ``condition``
        takes as values), the shape of ``x``."""
        ...

    def joint_relative(self, points: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Joint mean (..., n) and covariance (..., n, n) at (..., n, 2) local points (m), in
        relative units (differentiable: the acquisition optimiser uses it). The built-in
        posterior also takes ``closed_form_gradient`` (the planners pass it only where the
        signature has it)."""
        ...

    def normalise(self, x: np.ndarray, y: np.ndarray) -> torch.Tensor:
        """Local points -> (n, 2) normalised inputs."""
        ...

    def condition(self, x: np.ndarray, y: np.ndarray, values: np.ndarray,
                  noise: float | None = None) -> MapPosterior:
        """This posterior after observing ``values`` (standardised) at local (x, y)."""
        ...


@runtime_checkable
class MapModel(Protocol):
    """An online bathymetric map, trained as the beams arrive."""

    @property
    def steps(self) -> int:
        """Optimiser (or update) steps taken so far."""
        ...

    @property
    def events(self) -> Mapping[str, int]:
        """Every fallback taken so far, by name (counted, never hidden: run summaries report
        them)."""
        ...

    @property
    def first_beams_mean(self) -> float | None:
        """Mean elevation of the first beams, m (the paper's prior map, for RMSE(0)), or
        ``None`` before any beam."""
        ...

    @property
    def num_data(self) -> int:
        """Beams taken in so far."""
        ...

    @property
    def steps_per_second(self) -> float:
        """Training steps owed per simulated second of survey."""
        ...

    def add_beams(self, x: np.ndarray, y: np.ndarray, z: np.ndarray, omega: np.ndarray) -> int:
        """Take (n,) local x, y, elevation z (m) and (n, 3) input covariances [xx, xy, yy]
        (m^2); returns how many were kept."""
        ...

    def train(self, steps: int) -> int:
        """Take ``steps`` training steps now; returns the steps taken."""
        ...

    def snapshot(self) -> MapPosterior | None:
        """A frozen posterior for the planners, or ``None`` before the first beam."""
        ...

    def predict(self, x: np.ndarray, y: np.ndarray, include_noise: bool = False
                ) -> tuple[np.ndarray, np.ndarray]:
        """Mean and sigma of the elevation in metres at local points, the shape of ``x``;
        ``include_noise`` adds what the map cannot resolve (map products and calibration)."""
        ...

    def diagnostics(self) -> dict[str, float]:
        """Numbers recorded beside the RMSE at every checkpoint (see
        :data:`~bathyplan.survey.mapping.METRIC_FIELDS`); missing ones are recorded as NaN.
        ``noise_sigma_m`` (the sigma :meth:`predict` adds with ``include_noise``) is used for
        the calibration."""
        ...

    def save(self, path: str | Path) -> None:
        """Write the map's state (for checkpoints and ``bathyplan evaluate``)."""
        ...

    def load(self, path: str | Path) -> None:
        """Restore a state written by :meth:`save`."""
        ...


def mean_elevation(source: MapModel | MapPosterior, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """The mean elevation (m) at local points of a map or a posterior: its ``predict_mean``
    where it has one (the built-in ones: ``predict``'s mean to the bit, without the variance,
    which costs a matrix product per point where the mean costs a dot product), else
    ``predict``'s mean."""
    mean_only = getattr(source, "predict_mean", None)
    return mean_only(x, y) if callable(mean_only) else source.predict(x, y)[0]


def standardised_mean(posterior: MapPosterior, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """The posterior mean at local points in standardised output units (what ``condition``
    takes): ``predict_standardised_mean`` where the posterior has one (the built-in one: the
    same bits without the variance), else ``predict_standardised``'s mean."""
    mean_only = getattr(posterior, "predict_standardised_mean", None)
    return mean_only(x, y) if callable(mean_only) else posterior.predict_standardised(x, y)[0]
