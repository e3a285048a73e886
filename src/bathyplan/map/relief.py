"""The relief of a map's mean: what the map's sigma does not know about (docs/design.md, "Map").

A stationary GP's mean returns to its prior within a lengthscale of the data while the seabed
keeps its slope, so the error beside a swath grows with the slope seen at its edge times the
distance from it. Both the evaluator's depth sigma (:func:`bathyplan.survey.mapping.depth_sigma`)
and the planners' value of unswept seabed (:mod:`bathyplan.planners.swept`) use that product.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

MeanFunction = Callable[[np.ndarray, np.ndarray], np.ndarray]


def mean_slope(mean: MeanFunction, x: np.ndarray, y: np.ndarray, step: float = 1.0) -> np.ndarray:
    """Slope of ``mean`` at points (its units per metre), from central differences of ``step`` m.

    Args:
        mean: the map's mean at local (x, y), any matching shape.
        x, y: (n,) local points, m.

    Returns:
        (n,) slope magnitudes.
    """
    x = np.asarray(x, dtype=np.float64).ravel()
    y = np.asarray(y, dtype=np.float64).ravel()
    dx = np.array([step, -step, 0.0, 0.0])[:, None]
    dy = np.array([0.0, 0.0, step, -step])[:, None]
    probe = np.asarray(mean((x[None, :] + dx).ravel(), (y[None, :] + dy).ravel()))
    probe = probe.reshape(4, -1)
    return np.hypot(probe[0] - probe[1], probe[2] - probe[3]) / (2.0 * step)
