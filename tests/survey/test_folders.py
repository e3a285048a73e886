import os
import signal
import subprocess
import sys
import time

import pytest

from bathyplan.errors import ConfigError
from bathyplan.survey.folders import staged_folder

FAST = ["--beams", "16", "--ping-rate", "2", "--no-progress", "--inducing", "16",
        "--steps-per-second", "0.5", "--metrics-interval", "200", "--stride", "8"]


def test_a_staged_folder_appears_only_when_complete(tmp_path):
    out = tmp_path / "run"
    with staged_folder(out) as staging:
        (staging / "summary.json").write_text("{}")
        assert not out.exists() and staging.parent == tmp_path
    assert (out / "summary.json").is_file()
    assert [p.name for p in tmp_path.iterdir()] == ["run"]


def test_a_failed_run_leaves_the_old_folder_and_no_leftover(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    (out / "summary.json").write_text("old")
    with pytest.raises(RuntimeError), staged_folder(out, overwrite=True) as staging:
        (staging / "summary.json").write_text("new")
        raise RuntimeError("killed")
    assert (out / "summary.json").read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["run"]


def test_an_existing_folder_is_refused_or_replaced_as_a_whole(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    (out / "map.tif").write_text("stale")
    with pytest.raises(ConfigError, match="--overwrite"), staged_folder(out):
        pass
    with staged_folder(out, overwrite=True) as staging:
        (staging / "summary.json").write_text("{}")
    assert sorted(p.name for p in out.iterdir()) == ["summary.json"]


def _survey(out, *extra):
    return [sys.executable, "-m", "bathyplan.cli.main", "survey", "--scenario", "synthetic",
            "--budget", "3000", *FAST, "--out", str(out), *extra]


@pytest.mark.parametrize("existing", [False, True])
def test_sigkill_of_a_survey_leaves_no_complete_looking_folder(tmp_path, existing):
    out = tmp_path / "run"
    if existing:
        out.mkdir()
        (out / "summary.json").write_text('{"old": true}')
    proc = subprocess.Popen(_survey(out, "--overwrite"), stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    deadline = time.time() + 120
    while time.time() < deadline and not list(tmp_path.glob(".run.partial-*/plans.jsonl")):
        time.sleep(0.1)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    if existing:  # the old run, untouched, is the only folder at --out
        assert (out / "summary.json").read_text() == '{"old": true}'
        assert sorted(p.name for p in out.iterdir()) == ["summary.json"]
    else:
        assert not out.exists()
    leftovers = [p for p in tmp_path.iterdir() if p.name != "run"]
    assert all(".partial-" in p.name and not (p / "summary.json").exists() for p in leftovers)
