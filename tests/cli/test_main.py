import json
import tomllib

import numpy as np
import pytest

from bathyplan.cli.main import _resolve_scenario, build_parser, main

FAST = ["--beams", "16", "--ping-rate", "2", "--no-progress", "--inducing", "16",
        "--steps-per-second", "0.5", "--metrics-interval", "200", "--stride", "8"]


def test_scenarios_lists_the_named_scenarios(capsys):
    assert main(["scenarios"]) == 0
    out = capsys.readouterr().out
    assert "sh2007-5ha" in out and "sh2007-10ha" in out and "synthetic" in out


def test_survey_writes_the_run_folder(tmp_path):
    out = tmp_path / "run"
    code = main(["survey", "--scenario", "synthetic", "--seed", "3", "--budget", "400",
                 "--out", str(out), *FAST])
    assert code == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["distance_m"] >= 400 and summary["beams"] > 0
    assert 0 < summary["coverage"] < 1
    config = tomllib.loads((out / "config.toml").read_text())
    assert config["survey"]["seed"] == 3 and config["sonar"]["n_beams"] == 16
    assert config["scenario"]["name"] == "synthetic"
    beams = np.load(out / "beams.npz")
    assert beams["z"].shape == (summary["beams"],) and beams["z"].dtype == np.float32
    est = np.loadtxt(out / "trajectory_estimated.csv", delimiter=",", skiprows=1)
    true = np.loadtxt(out / "trajectory_true.csv", delimiter=",", skiprows=1)
    assert est.shape[0] == true.shape[0] > 400 / 0.8 - 2
    assert (out / "survey.png").stat().st_size > 10_000
    assert len((out / "plans.jsonl").read_text().splitlines()) == 2
    # Given back as --config, the run's own config.toml (which records the named area) is
    # the same scenario.
    args = build_parser().parse_args(["survey", "--config", str(out / "config.toml"),
                                      "--out", str(tmp_path / "again")])
    again = _resolve_scenario(args, config["scenario"], seed=3)
    assert again.name == "synthetic" and again.area.vertices == tuple(
        tuple(v) for v in config["scenario"]["polygon"])


def test_a_run_record_older_than_a_setting_is_given_back_with_a_note(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["survey", "--scenario", "synthetic", "--budget", "60", "--out", str(out),
                 *FAST]) == 0
    record = (out / "config.toml").read_text()
    capsys.readouterr()
    assert main(["survey", "--config", str(out / "config.toml"), "--out", str(tmp_path / "a"),
                 *FAST]) == 0
    assert "note:" not in capsys.readouterr().err
    older = tmp_path / "older.toml"
    older.write_text(record.replace('opening = "auto"\n', ""))
    assert main(["survey", "--config", str(older), "--out", str(tmp_path / "b"), *FAST]) == 0
    err = capsys.readouterr().err
    assert "made before these settings existed: bo.opening;" in err


def test_user_bathymetry_with_polygon_area_and_toml(tmp_path):
    grid = np.full((200, 200), -14.0, dtype=np.float32)
    np.save(tmp_path / "flat.npy", grid)
    cfg = tmp_path / "run.toml"
    cfg.write_text('[scenario]\nbathymetry = "%s"\ncell_size = 0.5\n'
                   'polygon = [[10, 10], [90, 10], [90, 60], [10, 90]]\n'
                   "[vehicle]\nspeed = 1.2\n[survey]\nbudget = 150.0\n" % (tmp_path / "flat.npy"))
    out = tmp_path / "run"
    assert main(["survey", "--config", str(cfg), "--out", str(out), *FAST]) == 0
    config = tomllib.loads((out / "config.toml").read_text())
    assert config["vehicle"]["speed"] == 1.2 and len(config["scenario"]["polygon"]) == 4
    assert json.loads((out / "summary.json").read_text())["duration_s"] == pytest.approx(
        150 / 1.2, abs=1)
