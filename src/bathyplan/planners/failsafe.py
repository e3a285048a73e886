"""What the planners' fail-safes catch (the paper's §III-D), and nothing else.

The fail-safes exist for numerical trouble: a covariance that is not positive definite, an
optimiser that diverges, a GP fit that fails, a search that runs out of time. Programming errors
(``TypeError``, ``AttributeError``, a wrong shape) propagate and stop the survey, so a broken
layer cannot hide behind its fallback.

The optimisers have fail-safes of their own, which warn rather than raise: BoTorch's
``optimize_acqf`` runs the L-BFGS-B restarts again from new initial conditions when one of them
fails (a line search that ends ABNORMAL, say) and, when the second try fails too, keeps the best
point found; ``fit_gpytorch_mll`` refits from other hyperparameters. :class:`OptimiserLog` counts
them per plan instead of letting them scroll past on stderr.
"""

from __future__ import annotations

import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import asdict, dataclass

import torch
from botorch.exceptions.errors import ModelFittingError
from botorch.exceptions.warnings import OptimizationWarning
from linear_operator.utils.errors import NanError, NotPSDError


class PlanningFailure(RuntimeError):
    """A planner layer produced no usable result for a numerical reason."""


NUMERICAL_FAILURES: tuple[type[BaseException], ...] = (
    PlanningFailure, NotPSDError, NanError, torch.linalg.LinAlgError, ModelFittingError,
)
"""Exceptions the fail-safes catch."""


def describe(exc: BaseException) -> str:
    """A short JSON-friendly description of a caught failure."""
    return f"{type(exc).__name__}: {exc}"[:200]


_RETRIED = "Optimization failed in `gen_candidates_scipy`"
_FAILED_TWICE = "Optimization failed on the second try"


@dataclass
class OptimiserLog:
    """What the optimisers' own fail-safes did during one plan (``optimiser`` in plans.jsonl).

    Attributes:
        acquisitions: acquisition optimisations run (``optimize_acqf`` calls).
        retried: of those, how many BoTorch ran again from new initial conditions.
        failed_twice: of those, how many failed again (BoTorch kept the best point found).
        fit_retries: fitting attempts of the heading layer's GP that failed (an optimiser
            warning), each followed by another attempt or, after the last, a ModelFittingError.
        evaluations: calls of the acquisition functions (each a batch of restarts, with its
            gradient; the raw-sample batches included), where the optimisation named its
            acquisition: what L-BFGS-B's tolerance (``[bo] mc_ftol``) spends.
    """

    acquisitions: int = 0
    retried: int = 0
    failed_twice: int = 0
    fit_retries: int = 0
    evaluations: int = 0

    @contextmanager
    def acquisition(self, function: torch.nn.Module | None = None) -> Iterator[None]:
        """Count one acquisition optimisation, the calls of its acquisition ``function``, and
        the retries BoTorch warns of inside it; other warnings pass on unchanged."""
        caught: list[warnings.WarningMessage] = []
        hook = None if function is None else function.register_forward_hook(self._evaluated)
        try:
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                yield
        finally:  # also when the optimisation raises: its retries happened all the same
            if hook is not None:
                hook.remove()
            self.acquisitions += 1
            messages = [str(w.message) for w in caught]
            self.retried += any(m.startswith(_RETRIED) for m in messages)
            self.failed_twice += any(m.startswith(_FAILED_TWICE) for m in messages)
            _pass_on(w for w, m in zip(caught, messages, strict=True)
                     if not m.startswith((_RETRIED, _FAILED_TWICE)))

    @contextmanager
    def fit(self) -> Iterator[None]:
        """Count the failed attempts of a GP fit; its other warnings (input scaling notes on
        a GP of headings in radians) are not shown."""
        caught: list[warnings.WarningMessage] = []
        try:
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                yield
        finally:
            self.fit_retries += sum(issubclass(w.category, OptimizationWarning) for w in caught)

    def _evaluated(self, *_: object) -> None:
        self.evaluations += 1

    def record(self) -> dict[str, int]:
        """The counts, for the plan's record."""
        return asdict(self)


def _pass_on(caught: Iterator[warnings.WarningMessage]) -> None:
    for w in caught:
        warnings.warn_explicit(w.message, w.category, w.filename, w.lineno, source=w.source)
