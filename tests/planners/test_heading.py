import math

import numpy as np
import pytest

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
