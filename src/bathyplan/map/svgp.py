"""Online SVGP map with uncertain inputs (the paper's Eq. 2; decisions in docs/design.md, "Map").

Model: a GPyTorch ``ApproximateGP`` with ``num_inducing`` learned inducing points starting on a
regular grid over the survey area's bounding box, a whitened ``VariationalStrategy`` with a
``CholeskyVariationalDistribution``, a zero mean (the depth prior's centre),
``ScaleKernel(MaternKernel(nu=2.5))`` and a Gaussian likelihood.

Normalisation: inputs are mapped to the survey area's bounding box by one isotropic scale (the box's
longer side maps to 1, so the Matérn lengthscale is isotropic in metres), never raw projected
coordinates. Outputs are standardised by a :class:`DepthPrior`: what a surveyor knows of the depths
before the survey (a chart; in the simulator, the ground truth inside the area, the same
knowledge the lawn-mower's line spacing uses): their mean, and the spread within which 95 % of
them lie at 2 spreads. It is fixed for the whole survey, so
the planners' units never move: the prior mean of unseen seabed is 0 (the chart's centre) and its
prior standard deviation is ``sqrt(outputscale)``, at least 1 (the chart's spread).

Why not the first beams: they describe one corner. Standardising by them (with a floor) made the
prior of unseen seabed as narrow as that corner's relief, so the map was confidently wrong
elsewhere and the UCB's mean term was dominated by the corner's offset (docs/design.md, "Map").

Hyperparameters are bounded in metres, from the area and the map's size, never per scenario:
the lengthscale lies between the inducing points' mean spacing ``sqrt(area / m)`` (shorter
features cannot be represented, so the model must not claim them) and
``max_lengthscale_fraction`` of the area's shorter side, or 1.25 spacings if that is more
(longer ones let one survey line make the seabed far beside it look known); the output scale
between 1 and 4 chart spreads squared (the prior never claims to know unseen seabed better than
the chart does); the noise between ``min_noise_std`` metres and one chart spread.

Inducing points are learned and projected back into the area's bounding box (grown by
``inducing_margin`` m) after every optimiser step: unconstrained, most of them left the area,
where no beam will ever be. A fixed grid (``learn_inducing = false``) keeps them spread but was
measured worse (docs/design.md, "Map").

Training: the minibatch ELBO (GPyTorch's ``VariationalELBO``, computed by
:mod:`bathyplan.map.elbo` without GPyTorch's per-call overhead) with M beams drawn uniformly
from all N_t beams so far and ``num_data`` the number of ``independent_cell`` cells that hold a
beam (not M); each step draws every input afresh from ``N(x_j, Omega_j)`` (uncertain inputs;
switch off with ``uncertain_inputs = False``), with Adam at ``adam_eps = 1e-4``: with
the usual 1e-8, Adam's per-parameter normalisation moved the inducing values that no beam
constrains by the full step size on gradients of 1e-6, and the map drifted off the prior over
unsurveyed seabed. ``natural_gradient`` switches the
variational distribution to GPyTorch's natural-gradient steps (``NGD``); measured on the synthetic
lawn-mower it ends with a better map but drifts metres off over unsurveyed seabed mid-survey, so
it is off by default (docs/design.md, "Map").

Averaging: predictions, planner snapshots and saved states use an exponential moving average of
the parameters over the last ``1 / (1 - average_decay)`` steps (Polyak-Ruppert averaging), not the
last iterate: at a constant step size the iterate keeps bouncing around the optimum, and the map's
RMSE with it (+-0.03 m between checkpoints on sh2007-5ha), while the average is a lower-variance
estimate of the same optimum. Training continues from the iterate.

Robustness: a Cholesky failure is retried once with a larger jitter; a failure that persists, or a
non-finite loss, restores the last good state. Beams with non-finite values or a depth outside the
ground truth's range by more than ``depth_margin`` are rejected at ingestion. Every such event is
counted in :attr:`OnlineMap.events`.
"""

from __future__ import annotations

import contextlib
import copy
import math
import pickle
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gpytorch
import linear_operator
import numpy as np
import torch
from linear_operator.utils.errors import NotPSDError

from bathyplan.errors import ConfigError, DataError
from bathyplan.map import elbo
from bathyplan.map.posterior import SparsePosterior, matern52
from bathyplan.world.area import SurveyArea


@dataclass(frozen=True)
class MapConfig:
    """SVGP-UI map settings.

    Attributes:
        model: the map model by its registry name (``svgp-ui``: :class:`OnlineMap`; a plug-in
            may read the other fields as it sees fit).
        num_inducing: inducing points (paper: 250).
        minibatch: beams per training step, M (paper: 1024).
        learning_rate: Adam's step size (hyperparameters, the variational distribution and,
            unless ``inducing_step`` is set, the inducing points; normalised units, in which the
            area's longer side is 1).
        inducing_step: Adam's step size for the learned inducing points, in cells of their
            regular layout (0: ``learning_rate``'s, which in metres is ``learning_rate`` x the
            area's longer side: 0.3-0.4 cells on the scenarios shipped). Adam moves each point by
            about its step whatever its gradient's size, so a step of a third of a cell let
            neighbours meet on their cells' shared edge, K_uu turn singular and the map's fit
            collapse for tens of steps (docs/design.md, "Training excursions").
        adam_eps: Adam's epsilon: gradients far below it barely move a parameter. The default
            1e-8 let the inducing values that no beam constrains random-walk at the full step
            size (Adam divides by the gradient's own scale), and the map drifted metres off over
            unsurveyed seabed; 1e-4 keeps them near the prior (docs/design.md, "Map").
        natural_gradient: natural-gradient steps for the variational distribution (else Adam
            on a Cholesky-parameterised one, the paper's).
        natural_learning_rate: natural-gradient step of the variational distribution.
        steps_per_second: optimiser steps per simulated second of survey.
        uncertain_inputs: draw each input from N(x_j, Omega_j) at every step.
        initial_lengthscale: initial Matérn lengthscale, m (clipped into its bounds).
        max_lengthscale_fraction: upper bound of the lengthscale as a share of the area's
            shorter side (at least 1.25 inducing spacings).
        min_noise_std: lower bound of the likelihood's noise standard deviation, m.
        learn_inducing: learn the inducing points' locations (projected back after each step)
            instead of keeping the regular layout.
        inducing_travel: how far a learned inducing point may move from its place in the regular
            layout, in layout cells per axis (0.5: it stays inside its own cell; ``inf``: anywhere
            in the area's bounding box).
        inducing_margin: learned inducing points are kept inside the area's bounding box grown by this,
            m (at most a swath width).
        depth_margin: beams deeper or shallower than the ground truth's range by more than this
            are rejected, m.
        jitter_retry: Cholesky jitter of the retry after a failure.
        independent_cell: if positive, the ELBO counts beams as independent only once per cell
            of this size, m: ``num_data`` is the number of such cells that hold a beam.
        average_decay: decay of the parameters' moving average that predictions use (0: the
            last iterate).
        device: torch device (``cpu``, ``cuda``, ...).
        dtype: ``float32`` or ``float64``.
        prediction_batch: points per batch when predicting; 0 picks it by device (see
            :meth:`prediction_rows`).
        training_loss: ``gpytorch`` (default): GPyTorch's ``VariationalELBO`` itself;
            ``direct``: the ELBO computed by :mod:`bathyplan.map.elbo`, GPyTorch's to rounding
            at about 0.8x of its time a step, whose campaign (campaign-v13) did worse on
            sh2007-10ha for reasons not found (docs/design.md, "The training step without
            GPyTorch's overhead"). With ``natural_gradient`` it is always GPyTorch's.
    """

    model: str = "svgp-ui"
    num_inducing: int = 250
    minibatch: int = 1024
    learning_rate: float = 0.02
    adam_eps: float = 1e-4
    natural_gradient: bool = False
    natural_learning_rate: float = 0.1
    steps_per_second: float = 2.0
    uncertain_inputs: bool = True
    initial_lengthscale: float = 20.0
    max_lengthscale_fraction: float = 0.125
    min_noise_std: float = 0.01
    learn_inducing: bool = True
    inducing_step: float = 0.0
    inducing_travel: float = 0.5
    inducing_margin: float = 0.0
    depth_margin: float = 10.0
    jitter_retry: float = 1e-3
    average_decay: float = 0.98
    independent_cell: float = 1.0
    device: str = "cpu"
    dtype: str = "float32"
    prediction_batch: int = 0
    training_loss: str = "gpytorch"

    def __post_init__(self) -> None:
        for name in ("num_inducing", "minibatch"):
            value = getattr(self, name)
            if not isinstance(value, int) or value < 1:
                raise ConfigError(f"MapConfig.{name} must be a positive integer, got {value!r}")
        if not isinstance(self.prediction_batch, int) or self.prediction_batch < 0:
            raise ConfigError(f"MapConfig.prediction_batch must be 0 (by device) or a positive "
                              f"integer, got {self.prediction_batch!r}")
        if not (math.isfinite(self.inducing_step) and self.inducing_step >= 0):
            raise ConfigError("MapConfig.inducing_step must be non-negative (0: learning_rate)")
        for name in ("learning_rate", "adam_eps", "natural_learning_rate", "initial_lengthscale",
                     "max_lengthscale_fraction", "min_noise_std", "jitter_retry"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ConfigError(f"MapConfig.{name} must be positive, got {value!r}")
        if not (isinstance(self.average_decay, int | float) and 0.0 <= self.average_decay < 1.0):
            raise ConfigError("MapConfig.average_decay must be in [0, 1)")
        if not (isinstance(self.inducing_travel, int | float) and self.inducing_travel >= 0):
            raise ConfigError("MapConfig.inducing_travel must be non-negative (inf allowed)")
        if not (math.isfinite(self.inducing_margin) and self.inducing_margin >= 0):
            raise ConfigError("MapConfig.inducing_margin must be non-negative")
        if not (math.isfinite(self.steps_per_second) and self.steps_per_second >= 0):
            raise ConfigError("MapConfig.steps_per_second must be non-negative")
        if self.training_loss not in ("direct", "gpytorch"):
            raise ConfigError(f"MapConfig.training_loss must be direct or gpytorch, got "
                              f"{self.training_loss!r}")
        if self.dtype not in ("float32", "float64"):
            raise ConfigError(f"MapConfig.dtype must be float32 or float64, got {self.dtype!r}")
        try:
            device = torch.device(self.device)
        except RuntimeError:
            raise ConfigError(f"unknown torch device {self.device!r}") from None
        if device.type == "cuda" and not torch.cuda.is_available():
            raise ConfigError(f"device {self.device!r}: this PyTorch has no CUDA device "
                              f"(torch {torch.__version__}); use cpu")
        if device.type == "mps" and not torch.backends.mps.is_available():
            raise ConfigError(f"device {self.device!r}: no Apple MPS device here; use cpu")

    def prediction_rows(self) -> int:
        """Points per prediction batch: ``prediction_batch``, or with 0 one chosen by device.

        On a CPU the batch's (rows x inducing) float64 temporaries are kept to about 4 MB so
        that the kernel's element-wise passes run in cache: 200,000 cells against 250 inducing
        points predict 4x faster in batches of 2,048 than of 65,536 (``benchmarks/bench_map.py``
        (b)). Only rounding depends on the batch (BLAS picks its kernels by the rows), and on
        the surveys measured not even that. A GPU wants large batches instead.
        """
        if self.prediction_batch:
            return self.prediction_batch
        if torch.device(self.device).type == "cpu":
            return max(256, _CACHE_ENTRIES // self.num_inducing)
        return 65_536


@dataclass(frozen=True)
class DepthPrior:
    """What is known of the area's depths before the survey: the map's prior and its units.

    Attributes:
        centre: prior mean elevation of unseen seabed, m (the map's output offset).
        spread: prior standard deviation of unseen seabed, m (the map's output unit).
    """

    centre: float
    spread: float

    def __post_init__(self) -> None:
        if not (math.isfinite(self.centre) and math.isfinite(self.spread) and self.spread > 0):
            raise ConfigError(f"depth prior needs a finite centre and a positive spread, got "
                              f"{self.centre!r}, {self.spread!r}")

    @classmethod
    def from_elevations(cls, elevations: np.ndarray, min_spread: float = 0.05) -> DepthPrior:
        """A prior from a chart's elevations: their mean, and the spread that makes the chart
        itself calibrated (95 % of its cells within 2 spreads of the mean).

        The mean, not the mid-range: the prior map's error over unseen seabed is smallest there,
        and an offset the GP has to learn is expensive in the whitened parameters (on
        sh2007-10ha, whose depths are skewed by the channel, the mid-range left the lawn-mower's
        final map at 0.274 m). Cells outside the 1-99 % range are left out of both, so a spike
        in the chart does not set the scale.

        Args:
            elevations: any shape; NaN is ignored.
            min_spread: floor of the spread, m (a flat chart).
        """
        z = np.asarray(elevations, dtype=np.float64)
        z = z[np.isfinite(z)]
        if z.size == 0:
            raise ConfigError("depth prior: the chart has no finite elevation in the area")
        low, high = np.percentile(z, [1.0, 99.0])
        z = z[(z >= low) & (z <= high)]
        centre = float(z.mean())
        spread = float(np.percentile(np.abs(z - centre), 95.0)) / 2.0
        return cls(centre, max(spread, min_spread))

    @classmethod
    def from_range(cls, low: float, high: float) -> DepthPrior:
        """A prior from a plausible elevation range (m): its mid-point and a quarter of it."""
        if not (math.isfinite(low) and math.isfinite(high) and high >= low):
            raise ConfigError(f"depth prior needs a finite range, got ({low!r}, {high!r})")
        return cls(0.5 * (low + high), max((high - low) / 4.0, 0.05))


@contextlib.contextmanager
def prediction_settings() -> Iterator[None]:
    """GPyTorch settings for fast, memory-bounded prediction, set explicitly.

    ``import botorch`` switches GPyTorch's fast computations off globally; prediction must not
    depend on whether BoTorch was imported.
    """
    with (
        torch.no_grad(),
        gpytorch.settings.fast_pred_var(True),
        gpytorch.settings.skip_posterior_variances(False),
        linear_operator.settings.fast_computations(
            covar_root_decomposition=True, log_prob=True, solves=True),
    ):
        yield


OUTPUTSCALE_BOUNDS = (1.0, 4.0)
"""Bounds of the kernel's output scale, in squared chart spreads (see the module docstring)."""


class _SVGP(gpytorch.models.ApproximateGP):
    """Zero mean (the chart's centre in standardised units), bounded Matérn-5/2 with scale."""

    def __init__(self, inducing_points: torch.Tensor, lengthscale: float,
                 lengthscale_bounds: tuple[float, float], learn_inducing: bool,
                 natural: bool) -> None:
        kind = (gpytorch.variational.NaturalVariationalDistribution if natural
                else gpytorch.variational.CholeskyVariationalDistribution)
        distribution = kind(inducing_points.size(0))
        strategy = gpytorch.variational.VariationalStrategy(
            self, inducing_points, distribution, learn_inducing_locations=learn_inducing)
        super().__init__(strategy)
        self.mean_module = gpytorch.means.ZeroMean()
        low, high = lengthscale_bounds
        base = gpytorch.kernels.MaternKernel(
            nu=2.5, lengthscale_constraint=gpytorch.constraints.Interval(low, high))
        self.covar_module = gpytorch.kernels.ScaleKernel(
            base, outputscale_constraint=gpytorch.constraints.Interval(*OUTPUTSCALE_BOUNDS))
        base.lengthscale = min(max(lengthscale, low + 1e-3 * (high - low)),
                               high - 1e-3 * (high - low))
        self.covar_module.outputscale = 1.5

    def forward(self, x: torch.Tensor) -> gpytorch.distributions.MultivariateNormal:
        return gpytorch.distributions.MultivariateNormal(self.mean_module(x), self.covar_module(x))


class OnlineMap:
    """The SVGP-UI map of one survey, trained online from a growing set of beams (the built-in
    :class:`~bathyplan.map.base.MapModel`).

    Args:
        area: the survey area (defines the input normalisation, the inducing points' box and
            the lengthscale bounds).
        config: map settings.
        depth_range: (lowest, highest) plausible elevation, m; beams outside it by more than
            ``config.depth_margin`` are rejected.
        prior: the depth prior that standardises the outputs; default
            ``DepthPrior.from_range(*depth_range)``.
        seed: seeds the inducing-point layout, the minibatches and the input draws.
    """

    def __init__(
        self,
        area: SurveyArea,
        config: MapConfig | None = None,
        depth_range: tuple[float, float] = (-math.inf, math.inf),
        seed: int = 0,
        prior: DepthPrior | None = None,
    ) -> None:
        self.config = config or MapConfig()
        cfg = self.config
        self.device = torch.device(cfg.device)
        self.dtype = torch.float32 if cfg.dtype == "float32" else torch.float64
        x0, y0, x1, y1 = self.bounds = area.bounds
        self.origin = np.array([x0, y0], dtype=np.float64)
        self.scale = float(max(x1 - x0, y1 - y0))
        self.depth_range = depth_range
        self.prior = prior or DepthPrior.from_range(*depth_range)
        self._rng = np.random.default_rng(seed)
        extent = np.array([x1 - x0, y1 - y0]) / self.scale
        spacing = math.sqrt((x1 - x0) * (y1 - y0) / cfg.num_inducing)
        longest = cfg.max_lengthscale_fraction * min(x1 - x0, y1 - y0)
        self.lengthscale_bounds_m = (spacing, max(longest, 1.25 * spacing))

        layout, cell = _grid_layout(cfg.num_inducing, x1 - x0, y1 - y0)
        inducing = torch.as_tensor(layout * extent, dtype=self.dtype)
        self._inducing_box = _inducing_box(layout * extent, cell * extent, extent,
                                           cfg.inducing_travel, cfg.inducing_margin / self.scale,
                                           self.dtype, self.device)
        low, high = (b / self.scale for b in self.lengthscale_bounds_m)
        # GPyTorch initialises the variational mean from torch's global generator: seed a fork.
        with torch.random.fork_rng():
            torch.manual_seed(seed)
            self.model = _SVGP(inducing, cfg.initial_lengthscale / self.scale, (low, high),
                               cfg.learn_inducing, cfg.natural_gradient).to(self.device, self.dtype)
        noise_low = (cfg.min_noise_std / self.prior.spread) ** 2
        self.likelihood = gpytorch.likelihoods.GaussianLikelihood(
            noise_constraint=gpytorch.constraints.Interval(min(noise_low, 0.5), 1.0)
        ).to(self.device, self.dtype)
        self.likelihood.noise = min(max(0.01, 2 * noise_low), 0.9)
        self.mll = gpytorch.mlls.VariationalELBO(self.likelihood, self.model, num_data=1)
        self._direct_loss = cfg.training_loss == "direct" and elbo.supports(self.model)
        variational = list(self.model.variational_strategy._variational_distribution.parameters())
        known = {id(p) for p in variational}
        if not cfg.natural_gradient:
            variational, known = [], set()
        self.natural = gpytorch.optim.NGD(variational, num_data=1, lr=cfg.natural_learning_rate) \
            if variational else None
        self.optimizer = torch.optim.Adam(
            self._parameter_groups(known, float(np.mean(cell * extent))),
            lr=cfg.learning_rate, eps=cfg.adam_eps)
        self.output_mean = self.prior.centre
        self.output_scale = self.prior.spread
        self.first_beams_mean: float | None = None

        self._x = np.empty((0, 2), np.float32)  # normalised inputs
        self._z = np.empty(0, np.float32)  # standardised later; raw elevations here
        self._omega = np.empty((0, 3), np.float32)
        self._size = 0
        self._occupied: np.ndarray | None = None
        if cfg.independent_cell > 0:
            shape = np.ceil(np.array([y1 - y0, x1 - x0]) / cfg.independent_cell).astype(int) + 1
            self._occupied = np.zeros(shape, bool)
        self.steps = 0
        self.events = {"rejected_beams": 0, "cholesky_retries": 0, "restored_states": 0,
                       "nonfinite_losses": 0}
        self.last_loss = math.nan
        # Called after every optimiser step with the map: a diagnostic hook (examples/
        # refit_run.py --trace), which sees the iterate where checkpoints see the average.
        self.step_observer: Callable[[OnlineMap], None] | None = None
        self._average = self._parameters_copy()
        self._averaged_steps = 0
        self._good_state = self._state()

    # --- data ---------------------------------------------------------------------------
    @property
    def num_data(self) -> int:
        """N_t: beams ingested so far."""
        return self._size

    @property
    def steps_per_second(self) -> float:
        """Optimiser steps owed per simulated second of survey (``config.steps_per_second``)."""
        return self.config.steps_per_second

    def add_beams(self, x: np.ndarray, y: np.ndarray, z: np.ndarray, omega: np.ndarray) -> int:
        """Ingest beams (local frame); returns how many were accepted.

        Args:
            x, y, z: (n,) beam positions and elevations, m.
            omega: (n, 3) input covariances [xx, xy, yy], m^2.
        """
        x, y, z = (np.asarray(a, np.float64) for a in (x, y, z))
        omega = np.asarray(omega, np.float64).reshape(-1, 3)
        low, high = self.depth_range
        ok = (np.isfinite(x) & np.isfinite(y) & np.isfinite(z) & np.isfinite(omega).all(1)
              & (z >= low - self.config.depth_margin) & (z <= high + self.config.depth_margin)
              & (omega[:, 0] >= 0) & (omega[:, 2] >= 0))
        self.events["rejected_beams"] += int((~ok).sum())
        n = int(ok.sum())
        if n == 0:
            return 0
        if self.first_beams_mean is None:
            self.first_beams_mean = float(z[ok].mean())
        xy = (np.stack([x[ok], y[ok]], 1) - self.origin) / self.scale
        if self._occupied is not None:
            cell = self.config.independent_cell / self.scale
            rows, cols = (np.clip((xy[:, k] / cell).astype(int), 0, self._occupied.shape[1 - k] - 1)
                          for k in (1, 0))
            self._occupied[rows, cols] = True
        self._append(xy.astype(np.float32), z[ok].astype(np.float32),
                     (omega[ok] / self.scale**2).astype(np.float32))
        return n

    def _append(self, xy: np.ndarray, z: np.ndarray, omega: np.ndarray) -> None:
        n = len(z)
        if self._size + n > len(self._z):
            capacity = max(2 * len(self._z), self._size + n, 65_536)
            self._x = _grow(self._x, capacity, self._size)
            self._z = _grow(self._z, capacity, self._size)
            self._omega = _grow(self._omega, capacity, self._size)
        end = self._size + n
        self._x[self._size:end], self._z[self._size:end] = xy, z
        self._omega[self._size:end] = omega
        self._size = end

    def _parameter_groups(self, natural: set[int], cell: float) -> list[dict[str, Any]]:
        """Adam's parameter groups: everything but the parameters ``natural`` steps (their ids),
        the inducing points in a group of their own where ``inducing_step`` is set; ``cell``:
        the layout's mean cell side, normalised units."""
        params = [p for p in [*self.model.parameters(), *self.likelihood.parameters()]
                  if id(p) not in natural]
        inducing = self.model.variational_strategy.inducing_points
        if self.config.inducing_step == 0.0 or not inducing.requires_grad:
            return [{"params": params}]
        return [{"params": [p for p in params if p is not inducing]},
                {"params": [inducing], "lr": self.config.inducing_step * cell}]

    # --- training -----------------------------------------------------------------------
    def _minibatch(self) -> tuple[torch.Tensor, torch.Tensor]:
        idx = self._rng.integers(0, self._size, size=min(self.config.minibatch, self._size))
        xy, z = self._draw(idx)
        return (torch.as_tensor(xy, dtype=self.dtype, device=self.device),
                torch.as_tensor(z, dtype=self.dtype, device=self.device))

    def _draw(self, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Beams ``idx``: (n, 2) normalised inputs (float64), each drawn from N(x_j, Omega_j)
        with uncertain inputs, and (n,) standardised elevations (float32, as they always were
        standardised: a change of rounding would change every run)."""
        xy = self._x[idx].astype(np.float64)
        if self.config.uncertain_inputs:
            a, b, c = (self._omega[idx, k].astype(np.float64) for k in range(3))
            l11 = np.sqrt(a)
            l21 = np.divide(b, l11, out=np.zeros_like(b), where=l11 > 0)
            l22 = np.sqrt(np.clip(c - l21**2, 0.0, None))
            eps = self._rng.standard_normal((len(idx), 2))
            xy = xy + np.stack([l11 * eps[:, 0], l21 * eps[:, 0] + l22 * eps[:, 1]], 1)
        z = (self._z[idx] - self.output_mean) / self.output_scale
        return xy, z

    def _elbo_num_data(self) -> int:
        """The ELBO's N: beams, or with ``independent_cell`` the cells that hold one."""
        return self._size if self._occupied is None else max(1, int(self._occupied.sum()))

    def _loss(self, x: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
        # The ELBO's N, which both losses read from the mll.
        self.mll.num_data = self._elbo_num_data()
        if self._direct_loss:
            return elbo.variational_elbo_loss(self.model, self.likelihood, x, z,
                                              self.mll.num_data)
        return -self.mll(self.model(x), z)

    def train(self, steps: int) -> int:
        """Run ``steps`` optimiser steps on minibatches of all beams so far.

        Returns:
            Steps actually taken (0 without data).
        """
        if self._size == 0 or steps <= 0:
            return 0
        # GPyTorch draws from torch's global generator during training; a seeded fork keeps the
        # run reproducible and leaves the caller's generator alone.
        with torch.random.fork_rng():
            torch.manual_seed(int(self._rng.integers(0, 2**31 - 1)))
            return self._train(steps)

    def _train(self, steps: int) -> int:
        self.model.train()
        self.likelihood.train()
        for _ in range(steps):
            x, z = self._minibatch()
            self.optimizer.zero_grad(set_to_none=True)
            if self.natural is not None:
                self.natural.zero_grad(set_to_none=True)
                self.natural.num_data = self._size
            try:
                loss = self._loss(x, z)
            except NotPSDError:
                self.events["cholesky_retries"] += 1
                try:
                    with gpytorch.settings.cholesky_jitter(float_value=self.config.jitter_retry,
                                                           double_value=self.config.jitter_retry):
                        loss = self._loss(x, z)
                except NotPSDError:
                    self._restore()
                    continue
            if not torch.isfinite(loss):
                self.events["nonfinite_losses"] += 1
                self._restore()
                continue
            loss.backward()
            if self.natural is not None:
                self.natural.step()
            self.optimizer.step()
            self._project_inducing()
            self.steps += 1
            if self.steps % _AVERAGE_EVERY == 0:
                self._update_average()
            self.last_loss = float(loss.detach())
            if self.step_observer is not None:
                self.step_observer(self)
            if self.steps % 100 == 0:
                self._good_state = self._state()
        return steps

    def set_variational_optimum(self, bin_side: float = 0.125) -> None:
        """Set q(u) to its closed-form optimum under the training ELBO, in the iterate and the
        average alike: a diagnostic of how far the optimiser is from it (``examples/
        map_at_optimum.py``). Training never calls it: a map kept at its optimum was measured
        less calibrated than the default, not more (docs/design.md, "The map at its optimum").

        The optimum for the averaged inducing points and hyperparameters (what predictions
        use), over every beam so far, each input drawn once from its N(x_j, Omega_j) as a
        training step draws it: the expectation over minibatches of the ELBO's likelihood term
        is ``num_data / N`` times its sum over all beams, so each beam weighs ``num_data / N``.
        Adam's moments of q are cleared: they point at where q was. Natural-gradient maps are
        left alone (their distribution is parameterised otherwise). Does nothing before the
        first beam.

        Args:
            bin_side: the beams are pooled in square bins of this side, in inducing spacings
                ``sqrt(area / num_inducing)`` (the shortest lengthscale allowed), each at its
                centroid with its mean elevation (:meth:`SparsePosterior.from_prior`): exact
                but for the kernel's change across a bin, and it costs the bins' number, not
                the beams'.
        """
        if not (math.isfinite(bin_side) and bin_side > 0):
            raise ConfigError(f"set_variational_optimum: bin_side must be positive, got "
                              f"{bin_side!r}")
        distribution = self.model.variational_strategy._variational_distribution
        if self._size == 0 or not isinstance(
                distribution, gpytorch.variational.CholeskyVariationalDistribution):
            return
        x, y, z, count = self._binned_beams(bin_side)
        posterior = self.posterior(torch.float64)
        weights = count * (self._elbo_num_data() / self._size)
        optimum = posterior.from_prior(x, y, z, posterior.noise, weights)
        mean, factor = distribution.variational_mean, distribution.chol_variational_covar
        with torch.no_grad():
            mean.copy_(optimum.mean_v.to(self.dtype))
            factor.copy_(optimum.chol_s.to(self.dtype))
        prefix = "model.variational_strategy._variational_distribution."
        self._average[prefix + "variational_mean"] = mean.detach().clone()
        self._average[prefix + _CHOLESKY] = _covariance(factor.detach())
        for param in (mean, factor):
            self.optimizer.state.pop(param, None)

    def _binned_beams(self, bin_side: float
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Every beam, its input drawn once, pooled in square bins of ``bin_side`` inducing
        spacings: (k,) centroids x, y in the local frame (m), mean standardised elevations and
        beam counts of the k bins that hold a beam."""
        x0, y0, x1, y1 = self.bounds
        side = bin_side * self.lengthscale_bounds_m[0] / self.scale  # [0]: the spacing
        pad = 4  # bins beyond the box for drawn inputs that fall outside; farther are clipped
        shape = (np.ceil(np.array([x1 - x0, y1 - y0]) / self.scale / side).astype(int)
                 + 2 * pad)
        sums = np.zeros((4, int(np.prod(shape))))
        for start in range(0, self._size, _BIN_CHUNK):
            xy, z = self._draw(np.arange(start, min(start + _BIN_CHUNK, self._size)))
            cell = np.clip(np.floor(xy / side).astype(np.int64) + pad, 0, shape - 1)
            key = cell[:, 0] * shape[1] + cell[:, 1]
            for row, value in enumerate((None, xy[:, 0], xy[:, 1], z)):
                sums[row] += np.bincount(key, value, minlength=sums.shape[1])
        held = sums[0] > 0
        count, sx, sy, sz = sums[:, held]
        return (sx / count * self.scale + self.origin[0], sy / count * self.scale
                + self.origin[1], sz / count, count)

    def _named_parameters(self) -> Iterator[tuple[str, torch.nn.Parameter]]:
        yield from (("model." + n, p) for n, p in self.model.named_parameters())
        yield from (("likelihood." + n, p) for n, p in self.likelihood.named_parameters())

    def _parameters_copy(self) -> dict[str, torch.Tensor]:
        """The parameters, with a Cholesky factor held as the covariance it stands for (a
        factor's columns can flip sign between steps; averaging factors would cancel them)."""
        return {n: _covariance(p.detach()) if n.endswith(_CHOLESKY) else p.detach().clone()
                for n, p in self._named_parameters()}

    def reset_average(self) -> None:
        """Restart the moving average from the current parameters (after setting them by hand)."""
        self._average = self._parameters_copy()
        self._averaged_steps = 0

    def _update_average(self) -> None:
        """Fold the current iterate into the average (every ``_AVERAGE_EVERY`` steps: the
        covariance product costs a 250^3 matrix product)."""
        self._averaged_steps += 1
        # 1/k until the window is full: the average of all iterates so far, unbiased at start.
        weight = max(1.0 - self.config.average_decay**_AVERAGE_EVERY, 1.0 / self._averaged_steps)
        with torch.no_grad():
            for name, param in self._named_parameters():
                value = _covariance(param.detach()) if name.endswith(_CHOLESKY) else param
                self._average[name].lerp_(value, weight)

    @contextlib.contextmanager
    def averaged(self) -> Iterator[None]:
        """Inside this block the model holds the averaged parameters (see the module docstring)."""
        if self.config.average_decay == 0.0:
            yield
            return
        params = dict(self._named_parameters())
        current = {n: p.detach().clone() for n, p in params.items()}
        with torch.no_grad():
            for name, value in self._average.items():
                params[name].copy_(_cholesky(value) if name.endswith(_CHOLESKY) else value)
        try:
            yield
        finally:
            with torch.no_grad():
                for name, value in current.items():
                    params[name].copy_(value)

    def _project_inducing(self) -> None:
        """Put every inducing point back inside its box (its layout cell, or the area's box)."""
        if not self.config.learn_inducing:
            return
        points = self.model.variational_strategy.inducing_points
        low, high = self._inducing_box
        with torch.no_grad():
            points.copy_(torch.maximum(torch.minimum(points, high), low))

    # --- diagnostics (of the averaged parameters, which predictions use) -----------------
    def inducing_points(self) -> np.ndarray:
        """(m, 2) inducing points in the local frame, m."""
        with self.averaged():
            z = self.model.variational_strategy.inducing_points.detach().double().cpu().numpy()
        return z * self.scale + self.origin

    @property
    def lengthscale_m(self) -> float:
        """The Matérn lengthscale in metres."""
        with self.averaged():
            return float(self.model.covar_module.base_kernel.lengthscale.detach()) * self.scale

    @property
    def prior_std_m(self) -> float:
        """Prior standard deviation of unseen seabed, m."""
        with self.averaged():
            outputscale = float(self.model.covar_module.outputscale.detach())
        return math.sqrt(outputscale) * self.output_scale

    @property
    def noise_std_m(self) -> float:
        """The likelihood's noise standard deviation, m."""
        with self.averaged():
            return math.sqrt(float(self.likelihood.noise.detach()[0])) * self.output_scale

    def diagnostics(self) -> dict[str, float]:
        """The share of inducing points inside the area's bounding box and the learned
        hyperparameters in metres (``inducing_inside``, ``lengthscale_m``, ``prior_sigma_m``,
        ``noise_sigma_m``)."""
        return {"inducing_inside": share_inside(self.inducing_points(), self.bounds),
                "lengthscale_m": self.lengthscale_m, "prior_sigma_m": self.prior_std_m,
                "noise_sigma_m": self.noise_std_m}

    def _state(self) -> dict:
        return copy.deepcopy({"model": self.model.state_dict(),
                              "likelihood": self.likelihood.state_dict(),
                              "optimizer": self.optimizer.state_dict()})


    def _restore(self) -> None:
        self.events["restored_states"] += 1
        self.model.load_state_dict(self._good_state["model"])
        self.likelihood.load_state_dict(self._good_state["likelihood"])
        self.optimizer.load_state_dict(self._good_state["optimizer"])

    # --- prediction ---------------------------------------------------------------------
    def posterior(self, dtype: torch.dtype | None = None) -> SparsePosterior:
        """The current posterior, frozen (see :mod:`bathyplan.map.posterior`).

        Args:
            dtype: precision of the posterior's terms (default the model's). Planners use
                float64: where the map is confident the posterior covariance is a small
                difference of large terms, which float32 turns indefinite.

        Before any beam it is the prior.
        """
        dtype = dtype or self.dtype
        strategy = self.model.variational_strategy
        kernel = self.model.covar_module
        with torch.no_grad(), self.averaged():
            z = strategy.inducing_points.detach().to(dtype).clone()
            lengthscale = float(kernel.base_kernel.lengthscale)
            outputscale = float(kernel.outputscale)
            k_uu = matern52(z, z, lengthscale, outputscale)
            # The jitter the model was trained with, whatever precision the posterior uses.
            jitter = gpytorch.settings.variational_cholesky_jitter.value(self.dtype)
            chol = torch.linalg.cholesky(k_uu + jitter * torch.eye(len(z), dtype=dtype,
                                                                   device=z.device))
            dist = strategy._variational_distribution
            if isinstance(dist, gpytorch.variational.CholeskyVariationalDistribution):
                mean_v = dist.variational_mean.detach()
                chol_s = torch.tril(dist.chol_variational_covar.detach())
            else:  # natural parameters: through the distribution they define
                q = dist()
                mean_v = q.mean.detach()
                chol_s = torch.linalg.cholesky(q.covariance_matrix.detach().double()
                                               + 1e-10 * torch.eye(len(z), dtype=torch.float64,
                                                                   device=z.device))
            return SparsePosterior(
                inducing=z, chol_kuu=chol,
                mean_v=mean_v.to(dtype).clone(),
                chol_s=chol_s.to(dtype).clone(),
                lengthscale=lengthscale, outputscale=outputscale,
                constant=0.0,
                noise=float(self.likelihood.noise[0]), origin=self.origin.copy(),
                scale=self.scale,
                output_mean=self.output_mean, output_scale=self.output_scale,
                batch=self.config.prediction_rows())

    def predict(self, x: np.ndarray, y: np.ndarray, include_noise: bool = False
                ) -> tuple[np.ndarray, np.ndarray]:
        """Posterior mean and standard deviation of the elevation at local points, in batches.

        Memory is bounded by ``config.prediction_rows()`` x inducing points, so a million points
        fit. Before any beam it is the prior: the chart's centre and spread.

        Args:
            x, y: local coordinates, m, any matching shape.
            include_noise: add the likelihood's noise to the variance: the uncertainty of the
                depth of a cell, including the structure the map cannot resolve (what map
                products and calibration use; planners use the latent sigma).

        Returns:
            (mean, std) in metres, float64, the shape of ``x``.
        """
        with prediction_settings():
            return self.posterior().predict(x, y, include_noise)

    def predict_mean(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """:meth:`predict`'s mean, to the bit, without the variance's cost (the metrics score
        the mean at every cell and the sigma at fewer; :class:`~bathyplan.survey.settings.
        MetricsConfig`)."""
        with prediction_settings():
            return self.posterior().predict_mean(x, y)

    def predict_gpytorch(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Reference prediction through GPyTorch's own posterior (slow; used to check
        :meth:`predict`)."""
        pts = (np.stack([np.ravel(x), np.ravel(y)], 1) - self.origin) / self.scale
        self.model.eval()
        with prediction_settings(), self.averaged():
            dist = self.model(torch.as_tensor(pts, dtype=self.dtype, device=self.device))
            mean, var = dist.mean.double().cpu().numpy(), dist.variance.double().cpu().numpy()
        self.model.train()
        return (mean * self.output_scale + self.output_mean,
                np.sqrt(var) * self.output_scale)

    def snapshot(self) -> SparsePosterior | None:
        """A frozen float64 posterior for planners, on the CPU, or ``None`` before the first
        beam.

        On the CPU whatever the map's device: planners evaluate a few hundred points at a time
        and BoTorch's optimiser steps through SciPy on the CPU, so a GPU would only add
        transfers (docs/design.md, "Map").
        """
        if self.first_beams_mean is None:
            return None
        return self.posterior(torch.float64).to(torch.device("cpu"))

    # --- persistence --------------------------------------------------------------------
    def state_dict(self) -> dict:
        """Everything needed to predict again: the averaged model and likelihood (what
        predictions use) and the normalisation."""
        with self.averaged():
            model, likelihood = (copy.deepcopy(m.state_dict()) for m in (self.model,
                                                                           self.likelihood))
        return {"model": model, "likelihood": likelihood,
                "origin": self.origin.tolist(), "scale": self.scale,
                "output_mean": self.output_mean, "output_scale": self.output_scale,
                "first_beams_mean": self.first_beams_mean,
                "average": {k: v.clone() for k, v in self._average.items()},
                "num_data": self._size, "steps": self.steps}

    def save(self, path: str | Path) -> None:
        """Write :meth:`state_dict` with ``torch.save``."""
        torch.save(self.state_dict(), path)

    def load(self, path: str | Path) -> None:
        """Restore a state written by :meth:`save` (same area and configuration).

        Raises:
            DataError: the file is missing, truncated, or not such a state.
        """
        try:
            state = torch.load(path, map_location=self.device, weights_only=True)
            self.model.load_state_dict(state["model"])
            self.likelihood.load_state_dict(state["likelihood"])
            self.origin = np.asarray(state["origin"], dtype=np.float64)
            self.scale = float(state["scale"])
            self.output_mean = float(state["output_mean"])
            self.output_scale = float(state["output_scale"])
            self.first_beams_mean = state.get("first_beams_mean")
            self.steps = int(state["steps"])
        except (OSError, EOFError, RuntimeError, KeyError, TypeError, ValueError,
                pickle.UnpicklingError) as exc:
            # torch.load raises all of these for truncated, foreign or mismatched files.
            raise DataError(f"{path}: not a map state of this area and configuration "
                            f"({type(exc).__name__})") from None
        self.reset_average()
        if "average" in state:  # the exact average, so that predictions match bit for bit
            self._average = {k: v.to(self.device, self.dtype) for k, v in state["average"].items()}


_CHOLESKY = "chol_variational_covar"
_AVERAGE_EVERY = 5
_CACHE_ENTRIES = 512_000  # float64 entries of a CPU prediction batch: 4 MB
_BIN_CHUNK = 262_144  # beams drawn at a time when binning them (memory, not arithmetic)


def share_inside(points: np.ndarray, bounds: tuple[float, float, float, float]) -> float:
    """Share of (n, 2) local points inside a bounding box (x0, y0, x1, y1).

    A tolerance of 1e-4 of the box absorbs the float32 rounding of points projected onto its
    edge.
    """
    x0, y0, x1, y1 = bounds
    tol = 1e-4 * max(x1 - x0, y1 - y0)
    inside = ((points[:, 0] >= x0 - tol) & (points[:, 0] <= x1 + tol)
              & (points[:, 1] >= y0 - tol) & (points[:, 1] <= y1 + tol))
    return float(np.mean(inside))


def _covariance(factor: torch.Tensor) -> torch.Tensor:
    lower = torch.tril(factor)
    return lower @ lower.mT


def _cholesky(covariance: torch.Tensor) -> torch.Tensor:
    """Lower factor of an averaged covariance, in float64 with escalating jitter (an average of
    float32 products can be singular to rounding)."""
    cov = covariance.double()
    eye = torch.eye(cov.shape[-1], dtype=cov.dtype, device=cov.device)
    scale = float(torch.diagonal(cov).mean())
    for jitter in (0.0, 1e-10, 1e-8, 1e-6, 1e-4):
        factor, info = torch.linalg.cholesky_ex(cov + jitter * scale * eye)
        if int(info) == 0:
            return factor.to(covariance.dtype)
    raise NotPSDError("the averaged variational covariance is not positive definite")


def _grid_layout(count: int, width: float, height: float) -> tuple[np.ndarray, np.ndarray]:
    """``count`` points on a regular grid over the unit box scaled to ``width x height``.

    Returns:
        (count, 2) points in [0, 1]^2 (cell centres of an nx x ny grid of the box's aspect; the
        few surplus cells of the grid are dropped evenly), and the (2,) cell size in the same
        units.
    """
    nx = max(1, round(math.sqrt(count * width / height)))
    ny = max(1, math.ceil(count / nx))
    gx, gy = np.meshgrid((np.arange(nx) + 0.5) / nx, (np.arange(ny) + 0.5) / ny)
    points = np.column_stack([gx.ravel(), gy.ravel()])
    keep = np.round(np.linspace(0, len(points) - 1, count)).astype(int)
    return points[keep], np.array([1.0 / nx, 1.0 / ny])


def _inducing_box(home: np.ndarray, cell: np.ndarray, extent: np.ndarray, travel: float,
                  margin: float, dtype: torch.dtype, device: torch.device
                  ) -> tuple[torch.Tensor, torch.Tensor]:
    """Per-point (m, 2) lower and upper bounds of the learned inducing points (normalised
    units): ``travel`` cells around each point's home, inside the area's box grown by ``margin``.
    """
    reach = travel * cell if math.isfinite(travel) else np.full(2, np.inf)
    low, high = home - reach, home + reach
    # Cells on the box's edge may reach out by the margin.
    low = np.where(low <= 1e-9, -margin, low)
    high = np.where(high >= extent - 1e-9, extent + margin, high)
    return (torch.as_tensor(low, dtype=dtype, device=device),
            torch.as_tensor(high, dtype=dtype, device=device))


def _grow(array: np.ndarray, capacity: int, size: int) -> np.ndarray:
    grown = np.empty((capacity, *array.shape[1:]), array.dtype)
    grown[:size] = array[:size]
    return grown
