import json
import math

import numpy as np
import pytest

from bathyplan.cli.main import main
from bathyplan.experiments.compare import (
    compare_campaigns,
    level,
    paired_rows,
    paired_summary,
    settings_difference,
)

DISTANCE = np.arange(0.0, 3001.0, 500.0)


def _write_run(root, planner, seed, reach_at, final, t_r=1.0, settings="[bo]\nbeta = 100.0\n",
               scenario="s"):
    """A run folder as a campaign leaves it: RMSE 1 m until ``reach_at`` (None: never), then
    ``final``; one planned segment timed at ``t_r``."""
    folder = root / scenario / planner / f"seed{seed:03d}"
    folder.mkdir(parents=True)
    rmse = np.where(DISTANCE >= (math.inf if reach_at is None else reach_at), final, 1.0)
    if reach_at is None:
        rmse[-1] = final
    rows = "\n".join(f"{d:.1f},{r:.6f},0.95" for d, r in zip(DISTANCE, rmse, strict=True))
    (folder / "metrics.csv").write_text("distance_m,rmse_m,within_2sigma\n" + rows + "\n")
    (folder / "summary.json").write_text(json.dumps({"distance_m": float(DISTANCE[-1])}))
    plan = {"outcome": "full tree", "timing": {"total_s": t_r}}
    (folder / "plans.jsonl").write_text(json.dumps(plan) + "\n")
    (folder / "config.toml").write_text(f"[survey]\nseed = {seed}\n{settings}")
    return folder


def _campaign(root, nonmyopic, lawnmower_final=0.1, settings="[bo]\nbeta = 100.0\n"):
    for seed in range(len(nonmyopic)):
        _write_run(root, "lawnmower", seed, 3000.0, lawnmower_final)
    for seed, (reach_at, final, t_r) in enumerate(nonmyopic):
        _write_run(root, "nonmyopic", seed, reach_at, final, t_r, settings)


def test_two_campaigns_are_compared_seed_by_seed_on_the_base_level(tmp_path):
    base, other = tmp_path / "base", tmp_path / "other"
    _campaign(base, [(1000.0, 0.10, 1.0), (1500.0, 0.11, 1.2), (2000.0, 0.10, 1.1),
                     (1000.0, 0.105, 1.0)])
    # OTHER's lawn-mower is worse (a higher level), but the yardstick is BASE's: by it, seed 3
    # of OTHER (0.2 m from 500 m on) never reaches the level.
    _campaign(other, [(500.0, 0.09, 0.5), (1000.0, 0.10, 0.6), (1500.0, 0.09, 0.5),
                      (500.0, 0.20, 0.4), (500.0, 0.1, 0.5)], lawnmower_final=0.3,
              settings="[bo]\nbeta = 10.0\n")
    from bathyplan.experiments.report import load_runs

    runs = {name: load_runs(path, derived=False) for name, path in
            (("base", base), ("other", other))}
    threshold = level(runs["base"], "s")
    assert threshold == pytest.approx(0.1 + 0.01 * 1.0)
    rows = paired_rows(runs["base"][("s", "nonmyopic")], runs["other"][("s", "nonmyopic")],
                       threshold)
    assert [r["seed"] for r in rows] == ["seed000", "seed001", "seed002", "seed003"]
    assert rows[0]["base_reach_m"] == 1000.0 and rows[0]["other_reach_m"] == 500.0
    assert math.isnan(rows[3]["other_reach_m"])
    summary = paired_summary(rows)
    assert (summary["pairs"], summary["base_reaches"], summary["other_reaches"]) == (4, 4, 3)
    assert summary["reach_diff_m"] == pytest.approx(-500.0)  # over the three both reach
    assert summary["reach_diff_low_m"] == summary["reach_diff_high_m"] == -500.0
    assert summary["final_diff_m"] == pytest.approx((-0.01 - 0.01 - 0.01 + 0.095) / 4)
    assert summary["final_diff_low_m"] < summary["final_diff_m"] < summary["final_diff_high_m"]
    assert summary["other_t_r_s"] == pytest.approx(0.5)
    text = "\n".join(compare_campaigns(base, other))
    assert "`bo.beta: 100.0 -> 10.0`" in text
    assert "| nonmyopic | 4 | 4 / 3 | -500 (3 both) | [-500, -500] |" in text
    assert "| nonmyopic | seed003 | 1,000 / never | 0.1050 / 0.2000 |" in text


def test_on_a_procedural_scenario_each_seed_is_judged_by_its_own_lawnmower(tmp_path):
    """`canyon` draws another seabed per seed: seed 1's lawn-mower ends at 0.5 m, seed 0's at
    0.1 m. A run of seed 1 at 0.45 m reaches its own level (0.51 m); by the mean level
    (0.31 m) it would never."""
    base, other = tmp_path / "base", tmp_path / "other"
    for root in (base, other):
        for seed, final in enumerate((0.1, 0.5)):
            _write_run(root, "lawnmower", seed, 3000.0, final, scenario="canyon")
    for seed, (reach_at, final) in enumerate(((1000.0, 0.1), (1500.0, 0.45))):
        _write_run(base, "nonmyopic", seed, reach_at, final, scenario="canyon")
        _write_run(other, "nonmyopic", seed, reach_at - 500.0, final, scenario="canyon")
    from bathyplan.experiments.report import load_runs

    threshold = level(load_runs(base, derived=False), "canyon")
    assert threshold == {"seed000": pytest.approx(0.11), "seed001": pytest.approx(0.51)}
    text = "\n".join(compare_campaigns(base, other))
    assert "each seed's own level (BASE's lawn-mower of that seed's seabed: seed000 0.1100 m, " \
           "seed001 0.5100 m)" in text
    assert "| nonmyopic | seed001 | 1,500 / 1,000 | 0.4500 / 0.4500 |" in text
    assert "| nonmyopic | 2 | 2 / 2 | -500 (2 both) |" in text


def test_a_setting_one_run_lacks_is_named_absent(tmp_path):
    old = _write_run(tmp_path / "a", "nonmyopic", 0, 1000.0, 0.1, settings="")
    new = _write_run(tmp_path / "b", "nonmyopic", 0, 1000.0, 0.1,
                     settings='[map]\ntraining_loss = "direct"\n')
    assert settings_difference(old, new) == ["map.training_loss: absent -> 'direct'"]
    assert settings_difference(old, old) == []


def test_campaigns_without_a_shared_seed_are_refused_in_one_line(tmp_path, capsys):
    _write_run(tmp_path / "a", "nonmyopic", 0, 1000.0, 0.1)
    _write_run(tmp_path / "b", "myopic", 0, 1000.0, 0.1)
    assert main(["compare", str(tmp_path / "a"), str(tmp_path / "b")]) == 2
    assert "share no scenario, planner and seed" in capsys.readouterr().err
    assert main(["compare", str(tmp_path / "a"), str(tmp_path / "missing")]) == 2


def test_the_comparison_and_its_figure_are_written_where_asked_and_nothing_else(tmp_path, capsys):
    base, other = tmp_path / "base", tmp_path / "other"
    _campaign(base, [(1000.0, 0.1, 1.0)] * 3)
    _campaign(other, [(1000.0, 0.1, 1.0)] * 3)
    before = sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*"))
    out = tmp_path / "comparison.md"
    assert main(["compare", str(base), str(other), "--out", str(out)]) == 0
    assert out.read_text().startswith(f"# {other} against {base}")
    assert "Settings that differ, nonmyopic (s/nonmyopic/seed000): none" in capsys.readouterr().out
    figure = out.with_suffix(".png")
    assert "![Seed by seed](comparison.png)" in out.read_text()
    assert figure.stat().st_size > 5000
    after = sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*"))
    assert after == sorted([*before, out.relative_to(tmp_path), figure.relative_to(tmp_path)])
    assert main(["compare", str(base), str(other)]) == 0  # no --out: nothing written
    assert sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*")) == after
