import numpy as np
import pytest

from bathyplan.errors import ConfigError
from bathyplan.world.scenarios import NAMED_SCENARIOS, load_scenario


@pytest.mark.parametrize(("name", "hectares"), [("sh2007-5ha", 5.0), ("sh2007-10ha", 10.0),
                                                ("synthetic", 4.0), ("canyon", 4.0)])
def test_named_scenarios(name, hectares, sh2007_path):
    scenario = load_scenario(name)
    assert scenario.area.size_m2 / 10_000 == pytest.approx(hectares)
    mask = scenario.area.cell_mask(scenario.bathymetry)
    assert not scenario.bathymetry.nodata_mask[mask].any()  # fully inside gap-free data
    x0, y0, _, _ = scenario.area.bounds
    assert (scenario.start.x, scenario.start.y) == (x0, y0)
    assert scenario.start.yaw == pytest.approx(np.pi / 2)  # the long side runs north


def test_synthetic_seabed_has_its_features():
    bathy = load_scenario("synthetic").bathymetry
    low, high = bathy.elevation_range
    assert -20 < low < high < -10
    flat = bathy.elevation[100:400, 20:60]  # western flat strip
    assert np.ptp(flat) < 0.2
    assert np.ptp(bathy.elevation[300:400, 150:400]) > 1.0  # sand waves and mounds
    assert load_scenario("synthetic", seed=1).bathymetry.elevation.tobytes() != bathy.elevation.tobytes()


def test_canyon_is_steep_with_30_m_of_relief():
    scenario = load_scenario("canyon")
    mask = scenario.area.cell_mask(scenario.bathymetry)
    z = scenario.bathymetry.elevation.astype(float)
    gy, gx = np.gradient(z, scenario.bathymetry.cell_size)
    slope = np.degrees(np.arctan(np.hypot(gx, gy)))[mask]
    assert 25 < np.ptp(z[mask]) < 35
    assert 10 < np.median(slope) < 20


def test_unknown_scenario_lists_the_names():
    with pytest.raises(ConfigError, match="sh2007-5ha"):
        load_scenario("atlantis")
    assert set(NAMED_SCENARIOS) == {"sh2007-5ha", "sh2007-10ha", "synthetic", "canyon"}
