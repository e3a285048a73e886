"""Layer-1 acquisition with BoTorch on the frozen SVGP posterior.

:class:`PosteriorModel` exposes a :class:`~bathyplan.map.posterior.SparsePosterior` as a BoTorch
``Model`` in the map's relative units (unseen seabed: mean 0, sigma 1; see
:mod:`bathyplan.map.posterior`), so BoTorch's ``UpperConfidenceBound`` (myopic) and
``qUpperConfidenceBound`` (the paper's Eq. 5, batch of q) rank unsurveyed seabed above surveyed
seabed. They are optimised with ``optimize_acqf`` over a rectangular region in metres, with a
disc around the vehicle excluded through BoTorch's ``PenalizedAcquisitionFunction``: a viewpoint
on top of the vehicle would make the Dubins path a loop.
"""

from __future__ import annotations

import functools
import inspect
import warnings
from collections.abc import Callable
from typing import Any

import numpy as np
import torch
from botorch.acquisition import AcquisitionFunction, UpperConfidenceBound, qUpperConfidenceBound
from botorch.acquisition.penalized import PenalizedAcquisitionFunction
from botorch.models.model import Model
from botorch.optim import optimize_acqf
from botorch.posteriors.gpytorch import GPyTorchPosterior
from botorch.sampling import SobolQMCNormalSampler
from gpytorch.distributions import MultivariateNormal
from linear_operator.utils.cholesky import psd_safe_cholesky
from linear_operator.utils.warnings import NumericalWarning

from bathyplan.map.base import MapPosterior
from bathyplan.planners.failsafe import OptimiserLog, PlanningFailure
from bathyplan.planners.value import ucb_mean_term


class DenseGPyTorchPosterior(GPyTorchPosterior):
    """A single-output ``GPyTorchPosterior`` whose samples come from a plain Cholesky factor.

    GPyTorch draws ``mean + root @ base`` through linear_operator's root decomposition and its
    ``Matmul`` autograd function, whose overhead was a quarter of a qUCB evaluation on the
    planner's q x q covariances (``benchmarks/bench_planner.py``). The same Cholesky
    (``psd_safe_cholesky``, the factor the root decomposition takes) and the same products,
    on plain tensors, give the same samples and gradients to the bit.
    """

    def rsample_from_base_samples(self, sample_shape: torch.Size, base_samples: torch.Tensor
                                  ) -> torch.Tensor:
        """Samples ``sample_shape x batch x q x 1`` from base samples of the same shape."""
        if base_samples.shape[: len(sample_shape)] != sample_shape:
            raise RuntimeError(f"`sample_shape` disagrees with shape of `base_samples`. Got "
                               f"{sample_shape=} and {base_samples.shape=}.")
        loc = self.distribution.loc
        root = _covariance_root(self.distribution.covariance_matrix)
        shape = base_samples.shape[: base_samples.dim() - loc.dim()]
        # (n, *batch, q) -> (*batch, q, n), as gpytorch's MultivariateNormal.rsample orders it.
        base = base_samples.reshape(-1, *loc.shape).permute(*range(1, loc.dim() + 1), 0)
        samples = root @ base + loc.unsqueeze(-1)
        # Contiguous, as gpytorch returns them: the acquisition's means over the samples then
        # add in the same order, and so round the same.
        samples = samples.permute(-1, *range(loc.dim())).contiguous()
        return samples.view(shape + loc.shape).unsqueeze(-1)


def _covariance_root(covariance: torch.Tensor) -> torch.Tensor:
    """A root R, R R^T = covariance (..., q, q), as linear_operator's ``root_decomposition``
    takes it: Cholesky with escalating jitter, else (a batch with coincident points) the
    eigen-decomposition in float64 with negative eigenvalues cut, under the same warning."""
    if covariance.shape[-1] == 1:
        return covariance.sqrt()
    try:
        return psd_safe_cholesky(covariance).contiguous()
    except RuntimeError as exc:  # NotPSDError: still not PD at the largest jitter
        warnings.warn(f"Runtime Error when computing Cholesky decomposition: {exc}. Using "
                      f"symeig method.", NumericalWarning, stacklevel=2)
        evals, evecs = torch.linalg.eigh(covariance.to(torch.float64))
        evals, evecs = evals.clamp_min(0.0).to(covariance.dtype), evecs.to(covariance.dtype)
        return evecs * evals.sqrt().unsqueeze(-2)


class PosteriorModel(Model):
    """A single-output BoTorch model backed by a frozen sparse posterior (relative units), its
    mean passed through the UCB's mean term (:func:`~bathyplan.planners.value.ucb_mean_term`).

    ``posterior_class`` wraps the joint normal: :class:`DenseGPyTorchPosterior` (BoTorch's
    ``GPyTorchPosterior`` gives the same samples, slower; ``benchmarks/bench_planner.py``
    times both). With ``closed_form_gradient`` the built-in map's joint posterior is
    differentiated in closed form (:meth:`~bathyplan.map.posterior.SparsePosterior.joint`)."""

    posterior_class: type[GPyTorchPosterior] = DenseGPyTorchPosterior

    def __init__(self, posterior: MapPosterior, jitter: float = 1e-6,
                 mean_term: str = "none", closed_form_gradient: bool = False) -> None:
        super().__init__()
        self._posterior = posterior
        self._jitter = jitter
        self._mean_term = mean_term
        joint: Any = posterior.joint_relative  # the protocol's signature has no such argument
        self._joint: Callable[[torch.Tensor], tuple[torch.Tensor, torch.Tensor]] = joint
        # A plug-in map's posterior without the argument is differentiated by autograd.
        if closed_form_gradient and "closed_form_gradient" in inspect.signature(joint).parameters:
            self._joint = functools.partial(joint, closed_form_gradient=True)

    @property
    def num_outputs(self) -> int:
        return 1

    @property
    def batch_shape(self) -> torch.Size:
        return torch.Size()

    def posterior(self, X: torch.Tensor, output_indices=None, observation_noise=False,
                  posterior_transform=None, **kwargs) -> GPyTorchPosterior:
        mean, cov = self._joint(X)
        mean = ucb_mean_term(mean, self._mean_term)
        eye = torch.eye(cov.shape[-1], dtype=cov.dtype, device=cov.device)
        return self.posterior_class(MultivariateNormal(mean, cov + self._jitter * eye))


class DiscPenalty(torch.nn.Module):
    """Penalty of points inside a disc: sum over the batch of ``max(0, 1 - d / radius)``.

    Maps (b, q, 2) candidates to (b,); zero outside the disc, 1 per point at its centre.
    """

    centre: torch.Tensor

    def __init__(self, centre: tuple[float, float], radius: float) -> None:
        super().__init__()
        self.register_buffer("centre", torch.tensor(centre, dtype=torch.float64))
        self.radius = float(radius)

    def forward(self, X: torch.Tensor) -> torch.Tensor:
        distance = torch.linalg.vector_norm(X - self.centre.to(X), dim=-1)
        return torch.clamp(1.0 - distance / self.radius, min=0.0).sum(-1)


def optimise_ucb(
    posterior: MapPosterior, bounds: np.ndarray, beta: float, q: int, seed: int,
    num_restarts: int = 4, raw_samples: int = 128, maxiter: int = 50, mc_samples: int = 128,
    exclude: tuple[float, float, float] | None = None, mean_term: str = "none",
    log: OptimiserLog | None = None, pending: np.ndarray | None = None,
    mc_ftol: float = 0.0, closed_form_gradient: bool = False,
) -> tuple[np.ndarray, float]:
    """Maximise UCB (q = 1, analytic) or qUCB (q > 1, or any q beside pending points, Monte
    Carlo) over a box.

    Args:
        bounds: [[x_min, y_min], [x_max, y_max]] in local metres.
        seed: seeds the raw-sample initialisation and the QMC sampler. BoTorch then picks
            the restarts among the raw samples with torch's global generator: the
            planners seed that once per plan (``_BOPlanner.plan``); a caller who wants
            the same result twice seeds it too.
        exclude: (x, y, radius) of a disc the candidates must avoid; candidates the optimiser
            still leaves inside it are dropped.
        mean_term: the UCB's mean term (:data:`~bathyplan.planners.settings.MEAN_TERMS`).
        log: counts the optimisation and BoTorch's retries of it.
        pending: (k, 2) points already in the batch: the q new ones are optimised jointly with
            them (BoTorch's ``X_pending``), so they go where those points leave value.
        mc_ftol: with a Monte Carlo acquisition (qUCB), L-BFGS-B stops once an iteration
            improves it by less than this share of its value (0: L-BFGS-B's own tolerance,
            2.2e-9). The analytic UCB is exact and always keeps L-BFGS-B's own.
        closed_form_gradient: the joint posterior's gradient in closed form
            (:meth:`~bathyplan.map.posterior.SparsePosterior.joint`); a map posterior without
            that argument is differentiated by autograd.

    Returns:
        (k, 2) candidates, k <= q (points inside the excluded disc dropped), and the
        acquisition value.

    Raises:
        PlanningFailure: the optimisation did not produce finite candidates.
    """
    model = PosteriorModel(posterior, mean_term=mean_term,
                           closed_form_gradient=closed_form_gradient)
    acquisition: AcquisitionFunction
    has_pending = pending is not None and len(pending) > 0
    options: dict[str, Any] = {"maxiter": maxiter, "seed": seed}
    if q == 1 and not has_pending:
        acquisition = UpperConfidenceBound(model, beta=beta)
    else:
        if mc_ftol > 0:
            # L-BFGS-B takes either factr (its default, 1e7 machine epsilons) or ftol.
            options.update(ftol=mc_ftol, factr=None)
        sampler = SobolQMCNormalSampler(sample_shape=torch.Size([mc_samples]), seed=seed)
        acquisition = qUpperConfidenceBound(
            model, beta=beta, sampler=sampler,
            X_pending=torch.as_tensor(pending, dtype=torch.float64) if has_pending else None)
    if exclude is not None:
        # Worth more than any UCB gain: at the disc's centre a point loses 2 (1 + sqrt(beta)).
        acquisition = PenalizedAcquisitionFunction(
            acquisition, DiscPenalty(exclude[:2], exclude[2]), 2.0 * (1.0 + beta**0.5))
    box = torch.as_tensor(bounds, dtype=torch.float64)
    with (log or OptimiserLog()).acquisition(acquisition):
        candidates, value = optimize_acqf(
            acquisition, bounds=box, q=q, num_restarts=num_restarts, raw_samples=raw_samples,
            options=options)
    result = candidates.detach().cpu().numpy().reshape(q, 2)
    if value is None or not np.isfinite(result).all() or not torch.isfinite(value).all():
        raise PlanningFailure("acquisition optimisation returned non-finite candidates")
    if exclude is not None:
        result = result[np.hypot(result[:, 0] - exclude[0], result[:, 1] - exclude[1])
                        >= exclude[2]]
    return result, float(value)
