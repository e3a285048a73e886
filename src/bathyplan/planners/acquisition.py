"""Layer-1 acquisition with BoTorch on the frozen SVGP posterior.

:class:`PosteriorModel` exposes a :class:`~bathyplan.map.posterior.SparsePosterior` as a BoTorch
``Model`` in the map's relative units (unseen seabed: mean 0, sigma 1; see
:mod:`bathyplan.map.posterior`), so BoTorch's ``UpperConfidenceBound`` (myopic) and
``qUpperConfidenceBound`` (the paper's Eq. 5, batch of q) rank unsurveyed seabed above surveyed
seabed. They are optimised with ``optimize_acqf`` over a rectangular region in metres, with a
disc around the vehicle excluded through BoTorch's ``PenalizedAcquisitionFunction``: a viewpoint
on top of the vehicle would make the Dubins path a loop. The penalised qUCB is evaluated by
:class:`PenalisedQUCB`, the same operations as BoTorch's classes on plain tensors, so the same
values and gradients to the bit at about four fifths of the time per evaluation.
"""

from __future__ import annotations

import functools
import inspect
import math
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from botorch.acquisition import AcquisitionFunction, UpperConfidenceBound
from botorch.acquisition.penalized import PenalizedAcquisitionFunction
from botorch.models.model import Model
from botorch.optim import optimize_acqf
from botorch.optim.batched_lbfgs_b import fmin_l_bfgs_b_batched
from botorch.optim.initializers import gen_batch_initial_conditions
from botorch.posteriors.gpytorch import GPyTorchPosterior
from botorch.utils.sampling import draw_sobol_normal_samples
from gpytorch.distributions import MultivariateNormal
from linear_operator.utils.cholesky import psd_safe_cholesky
from linear_operator.utils.warnings import NumericalWarning

from bathyplan.map.base import MapPosterior
from bathyplan.map.posterior import PosteriorStack, SparsePosterior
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
        return _draws(loc, root, base_samples).unsqueeze(-1)


def _draws(loc: torch.Tensor, root: torch.Tensor, base_samples: torch.Tensor) -> torch.Tensor:
    """``loc + root @ base`` for each base sample, ordered as GPyTorch orders its samples.

    Args:
        loc: (*batch, q) means.
        root: (*batch, q, q) roots of the covariances.
        base_samples: (*sample_shape, *batch, q) standard normal samples.

    Returns:
        (*sample_shape, *batch, q) samples, contiguous.
    """
    shape = base_samples.shape[: base_samples.dim() - loc.dim()]
    # (n, *batch, q) -> (*batch, q, n), as gpytorch's MultivariateNormal.rsample orders it.
    base = base_samples.reshape(-1, *loc.shape).permute(*range(1, loc.dim() + 1), 0)
    samples = root @ base + loc.unsqueeze(-1)
    # Contiguous, as gpytorch returns them: the acquisition's means over the samples then
    # add in the same order, and so round the same.
    samples = samples.permute(-1, *range(loc.dim())).contiguous()
    return samples.view(shape + loc.shape)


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


_JITTER = 1e-6
"""Added to the diagonal of every joint covariance the acquisitions sample through."""


class PosteriorModel(Model):
    """A single-output BoTorch model backed by a frozen sparse posterior (relative units), its
    mean passed through the UCB's mean term (:func:`~bathyplan.planners.value.ucb_mean_term`).

    ``posterior_class`` wraps the joint normal: :class:`DenseGPyTorchPosterior` (BoTorch's
    ``GPyTorchPosterior`` gives the same samples, slower; ``benchmarks/bench_planner.py``
    times both). With ``closed_form_gradient`` the built-in map's joint posterior is
    differentiated in closed form (:meth:`~bathyplan.map.posterior.SparsePosterior.joint`)."""

    posterior_class: type[GPyTorchPosterior] = DenseGPyTorchPosterior

    def __init__(self, posterior: MapPosterior, jitter: float = _JITTER,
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
        return self.posterior_class(MultivariateNormal(*self.joint_normal(X)))

    def joint_normal(self, X: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The joint normal that :meth:`posterior` wraps: the mean (..., q) through the mean
        term and the covariance (..., q, q) with the jitter on its diagonal."""
        mean, cov = self._joint(X)
        mean = ucb_mean_term(mean, self._mean_term)
        eye = torch.eye(cov.shape[-1], dtype=cov.dtype, device=cov.device)
        return mean, cov + self._jitter * eye


def disc_penalty(points: torch.Tensor, centre: torch.Tensor,
                 radius: float | torch.Tensor) -> torch.Tensor:
    """Sum over the batch of ``max(0, 1 - d / radius)``, d a point's distance to the centre.

    Args:
        points: (..., q, 2) candidates, m.
        centre: the disc's centre, broadcastable against ``points``: (2,), or (..., 1, 2) for
            one disc per batch.
        radius: the disc's radius, m: a float, or (..., 1) for one disc per batch.

    Returns:
        (...,) penalties: zero outside the disc, 1 per point at its centre.
    """
    distance = torch.linalg.vector_norm(points - centre, dim=-1)
    return torch.clamp(1.0 - distance / radius, min=0.0).sum(-1)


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
        return disc_penalty(X, self.centre.to(X), self.radius)


class PenalisedQUCB(AcquisitionFunction):
    """BoTorch's qUCB (Eq. 5) less the disc penalty, computed on plain tensors, to the bit.

    The same operations, in the same order, as ``PenalizedAcquisitionFunction(
    qUpperConfidenceBound(model, beta, sampler=SobolQMCNormalSampler(mc_samples, seed),
    X_pending=pending), DiscPenalty(centre, radius), weight)`` with the model's
    :class:`DenseGPyTorchPosterior`: the same values and gradients to the bit
    (``tests/planners/test_acquisition.py``), so the same decisions. Why by hand: on the
    planner's few points the sampler's, the distribution's and the decorators' per-call
    machinery was about a fifth of an evaluation, and an optimisation makes about 40 of them
    (``benchmarks/bench_planner.py`` times both).

    Args:
        model: the map as a BoTorch model.
        beta: the UCB's beta.
        mc_samples: Sobol normal samples (BoTorch's ``SobolQMCNormalSampler``).
        seed: the sampler's seed.
        pending: (k, 2) points already in the batch (BoTorch's ``X_pending``), or None.
        exclude: (x, y, radius) of the penalised disc, or None.
        weight: the penalty's weight.
    """

    def __init__(self, model: PosteriorModel, beta: float, mc_samples: int, seed: int,
                 pending: torch.Tensor | None = None,
                 exclude: tuple[float, float, float] | None = None, weight: float = 0.0
                 ) -> None:
        super().__init__(model)
        self._normal = model.joint_normal
        self._beta_prime = math.sqrt(beta * math.pi / 2)
        self._mc_samples = mc_samples
        self._seed = seed
        self._pending = pending
        self._penalty = None if exclude is None else DiscPenalty(exclude[:2], exclude[2])
        self._weight = weight
        self._base: torch.Tensor | None = None

    def forward(self, X: torch.Tensor) -> torch.Tensor:
        """Values (b,) at (b, q, 2) points, m (or (q, 2): one batch, as BoTorch's t-batch
        transform reads it)."""
        points = X if X.dim() > 2 else X.unsqueeze(0)
        if self._pending is not None:
            pending = self._pending.to(points).expand(*points.shape[:-2], *self._pending.shape)
            points = torch.cat([points, pending], dim=-2)
        mean, covariance = self._normal(points)
        # GPyTorch's MultivariateNormal of a dense covariance holds torch's Cholesky factor of
        # it and, once BoTorch's sampler has asked for its lazy form, returns the covariance as
        # that factor times its transpose: the samples' root is taken of that product.
        scale_tril = torch.linalg.cholesky(covariance)
        root = _covariance_root(torch.matmul(scale_tril, scale_tril.mT))
        draws = _draws(mean, root, self._base_samples(mean).expand(
            self._mc_samples, *mean.shape))
        average = draws.mean(dim=0)
        ucb = average + self._beta_prime * (draws - average).abs()
        value = torch.mean(torch.amax(ucb, dim=-1), dim=(0,))
        if self._penalty is None:
            return value
        return value - self._weight * self._penalty(X)

    def _base_samples(self, mean: torch.Tensor) -> torch.Tensor:
        """(n, 1, q) Sobol normal samples, as ``SobolQMCNormalSampler`` draws them for q points
        (a new draw, from the next seed, when q changes)."""
        q = mean.shape[-1]
        if self._base is None or self._base.shape[-1] != q:
            self._base = draw_sobol_normal_samples(
                d=q, n=self._mc_samples, device=mean.device, dtype=mean.dtype, seed=self._seed
            ).view(self._mc_samples, 1, q)
            self._seed += 1
        return self._base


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
    acquisition = _ucb_acquisition(posterior, beta, q, seed, mc_samples, exclude, mean_term,
                                   pending, closed_form_gradient)
    options: dict[str, Any] = {"maxiter": maxiter, "seed": seed}
    analytic = q == 1 and (pending is None or len(pending) == 0)
    if mc_ftol > 0 and not analytic:
        # L-BFGS-B takes either factr (its default, 1e7 machine epsilons) or ftol.
        options.update(ftol=mc_ftol, factr=None)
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


def _penalty_weight(beta: float) -> float:
    """Worth more than any UCB gain: at the disc's centre a point loses 2 (1 + sqrt(beta))."""
    return 2.0 * (1.0 + beta**0.5)


def _ucb_acquisition(posterior: MapPosterior, beta: float, q: int, seed: int, mc_samples: int,
                     exclude: tuple[float, float, float] | None, mean_term: str,
                     pending: np.ndarray | None = None, closed_form_gradient: bool = False
                     ) -> AcquisitionFunction:
    """:func:`optimise_ucb`'s acquisition: analytic UCB for one point alone, else qUCB with
    ``mc_samples`` Sobol samples seeded by ``seed``; penalised inside the excluded disc."""
    model = PosteriorModel(posterior, mean_term=mean_term,
                           closed_form_gradient=closed_form_gradient)
    has_pending = pending is not None and len(pending) > 0
    if q > 1 or has_pending:
        return PenalisedQUCB(
            model, beta, mc_samples, seed,
            pending=torch.as_tensor(pending, dtype=torch.float64) if has_pending else None,
            exclude=exclude, weight=_penalty_weight(beta))
    acquisition: AcquisitionFunction = UpperConfidenceBound(model, beta=beta)
    if exclude is not None:
        acquisition = PenalizedAcquisitionFunction(
            acquisition, DiscPenalty(exclude[:2], exclude[2]), _penalty_weight(beta))
    return acquisition


@dataclass(frozen=True)
class UCBProblem:
    """One qUCB optimisation among several optimised together (:func:`optimise_qucb_together`).

    Attributes:
        posterior: its map (one of the same map's conditionings as the others').
        bounds: [[x_min, y_min], [x_max, y_max]], local metres.
        exclude: (x, y, radius) of the disc its candidates must avoid.
        seed: seeds its raw-sample initialisation and its QMC samples, as in :func:`optimise_ucb`.
    """

    posterior: SparsePosterior
    bounds: np.ndarray
    exclude: tuple[float, float, float]
    seed: int


def stacked_qucb(stack: PosteriorStack, points: torch.Tensor, which: torch.Tensor,
                 base_samples: torch.Tensor, beta: float, mean_term: str,
                 discs: torch.Tensor, closed_form_gradient: bool = False) -> torch.Tensor:
    """The penalised qUCB of :func:`optimise_ucb` (BoTorch's ``qUpperConfidenceBound`` inside
    ``PenalizedAcquisitionFunction``), each row on its own map, computed on plain tensors.

    Args:
        stack: the maps.
        points: (b, q, 2) local points, m, float64.
        which: (b,) each row's map in ``stack``.
        base_samples: (N, n, q) standard normal samples of each map's sampler.
        discs: (N, 3) each map's excluded disc (x, y, radius).
        closed_form_gradient: the joint posterior's gradient in closed form
            (:meth:`~bathyplan.map.posterior.PosteriorStack.joint_relative`).

    Returns:
        (b,) acquisition values; equal to BoTorch's to rounding (tests/planners/test_acquisition).
    """
    mean, covariance = stack.joint_relative(points, which, closed_form_gradient)
    q = covariance.shape[-1]
    covariance = covariance + _JITTER * torch.eye(q, dtype=covariance.dtype)
    root = psd_safe_cholesky(covariance)  # (b, q, q)
    draws = ucb_mean_term(mean, mean_term).unsqueeze(-2) \
        + base_samples[which] @ root.mT  # (b, n, q)
    average = draws.mean(dim=-2, keepdim=True)
    ucb = (average + math.sqrt(beta * math.pi / 2) * (draws - average).abs()).amax(-1).mean(-1)
    disc = discs[which]
    return ucb - _penalty_weight(beta) * disc_penalty(points, disc[:, None, :2],
                                                      disc[:, None, 2])


def optimise_qucb_together(
    problems: list[UCBProblem], beta: float, q: int, num_restarts: int = 4,
    raw_samples: int = 128, maxiter: int = 50, mc_samples: int = 128, mean_term: str = "none",
    log: OptimiserLog | None = None, mc_ftol: float = 0.0, closed_form_gradient: bool = False,
) -> list[np.ndarray]:
    """:func:`optimise_ucb` (q > 1, no pending points) for several maps of one map at once.

    Each problem's restarts start where :func:`optimise_ucb`'s would (BoTorch's initial
    conditions on its own acquisition); then all restarts run one batched L-BFGS-B (BoTorch's
    ``fmin_l_bfgs_b_batched``, each restart its own problem), every evaluation computing all of
    them in one pass (:func:`stacked_qucb`). Each restart runs in its box's unit square (the
    only way one set of bounds fits every box), so its iterations differ from
    :func:`optimise_ucb`'s in metres. A problem with a restart that fails (not the iteration
    limit) is optimised again alone by :func:`optimise_ucb`, with BoTorch's own retry, and
    counted as retried. ``closed_form_gradient`` applies to the batch and to every retry.

    Returns:
        per problem, (k, 2) candidates, k <= q (points inside its excluded disc dropped).

    Raises:
        PlanningFailure: an optimisation did not produce finite candidates.
    """
    log = log or OptimiserLog()
    if not problems:
        return []
    stack = PosteriorStack([p.posterior for p in problems])
    starts, samples = [], []
    for problem in problems:
        acquisition = _ucb_acquisition(problem.posterior, beta, q, problem.seed, mc_samples,
                                       problem.exclude, mean_term)
        box = torch.as_tensor(problem.bounds, dtype=torch.float64)
        with log.acquisition(acquisition):
            starts.append(gen_batch_initial_conditions(
                acquisition, box, q=q, num_restarts=num_restarts, raw_samples=raw_samples,
                options={"seed": problem.seed}))
        samples.append(draw_sobol_normal_samples(q, mc_samples, dtype=torch.float64,
                                                 seed=problem.seed))
    low = torch.as_tensor(np.stack([p.bounds[0] for p in problems]), dtype=torch.float64)
    width = torch.as_tensor(np.stack([p.bounds[1] - p.bounds[0] for p in problems]),
                            dtype=torch.float64)
    discs = torch.as_tensor([p.exclude for p in problems], dtype=torch.float64)
    base_samples = torch.stack(samples)
    owner = torch.arange(len(problems)).repeat_interleave(num_restarts)
    unit = torch.cat([(s - low[i]) / width[i] for i, s in enumerate(starts)])

    def negated(x: np.ndarray, batch_indices: list[int]) -> tuple[np.ndarray, np.ndarray]:
        u = torch.from_numpy(x).view(-1, q, 2).requires_grad_(True)
        rows = owner[batch_indices]
        points = low[rows, None, :] + u * width[rows, None, :]
        value = stacked_qucb(stack, points, rows, base_samples, beta, mean_term, discs,
                             closed_form_gradient)
        (gradient,) = torch.autograd.grad(value.sum(), u)
        log.evaluations += 1
        return -value.detach().numpy(), -gradient.reshape(len(x), -1).numpy()

    tolerance: dict[str, Any] = {"ftol": mc_ftol, "factr": None} if mc_ftol > 0 else {}
    xs, fs, results = fmin_l_bfgs_b_batched(
        negated, unit.reshape(len(unit), -1).numpy(), bounds=[(0.0, 1.0)] * (2 * q),
        maxiter=maxiter, pass_batch_indices=True, **tolerance)
    failed = {int(owner[r]) for r, result in enumerate(results) if _failed(result)}
    values = -np.asarray(fs).reshape(len(problems), num_restarts)
    units = np.clip(xs, 0.0, 1.0).reshape(len(problems), num_restarts, q, 2)
    answers = []
    for i, problem in enumerate(problems):
        if i in failed:
            log.retried += 1
            candidates, _ = optimise_ucb(problem.posterior, problem.bounds, beta, q,
                                         problem.seed, num_restarts, raw_samples, maxiter,
                                         mc_samples, exclude=problem.exclude,
                                         mean_term=mean_term, log=log, mc_ftol=mc_ftol,
                                         closed_form_gradient=closed_form_gradient)
            answers.append(candidates)
            continue
        best = int(np.argmax(values[i]))
        result = problem.bounds[0] + units[i, best] * (problem.bounds[1] - problem.bounds[0])
        if not np.isfinite(values[i, best]) or not np.isfinite(result).all():
            raise PlanningFailure("acquisition optimisation returned non-finite candidates")
        cx, cy, radius = problem.exclude
        answers.append(result[np.hypot(result[:, 0] - cx, result[:, 1] - cy) >= radius])
    return answers


def _failed(result: dict[str, Any]) -> bool:
    """An L-BFGS-B result BoTorch would warn of, and retry (not the iteration limit)."""
    if result.get("success", False):
        return False
    message = str(result.get("message", ""))
    return not ("ITERATIONS REACHED LIMIT" in message or "EVALUATIONS EXCEEDS LIMIT" in message)
