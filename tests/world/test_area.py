import numpy as np
import pytest

from bathyplan.errors import AreaError
from bathyplan.world.area import SurveyArea, parse_area
from bathyplan.world.bathymetry import Bathymetry


def test_parse_rectangle_and_polygons():
    rect = parse_area("10,50,20,80")
    assert rect.bounds == (10.0, 20.0, 50.0, 80.0) and rect.is_rectangle
    assert rect.long_axis == "y" and rect.size_m2 == 2400.0
    tri = parse_area("0 0, 40 0, 0 30")
    assert not tri.is_rectangle and tri.size_m2 == pytest.approx(600.0)
    wkt = parse_area("POLYGON((0 0, 40 0, 0 30, 0 0))")
    assert wkt.size_m2 == pytest.approx(600.0)
    assert tri.contains(np.array([5.0, 35.0]), np.array([5.0, 25.0])).tolist() == [True, False]


@pytest.mark.parametrize("text", ["1,2,3", "a,b,c,d", "0 0, 1", "5,1,0,4", "0 0, 1 1, 2 2"])
def test_malformed_areas_are_refused(text):
    with pytest.raises(AreaError):
        parse_area(text)


def _grid_with_hole(hole_cells: int) -> Bathymetry:
    grid = np.full((100, 100), -15.0)
    grid.ravel()[:hole_cells] = np.nan  # along the south rows
    return Bathymetry(grid, 1.0)


def test_area_partly_outside_the_grid_is_refused():
    with pytest.raises(AreaError, match="partly outside the grid"):
        SurveyArea.rectangle(50, 120, 10, 60).validate_against(_grid_with_hole(0))


def test_area_with_too_much_nodata_is_refused():
    area = SurveyArea.rectangle(0, 100, 0, 100)
    area.validate_against(_grid_with_hole(100))  # exactly 1 %: accepted
    with pytest.raises(AreaError, match="no-data"):
        area.validate_against(_grid_with_hole(101))
