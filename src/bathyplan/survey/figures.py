"""Figures of a survey (matplotlib, non-interactive backend)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from bathyplan.survey.loop import SurveyResult
from bathyplan.survey.outputs import CHI2_2D_95, map_window, window_extent
from bathyplan.world.scenarios import Scenario


def survey_figure(result: SurveyResult, scenario: Scenario, planner: str, path: Path) -> None:
    """Two panels on the ground truth: the true and estimated paths; the swath footprint."""
    rows, cols = map_window(scenario, margin=30.0)
    extent = window_extent(scenario, rows, cols)
    elevation = scenario.bathymetry.elevation[rows, cols]
    boundary = np.asarray([*scenario.area.vertices, scenario.area.vertices[0]])
    traj = result.trajectory
    fig, axes = plt.subplots(1, 2, figsize=(13, 6.5), sharex=True, sharey=True)
    for ax in axes:
        image = ax.imshow(elevation, origin="lower", extent=extent, cmap="viridis",
                          interpolation="nearest")
        ax.plot(boundary[:, 0], boundary[:, 1], color="red", lw=1.5, label="survey area")
        ax.plot(scenario.start.x, scenario.start.y, "o", color="red", ms=6, label="start")
        ax.set_xlabel("x east (m, local frame)")
        ax.set_aspect("equal")
    axes[0].set_ylabel("y north (m, local frame)")
    axes[0].plot(traj["true_x"], traj["true_y"], color="black", lw=0.9, label="true path")
    axes[0].plot(traj["est_x"], traj["est_y"], color="orange", lw=0.7, ls="--",
                 label="estimated path")
    _error_ellipses(axes[0], traj)
    error = np.hypot(traj["est_x"] - traj["true_x"], traj["est_y"] - traj["true_y"])
    drift = f"\nposition error: final {error[-1]:.2f} m, max {error.max():.2f} m" \
        if len(error) else ""
    axes[0].set_title(f"ground truth and path: {result.distance:,.0f} m, "
                      f"{len(result.beams):,} beams{drift}", fontsize=10)
    if result.coverage_grid.size:
        covered = result.coverage_grid[rows, cols]
        overlay = np.zeros((*covered.shape, 4))
        overlay[covered] = (1.0, 1.0, 1.0, 0.55)
        axes[1].imshow(overlay, origin="lower", extent=extent, interpolation="nearest")
    axes[1].plot([], [], "s", color=(1, 1, 1, 0.8), mec="grey", label="swath footprint")
    axes[1].set_title(f"swath footprint: coverage {100 * result.coverage:.2f} %", fontsize=10)
    for ax in axes:
        ax.legend(loc="upper right", fontsize=8, framealpha=0.8)
    fig.colorbar(image, ax=axes, shrink=0.8, label="elevation (m, positive up)")
    fig.suptitle(f"{scenario.name} — {planner} ({result.end_reason})", fontsize=11)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _error_ellipses(ax, traj: dict[str, np.ndarray], count: int = 24) -> None:
    """The navigation's 95 % position ellipses, to scale, at ``count`` points along the estimated
    path (the true path should pass through them)."""
    from matplotlib.patches import Ellipse

    n = len(traj["est_x"])
    if n == 0:
        return
    drawn = False
    for k in np.unique(np.linspace(0, n - 1, count).round().astype(int)):
        cov = np.array([[traj["cov_xx"][k], traj["cov_xy"][k]],
                        [traj["cov_xy"][k], traj["cov_yy"][k]]])
        values, vectors = np.linalg.eigh(cov)
        if values.max() <= 0:
            continue
        width, height = 2 * np.sqrt(CHI2_2D_95 * np.clip(values[::-1], 0, None))
        angle = np.degrees(np.arctan2(vectors[1, 1], vectors[0, 1]))
        ax.add_patch(Ellipse((traj["est_x"][k], traj["est_y"][k]), width, height, angle=angle,
                             fill=False, color="orange", lw=0.9,
                             label=None if drawn else "95 % position ellipse (to scale)"))
        drawn = True


def map_figure(result: SurveyResult, scenario: Scenario, mean: np.ndarray, std: np.ndarray,
               path: Path) -> None:
    """Ground truth, map mean, map sigma and error, each with the true path."""
    rows, cols = map_window(scenario)
    extent = window_extent(scenario, rows, cols)
    truth = scenario.bathymetry.elevation[rows, cols].astype(float)
    truth = np.where(np.isnan(mean), np.nan, truth)
    error = mean - truth
    vmin, vmax = np.nanpercentile(truth, [1, 99])
    emax = max(float(np.nanpercentile(np.abs(error), 99)), 1e-3)
    panels = [("ground truth (m)", truth, "viridis", vmin, vmax),
              ("map mean (m)", mean, "viridis", vmin, vmax),
              ("map σ (m)", std, "magma", 0.0, float(np.nanpercentile(std, 99))),
              ("error: mean − truth (m)", error, "RdBu_r", -emax, emax)]
    fig, axes = plt.subplots(1, 4, figsize=(18, 5.2), sharex=True, sharey=True)
    traj = result.trajectory
    for ax, (title, data, cmap, lo, hi) in zip(axes, panels, strict=True):
        image = ax.imshow(data, origin="lower", extent=extent, cmap=cmap, vmin=lo, vmax=hi,
                          interpolation="nearest")
        ax.plot(traj["true_x"], traj["true_y"], color="black", lw=0.5, alpha=0.7)
        ax.set_title(title, fontsize=10)
        ax.set_aspect("equal")
        ax.set_xlim(extent[0], extent[1])
        ax.set_ylim(extent[2], extent[3])
        ax.set_xlabel("x east (m)")
        fig.colorbar(image, ax=ax, shrink=0.75)
    axes[0].set_ylabel("y north (m)")
    rmse = float(np.sqrt(np.nanmean(error**2)))
    fig.suptitle(f"{scenario.name}: SVGP-UI map after {result.distance:,.0f} m "
                 f"(RMSE {rmse:.3f} m)", fontsize=11)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def rmse_figure(metrics: dict[str, np.ndarray], title: str, path: Path) -> None:
    """RMSE (whole area, and over swept seabed where ``metrics.csv`` has it) and coverage
    against distance travelled."""
    fig, ax = plt.subplots(figsize=(7, 4.2))
    ax.plot(metrics["distance_m"], metrics["rmse_m"], color="tab:blue", lw=1.5, label="RMSE")
    if "rmse_swept_m" in metrics:
        ax.plot(metrics["distance_m"], metrics["rmse_swept_m"], color="tab:blue", lw=1,
                ls=":", label="RMSE over swept seabed")
        ax.legend(fontsize=8, loc="upper right")
    ax.set_xlabel("distance travelled (m)")
    ax.set_ylabel("RMSE against ground truth (m)", color="tab:blue")
    ax.set_ylim(bottom=0)
    ax.grid(alpha=0.3)
    twin = ax.twinx()
    twin.plot(metrics["distance_m"], 100 * metrics["coverage"], color="tab:orange", lw=1,
              ls="--", label="coverage")
    twin.set_ylabel("coverage (%)", color="tab:orange")
    twin.set_ylim(0, 105)
    ax.set_title(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def uncertainty_figure(metrics: dict[str, np.ndarray], title: str, path: Path) -> None:
    """The map's uncertainty diagnostics against distance (see :mod:`bathyplan.survey.mapping`):
    calibration, sigma near and far from the beams, inducing points inside, hyperparameters."""
    d = metrics["distance_m"]
    fig, axes = plt.subplots(1, 3, figsize=(14, 4))
    ax = axes[0]
    ax.plot(d, 100 * metrics["within_2sigma"], color="tab:green", label="cells within 2σ")
    ax.plot(d, 100 * metrics["inducing_inside"], color="tab:purple", ls="--",
            label="inducing points inside")
    ax.axhline(90, color="grey", lw=0.8, ls=":", label="90 %")
    ax.set_ylim(0, 102)
    ax.set_ylabel("%")
    ax.set_title("calibration and capacity", fontsize=9)
    ax = axes[1]
    ax.plot(d, metrics["sigma_far_m"], color="tab:red", label="σ > 30 m from every beam")
    ax.plot(d, metrics["sigma_near_m"], color="tab:blue", label="σ within 2 m of a beam")
    ax.plot(d, metrics["prior_sigma_m"], color="grey", ls="--", label="prior σ")
    ax.set_ylim(bottom=0)
    ax.set_ylabel("median latent σ (m)")
    ax.set_title("σ: seen against unseen seabed", fontsize=9)
    ax = axes[2]
    ax.plot(d, metrics["lengthscale_m"], color="tab:brown", label="lengthscale (m)")
    twin = ax.twinx()
    twin.plot(d, metrics["noise_sigma_m"], color="tab:cyan", ls="--", label="noise σ (m)")
    twin.set_ylabel("noise σ (m)")
    ax.set_ylabel("lengthscale (m)")
    ax.set_title("hyperparameters", fontsize=9)
    for ax in axes:
        ax.set_xlabel("distance travelled (m)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="best")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
