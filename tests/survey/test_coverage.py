import numpy as np
import pytest

from bathyplan.survey.coverage import SWEEP_BOUND_SHARES, sweep_bound
from bathyplan.world.area import SurveyArea
from bathyplan.world.bathymetry import Bathymetry
from bathyplan.world.sonar import FanSwath

# A 90-degree fan 1 m below the surface: the swath is twice the altitude wide.
SWATH = FanSwath(-1.0, 1.0)


def test_a_flat_seabed_takes_its_area_over_the_swath_width():
    seabed = Bathymetry(np.full((50, 100), -11.0), 1.0)  # altitude 10 m: a 20 m swath
    bound = sweep_bound(seabed, SurveyArea.rectangle(0, 100, 0, 50), SWATH)
    assert len(bound) == len(SWEEP_BOUND_SHARES)
    assert bound[0] == 0.0
    assert bound[-1] == pytest.approx(5000.0 / 20.0)
    assert bound[10] == pytest.approx(0.5 * 5000.0 / 20.0)


def test_the_deepest_seabed_is_swept_first():
    elevation = np.full((50, 100), -11.0)
    elevation[:, 50:] = -21.0  # the east half: a 40 m swath
    bound = sweep_bound(Bathymetry(elevation, 1.0), SurveyArea.rectangle(0, 100, 0, 50), SWATH,
                        shares=(0.5, 1.0))
    assert bound == pytest.approx([2500.0 / 40.0, 2500.0 / 40.0 + 2500.0 / 20.0])


def test_seabed_at_the_sonar_cannot_be_swept():
    elevation = np.full((10, 10), -11.0)
    elevation[0, 0] = 0.0
    bound = sweep_bound(Bathymetry(elevation, 1.0), SurveyArea.rectangle(0, 10, 0, 10), SWATH,
                        shares=(0.5, 1.0))
    assert np.isfinite(bound[0]) and bound[1] == np.inf
