"""A procedural seabed that always works offline and keeps tests fast.

It holds the kinds of terrain the real scenarios hold: a gentle regional slope, a field of sand
waves, a meandering channel, a few mounds and a flat region, on 0.5 m cells.
"""

from __future__ import annotations

import numpy as np

from bathyplan.world.bathymetry import Bathymetry, GeoReference


def _cell_centres(width: float, height: float, cell_size: float) -> tuple[np.ndarray, np.ndarray]:
    """(ny, nx) x and y of the cell centres of a grid from the origin, m."""
    nx, ny = round(width / cell_size), round(height / cell_size)
    return np.meshgrid((np.arange(nx) + 0.5) * cell_size, (np.arange(ny) + 0.5) * cell_size)


def synthetic_seabed(
    seed: int = 0, width: float = 240.0, height: float = 240.0, cell_size: float = 0.5
) -> Bathymetry:
    """Make the synthetic seabed.

    Args:
        seed: seeds the mound positions and sand-wave phase; the layout is otherwise fixed.
        width, height: grid extent in m.
        cell_size: cell edge in m.

    Returns:
        A grid with elevations between about -19 m and -11 m.
    """
    rng = np.random.default_rng(seed)
    xx, yy = _cell_centres(width, height, cell_size)
    u, v = xx / width, yy / height

    z = -14.0 - 2.0 * u + 0.8 * v  # regional slope, deeper to the east
    flat = 1.0 / (1.0 + np.exp((u - 0.35) / 0.03))  # western flat strip: 1 there, 0 elsewhere
    z = flat * -13.5 + (1 - flat) * z

    # Sand waves in the north-east: 0.4 m high, 12 m wavelength, crests running NNW.
    phase = rng.uniform(0, 2 * np.pi)
    crest = np.cos(2 * np.pi * (0.95 * xx + 0.3 * yy) / 12.0 + phase)
    sand_field = (1 - flat) / (1.0 + np.exp(-(v - 0.45) / 0.04))
    z += 0.2 * crest * sand_field

    # A channel meandering west to east through the south, 2.5 m deep, about 25 m wide.
    centre = 0.22 * height + 10.0 * np.sin(2 * np.pi * xx / (0.8 * width))
    z -= 2.5 * np.exp(-(((yy - centre) / 12.0) ** 2)) * (1 - flat)

    # A few mounds, kept off the flat strip.
    for _ in range(4):
        mx = rng.uniform(0.45, 0.9) * width
        my = rng.uniform(0.35, 0.9) * height
        radius = rng.uniform(5.0, 10.0)
        z += rng.uniform(0.8, 1.8) * np.exp(-((xx - mx) ** 2 + (yy - my) ** 2) / (2 * radius**2))
    return Bathymetry(z.astype(np.float32), cell_size, GeoReference(0.0, 0.0, None),
                      name=f"synthetic-{seed}")


def canyon_seabed(
    seed: int = 0, width: float = 240.0, height: float = 240.0, cell_size: float = 0.5
) -> Bathymetry:
    """A steep procedural seabed: a meandering canyon with gullied walls.

    Most of the area slopes at 10-20 degrees with about 30 m of relief (the walls), which is where
    navigation error and uncertain inputs matter most and where a map's extrapolation is most
    wrong; the gentle ``synthetic`` seabed cannot show either.

    Args:
        seed: seeds the meander's phase, the gullies and the boulders.
        width, height: grid extent in m.
        cell_size: cell edge in m.

    Returns:
        A grid with elevations between about -42 m and -10 m.
    """
    rng = np.random.default_rng(seed)
    xx, yy = _cell_centres(width, height, cell_size)

    # The canyon runs south to north and meanders; its floor deepens to the north.
    phase = rng.uniform(0, 2 * np.pi)
    axis = 0.5 * width + 0.12 * width * np.sin(2 * np.pi * yy / (0.8 * height) + phase)
    across = (xx - axis) / (0.3 * width)
    floor = -38.0 - 3.0 * yy / height
    z = -11.0 + (floor + 11.0) * np.exp(-(across**2))

    # Gullies down the walls, strongest where the wall is steepest.
    wall = np.abs(across) * np.exp(-(across**2))
    gully_phase = rng.uniform(0, 2 * np.pi)
    z += 2.5 * wall * np.cos(2 * np.pi * yy / 22.0 + 3.0 * across + gully_phase)

    # Boulders on the floor and the rims.
    for _ in range(12):
        bx, by = rng.uniform(0.1, 0.9) * width, rng.uniform(0.1, 0.9) * height
        radius = rng.uniform(2.0, 5.0)
        z += rng.uniform(0.5, 2.0) * np.exp(-((xx - bx) ** 2 + (yy - by) ** 2) / (2 * radius**2))
    return Bathymetry(z.astype(np.float32), cell_size, GeoReference(0.0, 0.0, None),
                      name=f"canyon-{seed}")
