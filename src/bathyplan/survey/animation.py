"""A time-lapse of a finished run (``bathyplan animate``): one frame per map checkpoint with the
ground truth, the posterior mean and the posterior sigma, the path flown so far, the current
plan's viewpoint (star) and the candidates it was chosen from (rings), as an animated GIF
(Pillow, through matplotlib)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.animation import FuncAnimation, PillowWriter

from bathyplan.errors import DataError
from bathyplan.registry import make_map
from bathyplan.survey.evaluate import checkpoint_files, load_run_scenario
from bathyplan.survey.outputs import read_plans

MAX_CELLS = 40_000
"""Cells per frame (the grid is strided down to about this many)."""


def animate_run(run: Path, out: Path | None = None, fps: float = 4.0) -> tuple[Path, int]:
    """Write the run's time-lapse GIF; returns its path and the number of frames.

    Raises:
        DataError: the run has no map checkpoints (``--no-map``, or ``save_checkpoints`` off).
    """
    if not (run / "summary.json").is_file():
        raise DataError(f"{run} is not a finished run folder (no summary.json)")
    scenario, config = load_run_scenario(run)
    checkpoints = checkpoint_files(run)
    online_map = make_map(scenario, config)
    trajectory = np.loadtxt(run / "trajectory_true.csv", delimiter=",", skiprows=1, ndmin=2)
    plans = read_plans(run / "plans.jsonl")
    bathy, area = scenario.bathymetry, scenario.area
    x0, y0, x1, y1 = area.bounds
    stride = max(1, int(np.ceil(np.sqrt((x1 - x0) * (y1 - y0) / bathy.cell_size**2
                                        / MAX_CELLS))))
    xs, ys = bathy.cell_centres()
    cols = np.flatnonzero((xs >= x0) & (xs <= x1))[::stride]
    rows = np.flatnonzero((ys >= y0) & (ys <= y1))[::stride]
    xx, yy = np.meshgrid(xs[cols], ys[rows])
    inside = area.contains(xx, yy)
    truth = np.where(inside, bathy.elevation[np.ix_(rows, cols)], np.nan)
    low, high = np.nanpercentile(truth, [1, 99])
    extent = [xs[cols[0]], xs[cols[-1]], ys[rows[0]], ys[rows[-1]]]

    fig, axes = plt.subplots(1, 3, figsize=(12, 4.6), constrained_layout=True)
    images = []
    for ax, title, cmap, limits in ((axes[0], "ground truth", "viridis", (low, high)),
                                    (axes[1], "posterior mean", "viridis", (low, high)),
                                    (axes[2], "posterior sigma (m)", "magma", (0, None))):
        image = ax.imshow(truth, origin="lower", extent=extent, cmap=cmap, vmin=limits[0],
                          vmax=limits[1])
        ax.set_title(title)
        ax.set_xlabel("x (m)")
        images.append(image)
    axes[0].set_ylabel("y (m)")
    fig.colorbar(images[0], ax=axes[:2], shrink=0.8, label="elevation (m)")
    fig.colorbar(images[2], ax=axes[2], shrink=0.8)
    paths = [ax.plot([], [], "w-", lw=0.8)[0] for ax in axes]
    targets = [ax.plot([], [], "r*", ms=9)[0] for ax in axes]
    options = [ax.plot([], [], "o", mfc="none", mec="red", ms=6)[0] for ax in axes]
    header = fig.suptitle("")

    def frame(k: int) -> list:
        distance, path = checkpoints[k]
        online_map.load(path)
        mean, std = online_map.predict(xx, yy, include_noise=True)
        images[1].set_data(np.where(inside, mean, np.nan))
        sigma = np.where(inside, std, np.nan)
        images[2].set_data(sigma)
        images[2].set_clim(0, np.nanpercentile(sigma, 99) if k == 0 else images[2].norm.vmax)
        flown = trajectory[trajectory[:, 1] <= distance]
        current = [p for p in plans if p.get("distance", 0.0) <= distance and "viewpoint" in p]
        candidates = np.asarray(current[-1].get("candidates", []) if current else [],
                                dtype=float).reshape(-1, 2)
        for line, star, ring in zip(paths, targets, options, strict=True):
            line.set_data(flown[:, 2], flown[:, 3])
            star.set_data(*([current[-1]["viewpoint"][0]], [current[-1]["viewpoint"][1]])
                          if current else ([], []))
            ring.set_data(candidates[:, 0], candidates[:, 1])
        header.set_text(f"{scenario.name}: {distance:.0f} m flown")
        return [*images, *paths, *targets, *options, header]

    animation = FuncAnimation(fig, frame, frames=len(checkpoints), blit=False)
    out = out or run / "timelapse.gif"
    # PillowWriter takes a float frame rate (a frame lasts 1000 / fps ms); its stub says int.
    animation.save(out, writer=PillowWriter(fps=fps), dpi=60)  # type: ignore[arg-type]
    plt.close(fig)
    return out, len(checkpoints)
