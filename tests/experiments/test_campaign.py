import json
import os
import shutil
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from bathyplan.cli.main import main
from bathyplan.config import RunConfig
from bathyplan.errors import ConfigError
from bathyplan.experiments.campaign import RunSpec, _budgets, parse_seeds
from bathyplan.experiments.report import FINISH_MARGIN
from bathyplan.survey.runner import default_budget
from bathyplan.world.scenarios import load_scenario, seabed_per_seed

TINY = """
[sonar]
n_beams = 16
ping_rate = 2.0
[map]
num_inducing = 16
minibatch = 128
steps_per_second = 0.5
[metrics]
interval = 100.0
stride = 8
save_checkpoints = false
[bo]
num_restarts = 1
raw_samples = 16
maxiter = 10
mc_samples = 16
heading_initial = 4
heading_iterations = 1
endgame = false  # on a 150 m budget the endgame would fly every plan, and no plan would be timed
"""


def _campaign(tmp_path, out, extra=(), config=TINY):
    cfg = tmp_path / "tiny.toml"
    cfg.write_text(config)
    return ["campaign", "--scenarios", "synthetic", "--planners", "lawnmower,myopic",
            "--seeds", "2", "--budget", "150", "--out", str(out), "--config", str(cfg),
            "--workers", "2", "--no-progress", *extra]


def _finished(out):
    return sorted(str(p.parent.relative_to(out)) for p in out.glob("*/*/seed*/summary.json"))


def test_campaign_runs_every_combination_and_resumes(tmp_path, capsys):
    out = tmp_path / "camp"
    assert main(_campaign(tmp_path, out)) == 0
    expected = [f"synthetic/{p}/seed{k:03d}" for p in ("lawnmower", "myopic") for k in (0, 1)]
    assert _finished(out) == expected
    first = json.loads((out / "synthetic/myopic/seed001/summary.json").read_text())
    assert first["distance_m"] >= 150 and (out / "synthetic/myopic/seed001/metrics.csv").is_file()

    # A killed run leaves a staging folder and no finished folder: both are redone.
    (out / ".incomplete" / "synthetic__myopic__seed000-dead").mkdir(parents=True)
    (out / ".incomplete" / "synthetic__myopic__seed000-dead" / "beams.npz").write_text("x")
    shutil.rmtree(out / "synthetic/myopic/seed000")
    capsys.readouterr()
    assert main(_campaign(tmp_path, out)) == 0
    assert "1 run, 3 already complete, 0 failed" in capsys.readouterr().out
    assert _finished(out) == expected and not any((out / ".incomplete").iterdir())


def test_seeds_are_a_count_or_a_list_of_seeds_and_ranges():
    assert parse_seeds("3") == [0, 1, 2]
    assert parse_seeds(" 7-9 ") == [7, 8, 9]
    assert parse_seeds("0,3,5-6") == [0, 3, 5, 6]
    assert parse_seeds("0") == []  # campaign_runs refuses it
    for text, message in (("3-1", "backwards"), ("2,1-3", "twice"), ("a", "a count"),
                          ("1-", "a count"), ("-2", "a count"), ("", "a count")):
        with pytest.raises(ConfigError, match=message):
            parse_seeds(text)


def test_chosen_seeds_run_alone_and_a_later_count_skips_them(tmp_path, capsys):
    out = tmp_path / "camp"
    chosen = _campaign(tmp_path, out)
    chosen[chosen.index("lawnmower,myopic")] = "lawnmower"
    chosen[chosen.index("--seeds") + 1] = "1-2"
    assert main(chosen) == 0
    assert _finished(out) == ["synthetic/lawnmower/seed001", "synthetic/lawnmower/seed002"]
    chosen[chosen.index("--seeds") + 1] = "3"
    capsys.readouterr()
    assert main(chosen) == 0
    assert "1 run, 2 already complete, 0 failed" in capsys.readouterr().out
    assert len(_finished(out)) == 3


def test_a_failing_run_is_recorded_and_does_not_stop_the_campaign(tmp_path):
    out = tmp_path / "camp"
    broken = TINY.replace("[map]\n", '[map]\ndevice = "meta"\n')
    assert main(_campaign(tmp_path, out, config=broken)) == 1
    failures = sorted(p.name for p in (out / "failed").glob("*.json"))
    assert len(failures) == 4 and _finished(out) == []
    assert "error" in json.loads((out / "failed" / failures[0]).read_text())


def test_sigkill_then_restart_completes_without_redoing_or_losing_runs(tmp_path):
    out = tmp_path / "camp"
    argv = [sys.executable, "-m", "bathyplan.cli.main", *_campaign(tmp_path, out)]
    proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    deadline = time.time() + 240
    while time.time() < deadline and len(_finished(out)) < 1:
        time.sleep(0.2)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    before = {run: (out / run / "summary.json").stat().st_mtime_ns for run in _finished(out)}
    if len(before) == 4:
        pytest.skip("the campaign finished before it could be killed")
    assert len(before) >= 1
    done = subprocess.run(argv, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    assert f"{4 - len(before)} run, {len(before)} already complete" in done.stdout
    assert len(_finished(out)) == 4
    for run, mtime in before.items():  # finished runs were not redone
        assert (out / run / "summary.json").stat().st_mtime_ns == mtime


def test_report_numbers_match_a_recomputation_from_the_run_folders(tmp_path):
    import csv

    out = tmp_path / "camp"
    assert main(_campaign(tmp_path, out)) == 0
    assert main(["report", str(out)]) == 0
    assert (out / "report.md").is_file() and (out / "figure3_synthetic.png").stat().st_size > 5000
    rows = {r["planner"]: r for r in csv.DictReader((out / "summary.csv").open())}

    def metrics(planner, seed):
        return np.loadtxt(out / f"synthetic/{planner}/seed{seed:03d}/metrics.csv", delimiter=",",
                          skiprows=1)

    lm = [metrics("lawnmower", k) for k in (0, 1)]
    my = [metrics("myopic", k) for k in (0, 1)]
    lm_final = np.mean([m[-1, 3] for m in lm])
    # synthetic draws its seabed per seed: each run meets its own seed's lawn-mower's level.
    thresholds = [m[-1, 3] + FINISH_MARGIN * m[0, 3] for m in lm]
    assert float(rows["lawnmower"]["final_rmse_m"]) == pytest.approx(lm_final)
    gap = (np.mean([m[-1, 3] for m in my]) - lm_final) / np.mean([m[0, 3] for m in lm])
    assert float(rows["myopic"]["residual_gap"]) == pytest.approx(gap)
    finishes = [m[np.argmax(m[:, 3] <= level), 0] for m, level in zip(my, thresholds, strict=True)
                if (m[:, 3] <= level).any()]
    expected = np.mean(finishes) if finishes else float("nan")
    assert float(rows["myopic"]["distance_to_finish_m"]) == pytest.approx(expected, nan_ok=True)
    coverage = np.mean([m[-1, 4] for m in my])
    assert float(rows["myopic"]["final_coverage"]) == pytest.approx(coverage, abs=1e-4)
    shares = [float(v) for k, v in rows["myopic"].items() if k.startswith("plans_") and v]
    assert sum(shares) == pytest.approx(1.0)
    folders = [out / f"synthetic/myopic/seed{k:03d}" for k in (0, 1)]
    t_r = [p["timing"]["total_s"] for f in folders
           for p in map(json.loads, (f / "plans.jsonl").read_text().splitlines())
           if p["outcome"] != "initial"]
    assert float(rows["myopic"]["median_t_r_s"]) == pytest.approx(np.median(t_r))
    summaries = [json.loads((f / "summary.json").read_text()) for f in folders]
    assert float(rows["myopic"]["median_onboard_realtime_factor"]) == pytest.approx(
        np.median([s["onboard_realtime_factor"] for s in summaries]))
    assert rows["lawnmower"]["median_t_r_s"] == ""  # the lawn-mower times no plan
    step = {f: s["wall_times_s"]["training"] / s["train_steps"] for f, s in (
        (f, json.loads((f / "summary.json").read_text())) for f in folders)}
    in_steps = [p["timing"]["total_s"] / step[f] for f in folders
                for p in map(json.loads, (f / "plans.jsonl").read_text().splitlines())
                if p["outcome"] != "initial"]
    assert float(rows["myopic"]["median_t_r_steps"]) == pytest.approx(np.median(in_steps))
    cpu = [p["timing"]["total_cpu_s"] for f in folders
           for p in map(json.loads, (f / "plans.jsonl").read_text().splitlines())
           if p["outcome"] != "initial"]
    assert float(rows["myopic"]["median_t_r_cpu_s"]) == pytest.approx(np.median(cpu))
    assert all(0.0 <= c for c in cpu)
    logs = [p["optimiser"] for f in folders
            for p in map(json.loads, (f / "plans.jsonl").read_text().splitlines())
            if "optimiser" in p]
    assert float(rows["myopic"]["acquisitions_retried"]) == pytest.approx(
        sum(g["retried"] for g in logs) / sum(g["acquisitions"] for g in logs))
    assert rows["lawnmower"]["acquisitions_retried"] == ""
    # Each optimisation evaluates its raw samples, then at least one L-BFGS-B step.
    assert sum(g["evaluations"] for g in logs) >= 2 * sum(g["acquisitions"] for g in logs)
    assert float(rows["myopic"]["evaluations_per_acquisition"]) == pytest.approx(
        sum(g["evaluations"] for g in logs) / sum(g["acquisitions"] for g in logs))
    within = min(m[:, 7].min() for m in my)  # within_2sigma
    assert float(rows["myopic"]["least_within_2sigma"]) == pytest.approx(within)
    assert int(rows["myopic"]["runs_under_calibration_target"]) == sum(
        m[:, 7].min() < 0.9 for m in my)
    assert float(rows["myopic"]["max_rmse_ratio"]) == pytest.approx(
        max((m[:, 3] / m[0, 3]).max() for m in my))
    report = (out / "report.md").read_text()
    assert f"| myopic | {100 * within:.2f} % |" in report
    reached = int(rows["myopic"]["finished_runs"])
    verdict = "met" if reached >= 0.8 * 2 else "**missed**"
    assert (f"| myopic reaches the level on ≥ 80 % of seeds | {reached} of 2 | {verdict} |"
            in report)


def test_ray_and_process_pool_give_identical_metrics(tmp_path):

    cfg = tmp_path / "tiny.toml"
    cfg.write_text(TINY)
    runs = {}
    for backend in ("local", "ray"):
        out = tmp_path / backend
        argv = ["campaign", "--scenarios", "synthetic", "--planners",
                "lawnmower,myopic,nonmyopic", "--seeds", "2", "--budget", "120", "--out",
                str(out), "--config", str(cfg), "--workers", "2", "--no-progress",
                "--backend", backend]
        assert main(argv) == 0
        runs[backend] = out
    finished = _finished(runs["local"])
    assert len(finished) == 6 and _finished(runs["ray"]) == finished
    for run in finished:
        a = (runs["local"] / run / "metrics.csv").read_bytes()
        assert a == (runs["ray"] / run / "metrics.csv").read_bytes(), run


def test_report_says_never_and_gives_the_lawnmower_no_saving(tmp_path):
    out = tmp_path / "camp"
    assert main(_campaign(tmp_path, out)) == 0
    assert main(["report", str(out)]) == 0
    table = [line for line in (out / "report.md").read_text().splitlines()
             if line.startswith("| lawnmower") or line.startswith("| myopic")]
    assert table and all("nan" not in line.lower() for line in table)
    lawnmower = next(line for line in table if line.startswith("| lawnmower"))
    header = next(line for line in (out / "report.md").read_text().splitlines()
                  if line.startswith("| planner"))
    column = [c.strip() for c in header.split("|")].index("saving")
    assert lawnmower.split("|")[column].strip() == "—"


def test_report_gives_the_seabeds_fine_relief_beside_the_lawnmowers_final_rmse(tmp_path):
    from bathyplan.survey.evaluate import load_run_scenario
    from bathyplan.world.bathymetry import fine_relief_rms

    out = tmp_path / "camp"
    argv = _campaign(tmp_path, out)
    argv[argv.index("lawnmower,myopic")] = "lawnmower"
    assert main(argv) == 0
    assert main(["report", str(out)]) == 0
    # `synthetic` draws another seabed per seed: the relief is the mean over the two.
    seabeds = [load_run_scenario(out / f"synthetic/lawnmower/seed{k:03d}")[0] for k in (0, 1)]
    reliefs = [fine_relief_rms(w.bathymetry, w.area.cell_mask(w.bathymetry)) for w in seabeds]
    assert reliefs[0] != reliefs[1]
    relief = {s: np.mean([r[s] for r in reliefs]) for s in reliefs[0]}
    line = next(line for line in (out / "report.md").read_text().splitlines()
                if line.startswith("Seabed relief finer than"))
    assert "the mean over the 2 seeds' seabeds" in line
    assert " / ".join(f"{v:.3f}" for v in relief.values()) in line
    assert list(relief.values()) == sorted(relief.values())  # coarser scales hold more relief
    finals = [json.loads((out / f"synthetic/lawnmower/seed{k:03d}/summary.json").read_text())
              ["rmse_final_m"] for k in (0, 1)]
    assert f"final RMSE here is {np.mean(finals):.3f} m" in line


def test_a_resume_with_other_settings_is_refused_and_force_redoes_exactly_those(tmp_path):
    out = tmp_path / "camp"
    argv = _campaign(tmp_path, out)
    argv[argv.index("lawnmower,myopic")] = "lawnmower"
    assert main(argv) == 0
    stamp = {k: (out / f"synthetic/lawnmower/seed{k:03d}/summary.json").stat().st_mtime_ns
             for k in (0, 1)}
    changed = list(argv)
    changed[changed.index("--budget") + 1] = "120"
    run = [sys.executable, "-m", "bathyplan.cli.main"]
    refused = subprocess.run([*run, *changed], capture_output=True, text=True, timeout=120)
    assert refused.returncode == 2 and "Traceback" not in refused.stderr
    assert len(refused.stderr.strip().splitlines()) == 1
    assert "survey.budget 150.0 -> 120.0" in refused.stderr and "--force" in refused.stderr

    # One run made with other settings (its fingerprint edited): --force redoes it alone.
    path = out / "synthetic/lawnmower/seed001/summary.json"
    summary = json.loads(path.read_text())
    path.write_text(json.dumps({**summary, "settings_sha256": "0" * 64}))
    again = subprocess.run([*run, *argv, "--force"], capture_output=True, text=True, timeout=300)
    assert again.returncode == 0, again.stderr
    assert "1 run, 1 already complete" in again.stdout
    assert (out / "synthetic/lawnmower/seed000/summary.json").stat().st_mtime_ns == stamp[0]
    assert json.loads(path.read_text())["settings_sha256"] != "0" * 64


def test_a_folder_that_no_campaign_made_is_refused_and_left_alone(tmp_path):
    out = tmp_path / "mine"
    (out / "failed").mkdir(parents=True)
    (out / "failed" / "notes.json").write_text("{}")
    assert main(_campaign(tmp_path, out)) == 2
    assert (out / "failed" / "notes.json").read_text() == "{}"


def _expect_group_gone(pgid, message, within=10.0):
    """Wait until no process of the group is left; kill it and fail otherwise."""
    deadline = time.time() + within
    while time.time() < deadline:
        try:
            os.killpg(pgid, 0)
        except ProcessLookupError:
            return
        time.sleep(0.2)
    os.killpg(pgid, signal.SIGKILL)
    pytest.fail(message)


def test_killing_only_the_main_process_stops_the_workers(tmp_path):
    out = tmp_path / "camp"
    argv = [sys.executable, "-m", "bathyplan.cli.main", *_campaign(tmp_path, out)]
    argv[argv.index("150")] = "3000"  # long runs: the workers are busy when the main dies
    proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    deadline = time.time() + 120
    while time.time() < deadline and len(list((out / ".incomplete").glob("*/plans.jsonl"))) < 2:
        time.sleep(0.2)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    _expect_group_gone(proc.pid, "a worker outlived the campaign's main process")
    assert _finished(out) == []


def test_sigint_stops_the_campaign_and_a_resume_loses_and_repeats_nothing(tmp_path):
    out = tmp_path / "camp"
    argv = [sys.executable, "-m", "bathyplan.cli.main", *_campaign(tmp_path, out)]
    argv[argv.index("150")] = "300"
    # SIGINT as a terminal sends it, even when this suite runs in a background job (which starts
    # its children with SIGINT ignored, and Python then installs no KeyboardInterrupt handler).
    proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            start_new_session=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    # A myopic run's first plan is logged 60 m into it, so one is surely in flight; the
    # lawn-mower's first line is longer than the budget and is logged only as its run ends.
    deadline = time.time() + 240
    while time.time() < deadline and not list((out / ".incomplete").glob("*myopic*/plans.jsonl")):
        time.sleep(0.1)
    os.kill(proc.pid, signal.SIGINT)
    assert proc.wait(timeout=30) == 130 and "interrupted" in proc.stderr.read()
    _expect_group_gone(proc.pid, "a worker outlived the interrupted campaign")
    before = {run: (out / run / "summary.json").stat().st_mtime_ns for run in _finished(out)}
    done = subprocess.run(argv, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    assert f"{4 - len(before)} run, {len(before)} already complete" in done.stdout
    assert len(_finished(out)) == 4
    for run, mtime in before.items():
        assert (out / run / "summary.json").stat().st_mtime_ns == mtime


def test_report_says_where_the_final_error_is_and_recomputes_it_for_older_runs(tmp_path):
    out = tmp_path / "camp"
    argv = _campaign(tmp_path, out)
    argv[argv.index("lawnmower,myopic")] = "lawnmower"
    assert main(argv) == 0
    run = out / "synthetic/lawnmower/seed000"
    summary = json.loads((run / "summary.json").read_text())
    recorded = summary.pop("final_error_by_beam_distance")
    assert sum(b["cells_share"] for b in recorded) == pytest.approx(1.0)
    (run / "summary.json").write_text(json.dumps(summary))  # as a run made before the field
    assert main(["report", str(out)]) == 0
    recomputed = json.loads((run / "final_error_by_beam_distance.json").read_text())
    assert [b["from_m"] for b in recomputed] == [b["from_m"] for b in recorded]
    for old, new in zip(recorded, recomputed, strict=True):
        assert new["cells_share"] == pytest.approx(old["cells_share"])
        assert new["rmse_m"] == pytest.approx(old["rmse_m"], rel=1e-4)
    report = (out / "report.md").read_text()
    assert "Where the final error is" in report
    row = next(line for line in report.splitlines()
               if line.startswith("| lawnmower | 2 |") and "%" in line)
    assert "nan" not in row.lower()


def test_each_seed_of_a_procedural_scenario_gets_its_own_lawnmowers_length_as_budget():
    """A procedural scenario draws a new seabed per seed, and its lawn-mower's length with it:
    the informative runs of a seed fly that seed's lawn-mower's length, not seed 0's."""
    config = RunConfig()
    specs = [RunSpec("canyon", "nonmyopic", seed) for seed in (0, 1)]
    specs += [RunSpec("sh2007-5ha", "myopic", seed) for seed in (3, 4)]
    budgets = _budgets(specs, config)
    canyon = [default_budget(load_scenario("canyon", seed=seed), config) for seed in (0, 1)]
    assert canyon[0] != canyon[1]
    assert [budgets["canyon", seed].survey.budget for seed in (0, 1)] == canyon
    assert seabed_per_seed("canyon") and not seabed_per_seed("sh2007-5ha")
    assert budgets["sh2007-5ha", 3] is budgets["sh2007-5ha", 4]  # one seabed: loaded once
