"""Layer-1 acquisition with BoTorch on the frozen SVGP posterior.

:class:`PosteriorModel` exposes a :class:`~bathyplan.map.posterior.SparsePosterior` as a BoTorch
``Model`` (joint Gaussian posteriors, differentiable in the inputs), so BoTorch's
``UpperConfidenceBound`` (myopic) and ``qUpperConfidenceBound`` (the paper's Eq. 5, batch of q)
are optimised with ``optimize_acqf`` over a rectangular region in metres.
"""

from __future__ import annotations

import numpy as np
import torch
from botorch.acquisition import UpperConfidenceBound, qUpperConfidenceBound
from botorch.models.model import Model
from botorch.optim import optimize_acqf
from botorch.posteriors.gpytorch import GPyTorchPosterior
from botorch.sampling import SobolQMCNormalSampler
from gpytorch.distributions import MultivariateNormal

from bathyplan.map.posterior import SparsePosterior


class PosteriorModel(Model):
    """A single-output BoTorch model backed by a frozen sparse posterior (standardised units)."""

    def __init__(self, posterior: SparsePosterior, jitter: float = 1e-6) -> None:
        super().__init__()
        self._posterior = posterior
        self._jitter = jitter

    @property
    def num_outputs(self) -> int:
        return 1

    @property
    def batch_shape(self) -> torch.Size:
        return torch.Size()

    def posterior(self, X: torch.Tensor, output_indices=None, observation_noise=False,
                  posterior_transform=None, **kwargs) -> GPyTorchPosterior:
        mean, cov = self._posterior.joint(X)
        eye = torch.eye(cov.shape[-1], dtype=cov.dtype, device=cov.device)
        return GPyTorchPosterior(MultivariateNormal(mean, cov + self._jitter * eye))


def optimise_ucb(
    posterior: SparsePosterior, bounds: np.ndarray, beta: float, q: int, seed: int,
    num_restarts: int = 4, raw_samples: int = 128, maxiter: int = 50, mc_samples: int = 128,
) -> tuple[np.ndarray, float]:
    """Maximise UCB (q = 1, analytic) or qUCB (q > 1, Monte Carlo) over a box.

    Args:
        bounds: [[x_min, y_min], [x_max, y_max]] in local metres.
        seed: seeds the raw-sample initialisation and the QMC sampler (no global state).

    Returns:
        (q, 2) candidates and the acquisition value.

    Raises:
        RuntimeError: the optimisation did not produce finite candidates.
    """
    model = PosteriorModel(posterior)
    if q == 1:
        acquisition = UpperConfidenceBound(model, beta=beta)
    else:
        sampler = SobolQMCNormalSampler(sample_shape=torch.Size([mc_samples]), seed=seed)
        acquisition = qUpperConfidenceBound(model, beta=beta, sampler=sampler)
    box = torch.as_tensor(bounds, dtype=torch.float64)
    candidates, value = optimize_acqf(
        acquisition, bounds=box, q=q, num_restarts=num_restarts, raw_samples=raw_samples,
        options={"maxiter": maxiter, "seed": seed})
    result = candidates.detach().cpu().numpy().reshape(q, 2)
    if not np.isfinite(result).all() or not torch.isfinite(value).all():
        raise RuntimeError("acquisition optimisation returned non-finite candidates")
    return result, float(value)
