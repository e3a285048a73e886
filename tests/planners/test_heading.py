import math

import numpy as np
import pytest
import torch

from bathyplan.planners.heading import optimise_heading


@pytest.mark.parametrize("optimum", [0.7, 3.1, -3.1, math.pi - 0.02])
def test_heading_bo_finds_a_periodic_optimum_even_near_pi(optimum):
    evaluations = []

    def objective(thetas):
        evaluations.extend(thetas)
        # Symmetric about the optimum, with a second, lower peak opposite it.
        return np.cos(thetas - optimum) + 0.3 * np.cos(2 * (thetas - optimum))

    result = optimise_heading(objective, n_initial=6, n_iterations=6)
    error = (result.heading - optimum + math.pi) % (2 * math.pi) - math.pi
    assert abs(error) < 0.1
    assert len(evaluations) == 12 and all(-math.pi <= t < math.pi for t in evaluations)


def test_grid_posterior_matches_botorchs_conditioned_model():
    """The closed-form update is BoTorch's fantasy update (condition_on_observations), to
    float64 rounding, after each added heading."""
    from botorch.fit import fit_gpytorch_mll
    from gpytorch.mlls import ExactMarginalLogLikelihood

    from bathyplan.planners.heading import _GridPosterior, _periodic_gp

    rng = np.random.default_rng(0)
    x = torch.as_tensor(rng.uniform(-math.pi, math.pi, (6, 1)))
    y = torch.sin(x) + 0.1 * torch.as_tensor(rng.standard_normal((6, 1)))
    gp = _periodic_gp(x, y)
    fit_gpytorch_mll(ExactMarginalLogLikelihood(gp.likelihood, gp))
    gp.eval()
    grid = torch.linspace(-math.pi, math.pi, 361, dtype=torch.float64)[:-1, None]
    ours, model = _GridPosterior(gp, grid), gp
    for theta, value in [(0.3, 0.9), (-2.0, -0.4), (3.0, 0.1), (None, None)]:
        model.eval()
        with torch.no_grad():
            expected = model.posterior(grid)
        mean, variance = ours.mean_and_variance()
        torch.testing.assert_close(mean, expected.mean[:, 0], rtol=0, atol=1e-12)
        torch.testing.assert_close(variance, expected.variance[:, 0], rtol=0, atol=1e-12)
        if theta is not None:
            ours.add(theta, value)
            model = model.condition_on_observations(
                torch.tensor([[theta]], dtype=torch.float64),
                torch.tensor([[value]], dtype=torch.float64))


def test_direct_loss_closure_matches_botorchs_on_gpytorchs_marginal_likelihood():
    from botorch.optim.closures import get_loss_closure_with_grads
    from gpytorch.mlls import ExactMarginalLogLikelihood

    from bathyplan.planners.heading import _exact_mll_closure, _periodic_gp

    rng = np.random.default_rng(1)
    x = torch.as_tensor(rng.uniform(-math.pi, math.pi, (7, 1)))
    gp = _periodic_gp(x, torch.cos(2 * x))
    mll = ExactMarginalLogLikelihood(gp.likelihood, gp)
    mll.train()
    parameters = {n: p for n, p in mll.named_parameters() if p.requires_grad}
    assert len(parameters) == 4  # noise, mean, output scale, lengthscale (the period is fixed)
    for _ in range(3):
        with torch.no_grad():
            for p in parameters.values():
                p.add_(torch.as_tensor(rng.normal(0, 0.5, p.shape)))
        expected, expected_grads = get_loss_closure_with_grads(mll, parameters)()
        loss, grads = _exact_mll_closure(mll)()
        torch.testing.assert_close(loss, expected, rtol=1e-12, atol=0)
        for g, e in zip(grads, expected_grads, strict=True):
            torch.testing.assert_close(g, e, rtol=1e-10, atol=1e-14)
