import dataclasses

import numpy as np
import pytest
import torch
from botorch.acquisition import qUpperConfidenceBound
from botorch.acquisition.penalized import PenalizedAcquisitionFunction
from botorch.optim import optimize_acqf
from botorch.optim.initializers import gen_batch_initial_conditions
from botorch.posteriors.gpytorch import GPyTorchPosterior
from botorch.sampling import SobolQMCNormalSampler
from botorch.utils.sampling import draw_sobol_normal_samples

from bathyplan.map.posterior import PosteriorStack
from bathyplan.map.svgp import MapConfig, OnlineMap
from bathyplan.planners.acquisition import (
    DenseGPyTorchPosterior,
    DiscPenalty,
    PenalisedQUCB,
    PosteriorModel,
    UCBProblem,
    _ucb_acquisition,
    optimise_qucb_together,
    optimise_ucb,
    stacked_qucb,
)
from bathyplan.planners.failsafe import OptimiserLog
from bathyplan.world.area import SurveyArea


class _GPyTorchSampled(PosteriorModel):
    posterior_class = GPyTorchPosterior


@pytest.fixture(scope="module")
def posterior():
    area = SurveyArea.rectangle(0.0, 100.0, 0.0, 80.0)
    online = OnlineMap(area, MapConfig(num_inducing=36, minibatch=256), depth_range=(-25.0, -10.0),
                       seed=0)
    rng = np.random.default_rng(0)
    x, y = rng.uniform(0, 50, 3000), rng.uniform(0, 80, 3000)
    online.add_beams(x, y, -20.0 + 0.05 * x + np.sin(y / 9.0), np.full((3000, 3), [0.01, 0, 0.01]))
    online.train(60)
    return online.snapshot()


def _value_and_gradient(model, points, pending):
    acquisition = qUpperConfidenceBound(
        model, beta=100.0, sampler=SobolQMCNormalSampler(torch.Size([64]), seed=3),
        X_pending=pending)
    x = points.clone().requires_grad_(True)
    value = acquisition(x)
    (gradient,) = torch.autograd.grad(value.sum(), x)
    return value.detach(), gradient


@pytest.mark.parametrize("shape", [(64, 3, 2), (2, 3, 2), (1, 1, 2), (5, 4, 2)])
@pytest.mark.parametrize("with_pending", [False, True])
def test_the_dense_posterior_gives_gpytorchs_qucb_values_and_gradients_to_the_bit(
        posterior, shape, with_pending):
    """The planner's decisions, and so every recorded survey, depend on it."""
    generator = torch.Generator().manual_seed(sum(shape))
    points = torch.rand(*shape, generator=generator, dtype=torch.float64) * 90.0 + 5.0
    if shape[1] > 1:
        points[:, 1] = points[:, 0]  # coincident points: a singular batch covariance
    pending = torch.tensor([[60.0, 40.0]], dtype=torch.float64) if with_pending else None
    dense = _value_and_gradient(PosteriorModel(posterior), points, pending)
    reference = _value_and_gradient(_GPyTorchSampled(posterior), points, pending)
    assert torch.equal(dense[0], reference[0])
    assert torch.equal(dense[1], reference[1])
    assert torch.isfinite(dense[1]).all()


def test_the_dense_posterior_is_the_one_the_planner_samples(posterior):
    points = torch.tensor([[[10.0, 10.0], [70.0, 60.0]]], dtype=torch.float64)
    assert type(PosteriorModel(posterior).posterior(points)) is DenseGPyTorchPosterior


def _botorch_penalised_qucb(model, seed, pending, exclude):
    acquisition = qUpperConfidenceBound(
        model, beta=100.0, sampler=SobolQMCNormalSampler(torch.Size([64]), seed=seed),
        X_pending=pending)
    if exclude is None:
        return acquisition
    return PenalizedAcquisitionFunction(acquisition, DiscPenalty(exclude[:2], exclude[2]), 22.0)


_VARIANTS = {"disc": {"exclude": (20.0, 20.0, 15.0)},
             "disc, pending, closed form": {"exclude": (20.0, 20.0, 15.0), "pending": True,
                                            "closed_form_gradient": True},
             "no disc, pending": {"exclude": None, "pending": True}}


@pytest.mark.parametrize("shape", [(64, 3, 2), (2, 3, 2), (3, 2), (5, 4, 2)])
@pytest.mark.parametrize("mean_term", ["none", "signed", "absolute"])
@pytest.mark.parametrize("variant", list(_VARIANTS))
def test_the_plain_qucb_is_botorchs_penalised_qucb_to_the_bit(posterior, shape, mean_term,
                                                              variant):
    """The planner's decisions, and so every recorded survey, depend on it: the same values
    and gradients as BoTorch's classes, with a point in the disc and two that coincide."""
    options = _VARIANTS[variant]
    generator = torch.Generator().manual_seed(sum(shape))
    points = torch.rand(*shape, generator=generator, dtype=torch.float64) * 90.0 + 5.0
    points[..., 0, :] = torch.tensor([22.0, 18.0], dtype=torch.float64)
    if shape[-2] > 2:
        points[..., 2, :] = points[..., 1, :]
    model = PosteriorModel(posterior, mean_term=mean_term,
                           closed_form_gradient=options.get("closed_form_gradient", False))
    pending = (torch.tensor([[60.0, 40.0], [61.0, 40.5]], dtype=torch.float64)
               if options.get("pending") else None)
    exclude = options["exclude"]
    ours = PenalisedQUCB(model, 100.0, 64, seed=3, pending=pending, exclude=exclude, weight=22.0)
    reference = _botorch_penalised_qucb(model, 3, pending, exclude)
    for _ in range(2):  # the second call reuses the first call's samples, as BoTorch's does
        results = []
        for acquisition in (ours, reference):
            x = points.clone().requires_grad_(True)
            value = acquisition(x)
            (gradient,) = torch.autograd.grad(value.sum(), x)
            results.append((value.detach(), gradient))
        assert torch.equal(results[0][0], results[1][0])
        assert torch.equal(results[0][1], results[1][1])
        assert torch.isfinite(results[0][1]).all()


def test_optimising_the_plain_qucb_gives_botorchs_candidates_to_the_bit(posterior):
    model = PosteriorModel(posterior)
    box = torch.tensor([[5.0, 5.0], [95.0, 75.0]], dtype=torch.float64)
    answers = []
    for acquisition in (PenalisedQUCB(model, 100.0, 64, 4, exclude=(50.0, 40.0, 20.0),
                                      weight=22.0),
                        _botorch_penalised_qucb(model, 4, None, (50.0, 40.0, 20.0))):
        with torch.random.fork_rng():
            torch.manual_seed(0)
            answers.append(optimize_acqf(acquisition, bounds=box, q=3, num_restarts=2,
                                         raw_samples=32, options={"maxiter": 40, "seed": 4}))
    assert torch.equal(answers[0][0], answers[1][0])
    assert torch.equal(answers[0][1], answers[1][1])


def test_the_planners_qucb_is_the_plain_one_and_its_ucb_botorchs(posterior):
    for q, pending, expected in ((3, None, PenalisedQUCB), (1, np.array([[60.0, 40.0]]),
                                 PenalisedQUCB), (1, None, PenalizedAcquisitionFunction)):
        acquisition = _ucb_acquisition(posterior, 100.0, q, 4, 64, (50.0, 40.0, 20.0), "none",
                                       pending)
        assert type(acquisition) is expected


class _CountingPosterior:
    """A plug-in's posterior (no ``closed_form_gradient``) that counts joint evaluations."""

    def __init__(self, posterior):
        self._posterior = posterior
        self.joint_calls = 0

    def joint_relative(self, points):
        self.joint_calls += 1
        return self._posterior.joint_relative(points)


def _optimise(posterior, q, **options):
    # BoTorch picks the restarts among the raw samples with torch's global generator.
    with torch.random.fork_rng():
        torch.manual_seed(0)
        return optimise_ucb(posterior, np.array([[5.0, 5.0], [95.0, 75.0]]), 100.0, q, seed=4,
                            num_restarts=2, raw_samples=32, maxiter=40, mc_samples=64,
                            **options)


def _evaluations(posterior, q, **options):
    counting = _CountingPosterior(posterior)
    candidates, value = _optimise(counting, q, **options)
    return counting.joint_calls, candidates, value


def test_a_looser_mc_tolerance_stops_qucb_sooner_and_leaves_the_analytic_ucb_alone(posterior):
    full, _, full_value = _evaluations(posterior, 3)
    loose, _, loose_value = _evaluations(posterior, 3, mc_ftol=1e-3)
    assert loose < full
    assert loose_value >= 0.9 * full_value  # it stops near the optimum, not at the start
    analytic = [_evaluations(posterior, 1, mc_ftol=f) for f in (0.0, 1e-3)]
    assert analytic[0][0] == analytic[1][0]
    np.testing.assert_array_equal(analytic[0][1], analytic[1][1])


def test_the_closed_form_gradient_reaches_the_same_optimum_to_rounding(posterior):
    runs = [_optimise(posterior, 3, closed_form_gradient=flag) for flag in (False, True)]
    assert runs[1][1] == pytest.approx(runs[0][1], rel=1e-6)
    # A plug-in posterior without the argument is differentiated by autograd instead.
    assert _evaluations(posterior, 3, closed_form_gradient=True)[0] > 0



def _conditioned(posterior, x0):
    """The posterior after a fantasised swath along x = x0 (as a tree node's map is made)."""
    y = np.linspace(5.0, 75.0, 40)
    x = np.full_like(y, x0)
    return posterior.condition(x, y, posterior.predict_standardised(x, y)[0])


@pytest.mark.parametrize(("mean_term", "closed_form"),
                         [("none", False), ("signed", False), ("none", True)])
def test_stacked_qucb_gives_botorchs_penalised_qucb_on_each_map(posterior, mean_term,
                                                                closed_form):
    """Rows of one batch, each on its own map, with its own samples and disc: the values and
    gradients of BoTorch's acquisition on that map alone, to rounding (and so with the joint
    posterior's closed-form gradient)."""
    maps = [posterior, _conditioned(posterior, 30.0), _conditioned(posterior, 70.0)]
    discs = [(20.0, 20.0, 15.0), (60.0, 40.0, 30.0), (80.0, 70.0, 10.0)]
    seeds = [3, 4, 5]
    generator = torch.Generator().manual_seed(1)
    points = torch.rand(6, 3, 2, generator=generator, dtype=torch.float64) * 90.0 + 5.0
    which = torch.tensor([0, 1, 2, 2, 1, 0])
    samples = torch.stack([draw_sobol_normal_samples(3, 64, dtype=torch.float64, seed=s)
                           for s in seeds])
    x = points.clone().requires_grad_(True)
    value = stacked_qucb(PosteriorStack(maps), x, which, samples, 100.0, mean_term,
                         torch.tensor(discs, dtype=torch.float64), closed_form)
    (gradient,) = torch.autograd.grad(value.sum(), x)
    for row, k in enumerate(which.tolist()):
        reference = PenalizedAcquisitionFunction(
            qUpperConfidenceBound(PosteriorModel(maps[k], mean_term=mean_term), beta=100.0,
                                  sampler=SobolQMCNormalSampler(torch.Size([64]), seed=seeds[k])),
            DiscPenalty(discs[k][:2], discs[k][2]), 2.0 * (1.0 + 10.0))
        xr = points[row:row + 1].clone().requires_grad_(True)
        expected = reference(xr)
        (expected_gradient,) = torch.autograd.grad(expected.sum(), xr)
        assert float(value[row].detach()) == pytest.approx(float(expected), rel=1e-9, abs=1e-9)
        torch.testing.assert_close(gradient[row], expected_gradient[0], rtol=1e-7, atol=1e-9)
    # The maps differ where the fantasised swaths are: the stack did not use one for all.
    assert not torch.equal(value[0], stacked_qucb(
        PosteriorStack(maps), points[:1], torch.tensor([1]), samples, 100.0, mean_term,
        torch.tensor(discs, dtype=torch.float64))[0])


def test_a_stack_refuses_posteriors_of_different_maps(posterior):
    other = dataclasses.replace(posterior, lengthscale=2.0 * posterior.lengthscale)
    with pytest.raises(ValueError, match="not one map's"):
        PosteriorStack([posterior, other])


@pytest.mark.parametrize("closed_form", [False, True])
def test_optimising_together_improves_on_each_problems_own_starts(posterior, closed_form):
    """Three problems in one batched L-BFGS-B: each answer lies in its own box, outside its
    disc, and is better on its own map than the best of that problem's own initial conditions
    (L-BFGS-B never ends below where it starts; a restart run on another problem's map would).
    Against BoTorch's optimisation of each problem alone only the total is compared: with two
    restarts on a many-peaked qUCB either run may end on a lower peak, by up to ~10 % on one
    problem, and which one does shifts with the rounding of the CPU that trains the map."""
    maps = [posterior, _conditioned(posterior, 60.0), _conditioned(posterior, 80.0)]
    boxes = [np.array([[0.0, 0.0], [60.0, 60.0]]), np.array([[40.0, 20.0], [100.0, 80.0]]),
             np.array([[50.0, 0.0], [100.0, 50.0]])]
    discs = [(30.0, 30.0, 10.0), (70.0, 50.0, 10.0), (75.0, 25.0, 10.0)]
    problems = [UCBProblem(m, b, d, seed)
                for m, b, d, seed in zip(maps, boxes, discs, (7, 8, 9), strict=True)]
    log = OptimiserLog()
    together = optimise_qucb_together(problems, 100.0, 3, num_restarts=2, raw_samples=32,
                                      maxiter=30, mc_samples=64, log=log,
                                      closed_form_gradient=closed_form)
    assert log.acquisitions == 3 and log.evaluations > 0
    totals = np.zeros(2)
    for problem, answer in zip(problems, together, strict=True):
        low, high = problem.bounds
        assert len(answer) >= 1 and ((answer >= low - 1e-9) & (answer <= high + 1e-9)).all()
        cx, cy, radius = problem.exclude
        assert (np.hypot(answer[:, 0] - cx, answer[:, 1] - cy) >= radius).all()
        value = _acquisition_value(problem, answer)
        starts = gen_batch_initial_conditions(
            _ucb_acquisition(problem.posterior, 100.0, 3, problem.seed, 64, problem.exclude, "none"),
            torch.as_tensor(problem.bounds), q=3,
            num_restarts=2, raw_samples=32, options={"seed": problem.seed})
        assert value > max(_acquisition_value(problem, s.numpy()) for s in starts)
        alone, _ = optimise_ucb(problem.posterior, problem.bounds, 100.0, 3, problem.seed, 2, 32,
                                30, 64, exclude=problem.exclude)
        totals += value, _acquisition_value(problem, alone)
    assert totals[0] >= 0.95 * totals[1]


def _reference_acquisition(problem):
    """BoTorch's penalised qUCB of the problem (beta 100, 64 Sobol samples of its seed)."""
    return PenalizedAcquisitionFunction(
        qUpperConfidenceBound(PosteriorModel(problem.posterior), beta=100.0,
                              sampler=SobolQMCNormalSampler(torch.Size([64]), seed=problem.seed)),
        DiscPenalty(problem.exclude[:2], problem.exclude[2]), 22.0)


def _acquisition_value(problem, points):
    """The problem's penalised qUCB at (k, 2) points (k <= 3), padded to 3 by repeating one."""
    padded = np.vstack([points, np.repeat(points[-1:], 3 - len(points), axis=0)])
    with torch.no_grad():
        return float(_reference_acquisition(problem)(
            torch.as_tensor(padded[None], dtype=torch.float64)))
