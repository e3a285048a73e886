"""A map-model plug-in: the mean of the beams in each 2 m cell; cells without a beam keep the
chart's centre and spread. It does not learn and gives planners no posterior."""

from pathlib import Path

import numpy as np

CELL_M = 2.0
BEAM_SIGMA_M = 0.1


class CellMeanMap:
    """``factory(scenario, config, seed)``."""

    steps_per_second = 0.0
    steps = 0

    def __init__(self, scenario, config, seed):
        x0, y0, x1, y1 = scenario.area.bounds
        self.origin = np.array([x0, y0])
        self.shape = (int((y1 - y0) // CELL_M) + 1, int((x1 - x0) // CELL_M) + 1)
        low, high = scenario.bathymetry.elevation_range
        self.prior = (0.5 * (low + high), (high - low) / 4)
        self.sums = np.zeros(self.shape)
        self.counts = np.zeros(self.shape)
        self.first_beams_mean = None
        self.events = {"beams_outside": 0}

    @property
    def num_data(self) -> int:
        return int(self.counts.sum())

    def _cells(self, x, y):
        col = np.floor((np.asarray(x) - self.origin[0]) / CELL_M).astype(int)
        row = np.floor((np.asarray(y) - self.origin[1]) / CELL_M).astype(int)
        inside = (row >= 0) & (row < self.shape[0]) & (col >= 0) & (col < self.shape[1])
        return np.clip(row, 0, self.shape[0] - 1), np.clip(col, 0, self.shape[1] - 1), inside

    def add_beams(self, x, y, z, omega) -> int:
        if self.first_beams_mean is None and len(z):
            self.first_beams_mean = float(np.mean(z))
        row, col, inside = self._cells(x, y)
        self.events["beams_outside"] += int((~inside).sum())
        np.add.at(self.sums, (row[inside], col[inside]), np.asarray(z)[inside])
        np.add.at(self.counts, (row[inside], col[inside]), 1)
        return int(inside.sum())

    def train(self, steps: int) -> int:
        return 0

    def snapshot(self):
        return None

    def predict(self, x, y, include_noise=False):
        row, col, _ = self._cells(x, y)
        n = self.counts[row, col]
        seen = n > 0
        mean = np.where(seen, self.sums[row, col] / np.maximum(n, 1), self.prior[0])
        std = np.where(seen, BEAM_SIGMA_M / np.sqrt(np.maximum(n, 1)), self.prior[1])
        return mean, std

    def diagnostics(self) -> dict[str, float]:
        return {"noise_sigma_m": BEAM_SIGMA_M}

    def save(self, path: str | Path) -> None:
        with Path(path).open("wb") as fh:
            np.savez(fh, sums=self.sums, counts=self.counts,
                     first=np.nan if self.first_beams_mean is None else self.first_beams_mean)

    def load(self, path: str | Path) -> None:
        state = np.load(path)
        self.sums, self.counts = state["sums"], state["counts"]
        first = float(state["first"])
        self.first_beams_mean = None if np.isnan(first) else first
