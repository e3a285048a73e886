"""Layer 2: the arrival heading by Bayesian optimisation over a periodic 1-D domain.

The objective maps a heading theta in [-pi, pi) to the value per metre of the Dubins path that
ends at the chosen viewpoint with that heading. It is regressed with an exact BoTorch
``SingleTaskGP`` whose kernel is ``ScaleKernel(PeriodicKernel)`` with the period fixed at 2 pi, so
-pi and pi are the same heading. Hyperparameters are fitted once on the initial design (BoTorch's
``fit_gpytorch_mll``); each later observation is added with the hyperparameters kept (what
BoTorch's ``condition_on_observations`` does, no refit). The next heading maximises analytic UCB
on a dense grid of headings (exact for a 1-D problem).

The fit keeps BoTorch's whole procedure (its L-BFGS-B settings, bounds, retries and state
restore) but is given a loss closure (:func:`_exact_mll_closure`) that evaluates the same
marginal likelihood from the same GPyTorch kernel, mean, noise and priors without the
linear-operator and distribution layers: on six headings those cost about 4 ms an evaluation,
and a fit makes about 40.

The posterior on the grid after each added heading is computed in closed form
(:class:`_GridPosterior`) from the fitted GP's own kernel, mean and noise, rather than by
``condition_on_observations`` and ``posterior``: for at most a dozen headings those two calls
cost about 20 ms each in model copies and linear-operator bookkeeping, together about a tenth
of a plan's time, for a 12 x 12 solve (docs/design.md, "Planner time"). The result is the same
posterior up to float64 rounding.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch
from botorch.fit import fit_gpytorch_mll
from botorch.models import SingleTaskGP
from botorch.optim.closures import ForwardBackwardClosure
from gpytorch.kernels import PeriodicKernel, ScaleKernel
from gpytorch.mlls import ExactMarginalLogLikelihood
from linear_operator.utils.cholesky import psd_safe_cholesky

from bathyplan.planners.failsafe import OptimiserLog


@dataclass
class HeadingResult:
    """Outcome of the heading optimisation.

    Attributes:
        heading: best heading found, rad in [-pi, pi).
        value: its objective value.
        evaluations: headings evaluated, in order.
        values: their objective values.
    """

    heading: float
    value: float
    evaluations: np.ndarray
    values: np.ndarray


def _exact_mll_closure(mll: ExactMarginalLogLikelihood) -> ForwardBackwardClosure:
    """The loss closure BoTorch's fit would build for ``mll`` (the exact marginal log
    likelihood over the number of data, negated), computed directly.

    Valid for the GP of :func:`_periodic_gp`: constant mean, homoskedastic Gaussian noise, no
    input or outcome transforms, no added loss terms (``tests/planners/test_heading.py``
    compares it with GPyTorch's, value and gradient).
    """
    model = mll.model
    parameters = {n: p for n, p in mll.named_parameters() if p.requires_grad}

    def loss() -> torch.Tensor:
        x, y = model.train_inputs[0], model.train_targets
        n = y.shape[-1]
        factor = _noisy_cholesky(model.covar_module.forward(x, x), model.likelihood.noise)
        residual = (y - model.mean_module.constant)[:, None]
        half = torch.linalg.solve_triangular(factor, residual, upper=False)
        log_likelihood = (-0.5 * (n * math.log(2 * math.pi) + half.pow(2).sum())
                          - factor.diagonal().log().sum())
        for _, module, prior, closure, _ in model.named_priors():
            log_likelihood = log_likelihood + prior.log_prob(closure(module)).sum()
        return -log_likelihood / n

    return ForwardBackwardClosure(forward=loss, parameters=parameters)


def _noisy_cholesky(covariance: torch.Tensor, noise: torch.Tensor) -> torch.Tensor:
    """Lower Cholesky factor of (n, n) ``covariance`` + ``noise`` I, with GPyTorch's jitter
    retries (the same factorisation for the fit's loss and the grid posterior)."""
    eye = torch.eye(covariance.shape[-1], dtype=covariance.dtype)
    return psd_safe_cholesky(covariance + noise * eye)


def _periodic_gp(x: torch.Tensor, y: torch.Tensor) -> SingleTaskGP:
    kernel = ScaleKernel(PeriodicKernel())
    kernel.base_kernel.period_length = 2 * math.pi
    kernel.base_kernel.raw_period_length.requires_grad_(False)
    return SingleTaskGP(x, y, covar_module=kernel, outcome_transform=None)


class _GridPosterior:
    """An exact GP's posterior on a fixed grid with its hyperparameters frozen, as headings are
    added.

    Args:
        gp: the fitted GP (its kernel, constant mean and noise are read, never changed).
        grid: (g, 1) headings on which the posterior is wanted.
    """

    def __init__(self, gp: SingleTaskGP, grid: torch.Tensor) -> None:
        self._kernel = gp.covar_module
        with torch.no_grad():
            self._mean = gp.mean_module.constant.detach().reshape(())
            self._noise = gp.likelihood.noise.detach().reshape(())
            self._grid = grid
            self._prior_variance = self._kernel(grid, diag=True).detach()
        self._x = gp.train_inputs[0].detach()
        self._y = gp.train_targets.detach()

    def add(self, theta: float, value: float) -> None:
        """Condition on one more observed heading (standardised value)."""
        self._x = torch.cat([self._x, self._x.new_tensor([[theta]])])
        self._y = torch.cat([self._y, self._y.new_tensor([value])])

    def mean_and_variance(self) -> tuple[torch.Tensor, torch.Tensor]:
        """(g,) posterior mean and variance of the latent function on the grid."""
        with torch.no_grad():
            factor = _noisy_cholesky(self._kernel(self._x).to_dense(), self._noise)
            cross = self._kernel(self._x, self._grid).to_dense()  # (n, g)
            weights = torch.cholesky_solve((self._y - self._mean)[:, None], factor)
            mean = self._mean + (cross.mT @ weights)[:, 0]
            half = torch.linalg.solve_triangular(factor, cross, upper=False)
            return mean, self._prior_variance - (half * half).sum(0)


def optimise_heading(
    objective: Callable[[np.ndarray], np.ndarray],
    n_initial: int = 6,
    n_iterations: int = 6,
    beta: float = 4.0,
    grid_size: int = 360,
    offset: float = 0.0,
    log: OptimiserLog | None = None,
) -> HeadingResult:
    """Maximise a heading objective by BO with fantasised updates.

    Args:
        objective: headings (k,) -> values (k,), evaluated in batches.
        n_initial: evenly spaced headings of the initial design (rotated by ``offset``).
        n_iterations: BO steps after it.
        beta: UCB weight of the heading acquisition.
        grid_size: headings on which the acquisition is maximised.
        log: counts the GP fit's failed attempts (without one they are not shown).
    """
    x = (offset + np.arange(n_initial) * 2 * math.pi / n_initial + math.pi) % (2 * math.pi)
    x = x - math.pi
    y = np.asarray(objective(x), dtype=np.float64)
    evaluations, values = list(x), list(y)
    finite = np.isfinite(y)
    if finite.sum() >= 2 and np.ptp(y[finite]) > 0 and n_iterations > 0:
        centre, spread = float(y[finite].mean()), float(y[finite].std()) or 1.0
        y_std = np.where(finite, (y - centre) / spread, -3.0)
        tx = torch.as_tensor(x[:, None], dtype=torch.float64)
        ty = torch.as_tensor(y_std[:, None], dtype=torch.float64)
        gp = _periodic_gp(tx, ty)
        with (log or OptimiserLog()).fit():
            mll = ExactMarginalLogLikelihood(gp.likelihood, gp)
            fit_gpytorch_mll(mll, closure=_exact_mll_closure(mll))
        gp.eval()
        grid = torch.linspace(-math.pi, math.pi, grid_size + 1, dtype=torch.float64)[:-1, None]
        posterior = _GridPosterior(gp, grid)
        for step in range(n_iterations):
            # The last step exploits (beta 0): it refines the best region rather than exploring.
            weight = 0.0 if step == n_iterations - 1 else math.sqrt(beta)
            mean, variance = posterior.mean_and_variance()
            ucb = mean + weight * variance.clamp_min(0).sqrt()
            theta = float(grid[int(torch.argmax(ucb)), 0])
            value = float(np.asarray(objective(np.array([theta])))[0])
            evaluations.append(theta)
            values.append(value)
            posterior.add(theta, (value - centre) / spread if math.isfinite(value) else -3.0)
    ev, va = np.array(evaluations), np.array(values)
    best = int(np.nanargmax(np.where(np.isfinite(va), va, -np.inf))) if np.isfinite(va).any() else 0
    return HeadingResult(float(ev[best]), float(va[best]), ev, va)
