"""The map's training loss, GPyTorch's minibatch ELBO without its per-call overhead.

:func:`variational_elbo_loss` returns ``-VariationalELBO(likelihood, model, num_data)(model(x),
z)`` for the map's model (a whitened ``VariationalStrategy`` with a
``CholeskyVariationalDistribution``, zero mean, ``ScaleKernel(MaternKernel(nu=2.5))``, Gaussian
likelihood, no priors): the same terms from the same GPyTorch parameters, jitter and Cholesky
(in GPyTorch's Cholesky dtype, with its retries), and GPyTorch's own ``ComputePredictiveUpdates``
for the predictive mean and variance. Equal to GPyTorch's in float64 to rounding, value and
gradients (``tests/map/test_elbo.py``).

Why by hand (docs/design.md, "The training step without GPyTorch's overhead"): a training step
spent a third of its time outside the arithmetic it needs. The lazily evaluated kernel built the
(250 x 1024) cross-covariance through about a dozen element-wise passes and their autograd
records, each a pass over 1 MB of memory; :class:`Matern52` makes it in four and its gradient in
four, with the gradient in closed form. What is left is the matrix products and the triangular
solve of the sparse GP itself.
"""

from __future__ import annotations

import math

import gpytorch
import torch
from gpytorch.variational.variational_strategy import ComputePredictiveUpdates
from linear_operator.utils.cholesky import psd_safe_cholesky

_SQRT5 = math.sqrt(5.0)
_LOG_2PI = math.log(2.0 * math.pi)


class Matern52(torch.autograd.Function):
    """Matérn-5/2 correlation of scaled points, (n, d) x (m, d) -> (n, m), with its gradient in
    closed form.

    k(r) = (1 + sqrt5 r + 5/3 r^2) exp(-sqrt5 r), r = |x1_i - x2_j|. Its derivative over r, divided
    by r, is w = -5/3 (1 + sqrt5 r) exp(-sqrt5 r), finite at r = 0, so the gradient is
    d/dx1_i = sum_j g_ij w_ij (x1_i - x2_j) with no division by a distance.

    ``same`` (x1 is x2, the inducing points against themselves): the distances come from the
    difference tensor, so the diagonal is exactly 0, as GPyTorch makes it; otherwise from
    ``torch.cdist``, as GPyTorch computes them.
    """

    @staticmethod
    def forward(ctx, x1: torch.Tensor, x2: torch.Tensor, same: bool) -> torch.Tensor:
        if same:
            r = (x1.unsqueeze(-2) - x2.unsqueeze(-3)).pow_(2).sum(-1).sqrt_()
        else:
            r = torch.cdist(x1, x2).clamp_min_(1e-15)
        decay = torch.exp(r * -_SQRT5)
        ctx.save_for_backward(x1, x2, r, decay)
        k = r * (5.0 / 3.0)
        return k.add_(_SQRT5).mul_(r).add_(1.0).mul_(decay)

    @staticmethod
    def backward(ctx, grad: torch.Tensor) -> tuple[torch.Tensor | None, torch.Tensor | None, None]:
        x1, x2, r, decay = ctx.saved_tensors
        w = r.mul(_SQRT5).add_(1.0).mul_(decay).mul_(grad).mul_(-5.0 / 3.0)
        grad1 = grad2 = None
        if ctx.needs_input_grad[0]:
            grad1 = w.sum(-1, keepdim=True) * x1 - w @ x2
        if ctx.needs_input_grad[1]:
            grad2 = w.sum(-2).unsqueeze(-1) * x2 - w.mT @ x1
        return grad1, grad2, None


def supports(model: gpytorch.models.ApproximateGP) -> bool:
    """Whether :func:`variational_elbo_loss` computes this model's ELBO: the map's own
    configuration (Cholesky variational distribution; natural-gradient steps use GPyTorch's)."""
    strategy = model.variational_strategy
    return (type(strategy) is gpytorch.variational.VariationalStrategy
            and type(strategy._variational_distribution)
            is gpytorch.variational.CholeskyVariationalDistribution
            and isinstance(model.mean_module, gpytorch.means.ZeroMean)
            and isinstance(model.covar_module, gpytorch.kernels.ScaleKernel)
            and isinstance(model.covar_module.base_kernel, gpytorch.kernels.MaternKernel)
            and model.covar_module.base_kernel.nu == 2.5
            and model.covar_module.base_kernel.ard_num_dims is None
            and not list(model.named_priors()))


def variational_elbo_loss(model: gpytorch.models.ApproximateGP,
                          likelihood: gpytorch.likelihoods.GaussianLikelihood,
                          x: torch.Tensor, z: torch.Tensor, num_data: int) -> torch.Tensor:
    """-ELBO per beam of one minibatch, as GPyTorch's ``VariationalELBO`` computes it.

    Args:
        model: the map's SVGP (see :func:`supports`), in training mode.
        likelihood: its Gaussian likelihood.
        x: (b, 2) inputs.
        z: (b,) standardised elevations.
        num_data: the ELBO's N (the KL term is divided by it).

    Returns:
        () the loss: -(mean expected log-likelihood - KL / N).

    Raises:
        NotPSDError: K_uu has no Cholesky factor after GPyTorch's jitter retries.
    """
    strategy = model.variational_strategy
    if not strategy.variational_params_initialized.item():
        # As GPyTorch's strategy does on its first call (from torch's generator); without it a
        # later GPyTorch call would reset the trained distribution to the prior.
        strategy._variational_distribution.initialize_variational_distribution(
            strategy.prior_distribution)
        strategy.variational_params_initialized.fill_(1)
    kernel = model.covar_module
    inducing = strategy.inducing_points
    jitter = strategy.jitter_val
    # GPyTorch centres both sets on the first one's mean before the distances.
    centre = inducing.mean(dim=-2, keepdim=True)
    lengthscale = kernel.base_kernel.lengthscale
    zs = (inducing - centre).div(lengthscale)
    xs = (x - centre).div(lengthscale)
    outputscale = kernel.outputscale

    k_uu = Matern52.apply(zs, zs, True) * outputscale
    k_uu = k_uu + jitter * torch.eye(k_uu.shape[-1], dtype=k_uu.dtype, device=k_uu.device)
    factor = psd_safe_cholesky(k_uu.to(gpytorch.settings._linalg_dtype_cholesky.value()))
    factor = factor.to(k_uu.dtype)
    k_uf = Matern52.apply(zs, xs, False) * outputscale

    distribution = strategy._variational_distribution
    root = distribution.chol_variational_covar.tril()
    mean = distribution.variational_mean
    eye = torch.eye(root.shape[-1], dtype=root.dtype, device=root.device)
    middle = root @ root.mT - eye  # S - I
    mean_f, variance_update = ComputePredictiveUpdates.apply(factor, k_uf, middle, mean)
    variance_f = variance_update + (outputscale + jitter)

    noise = likelihood.noise.squeeze(-1)
    expected = ((z - mean_f).square() + variance_f).div(noise).add(noise.log() + _LOG_2PI)
    log_likelihood = expected.sum().mul(-0.5).div(z.shape[-1])
    # KL(N(m, S) || N(0, I)) with S = root root^T, as GPyTorch's kl_mvn_mvn evaluates it.
    kl = 0.5 * (mean.square().sum() + root.square().sum() - mean.shape[-1]
                - 2.0 * root.diagonal().abs().log().sum())
    return kl.div(num_data) - log_likelihood
