"""Online SVGP map with uncertain inputs (SPEC §3, the paper's Eq. 2).

Model: a GPyTorch ``ApproximateGP`` with ``num_inducing`` learned inducing points initialised by a
scrambled Sobol sequence over the survey area, a whitened ``VariationalStrategy`` with a
``CholeskyVariationalDistribution``, a constant mean, ``ScaleKernel(MaternKernel(nu=2.5))`` and a
Gaussian likelihood.

Normalisation: inputs are mapped to the survey area's bounding box by one isotropic scale (the box's
longer side maps to 1, so the Matérn lengthscale is isotropic in metres), never raw projected
coordinates; outputs are standardised with the mean and standard deviation of the first beams the
map receives (with a floor of ``min_output_scale`` metres so a flat start does not blow up).

Training: Adam on the minibatch ELBO with M beams drawn uniformly from all N_t beams so far and
``num_data = N_t`` (not M); each step draws every input afresh from ``N(x_j, Omega_j)`` (uncertain
inputs; switch off with ``uncertain_inputs = False``).

Robustness: a Cholesky failure is retried once with a larger jitter; a failure that persists, or a
non-finite loss, restores the last good state. Beams with non-finite values or a depth outside the
ground truth's range by more than ``depth_margin`` are rejected at ingestion. Every such event is
counted in :attr:`OnlineMap.events`.
"""

from __future__ import annotations

import contextlib
import copy
import math
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import gpytorch
import linear_operator
import numpy as np
import torch
from linear_operator.utils.errors import NotPSDError
from scipy.stats import qmc

from bathyplan.errors import ConfigError
from bathyplan.map.posterior import SparsePosterior, matern52
from bathyplan.world.area import SurveyArea


@dataclass(frozen=True)
class MapConfig:
    """SVGP-UI map settings.

    Attributes:
        num_inducing: inducing points (paper: 250).
        minibatch: beams per training step, M (paper: 1024).
        learning_rate: Adam's step size.
        steps_per_second: optimiser steps per simulated second of survey.
        uncertain_inputs: draw each input from N(x_j, Omega_j) at every step.
        initial_lengthscale: initial Matérn lengthscale, m.
        min_output_scale: floor of the output standardisation's scale, m.
        depth_margin: beams deeper or shallower than the ground truth's range by more than this
            are rejected, m.
        jitter_retry: Cholesky jitter of the retry after a failure.
        device: torch device (``cpu``, ``cuda``, ...).
        dtype: ``float32`` or ``float64``.
        prediction_batch: points per batch when predicting.
    """

    num_inducing: int = 250
    minibatch: int = 1024
    learning_rate: float = 0.02
    steps_per_second: float = 2.0
    uncertain_inputs: bool = True
    initial_lengthscale: float = 10.0
    min_output_scale: float = 0.5
    depth_margin: float = 10.0
    jitter_retry: float = 1e-3
    device: str = "cpu"
    dtype: str = "float32"
    prediction_batch: int = 65_536

    def __post_init__(self) -> None:
        for name in ("num_inducing", "minibatch", "prediction_batch"):
            value = getattr(self, name)
            if not isinstance(value, int) or value < 1:
                raise ConfigError(f"MapConfig.{name} must be a positive integer, got {value!r}")
        for name in ("learning_rate", "initial_lengthscale", "min_output_scale", "jitter_retry"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ConfigError(f"MapConfig.{name} must be positive, got {value!r}")
        if not (math.isfinite(self.steps_per_second) and self.steps_per_second >= 0):
            raise ConfigError("MapConfig.steps_per_second must be non-negative")
        if self.dtype not in ("float32", "float64"):
            raise ConfigError(f"MapConfig.dtype must be float32 or float64, got {self.dtype!r}")
        try:
            torch.device(self.device)
        except RuntimeError:
            raise ConfigError(f"unknown torch device {self.device!r}") from None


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


class _SVGP(gpytorch.models.ApproximateGP):
    def __init__(self, inducing_points: torch.Tensor, lengthscale: float) -> None:
        distribution = gpytorch.variational.CholeskyVariationalDistribution(
            inducing_points.size(0))
        strategy = gpytorch.variational.VariationalStrategy(
            self, inducing_points, distribution, learn_inducing_locations=True)
        super().__init__(strategy)
        self.mean_module = gpytorch.means.ConstantMean()
        self.covar_module = gpytorch.kernels.ScaleKernel(gpytorch.kernels.MaternKernel(nu=2.5))
        self.covar_module.base_kernel.lengthscale = lengthscale

    def forward(self, x: torch.Tensor) -> gpytorch.distributions.MultivariateNormal:
        return gpytorch.distributions.MultivariateNormal(self.mean_module(x), self.covar_module(x))


class OnlineMap:
    """The SVGP-UI map of one survey, trained online from a growing set of beams.

    Args:
        area: the survey area (defines the input normalisation and the inducing points' start).
        config: map settings.
        depth_range: (lowest, highest) plausible elevation, m; beams outside it by more than
            ``config.depth_margin`` are rejected.
        seed: seeds the inducing-point layout, the minibatches and the input draws.
    """

    def __init__(
        self,
        area: SurveyArea,
        config: MapConfig | None = None,
        depth_range: tuple[float, float] = (-math.inf, math.inf),
        seed: int = 0,
    ) -> None:
        self.config = config or MapConfig()
        cfg = self.config
        self.device = torch.device(cfg.device)
        self.dtype = torch.float32 if cfg.dtype == "float32" else torch.float64
        x0, y0, x1, y1 = area.bounds
        self.origin = np.array([x0, y0], dtype=np.float64)
        self.scale = float(max(x1 - x0, y1 - y0))
        self.depth_range = depth_range
        self._rng = np.random.default_rng(seed)

        sobol = qmc.Sobol(d=2, scramble=True, seed=seed).random(2 ** math.ceil(math.log2(cfg.num_inducing)))[
            : cfg.num_inducing]
        extent = np.array([x1 - x0, y1 - y0]) / self.scale
        inducing = torch.as_tensor(sobol * extent, dtype=self.dtype)
        # GPyTorch initialises the variational mean from torch's global generator: seed a fork.
        with torch.random.fork_rng():
            torch.manual_seed(seed)
            self.model = _SVGP(inducing, cfg.initial_lengthscale / self.scale).to(
                self.device, self.dtype)
        self.likelihood = gpytorch.likelihoods.GaussianLikelihood().to(self.device, self.dtype)
        self.likelihood.noise = 0.01
        self.mll = gpytorch.mlls.VariationalELBO(self.likelihood, self.model, num_data=1)
        self.optimizer = torch.optim.Adam(
            [*self.model.parameters(), *self.likelihood.parameters()], lr=cfg.learning_rate)
        self.output_mean: float | None = None
        self.output_scale = 1.0

        self._x = np.empty((0, 2), np.float32)  # normalised inputs
        self._z = np.empty(0, np.float32)  # standardised later; raw elevations here
        self._omega = np.empty((0, 3), np.float32)
        self._size = 0
        self.steps = 0
        self.events = {"rejected_beams": 0, "cholesky_retries": 0, "restored_states": 0,
                       "nonfinite_losses": 0}
        self.last_loss = math.nan
        self._good_state = self._state()

    # --- data ---------------------------------------------------------------------------
    @property
    def num_data(self) -> int:
        """N_t: beams ingested so far."""
        return self._size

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
        if self.output_mean is None:
            self.output_mean = float(z[ok].mean())
            self.output_scale = max(float(z[ok].std()), self.config.min_output_scale)
        xy = (np.stack([x[ok], y[ok]], 1) - self.origin) / self.scale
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

    # --- training -----------------------------------------------------------------------
    def _minibatch(self) -> tuple[torch.Tensor, torch.Tensor]:
        idx = self._rng.integers(0, self._size, size=min(self.config.minibatch, self._size))
        xy = self._x[idx].astype(np.float64)
        if self.config.uncertain_inputs:
            a, b, c = (self._omega[idx, k].astype(np.float64) for k in range(3))
            l11 = np.sqrt(a)
            l21 = np.divide(b, l11, out=np.zeros_like(b), where=l11 > 0)
            l22 = np.sqrt(np.clip(c - l21**2, 0.0, None))
            eps = self._rng.standard_normal((len(idx), 2))
            xy = xy + np.stack([l11 * eps[:, 0], l21 * eps[:, 0] + l22 * eps[:, 1]], 1)
        z = (self._z[idx] - self.output_mean) / self.output_scale
        return (torch.as_tensor(xy, dtype=self.dtype, device=self.device),
                torch.as_tensor(z, dtype=self.dtype, device=self.device))

    def _loss(self, x: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
        self.mll.num_data = self._size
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
            self.optimizer.step()
            self.steps += 1
            self.last_loss = float(loss.detach())
            if self.steps % 100 == 0:
                self._good_state = self._state()
        return steps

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

        Before any beam the output offset is unknown and predictions are NaN.
        """
        dtype = dtype or self.dtype
        strategy = self.model.variational_strategy
        kernel = self.model.covar_module
        with torch.no_grad():
            z = strategy.inducing_points.detach().to(dtype).clone()
            lengthscale = float(kernel.base_kernel.lengthscale)
            outputscale = float(kernel.outputscale)
            k_uu = matern52(z, z, lengthscale, outputscale)
            # The jitter the model was trained with, whatever precision the posterior uses.
            jitter = gpytorch.settings.variational_cholesky_jitter.value(self.dtype)
            chol = torch.linalg.cholesky(k_uu + jitter * torch.eye(len(z), dtype=dtype,
                                                                   device=z.device))
            dist = strategy._variational_distribution
            return SparsePosterior(
                inducing=z, chol_kuu=chol,
                mean_v=dist.variational_mean.detach().to(dtype).clone(),
                chol_s=torch.tril(dist.chol_variational_covar.detach()).to(dtype).clone(),
                lengthscale=lengthscale, outputscale=outputscale,
                constant=float(self.model.mean_module.constant),
                noise=float(self.likelihood.noise[0]), origin=self.origin.copy(),
                scale=self.scale,
                output_mean=self.output_mean if self.output_mean is not None else math.nan,
                output_scale=self.output_scale, batch=self.config.prediction_batch)

    def predict(self, x: np.ndarray, y: np.ndarray, include_noise: bool = False
                ) -> tuple[np.ndarray, np.ndarray]:
        """Posterior mean and standard deviation of the elevation at local points, in batches.

        Memory is bounded by ``config.prediction_batch`` x inducing points, so a million points
        fit. Before any beam the mean is NaN (the output offset is not known yet).

        Args:
            x, y: local coordinates, m, any matching shape.
            include_noise: add the likelihood's noise to the variance.

        Returns:
            (mean, std) in metres, float64, the shape of ``x``.
        """
        with prediction_settings():
            return self.posterior().predict(x, y, include_noise)

    def predict_gpytorch(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Reference prediction through GPyTorch's own posterior (slow; used to check
        :meth:`predict`)."""
        pts = (np.stack([np.ravel(x), np.ravel(y)], 1) - self.origin) / self.scale
        self.model.eval()
        with prediction_settings():
            dist = self.model(torch.as_tensor(pts, dtype=self.dtype, device=self.device))
            mean, var = dist.mean.double().cpu().numpy(), dist.variance.double().cpu().numpy()
        self.model.train()
        return (mean * self.output_scale + (self.output_mean or 0.0),
                np.sqrt(var) * self.output_scale)

    def snapshot(self) -> SparsePosterior | None:
        """A frozen float64 posterior for planners, or ``None`` before the first beam."""
        return self.posterior(torch.float64) if self.output_mean is not None else None

    # --- persistence --------------------------------------------------------------------
    def state_dict(self) -> dict:
        """Everything needed to predict again: model, likelihood and normalisation."""
        return {"model": self.model.state_dict(), "likelihood": self.likelihood.state_dict(),
                "origin": self.origin.tolist(), "scale": self.scale,
                "output_mean": self.output_mean, "output_scale": self.output_scale,
                "num_data": self._size, "steps": self.steps}

    def save(self, path: str | Path) -> None:
        """Write :meth:`state_dict` with ``torch.save``."""
        torch.save(self.state_dict(), path)

    def load(self, path: str | Path) -> None:
        """Restore a state written by :meth:`save` (same area and configuration)."""
        state = torch.load(path, map_location=self.device, weights_only=True)
        self.model.load_state_dict(state["model"])
        self.likelihood.load_state_dict(state["likelihood"])
        self.origin = np.asarray(state["origin"], dtype=np.float64)
        self.scale = float(state["scale"])
        self.output_mean = state["output_mean"]
        self.output_scale = float(state["output_scale"])
        self.steps = int(state["steps"])


def _grow(array: np.ndarray, capacity: int, size: int) -> np.ndarray:
    grown = np.empty((capacity, *array.shape[1:]), array.dtype)
    grown[:size] = array[:size]
    return grown
