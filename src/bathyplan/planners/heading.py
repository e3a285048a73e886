"""Layer 2: the arrival heading by Bayesian optimisation over a periodic 1-D domain.

The objective maps a heading theta in [-pi, pi) to the value per metre of the Dubins path that
ends at the chosen viewpoint with that heading. It is regressed with an exact BoTorch
``SingleTaskGP`` whose kernel is ``ScaleKernel(PeriodicKernel)`` with the period fixed at 2 pi, so
-pi and pi are the same heading. Hyperparameters are fitted once on the initial design; each
later observation is added with ``condition_on_observations`` (a fantasy update, no refit). The
next heading maximises analytic UCB on a dense grid of headings (exact for a 1-D problem).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch
from botorch.fit import fit_gpytorch_mll
from botorch.models import SingleTaskGP
from botorch.models.model import Model
from botorch.posteriors.gpytorch import GPyTorchPosterior
from gpytorch.kernels import PeriodicKernel, ScaleKernel
from gpytorch.mlls import ExactMarginalLogLikelihood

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


def _periodic_gp(x: torch.Tensor, y: torch.Tensor) -> SingleTaskGP:
    kernel = ScaleKernel(PeriodicKernel())
    kernel.base_kernel.period_length = 2 * math.pi
    kernel.base_kernel.raw_period_length.requires_grad_(False)
    return SingleTaskGP(x, y, covar_module=kernel, outcome_transform=None)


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
            fit_gpytorch_mll(ExactMarginalLogLikelihood(gp.likelihood, gp))
        model: Model = gp  # conditioning on new headings returns a BoTorch Model
        grid = torch.linspace(-math.pi, math.pi, grid_size + 1, dtype=torch.float64)[:-1, None]
        for step in range(n_iterations):
            model.eval()
            # The last step exploits (beta 0): it refines the best region rather than exploring.
            weight = 0.0 if step == n_iterations - 1 else math.sqrt(beta)
            with torch.no_grad():
                post = model.posterior(grid)
                assert isinstance(post, GPyTorchPosterior)  # an exact GP's posterior
                ucb = post.mean[:, 0] + weight * post.variance[:, 0].clamp_min(0).sqrt()
            theta = float(grid[int(torch.argmax(ucb)), 0])
            value = float(np.asarray(objective(np.array([theta])))[0])
            evaluations.append(theta)
            values.append(value)
            y_new = (value - centre) / spread if math.isfinite(value) else -3.0
            model = model.condition_on_observations(
                torch.tensor([[theta]], dtype=torch.float64),
                torch.tensor([[y_new]], dtype=torch.float64))
    ev, va = np.array(evaluations), np.array(values)
    best = int(np.nanargmax(np.where(np.isfinite(va), va, -np.inf))) if np.isfinite(va).any() else 0
    return HeadingResult(float(ev[best]), float(va[best]), ev, va)
