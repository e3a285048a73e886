import inspect
import warnings

import pytest
import torch
from botorch.exceptions.warnings import OptimizationWarning
from botorch.optim import optimize

from bathyplan.planners import failsafe
from bathyplan.planners.failsafe import OptimiserLog


def _botorch_retry(second_try_fails: bool) -> None:
    warnings.warn("Optimization failed in `gen_candidates_scipy` with the following warning(s):"
                  "\n[ABNORMAL]\nTrying again with a new set of initial conditions.",
                  RuntimeWarning, stacklevel=2)
    if second_try_fails:
        warnings.warn("Optimization failed on the second try, after generating a new set of "
                      "initial conditions.", RuntimeWarning, stacklevel=2)


def test_botorch_retries_are_counted_and_other_warnings_pass_on():
    log = OptimiserLog()
    with log.acquisition():
        pass
    with log.acquisition():
        _botorch_retry(second_try_fails=False)
    with pytest.warns(UserWarning, match="unrelated"), log.acquisition():
        _botorch_retry(second_try_fails=True)
        warnings.warn("unrelated", UserWarning, stacklevel=2)
    assert log.record() == {"acquisitions": 3, "retried": 2, "failed_twice": 1,
                            "fit_retries": 0, "evaluations": 0}


def test_the_calls_of_a_named_acquisition_are_counted_inside_the_block_only():
    log = OptimiserLog()
    function = torch.nn.Identity()
    with log.acquisition(function):
        for _ in range(3):
            function(torch.zeros(1))
    function(torch.zeros(1))
    assert (log.acquisitions, log.evaluations) == (1, 3)


def test_an_optimisation_that_raises_is_still_counted():
    log = OptimiserLog()
    with pytest.raises(RuntimeError, match="diverged"), log.acquisition():
        _botorch_retry(second_try_fails=True)
        raise RuntimeError("diverged")
    assert (log.acquisitions, log.retried, log.failed_twice) == (1, 1, 1)


def test_failed_fitting_attempts_are_counted_and_not_shown():
    log = OptimiserLog()
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a warning that escaped the log would raise here
        with log.fit():
            warnings.warn("attempt 1 did not converge", OptimizationWarning, stacklevel=2)
            warnings.warn("inputs not in the unit cube", UserWarning, stacklevel=2)
    assert log.fit_retries == 1


def test_the_counted_messages_are_the_ones_this_botorch_writes():
    # If BoTorch rewords them, the counts would silently stay at zero.
    source = inspect.getsource(optimize._optimize_acqf_batch)
    assert failsafe._RETRIED in source
    assert failsafe._FAILED_TWICE in source
