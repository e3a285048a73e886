"""A sonar plug-in: a single-beam echosounder, one nadir beam per ping in an 8-degree cone."""

import math

import numpy as np

from bathyplan.world.navigation import NavigationSample
from bathyplan.world.sonar import Beams, FanSwath, beam_input_covariance, cast_rays, starboard

BEAM_WIDTH_DEG = 8.0
RANGE_NOISE_M = 0.05


class SingleBeam:
    """``factory(scenario, config)``: the vehicle's depth from ``config``, the seabed from the
    scenario; its swath is the cone's footprint."""

    def __init__(self, scenario, config):
        self.bathymetry = scenario.bathymetry
        self.geometry = FanSwath(-float(config.vehicle.depth),
                                 math.tan(math.radians(BEAM_WIDTH_DEG) / 2))

    def ping(self, navigation: NavigationSample, rng: np.random.Generator) -> Beams:
        true, sonar_z = navigation.true, self.geometry.sonar_z
        ranges = cast_rays(self.bathymetry, true[:, :2], sonar_z, starboard(true[:, 2]),
                           np.zeros(1))[:, 0]
        hit = np.nonzero(np.isfinite(ranges))[0]
        measured = ranges[hit] + rng.normal(0.0, RANGE_NOISE_M, len(hit))
        est = navigation.estimated[hit]
        omega = beam_input_covariance(navigation.covariance[hit], est[:, 2],
                                      np.zeros(len(hit)), np.zeros(len(hit)))
        return Beams(est[:, 0].astype(np.float32), est[:, 1].astype(np.float32),
                     (sonar_z - measured).astype(np.float32), omega.astype(np.float32),
                     true[hit, :2], hit)
