import math

import numpy as np
import pytest

from bathyplan.world.vehicle import DubinsPath, DubinsSpace, Pose

R = 10.0


@pytest.mark.parametrize(
    ("goal", "expected"),
    [
        (Pose(50.0, 0.0, 0.0), 50.0),  # straight line
        (Pose(R, R, math.pi / 2), math.pi * R / 2),  # quarter circle to the left
        (Pose(R, -R, -math.pi / 2), math.pi * R / 2),  # quarter circle to the right
        (Pose(0.0, 2 * R, math.pi), math.pi * R),  # U-turn of diameter 2R
        (Pose(30.0, 2 * R, math.pi), math.pi * R + 30.0),  # straight then U-turn
        (Pose(0.0, 0.0, math.pi), math.pi * R * 7 / 3),  # turn on the spot: LRL of 7/3 pi R
    ],
)
def test_dubins_lengths_match_closed_forms(goal, expected):
    assert DubinsSpace(R).distance(Pose(0.0, 0.0, 0.0), goal) == pytest.approx(expected, rel=1e-9)


def test_sampled_path_is_continuous_and_respects_the_turning_radius():
    path = DubinsPath([Pose(0, 0, 0), Pose(5, 30, math.pi), Pose(-20, -10, -1.0)], R)
    step = 0.1
    poses = path.sample_every(step)
    gaps = np.hypot(*np.diff(poses[:, :2], axis=0).T)
    assert gaps.max() <= step * 1.001
    assert gaps.sum() == pytest.approx(path.length, rel=1e-3)
    turn = np.abs((np.diff(poses[:, 2]) + math.pi) % (2 * math.pi) - math.pi)
    assert (turn / gaps.clip(1e-12)).max() <= 1.0 / R * 1.01
    assert np.allclose(poses[0], [0, 0, 0]) and np.allclose(poses[-1, :2], [-20, -10])
    np.testing.assert_allclose(path.sample(np.array([path.cumulative[1]]))[0, :2], [5, 30],
                               atol=1e-6)
