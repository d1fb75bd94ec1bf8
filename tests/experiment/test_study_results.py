"""``wm-bo best-known``, ``study-time`` and ``study-compare`` on real (tiny) studies."""

import json
import shutil

import pytest

from wm_bo.cli import main
from wm_bo.experiment.store import read_history
from wm_bo.experiment.study import load_study

# One seed, a washer problem at its default settings and a test function, a few evaluations.
TINY = """
name = "tiny"
seeds = [0]
methods = ["random"]
[problems.washer_5dv]
n_init = 1
n_iter = 1
[problems.branin]
n_init = 2
n_iter = 1
"""


@pytest.fixture(scope="module")
def studies(tmp_path_factory):
    """The tiny study at its default settings (``full``), and its ``--quick`` 5 s version."""
    tmp = tmp_path_factory.mktemp("studies")
    (tmp / "tiny.toml").write_text(TINY)
    for name, quick in (("full", []), ("quick", ["--quick"])):
        out = str(tmp / name)
        assert (
            main(["study", str(tmp / "tiny.toml"), "--out", out, "--jobs", "1", "--quiet", *quick])
            == 0
        )
    return tmp / "full", tmp / "quick"


def one_error_line(err, *words):
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    assert all(w in lines[0] for w in words), err


def test_best_known_takes_the_lowest_run_of_the_default_settings_only(studies, tmp_path, capsys):
    full, quick = studies
    h = read_history(full / "runs" / "washer_5dv" / "random" / "seed_0" / "history.csv")
    out = tmp_path / "best_known.json"
    assert main(["best-known", str(quick), str(full), "--out", str(out)]) == 0
    assert "runs of other model or simulation settings skipped" in capsys.readouterr().out
    best = json.loads(out.read_text())
    assert set(best) == {"washer_5dv"}  # a test function's optimum is known
    entry = best["washer_5dv"]
    assert entry["value"] == h.loc[h["status"] == "ok", "objective_mm"].min()
    assert entry["source"].startswith("full/runs/washer_5dv/random/seed_0, evaluation ")
    assert set(entry["at_bound"]) == {"W", "K", "A", "MD", "C"} and len(entry["design"]) == 9
    assert entry["command"] == f"wm-bo best-known {quick} {full} --out {out}"
    # The file is what a study reads.
    text = f'name = "x"\nbest_known = "{out}"\n[problems.washer_5dv]\nmethods = ["random"]\n'
    (tmp_path / "x.toml").write_text(text)
    assert load_study(tmp_path / "x.toml").best_known["washer_5dv"].value == entry["value"]


def test_best_known_refuses_folders_without_a_usable_run(studies, tmp_path, capsys):
    _, quick = studies
    out = str(tmp_path / "b.json")
    assert main(["best-known", str(quick), "--out", out]) == 2  # nothing of the default settings
    one_error_line(capsys.readouterr().err, "FOLDER", "default settings")
    assert main(["best-known", str(tmp_path), "--out", out]) == 2
    one_error_line(capsys.readouterr().err, "FOLDER", "study.json")
    assert main(["best-known", str(quick), "--out", str(tmp_path)]) == 2
    one_error_line(capsys.readouterr().err, "--out", "folder")
    (tmp_path / "a-file").write_text("not a folder")
    assert main(["best-known", str(quick), "--out", str(tmp_path / "a-file" / "b.json")]) == 2
    one_error_line(capsys.readouterr().err, "--out", "cannot be written")


def test_study_time_splits_each_run_into_simulations_and_the_rest(studies, tmp_path, capsys):
    full, _ = studies
    out = tmp_path / "time.txt"
    assert main(["study-time", str(full), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert out.read_text() == text
    lines = text.splitlines()
    assert lines[0].startswith(f"wm-bo study-time {full}: 2 runs, 1 seeds; 0 washer runs")
    rows = {tuple(line.split()[:2]): line.split()[2:] for line in lines if line.startswith("  ")}
    wall, sims, rest = map(float, rows["washer_5dv", "random"])
    assert sims > 0 and wall == pytest.approx(sims + rest, abs=0.11)
    assert float(rows["branin", "random"][1]) == 0.0  # a test function's time is the rest
    whole = next(line for line in lines if "the whole study" in line).split()
    assert whole[3] == "2"  # runs per seed


def test_study_time_refuses_a_folder_without_runs_csv(tmp_path, capsys):
    assert main(["study-time", str(tmp_path)]) == 2
    one_error_line(capsys.readouterr().err, "STUDY_DIR", "runs.csv")


def test_study_compare_finds_a_rerun_equal_and_a_changed_history(studies, tmp_path, capsys):
    full, _ = studies
    rerun = tmp_path / "rerun"
    assert main(["study", str(full.parent / "tiny.toml"), "--out", str(rerun), "--quiet"]) == 0
    assert main(["study-compare", str(rerun), str(full)]) == 0
    out = capsys.readouterr().out
    assert "washer_5dv/random/seed_0" in out and "2 of 2 histories equal" in out
    # A committed study written when every objective was named in mm is the same study.
    older = tmp_path / "older"
    shutil.copytree(full, older)
    branin = older / "runs" / "branin" / "random" / "seed_0" / "history.csv"
    header, rest = branin.read_text().split("\n", 1)
    assert ",objective,best_so_far," in header  # a test function's values have no unit
    header = header.replace(",objective,best_so_far,", ",objective_mm,best_so_far_mm,")
    branin.write_text(f"{header}\n{rest}")
    assert main(["study-compare", str(rerun), str(older)]) == 0
    assert "2 of 2 histories equal" in capsys.readouterr().out
    # A rerun the committed study does not hold, and a history that differs.
    history = rerun / "runs" / "branin" / "random" / "seed_0" / "history.csv"
    lines = history.read_text().splitlines(keepends=True)
    shutil.copytree(rerun / "runs" / "branin", rerun / "runs" / "levy9")
    history.write_text("".join(lines[:-1]))  # one evaluation fewer
    assert main(["study-compare", str(rerun), str(full)]) == 1
    out = capsys.readouterr().out
    assert "1 of 3 histories equal" in out and "1 run(s) of the rerun are not in" in out


def test_study_compare_refuses_a_folder_without_runs(studies, tmp_path, capsys):
    full, _ = studies
    assert main(["study-compare", str(tmp_path), str(full)]) == 2
    one_error_line(capsys.readouterr().err, "RERUN", "no finished run")
    assert main(["study-compare", str(full), str(tmp_path)]) == 2
    one_error_line(capsys.readouterr().err, "COMMITTED", "runs/")
