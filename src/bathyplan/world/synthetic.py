"""A procedural seabed that always works offline and keeps tests fast.

It holds the kinds of terrain the real scenarios hold: a gentle regional slope, a field of sand
waves, a meandering channel, a few mounds and a flat region, on 0.5 m cells.
"""

from __future__ import annotations

import numpy as np

from bathyplan.world.bathymetry import Bathymetry, GeoReference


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
    nx, ny = round(width / cell_size), round(height / cell_size)
    x = (np.arange(nx) + 0.5) * cell_size
    y = (np.arange(ny) + 0.5) * cell_size
    xx, yy = np.meshgrid(x, y)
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
