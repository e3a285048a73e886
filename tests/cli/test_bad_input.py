"""Every kind of bad input, given to the installed ``bathyplan`` command: exit 2, one line on
stderr, no traceback, and nothing left behind that looks like a finished run."""

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from bathyplan.cli.main import main

FAST = ["--beams", "16", "--ping-rate", "2", "--no-progress", "--inducing", "16",
        "--steps-per-second", "0.5", "--metrics-interval", "100", "--stride", "8"]
TINY = ("[sonar]\nn_beams = 16\nping_rate = 2.0\n[map]\nnum_inducing = 16\nminibatch = 128\n"
        "steps_per_second = 0.5\n[metrics]\ninterval = 100.0\nstride = 8\n")
BATHYPLAN = str(Path(sys.executable).with_name("bathyplan"))


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    """Bad files, and a finished run and campaign to damage."""
    t = tmp_path_factory.mktemp("inputs")
    np.save(t / "grid.npy", np.full((100, 100), -15.0))
    np.save(t / "above.npy", np.full((100, 100), 5.0))
    spike = np.full((100, 100), -15.0)
    spike[50, 50] = 1e30
    np.save(t / "spike.npy", spike)
    holes = np.full((100, 100), -15.0)
    holes[-10:] = np.nan  # .npy rows are north-up: the south edge
    np.save(t / "holes.npy", holes)
    (t / "corrupt.bag").write_bytes(b"\x00" * 100)
    (t / "grid.las").write_bytes(b"LASF")
    (t / "corrupt.tif").write_bytes(b"II*\x00" + b"\x00" * 50)
    (t / "corrupt.nc").write_bytes(b"CDF\x01" + b"\x00" * 50)
    (t / "corrupt.xyz").write_text("1 2 x\n3 4\n")
    (t / "corrupt.npz").write_bytes(b"PK\x03\x04garbage")
    (t / "a_file").write_text("x")
    (t / "tiny.toml").write_text(TINY)
    tomls = {
        "typo": "[vehicle]\nsped = 1.0\n",
        "malformed": "[vehicle\n",
        "table": "[vehicel]\nspeed = 1.0\n",
        "scenario_key": '[scenario]\nname = "synthetic"\nareaa = [0, 1, 0, 1]\n',
        "planner_key": '[planner]\nname = "lawnmower"\ncolour = "red"\n',
        "overlap_string": '[lawnmower]\noverlap = "a lot"\n',
        "speed_bool": "[vehicle]\nspeed = true\n",
        "seed_float": "[survey]\nseed = 1.5\n",
        "area_string": f'[scenario]\nbathymetry = "{t / "grid.npy"}"\ncell_size = 1\narea = "x"\n',
        "polygon_string": (f'[scenario]\nbathymetry = "{t / "grid.npy"}"\ncell_size = 1\n'
                           'polygon = "x"\n'),
        "bathymetry_number": "[scenario]\nbathymetry = 5\narea = [0, 10, 0, 10]\n",
        "named_area": '[scenario]\nname = "synthetic"\narea = [0, 100, 0, 100]\n',
    }
    for name, text in tomls.items():
        (t / f"{name}.toml").write_text(text)

    run = t / "run"
    assert main(["survey", "--scenario", "synthetic", "--budget", "200", *FAST,
                 "--out", str(run)]) == 0
    for name in ("foreign_pt", "truncated_pt", "corrupt_config", "corrupt_metrics"):
        shutil.copytree(run, t / name)
    for path in (t / "foreign_pt" / "checkpoints").glob("*.pt"):
        torch.save({"weights": [1, 2, 3]}, path)
    for path in (t / "truncated_pt" / "checkpoints").glob("*.pt"):
        path.write_bytes(path.read_bytes()[:300])
    (t / "corrupt_config" / "config.toml").write_text("[vehicle\n")
    (t / "corrupt_metrics" / "metrics.csv").write_text("distance_m,rmse_m\n1,x,3\n")

    camp = t / "camp"
    assert main(["campaign", "--scenarios", "synthetic", "--planners", "lawnmower", "--seeds",
                 "1", "--budget", "200", "--config", str(t / "tiny.toml"), "--workers", "1",
                 "--out", str(camp), "--no-progress"]) == 0
    for name in ("camp_summary", "camp_plans"):
        shutil.copytree(camp, t / name)
    (t / "camp_summary/synthetic/lawnmower/seed000/summary.json").write_text("{not json")
    with (t / "camp_plans/synthetic/lawnmower/seed000/plans.jsonl").open("a") as fh:
        fh.write("garbage\n")
    (t / "foreign").mkdir()
    (t / "foreign" / "notes.txt").write_text("mine")
    return t


SURVEY = ["survey", *FAST, "--budget", "200"]
SYN = [*SURVEY, "--scenario", "synthetic"]
GRID = [*SURVEY, "--bathymetry", "{t}/grid.npy", "--cell-size", "1"]
CAMPAIGN = ["campaign", "--scenarios", "synthetic", "--planners", "lawnmower", "--seeds", "1",
            "--config", "{t}/tiny.toml", "--no-progress"]

CASES = {
    # files
    "missing bathymetry": ([*SURVEY, "--bathymetry", "{t}/missing.bag", "--area", "0,10,0,10"],
                           "not found"),
    "corrupt BAG": ([*SURVEY, "--bathymetry", "{t}/corrupt.bag", "--area", "0,10,0,10"],
                    "cannot read as BAG"),
    "unknown format": ([*SURVEY, "--bathymetry", "{t}/grid.las", "--area", "0,10,0,10"],
                       "unknown bathymetry format"),
    "corrupt GeoTIFF": ([*SURVEY, "--bathymetry", "{t}/corrupt.tif", "--area", "0,10,0,10"], ""),
    "corrupt netCDF": ([*SURVEY, "--bathymetry", "{t}/corrupt.nc", "--area", "0,10,0,10"], ""),
    "corrupt XYZ": ([*SURVEY, "--bathymetry", "{t}/corrupt.xyz", "--cell-size", "1", "--area",
                     "0,10,0,10"], ""),
    "corrupt npz": ([*SURVEY, "--bathymetry", "{t}/corrupt.npz", "--cell-size", "1", "--area",
                     "0,10,0,10"], ""),
    "grid above water": ([*SURVEY, "--bathymetry", "{t}/above.npy", "--cell-size", "1",
                          "--area", "0,100,0,100"], "shallowest seabed"),
    "1e30 spike": ([*SURVEY, "--bathymetry", "{t}/spike.npy", "--cell-size", "1", "--area",
                    "0,100,0,100"], "beyond any seabed"),
    # areas
    "area outside the grid": ([*GRID, "--area", "50,150,0,50"], "partly outside the grid"),
    "area over no-data": ([*SURVEY, "--bathymetry", "{t}/holes.npy", "--cell-size", "1",
                           "--area", "0,50,0,50"], "no-data"),
    "unparseable area": ([*GRID, "--area", "0,5"], "cannot parse"),
    "polygon with a hole": ([*GRID, "--area", "POLYGON((0 0, 100 0, 100 100, 0 100, 0 0), "
                             "(40 40, 60 40, 60 60, 40 60, 40 40))"], "holes"),
    # values
    "negative speed": ([*SYN, "--speed", "-0.8"], "speed must be positive"),
    "zero turning radius": ([*SYN, "--turning-radius", "0"], "turning_radius must be positive"),
    "turning radius over the area": ([*SYN, "--turning-radius", "5000"], "does not fit"),
    "zero beams": ([*SYN, "--beams", "0"], "n_beams must be a positive integer"),
    "vehicle below the seabed": ([*SYN, "--vehicle-depth", "1000"], "shallowest seabed"),
    "vehicle below the seabed, BO": ([*SYN, "--vehicle-depth", "1000", "--planner", "myopic"],
                                     "shallowest seabed"),
    "a run that never ends": ([*SYN, "--speed", "1e-9"], "beams"),
    "a run that does not fit": ([*SYN, "--ping-rate", "1e9"], "beams"),
    "negative seed": ([*SYN, "--seed", "-1"], "seed"),
    "huge seed": ([*SYN, "--seed", "99999999999999"], "seed"),
    "string seed": ([*SYN, "--seed", "abc"], "--seed"),
    "negative budget": ([*SYN, "--budget", "-5"], "budget must be positive"),
    "zero stride": ([*SYN, "--stride", "0"], "stride"),
    "cuda without CUDA": ([*SYN, "--device", "cuda"], "CUDA"),
    "unknown scenario": ([*SURVEY, "--scenario", "atlantis"], "unknown scenario"),
    "unknown planner": ([*SYN, "--planner", "zigzag"], "unknown planner"),
    "scenario and bathymetry": ([*SYN, "--bathymetry", "{t}/grid.npy", "--area", "0,1,0,1"],
                                "not both"),
    "unknown flag": ([*SYN, "--frobnicate"], "unrecognized arguments"),
    "area with a named scenario": ([*SYN, "--area", "0,100,0,100"], "--area applies only"),
    "cell size with a named scenario": ([*SYN, "--cell-size", "2"], "--cell-size applies only"),
    # TOML
    "missing TOML": ([*SYN, "--config", "{t}/missing.toml"], "not found"),
    "malformed TOML": ([*SYN, "--config", "{t}/malformed.toml"], "not valid TOML"),
    "unknown key": ([*SYN, "--config", "{t}/typo.toml"], "unknown key"),
    "unknown table": ([*SYN, "--config", "{t}/table.toml"], "unknown table"),
    "unknown [scenario] key": ([*SURVEY, "--config", "{t}/scenario_key.toml"], "areaa"),
    "unknown [planner] key": ([*SYN, "--config", "{t}/planner_key.toml"], "colour"),
    "string for a number": ([*SYN, "--config", "{t}/overlap_string.toml"], "overlap"),
    "boolean for a number": ([*SYN, "--config", "{t}/speed_bool.toml"], "speed"),
    "float seed": ([*SYN, "--config", "{t}/seed_float.toml"], "seed"),
    "string area": ([*SURVEY, "--config", "{t}/area_string.toml"], "area"),
    "string polygon": ([*SURVEY, "--config", "{t}/polygon_string.toml"], "polygon"),
    "number for a path": ([*SURVEY, "--config", "{t}/bathymetry_number.toml"], "bathymetry"),
    "another area for a named scenario": ([*SURVEY, "--config", "{t}/named_area.toml"],
                                          "differs from the named scenario"),
    # output folders
    "--out under a file": ([*SYN, "--out", "{t}/a_file/run"], "not a folder"),
    "--out not empty": ([*SYN, "--out", "{t}/foreign"], "--overwrite"),
    # evaluate
    "evaluate a non-run": (["evaluate", "{t}/foreign"], "not a run folder"),
    "evaluate a foreign .pt": (["evaluate", "{t}/foreign_pt"], "not a map state"),
    "evaluate a truncated .pt": (["evaluate", "{t}/truncated_pt"], "not a map state"),
    "evaluate a corrupt config": (["evaluate", "{t}/corrupt_config"], "config.toml"),
    "evaluate a corrupt metrics.csv": (["evaluate", "{t}/corrupt_metrics"], "metrics"),
    # report
    "report a non-campaign": (["report", "{t}/foreign"], "no finished runs"),
    "report a corrupt summary": (["report", "{t}/camp_summary"], "summary"),
    "report corrupt plans": (["report", "{t}/camp_plans"], "plan record"),
    # campaign
    "campaign --out is a file": ([*CAMPAIGN, "--out", "{t}/a_file"], "not a folder"),
    "campaign over a foreign folder": ([*CAMPAIGN, "--out", "{t}/foreign"],
                                       "not a campaign folder"),
    "campaign with 0 seeds": ([*CAMPAIGN, "--out", "{t}/c0", "--seeds", "0"], "--seeds"),
    "campaign with a backward seed range": ([*CAMPAIGN, "--out", "{t}/c0", "--seeds", "5-2"],
                                            "backwards"),
    "campaign with 0 workers": ([*CAMPAIGN, "--out", "{t}/c0", "--workers", "0"], "--workers"),
    "campaign unknown planner": ([*CAMPAIGN, "--out", "{t}/c0", "--planners", "zz"],
                                 "unknown planner"),
    "campaign unknown scenario": ([*CAMPAIGN, "--out", "{t}/c0", "--scenarios", "mars"],
                                  "unknown scenario"),
    "campaign over a corrupt run": ([*CAMPAIGN, "--budget", "200", "--out", "{t}/camp_summary"],
                                    "other settings"),
}


@pytest.mark.parametrize("name", list(CASES))
def test_bad_input_is_one_line_and_exit_2(inputs, name):
    args, message = CASES[name]
    argv = [a.replace("{t}", str(inputs)) for a in args]
    if "survey" in argv and "--out" not in argv:
        argv += ["--out", str(inputs / "out" / name.replace(" ", "_"))]
    before = set(inputs.rglob("summary.json"))
    proc = subprocess.run([BATHYPLAN, *argv], capture_output=True, text=True, timeout=120)
    lines = proc.stderr.strip().splitlines()
    # A loader's note on what it assumed (the depth sign, a reprojection) may come first: it
    # can be what explains the error. The error itself is one line, the last.
    notes = [line for line in lines[:-1] if line.startswith("bathyplan: ") and
             not line.startswith("bathyplan: error")]
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert "Traceback" not in proc.stderr and len(notes) == len(lines) - 1, proc.stderr[-2000:]
    assert lines[-1].startswith("bathyplan") and message in lines[-1]
    if name == "grid above water":
        assert "no value is negative" in notes[0] and "--depth-positive-down" in notes[0]
    assert set(inputs.rglob("summary.json")) == before  # nothing that looks finished
