from bathyplan.cli.main import main
from tests.experiments.test_campaign import TINY, _campaign, _finished

WITH_CHECKPOINTS = TINY.replace("save_checkpoints = false", "save_checkpoints = true")


def _size(folder):
    return sum(p.stat().st_size for p in folder.rglob("*") if p.is_file())


def test_an_archive_reports_the_same_and_resumes_the_campaign(tmp_path, capsys):
    out, archive = tmp_path / "camp", tmp_path / "archive"
    assert main(_campaign(tmp_path, out, config=WITH_CHECKPOINTS)) == 0
    assert main(["archive", str(out), str(archive)]) == 0
    assert "archived 4 run(s)" in capsys.readouterr().out
    assert _finished(archive) == _finished(out)
    assert _size(archive) < 0.2 * _size(out)
    assert not list(archive.rglob("beams.npz")) and not list(archive.rglob("map_final.pt"))
    # Figure 4's three moments of seed 0, nothing of the other seeds.
    assert 1 <= len(list((archive / "synthetic/myopic/seed000/checkpoints").iterdir())) <= 3
    assert not (archive / "synthetic/myopic/seed001/checkpoints").exists()

    assert main(["report", str(out)]) == 0 and main(["report", str(archive)]) == 0
    assert (archive / "summary.csv").read_text() == (out / "summary.csv").read_text()
    assert (archive / "figure4_synthetic.png").stat().st_size > 5000
    report = (archive / "report.md").read_text()
    assert report.replace(str(archive), str(out)) == (out / "report.md").read_text()

    capsys.readouterr()
    assert main(["archive", str(out), str(archive)]) == 0
    assert "archived 0 run(s)" in capsys.readouterr().out

    # Resumed in the archive, the campaign makes only the runs it lacks.
    extra = _campaign(tmp_path, archive, config=WITH_CHECKPOINTS)
    extra[extra.index("--seeds") + 1] = "3"
    assert main(extra) == 0
    assert "2 run, 4 already complete" in capsys.readouterr().out
    assert (archive / "synthetic/myopic/seed002/beams.npz").is_file()


def test_archive_refuses_what_is_not_a_campaign_and_folders_it_did_not_make(tmp_path, capsys):
    stranger = tmp_path / "stranger"
    stranger.mkdir()
    (stranger / "notes.txt").write_text("mine")
    assert main(["archive", str(stranger), str(tmp_path / "a")]) == 2
    assert "not a campaign folder" in capsys.readouterr().err
    out = tmp_path / "camp"
    out.mkdir()
    (out / ".bathyplan-campaign").write_text("")
    assert main(["archive", str(out), str(stranger)]) == 2
    assert "not empty and is not a campaign folder" in capsys.readouterr().err
    assert main(["archive", str(out), str(out / "inside")]) == 2
    assert (stranger / "notes.txt").read_text() == "mine"
