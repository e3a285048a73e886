import math

import numpy as np
import pytest

from bathyplan.experiments.report import (
    distance_to_finish,
    error_split_table,
    lawnmower_levels,
    least_sweep_rate,
    mean_interval,
    plan_times,
    platform_lines,
    reach_efficiency,
    seed_spread,
    slow_only_after_level,
    spread_table,
    sweep_bound_of,
    targets_table,
)
from bathyplan.survey.coverage import SWEEP_BOUND_SHARES


def _row(planner, **values):
    row = {"scenario": "s", "planner": planner, "seeds": 10, "finished_runs": 10,
           "saving": math.nan, "final_rmse_m": 0.150, "median_t_r_s": math.nan,
           "median_t_r_cpu_s": math.nan, "median_realtime_factor": math.nan,
           "median_onboard_realtime_factor": math.nan, "median_cpu_realtime_factor": math.nan,
           "runs_with_cpu_times": 0,
           "runs_under_sweep_target": 0, "runs_under_sweep_target_only_after_level": 0,
           "runs_under_calibration_target": 0,
           "least_within_2sigma": 0.95, "max_rmse_ratio": 1.0}
    return {**row, **values}


def _verdicts(rows):
    return {line.split(" | ")[0].lstrip("| "): line.rstrip(" |").rsplit(" | ", 1)[1]
            for line in targets_table(rows, "s")[2:] if line}


def test_each_target_is_met_or_missed_by_its_own_figure():
    rows = [_row("lawnmower"),
            _row("nonmyopic", saving=0.45, final_rmse_m=0.149, median_t_r_s=0.9,
                 median_realtime_factor=0.12, median_onboard_realtime_factor=0.08,
                 runs_under_sweep_target=1),
            _row("myopic", finished_runs=8, saving=0.5, least_within_2sigma=0.8999,
                 runs_under_calibration_target=1)]
    verdicts = _verdicts(rows)
    assert verdicts["non-myopic reaches the lawn-mower's level on every seed"] == "met"
    assert verdicts["non-myopic mean saving ≥ 50 %"] == "**missed**"
    assert "ceiling" not in next(line for line in targets_table(rows, "s") if "saving" in line)
    rows[1]["saving_ceiling"] = 0.52
    assert "45.0 % (ceiling at the coverage it needed: 52.0 %)" in next(
        line for line in targets_table(rows, "s") if "saving" in line)
    assert verdicts["non-myopic final RMSE no worse than the lawn-mower's"] == "met"
    assert verdicts["non-myopic median t_r ≤ 1 s"] == "met"
    assert verdicts["non-myopic median wall / simulated time ≤ 0.1"] == "**missed**"
    assert verdicts["myopic reaches the level on ≥ 80 % of seeds"] == "met"
    sweep = "no informative run sweeps < 2 m²/m over 200 m before 90 % coverage"
    assert verdicts[sweep] == "**missed**"
    calibration = "every run keeps ≥ 90 % of cells within 2σ at every checkpoint"
    assert verdicts[calibration] == "**missed**"
    assert "least 89.99 %" in next(line for line in targets_table(rows, "s")
                                   if calibration in line)
    assert verdicts["RMSE(d) ≤ 1.1 × RMSE(0) throughout"] == "met"


def test_a_planner_that_never_reaches_the_level_misses_the_saving():
    rows = [_row("lawnmower"), _row("nonmyopic", finished_runs=0, median_t_r_s=0.5,
                                    median_realtime_factor=0.05)]
    verdicts = _verdicts(rows)
    assert verdicts["non-myopic mean saving ≥ 50 %"] == "**missed**"
    assert verdicts["non-myopic reaches the lawn-mower's level on every seed"] == "**missed**"


def test_no_targets_without_a_lawnmower_to_compare_with():
    assert targets_table([_row("nonmyopic", saving=0.6)], "s") == []


def test_least_sweep_rate_finds_the_slowest_window_before_90_percent():
    d = np.arange(0.0, 1001.0, 50.0)
    coverage = np.minimum(d / 1000.0, 1.0)  # 1 ha at 10 m^2/m ...
    coverage[(d > 300) & (d <= 500)] = 0.3  # ... except a 200 m stall
    coverage = np.maximum.accumulate(coverage)
    rate = least_sweep_rate({"distance_m": d, "coverage": coverage}, 10_000.0)
    assert rate == pytest.approx(0.0)
    assert least_sweep_rate({"distance_m": d, "coverage": d / 1000.0}, 10_000.0) == \
        pytest.approx(10.0)


def _stalled(stall_from):
    """1 ha at 10 m^2/m with a 200 m stall from ``stall_from`` m, RMSE 1 m falling by 0.1 m
    every 100 m to 0.1 m."""
    d = np.arange(0.0, 1001.0, 50.0)
    coverage = np.minimum(d / 1000.0, 1.0)
    coverage[(d > stall_from) & (d <= stall_from + 200)] = stall_from / 1000.0
    return {"distance_m": d, "coverage": np.maximum.accumulate(coverage),
            "rmse_m": np.maximum(1.0 - d / 1000.0, 0.1)}


def test_a_stall_counts_as_after_the_level_only_when_it_starts_after_the_map_reached_it():
    area = 10_000.0
    late = _stalled(500.0)
    assert least_sweep_rate(late, area) == pytest.approx(0.0)
    assert slow_only_after_level(late, area, threshold=0.55)  # level reached at 450 m
    assert not slow_only_after_level(late, area, threshold=0.35)  # reached at 650 m
    assert not slow_only_after_level(late, area, threshold=0.01)  # never reached
    no_stall = {**late, "coverage": late["distance_m"] / 1000.0}
    assert not slow_only_after_level(no_stall, area, threshold=0.55)
    rows = [_row("lawnmower"), _row("nonmyopic", runs_under_sweep_target=3,
                                    runs_under_sweep_target_only_after_level=2)]
    line = next(line for line in targets_table(rows, "s") if "200 m" in line)
    assert "3 of 10 runs do; in 2 of them only after the map reached the level" in line


def test_the_report_counts_runs_per_platform_and_warns_when_they_mix():
    here = {"processor": "CPU A", "cpu_capability": "AVX2", "torch": "2.13.0"}
    there = {**here, "processor": "CPU B", "cpu_capability": "AVX512"}
    one = {("s", "lawnmower"): [{"summary": {"platform": here}}] * 2}
    assert platform_lines(one) == ["Computing platforms: CPU A (AVX2), torch 2.13.0: 2 runs.", ""]
    mixed = {("s", "lawnmower"): [{"summary": {"platform": here}}, {"summary": {}}],
             ("s", "nonmyopic"): [{"summary": {"platform": there}}]}
    lines = platform_lines(mixed)
    assert "CPU B (AVX512), torch 2.13.0: 1 run" in lines[0] and "unrecorded: 1 run" in lines[0]
    assert "more than one platform" in lines[2]


def _run(distance, rmse, coverage, bound):
    return {"metrics": {"distance_m": np.asarray(distance, float),
                        "rmse_m": np.asarray(rmse, float),
                        "coverage": np.asarray(coverage, float)},
            "sweep_bound": bound}


def test_reach_efficiency_judges_the_runs_that_reach_against_the_sweep_bound():
    linear = [2000.0 * s for s in SWEEP_BOUND_SHARES]  # 2,000 m sweep the whole area
    group = [_run([0, 500, 1000, 1500], [1.0, 0.5, 0.15, 0.14], [0, 0.25, 0.5, 0.7], linear),
             _run([0, 500, 1000, 1500], [1.0, 0.9, 0.8, 0.7], [0, 0.3, 0.6, 0.9], linear)]
    row = reach_efficiency(group, threshold=0.16, lm_length=4000.0)
    assert row["coverage_at_level"] == pytest.approx(0.5)  # the run that never reaches is out
    assert row["least_distance_to_level_m"] == pytest.approx(1000.0)
    assert row["swath_use_to_level"] == pytest.approx(1.0)
    assert row["saving_ceiling"] == pytest.approx(0.75)
    never = reach_efficiency(group[1:], threshold=0.16, lm_length=4000.0)
    assert all(np.isnan(v) for v in never.values())
    unbounded = reach_efficiency([{**group[0], "sweep_bound": None}], 0.16, 4000.0)
    assert unbounded["coverage_at_level"] == pytest.approx(0.5)
    assert np.isnan(unbounded["saving_ceiling"])


def test_a_corrupt_sweep_bound_is_not_used(tmp_path):
    assert sweep_bound_of(tmp_path, {"sweep_bound_m": [1.0, 2.0]}, {}) is None
    (tmp_path / "sweep_bound.json").write_text("[1, 2")
    assert sweep_bound_of(tmp_path, {}, {}) is None  # and no config.toml to recompute it from
    good = [float(k) for k in range(len(SWEEP_BOUND_SHARES))]
    assert sweep_bound_of(tmp_path, {"sweep_bound_m": good}, {}) == good


def test_the_interval_over_seeds_covers_the_mean_as_a_normal_sample_would():
    rng = np.random.default_rng(3)
    values = rng.normal(0.45, 0.05, size=40)
    low, high = mean_interval(values)
    half = 1.96 * values.std(ddof=1) / math.sqrt(len(values))
    assert low < values.mean() < high
    assert (high - low) / 2 == pytest.approx(half, rel=0.2)
    assert mean_interval(values) == (low, high)  # seeded: the same report twice
    assert all(math.isnan(v) for v in mean_interval([0.4, 0.5]))  # two seeds say nothing
    assert mean_interval([0.3, 0.3, 0.3]) == (0.3, 0.3)
    assert mean_interval([0.3, math.nan, 0.5, 0.4])[0] < 0.4  # NaN (never) is left out


def _seeded(seed, finish_at, final):
    distance = np.array([0.0, 1000.0, 2000.0, 3000.0])
    rmse = np.where(distance >= finish_at, final, 1.0)
    return {"seed": f"seed{seed:03d}", "metrics": {"distance_m": distance, "rmse_m": rmse}}


def test_the_final_rmse_is_compared_with_the_lawnmowers_of_the_same_seed():
    lawnmower = [_seeded(k, 3000.0, 0.10 + 0.01 * k) for k in range(4)]
    group = [_seeded(k, 1000.0 * (1 + k % 2), 0.095 + 0.01 * k) for k in range(5)]
    spread = seed_spread(group, lawnmower, threshold=0.2, lm_length=4000.0)
    # Seed 4 has no lawn-mower run to pair with; each pair is 5 mm better.
    assert spread["paired_seeds"] == 4 and spread["seeds_better_than_lawnmower"] == 4
    assert spread["final_rmse_diff_m"] == pytest.approx(-0.005)
    assert spread["final_rmse_diff_ci_low"] == pytest.approx(-0.005)
    # Savings 0.75 and 0.5 alternate over five seeds: the mean 0.65 lies inside its interval.
    assert spread["saving_ci_low"] < 0.65 < spread["saving_ci_high"]
    assert 0.5 <= spread["saving_ci_low"] and spread["saving_ci_high"] <= 0.75
    row = _row("nonmyopic", saving=0.65, final_rmse_m=0.13, **spread)
    table = spread_table([_row("lawnmower"), row], "s")
    assert "| nonmyopic | 65.0 % | [" in table[-1] and "| -0.0050 | [-0.0050, -0.0050] |" in table[-1]
    assert table[-1].endswith("| 4 of 4 |")
    line = next(line for line in targets_table([_row("lawnmower"), row], "s") if "saving" in line)
    assert "65.0 %, 95 % interval over seeds [" in line
    assert spread_table([row], "s") == []  # nothing to compare with


def test_where_each_seed_draws_its_own_seabed_each_run_meets_its_own_seeds_lawnmower():
    """Three seabeds, one per seed: the lawn-mower of seed k flies L_k and ends at 0.1 (k + 1) m;
    the informative run of seed k reaches its own lawn-mower's level at L_k / 2."""
    lengths = (1000.0, 2000.0, 4000.0)

    def run(seed, rmse_at):
        distance = np.arange(0.0, 4001.0, 250.0)
        return {"seed": f"seed{seed:03d}", "summary": {"distance_m": lengths[seed]},
                "metrics": {"distance_m": distance,
                            "rmse_m": np.array([rmse_at(d) for d in distance])}}

    lawnmower = [run(k, lambda d, k=k: 1.0 if d < lengths[k] else 0.1 * (k + 1))
                 for k in range(3)]
    informative = [run(k, lambda d, k=k: 1.0 if d < lengths[k] / 2 else 0.1 * (k + 1))
                   for k in range(3)]
    level, length = lawnmower_levels(lawnmower, per_seed=True)
    assert level == pytest.approx({"seed000": 0.11, "seed001": 0.21, "seed002": 0.31})
    assert length == {"seed000": 1000.0, "seed001": 2000.0, "seed002": 4000.0}
    spread = seed_spread(informative, lawnmower, level, length)
    assert (spread["saving_ci_low"], spread["saving_ci_high"]) == pytest.approx((0.5, 0.5))
    # Against the mean of three seabeds' lawn-mowers, seed 2 (0.3 m) would never reach.
    shared_level, shared_length = lawnmower_levels(lawnmower, per_seed=False)
    assert shared_level == pytest.approx(0.2 + 0.01) and shared_length == pytest.approx(7000 / 3)
    assert np.isnan(distance_to_finish(informative[2]["metrics"], shared_level))


def test_plan_times_leave_out_the_initial_plan_the_opening_and_the_endgame_plans_that_did_not_plan():
    plans = [
        {"outcome": "initial", "timing": {"total_s": 0.0}},
        {"outcome": "opening", "layers": {}, "timing": {"total_s": 0.001}},  # the round
        {"outcome": "full tree", "layers": {"myopic": "ok", "tree": "ok"},
         "timing": {"total_s": 1.2}},
        # the tour's own trigger: neither the UCB optimum nor the tree ran
        {"outcome": "endgame", "layers": {"endgame": "ok", "heading": "ok"},
         "timing": {"total_s": 0.05}},
        # the trigger after the tree's edge: the tree ran, so its time counts
        {"outcome": "endgame", "layers": {"myopic": "ok", "tree": "ok", "endgame": "ok"},
         "timing": {"total_s": 1.4}},
        {"outcome": "myopic", "layers": {"myopic": "ok"}, "timing": {"total_s": 0.3}},
        {"outcome": "plugin", "timing": {"total_s": 0.7}},  # a planner without layers counts
    ]
    assert plan_times(plans) == [1.2, 1.4, 0.3, 0.7]


def test_the_error_split_is_read_half_way_and_where_each_run_reaches_the_level():
    """Two informative runs: one reaches the lawn-mower's level (0.11 m) at 1,500 m, one never;
    half way (1,000 m of the lawn-mower's 2,000) each has its gaps holding 60 % of the error."""
    distance = np.arange(0.0, 2001.0, 500.0)

    def run(seed, rmse, split=True):
        metrics = {"distance_m": distance, "rmse_m": np.asarray(rmse),
                   "coverage": distance / 2000.0}
        if split:
            metrics.update(rmse_swept_m=np.full(len(distance), 0.08),
                           gap_error_share=np.array([1.0, 0.8, 0.6, 0.2, 0.1]))
        return {"seed": f"seed{seed:03d}", "summary": {"distance_m": 2000.0},
                "metrics": metrics}

    runs = {("s", "lawnmower"): [run(0, [1.0, 0.8, 0.5, 0.3, 0.1])],
            ("s", "nonmyopic"): [run(0, [1.0, 0.5, 0.2, 0.1, 0.1]),
                                 run(1, [1.0, 0.5, 0.2, 0.15, 0.12]),
                                 run(2, [1.0, 0.5, 0.2, 0.1, 0.1], split=False)]}
    table = error_split_table(runs, "s")
    row = next(line for line in table if line.startswith("| nonmyopic"))
    # Two runs with the split; half way both at 50 % coverage, 0.2 m, gaps 60 %; one reaches.
    assert row == ("| nonmyopic | 2 | 50.0 % | 0.200 | 0.080 | 60 % | 1 | 1500 | 75.0 % | "
                   "0.100 | 0.080 | 20 % |")
    assert error_split_table({("s", "nonmyopic"): runs[("s", "nonmyopic")]}, "s") == []
