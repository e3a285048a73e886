import json
import subprocess
import sys
import tomllib

import numpy as np
import pytest

from bathyplan.cli.main import main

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


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--bathymetry", "{tmp}/missing.bag", "--area", "0,10,0,10"], "not found"),
        (["--bathymetry", "{tmp}/corrupt.bag", "--area", "0,10,0,10"], "cannot read as BAG"),
        (["--bathymetry", "{tmp}/grid.las", "--area", "0,10,0,10"], "unknown bathymetry format"),
        (["--bathymetry", "{tmp}/grid.npy", "--cell-size", "1", "--area", "50,150,0,50"],
         "partly outside the grid"),
        (["--bathymetry", "{tmp}/holes.npy", "--cell-size", "1", "--area", "0,50,0,50"],
         "no-data"),
        (["--bathymetry", "{tmp}/grid.npy", "--cell-size", "1", "--area", "0,5"], "cannot parse"),
        (["--scenario", "synthetic", "--speed", "-0.8"], "speed must be positive"),
        (["--scenario", "synthetic", "--turning-radius", "0"], "turning_radius must be positive"),
        (["--scenario", "synthetic", "--beams", "0"], "n_beams must be a positive integer"),
        (["--scenario", "atlantis"], "unknown scenario"),
        (["--scenario", "synthetic", "--planner", "zigzag"], "unknown planner"),
        (["--scenario", "synthetic", "--config", "{tmp}/missing.toml"], "not found"),
        (["--scenario", "synthetic", "--config", "{tmp}/bad.toml"], "unknown key"),
    ],
)
def test_bad_input_gets_one_line_and_exit_code_2(tmp_path, args, message):
    (tmp_path / "corrupt.bag").write_bytes(b"\x00" * 100)
    (tmp_path / "grid.las").write_bytes(b"LASF")
    np.save(tmp_path / "grid.npy", np.full((100, 100), -15.0))
    holes = np.full((100, 100), -15.0)
    holes[-10:] = np.nan  # .npy rows are north-up: the south edge
    np.save(tmp_path / "holes.npy", holes)
    (tmp_path / "bad.toml").write_text("[vehicle]\nsped = 1.0\n")
    argv = [a.replace("{tmp}", str(tmp_path)) for a in args]
    proc = subprocess.run(
        [sys.executable, "-m", "bathyplan.cli.main", "survey", *FAST, *argv, "--out",
         str(tmp_path / "out")], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr
    assert message in lines[0]
