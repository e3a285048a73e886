"""``bathyplan compare BASE OTHER``: two campaigns on the same scenarios, seed by seed.

Deciding whether a setting or a change of code helps means comparing two campaigns, and a seed's
outcome moves with the host's rounding as much as with many changes (docs/design.md,
"Reproducibility"). So the comparison is paired: for each scenario and planner the two
campaigns share, the runs of the same seed are set side by side, and the differences (OTHER
minus BASE) get an interval over the seeds (:func:`~bathyplan.experiments.report.mean_interval`).

- The level is BASE's lawn-mower level on that scenario (its mean final RMSE + 1 % of RMSE(0)),
  or OTHER's where BASE has no lawn-mower: both campaigns are judged by one yardstick. On a
  procedural scenario, where each seed is another seabed, each seed's own lawn-mower's level
  (:func:`~bathyplan.experiments.report.lawnmower_levels`).
- Per pair: where each run first reaches the level ("never" if not), its final RMSE, its least
  share of cells within 2 sigma and its median planning time t_r.
- Per planner: how many of the paired seeds reach the level in each; the mean difference of
  the reach distance (over the seeds both reach) and of the final RMSE, each with its interval;
  the median t_r of each.
- What differs between the two: the settings of their first paired runs (``config.toml``) and
  their computing platforms, since a platform of other rounding alone gives other samples.
- With an output file, a figure beside it: each seed's reach and final RMSE, BASE against
  OTHER.

Only the two campaigns' run folders are read; nothing is written there.
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from bathyplan.errors import DataError
from bathyplan.experiments.report import (
    CONFIDENCE,
    PerRun,
    distance_to_finish,
    interval_text,
    lawnmower_levels,
    load_runs,
    mean_interval,
    plan_times,
    value_for_run,
)
from bathyplan.survey.outputs import platform_label
from bathyplan.world.scenarios import seabed_per_seed

Runs = dict[tuple[str, str], list[dict]]


def level(runs: Runs, scenario: str) -> PerRun | None:
    """The lawn-mower level of ``scenario`` in ``runs``: one for every seed, or each seed's on a
    procedural scenario (:func:`~bathyplan.experiments.report.lawnmower_levels`); None without
    lawn-mower runs."""
    lawnmower = runs.get((scenario, "lawnmower"))
    return lawnmower_levels(lawnmower, seabed_per_seed(scenario))[0] if lawnmower else None


def _median_t_r(run: dict) -> float:
    times = plan_times(run["plans"])
    return float(np.median(times)) if times else math.nan


def _least_within_2sigma(run: dict) -> float:
    within = run["metrics"].get("within_2sigma")
    return float(np.min(within)) if within is not None and len(within) else math.nan


def paired_rows(base: list[dict], other: list[dict], threshold: PerRun | None
                ) -> list[dict[str, Any]]:
    """One row per seed in both groups (sorted by seed): reach distance (NaN if never or
    without a level, or without that seed's level), final RMSE, least share within 2 sigma and
    median t_r of each side."""
    by_seed = {r["seed"]: r for r in other}
    rows = []
    for run in sorted(base, key=lambda r: r["seed"]):
        twin = by_seed.get(run["seed"])
        if twin is None:
            continue
        row: dict[str, Any] = {"seed": run["seed"]}
        for side, r in (("base", run), ("other", twin)):
            row[f"{side}_reach_m"] = (distance_to_finish(r["metrics"],
                                                         value_for_run(threshold, r))
                                      if threshold is not None else math.nan)
            row[f"{side}_final_m"] = float(r["metrics"]["rmse_m"][-1])
            row[f"{side}_within_2sigma"] = _least_within_2sigma(r)
            row[f"{side}_t_r_s"] = _median_t_r(r)
        rows.append(row)
    return rows


def paired_summary(rows: list[dict[str, Any]]) -> dict[str, float]:
    """Over the paired seeds: reaches on each side, the mean reach difference (OTHER minus
    BASE, over the seeds both reach) and the mean final-RMSE difference, with their
    intervals, and each side's median of the runs' median t_r."""
    reach = [r["other_reach_m"] - r["base_reach_m"] for r in rows
             if np.isfinite(r["other_reach_m"]) and np.isfinite(r["base_reach_m"])]
    final = [r["other_final_m"] - r["base_final_m"] for r in rows]
    reach_low, reach_high = mean_interval(reach)
    final_low, final_high = mean_interval(final)

    def median(key: str) -> float:
        values = [r[key] for r in rows if np.isfinite(r[key])]
        return float(np.median(values)) if values else math.nan

    return {"pairs": len(rows),
            "base_reaches": int(sum(np.isfinite(r["base_reach_m"]) for r in rows)),
            "other_reaches": int(sum(np.isfinite(r["other_reach_m"]) for r in rows)),
            "both_reach": len(reach),
            "reach_diff_m": float(np.mean(reach)) if reach else math.nan,
            "reach_diff_low_m": reach_low, "reach_diff_high_m": reach_high,
            "final_diff_m": float(np.mean(final)) if final else math.nan,
            "final_diff_low_m": final_low, "final_diff_high_m": final_high,
            "base_t_r_s": median("base_t_r_s"), "other_t_r_s": median("other_t_r_s")}


def _flatten(table: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in table.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            out.update(_flatten(value, f"{name}."))
        else:
            out[name] = value
    return out


def settings_difference(base_folder: Path, other_folder: Path) -> list[str]:
    """``section.key: BASE -> OTHER`` for each setting that differs between two runs'
    ``config.toml`` ('absent' where one run has no such setting: made before it existed).
    Empty when neither run has a readable ``config.toml``."""
    tables: list[dict[str, Any] | None] = []
    for folder in (base_folder, other_folder):
        try:
            tables.append(_flatten(tomllib.loads((folder / "config.toml").read_text())))
        except (OSError, tomllib.TOMLDecodeError):
            tables.append(None)
    base, other = tables
    if base is None or other is None:
        return [] if base is None and other is None else ["a run has no readable config.toml"]
    lines = []
    for key in sorted(set(base) | set(other)):
        if key == "survey.seed" or base.get(key) == other.get(key):
            continue
        lines.append(f"{key}: {base.get(key, 'absent')!r} -> {other.get(key, 'absent')!r}"
                     .replace("'absent'", "absent"))
    return lines


def _reach(value: float) -> str:
    return f"{value:,.0f}" if np.isfinite(value) else "never"


def _figure(value: float, style: str) -> str:
    return f"{value:{style}}" if np.isfinite(value) else "—"


def _levels(base: Runs, other: Runs, scenario: str) -> tuple[PerRun | None, str]:
    """The scenario's level and whose lawn-mower set it (BASE's, else OTHER's)."""
    threshold = level(base, scenario)
    if threshold is not None:
        return threshold, "BASE"
    return level(other, scenario), "OTHER"


def reach_figure(paired: dict[tuple[str, str], list[dict[str, Any]]], path: Path) -> None:
    """Per scenario, each paired seed's reach (top) and final RMSE (bottom), BASE against
    OTHER, one colour per planner; a run that never reaches sits on the frame's far edge."""
    scenarios = sorted({s for s, _ in paired})
    fig, axes = plt.subplots(2, len(scenarios), figsize=(5 * len(scenarios), 9.5),
                             squeeze=False)
    for column, scenario in enumerate(scenarios):
        groups = {p: rows for (s, p), rows in sorted(paired.items()) if s == scenario and rows}
        reaches = [r[k] for rows in groups.values() for r in rows
                   for k in ("base_reach_m", "other_reach_m") if np.isfinite(r[k])]
        missing = any(not np.isfinite(r[k]) for rows in groups.values() for r in rows
                      for k in ("base_reach_m", "other_reach_m"))
        edge = (1.08 * max(reaches) if reaches else 1.0) if missing else None
        for row, (key, label, never) in enumerate((("reach_m", "reach (m)", edge),
                                                   ("final_m", "final RMSE (m)", None))):
            ax = axes[row, column]
            for planner, rows in groups.items():
                xs = np.array([r[f"base_{key}"] for r in rows])
                ys = np.array([r[f"other_{key}"] for r in rows])
                if never is not None:
                    xs, ys = np.where(np.isfinite(xs), xs, never), np.where(np.isfinite(ys),
                                                                            ys, never)
                ax.scatter(xs, ys, label=planner, s=28, alpha=0.8)
            low, high = ax.get_xlim()
            low, high = min(low, ax.get_ylim()[0]), max(high, ax.get_ylim()[1])
            ax.plot([low, high], [low, high], color="grey", lw=0.8, zorder=0)
            if never is not None:
                ax.axhline(never, color="grey", ls=":", lw=0.8)
                ax.axvline(never, color="grey", ls=":", lw=0.8)
                ax.text(never, low, " never", rotation=90, va="bottom", fontsize=8)
            ax.set_xlim(low, high)
            ax.set_ylim(low, high)
            ax.set_aspect("equal")
            ax.set_xlabel(f"BASE: {label}")
            ax.set_ylabel(f"OTHER: {label}")
            ax.set_title(f"{scenario}: {label}, one point per seed", fontsize=9)
        axes[0, column].legend(fontsize=8, loc="upper left")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def compare_campaigns(base_dir: Path, other_dir: Path, figure: Path | None = None
                      ) -> list[str]:
    """Markdown lines comparing ``other_dir`` with ``base_dir`` (see the module docstring);
    with ``figure``, also :func:`reach_figure` there, linked from the text.

    Raises:
        DataError: a folder holds no finished runs, or the two share no scenario, planner and
            seed.
    """
    base, other = load_runs(base_dir, derived=False), load_runs(other_dir, derived=False)
    shared = sorted(set(base) & set(other))
    paired = {key: paired_rows(base[key], other[key], _levels(base, other, key[0])[0])
              for key in shared}
    if not any(paired.values()):
        raise DataError(f"{base_dir} and {other_dir} share no scenario, planner and seed")
    lines = [f"# {other_dir} against {base_dir}", "",
             "Paired by seed; differences are OTHER minus BASE, with "
             f"{100 * CONFIDENCE:.0f} % intervals over the seeds (BCa bootstrap; '—' under "
             "three seeds). Reach: the first distance at the lawn-mower level of BASE "
             "(of OTHER where BASE has no lawn-mower). The intervals are over seeds, on "
             "each campaign's own rounding. Where the two runs of a seed round differently "
             "(another change, setting or host), pairing removes little of the spread, and "
             "neither campaign's rounding is a draw the intervals see: a host alone has "
             "moved most seeds of a campaign one way, so an interval that excludes zero "
             "may still hold the rounding's effect as well as the change's "
             "(docs/design.md, \"Intervals over seeds\").", ""]
    platforms = {side: sorted({platform_label(r["summary"].get("platform"))
                               for key in shared for r in runs[key]})
                 for side, runs in (("BASE", base), ("OTHER", other))}
    for side, labels in platforms.items():
        lines.append(f"- {side} platforms: {'; '.join(labels)}")
    if platforms["BASE"] != platforms["OTHER"]:
        lines.append("- The platforms differ: a seed's runs may round differently there "
                     "(where their numerics fingerprints differ, they do), so a difference "
                     "may be the change's and the host's together; times are the hosts' own.")
    # Per planner, from its first pair: campaigns often link another campaign's baselines.
    for planner in sorted({p for _, p in shared}):
        scenario, planner = next(key for key in shared if key[1] == planner and paired[key])
        folder = f"{scenario}/{planner}/{paired[(scenario, planner)][0]['seed']}"
        changed = settings_difference(base_dir / folder, other_dir / folder)
        lines.append(f"- Settings that differ, {planner} ({folder}): "
                     + ("; ".join(f"`{c}`" for c in changed) if changed else "none"))
    lines.append("")
    if figure is not None:
        reach_figure(paired, figure)
        lines += [f"![Seed by seed]({figure.name})", ""]
    for scenario in sorted({s for s, _ in shared}):
        threshold, source = _levels(base, other, scenario)
        if threshold is None:
            where = "no lawn-mower in either: no reach"
        elif isinstance(threshold, float):
            where = f"level {threshold:.4f} m ({source}'s lawn-mower)"
        else:
            where = (f"each seed's own level ({source}'s lawn-mower of that seed's seabed: "
                     + ", ".join(f"{seed} {v:.4f} m" for seed, v in sorted(threshold.items()))
                     + ")")
        lines += [f"## {scenario}: {where}", "",
                  "| planner | pairs | reach, BASE / OTHER | reach difference (m) | its interval "
                  "(m) | final RMSE difference (m) | its interval (m) | median t_r, BASE / "
                  "OTHER (s) |", "| --- | --- | --- | --- | --- | --- | --- | --- |"]
        details = []
        for planner in sorted(p for s, p in shared if s == scenario):
            rows = paired[(scenario, planner)]
            if not rows:
                continue
            s = paired_summary(rows)
            lines.append(
                f"| {planner} | {s['pairs']} | {s['base_reaches']} / {s['other_reaches']} | "
                f"{_figure(s['reach_diff_m'], '+,.0f')} "
                f"({s['both_reach']} both) | "
                f"{interval_text(s['reach_diff_low_m'], s['reach_diff_high_m'], 0, signed=True)} | "
                f"{_figure(s['final_diff_m'], '+.4f')} | "
                f"{interval_text(s['final_diff_low_m'], s['final_diff_high_m'], 4, signed=True)} | "
                f"{_figure(s['base_t_r_s'], '.2f')} / {_figure(s['other_t_r_s'], '.2f')} |")
            details += [f"| {planner} | {r['seed']} | {_reach(r['base_reach_m'])} / "
                        f"{_reach(r['other_reach_m'])} | {r['base_final_m']:.4f} / "
                        f"{r['other_final_m']:.4f} | "
                        f"{_figure(100 * r['base_within_2sigma'], '.2f')} / "
                        f"{_figure(100 * r['other_within_2sigma'], '.2f')} | "
                        f"{_figure(r['base_t_r_s'], '.2f')} / {_figure(r['other_t_r_s'], '.2f')} |"
                        for r in rows]
        lines += ["", "| planner | seed | reach (m), BASE / OTHER | final RMSE (m) | least "
                  "within 2σ (%) | median t_r (s) |", "| --- | --- | --- | --- | --- | --- |",
                  *details, ""]
    return lines


def write_comparison(base_dir: Path, other_dir: Path, out: Path | None = None) -> str:
    """The comparison as Markdown; with ``out``, also written there, with its figure beside
    it (``out`` with the suffix ``.png``). Without ``out`` nothing is written."""
    figure = out.with_suffix(".png") if out is not None else None
    try:
        if out is not None:
            out.parent.mkdir(parents=True, exist_ok=True)
        text = "\n".join(compare_campaigns(base_dir, other_dir, figure))
        if out is not None:
            out.write_text(text)
    except OSError as exc:
        raise DataError(f"cannot write the comparison to {out}: {exc}") from None
    return text
