"""What the planners' fail-safes catch (the paper's §III-D), and nothing else.

The fail-safes exist for numerical trouble: a covariance that is not positive definite, an
optimiser that diverges, a GP fit that fails, a search that runs out of time. Programming errors
(``TypeError``, ``AttributeError``, a wrong shape) propagate and stop the survey, so a broken
layer cannot hide behind its fallback.
"""

from __future__ import annotations

import torch
from botorch.exceptions.errors import ModelFittingError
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
