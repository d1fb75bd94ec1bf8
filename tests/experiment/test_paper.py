"""``reproduce`` end to end on miniature case studies (real simulations and GP fits)."""

import json
import re
import shutil
from pathlib import Path

import pandas as pd
import pytest

from wm_bo.cli import main
from wm_bo.design_space import SUBSETS
from wm_bo.experiment.config import load_config
from wm_bo.experiment.paper import FIGURES, FOLLOWUP, PAPER_RESULTS, STUDIES, reproduce
from wm_bo.experiment.records import RunSummary
from wm_bo.experiment.runner import BEST_TIMESERIES, STANDARD_TIMESERIES, restore_timeseries
from wm_bo.experiment.store import RunMismatchError, read_history
from wm_bo.experiment.sweep import run_sweep
from wm_bo.washer.simulate import SimulationSettings

REPO = Path(__file__).resolve().parents[2]

# The four paper configs shrunk to 3 LHS points + 1 infill of 2 s runs, serial, small GA.
SHRINK = {
    r"^n_init = .*$": "n_init = 3",
    r"^n_iter = .*$": "n_iter = 1",
    r"^duration = .*$": "duration = 2.0",
    r"^population_size = .*$": "population_size = 10\nmax_generations = 5",
    r'^kind = "process".*$': 'kind = "serial"',
}


@pytest.fixture(scope="module")
def tiny_paper(tmp_path_factory):
    configs = tmp_path_factory.mktemp("configs")
    for runs in STUDIES.values():
        for case in runs.values():
            text = (REPO / "configs" / f"{case}.toml").read_text()
            for pattern, repl in SHRINK.items():
                text = re.sub(pattern, repl, text, flags=re.M)
            (configs / f"{case}.toml").write_text(text)
    out = tmp_path_factory.mktemp("paper")
    report = reproduce(out, configs_dir=configs, workers=2, duration=2.0, progress=False)
    return out, report, configs


def test_every_figure_and_table_exists(tiny_paper):
    out, report, _ = tiny_paper
    names = ["fig03_spin_profile.png", "fig08_standard_response.png", "fig09_sweep.png"]
    for study, (conv, vs, lb, ei) in FIGURES.items():
        names += [f"fig{conv}_convergence_{study}.png", f"fig{vs}_standard_vs_optimum_{study}.png"]
        names += [f"fig{lb}_dv_traces_{STUDIES[study]['LB']}.png"]
        names += [f"fig{ei}_dv_traces_{STUDIES[study]['EI']}.png"]
    for name in names:
        assert (out / "figures" / name).stat().st_size > 1000, name
    for table, study, dvs in (("table2", "case1", "5dv"), ("table3", "case2", "9dv")):
        t = pd.read_csv(out / "tables" / f"{table}.csv", index_col=0)
        assert set(SUBSETS[dvs]) <= set(t.index)
        assert {"LB", "EI", "paper LB", "paper EI"} <= set(t.columns)
        # Our columns are the case studies' summaries; the paper's are Tables 2 and 3.
        assert float(t.loc["F_X", "paper LB"]) == PAPER_RESULTS[STUDIES[study]["LB"]]["F_X"]
        h = read_history(out / STUDIES[study]["EI"] / "history.csv")
        assert float(t.loc["F_X", "EI"]) == pytest.approx(h["objective_mm"].min())
        assert (out / "tables" / f"{table}.md").read_text().startswith("|")


def test_report_sets_our_numbers_beside_the_papers(tiny_paper):
    out, report, _ = tiny_paper
    text = report.read_text()
    assert report == out / "REPORT.md"
    for heading in ("Standard design", "Parametric analysis", "Table 2", "Table 3", "Comparisons"):
        assert f"## {heading}" in text
    assert "wall time" in text and "commit" in text
    sweep = pd.read_csv(out / "sweep" / "sweep.csv")
    assert len(sweep) == 45
    assert re.search(r"\d of 9 directions agree", text)
    # Tables 2 and 3 appear as written (tables/*.md): iteration numbers stay integers.
    for table in ("table2", "table3"):
        written = (out / "tables" / f"{table}.md").read_text()
        assert written in text
        assert re.search(r"^\| IN \|.*\| \d+ \| \d+ \|$", written, re.M), written
        # (Read back from the CSV, a column holding a text cell printed its numbers in full.)
        assert not re.search(r"\d\.\d{6,}", written), written
    for case in PAPER_RESULTS:
        assert f"paper {PAPER_RESULTS[case]['F_X']:.4f} mm" in text
    # The follow-up varies only the damper angles, the rest fixed at the case-1 optimum.
    follow = read_history(out / FOLLOWUP / "history.csv")
    case1 = min(
        read_history(out / STUDIES["case1"][k] / "history.csv")["objective_mm"].min()
        for k in ("LB", "EI")
    )
    assert {"u_FA", "u_RA", "u_DFR", "u_DRR"} == {c for c in follow.columns if c[:2] == "u_"}
    assert f"- Follow-up (`{FOLLOWUP}/`)" in text and f"against {case1:.4f} mm" in text


def test_rerun_reuses_finished_work(tiny_paper):
    out, _, configs = tiny_paper
    before = {p: p.stat().st_mtime_ns for p in out.glob("*/history.csv")}
    sweep_before = (out / "sweep" / "sweep.csv").stat().st_mtime_ns
    reproduce(out, configs_dir=configs, workers=2, duration=2.0, progress=False)
    assert {p: p.stat().st_mtime_ns for p in out.glob("*/history.csv")} == before
    assert (out / "sweep" / "sweep.csv").stat().st_mtime_ns == sweep_before


def test_rerun_with_other_settings_refuses_a_finished_case(tiny_paper, tmp_path):
    out, _, configs = tiny_paper
    changed = tmp_path / "configs"
    changed.mkdir()
    for path in configs.glob("*.toml"):
        text = path.read_text()
        if path.stem == "case1_5dv_ei":  # the first case study reproduce reaches
            text = text.replace("polish = false", "polish = true")
        (changed / path.name).write_text(text)
    with pytest.raises(RunMismatchError, match="polish"):
        reproduce(out, configs_dir=changed, workers=2, duration=2.0, progress=False)


def test_report_records_the_options_its_numbers_depend_on(tiny_paper):
    out, report, configs = tiny_paper
    command = f"wm-bo reproduce --out {out} --configs {configs} --duration 2.0"
    assert f"Command: `{command}`;" in report.read_text()


def test_rerun_with_another_duration_refuses_the_sweep_before_any_simulation(tiny_paper, capsys):
    out, _, configs = tiny_paper
    before = {p: p.stat().st_mtime_ns for p in out.glob("*/*.*")}
    argv = ["reproduce", "--out", str(out), "--configs", str(configs), "--duration", "3"]
    assert main([*argv, "--quiet"]) == 2
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    assert "sweep.csv" in lines[0] and "simulation.duration" in lines[0], err
    assert "allowed: the same --duration" in lines[0], err
    # Refused before the standard design was simulated again at 3 s (it was, and the sweep
    # was kept at 2 s).
    assert {p: p.stat().st_mtime_ns for p in out.glob("*/*.*")} == before


def test_a_sweep_without_its_made_with_record_is_refused(tiny_paper, tmp_path):
    # As `wm-bo variants` refuses one: what it was made with cannot be checked, so it is not
    # reused; the error says how to make it again.
    out, _, configs = tiny_paper
    old = tmp_path / "old"
    shutil.copytree(out, old)
    (old / "sweep" / "sweep.made_with.json").unlink()
    with pytest.raises(RunMismatchError, match="made by an older version") as err:
        reproduce(old, configs_dir=configs, workers=2, duration=2.0, progress=False)
    assert f"delete {old / 'sweep'}" in str(err.value)


def test_a_sweep_written_into_a_reproduction_is_not_reused_as_its_own(tiny_paper, tmp_path):
    # `wm-bo sweep --out DIR/sweep` (allowed: the folder holds a sweep) with another duration
    # replaces the table and its record together, so reproduce refuses it, not reuses it.
    out, _, configs = tiny_paper
    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    run_sweep(
        copy / "sweep",
        settings=SimulationSettings(duration=1.0),
        dvs=["K"],
        levels=[0.0, 1.0],
        progress=False,
    )
    with pytest.raises(RunMismatchError, match="simulation.duration"):
        reproduce(copy, configs_dir=configs, workers=2, duration=2.0, progress=False)


@pytest.mark.parametrize("command", ["simulate", "sweep", "study"])
def test_another_command_into_a_reproduction_is_exit_2(tiny_paper, command, tmp_path, capsys):
    out = tiny_paper[0]
    before = {p: p.stat().st_mtime_ns for p in out.rglob("*")}
    study = tmp_path / "s.toml"
    study.write_text('name = "s"\nseeds = 1\nmethods = ["random"]\n[problems.branin]\n')
    args = {
        "simulate": ["simulate", "--duration", "1"],
        "sweep": ["sweep", "--duration", "1"],
        "study": ["study", str(study), "--quick"],
    }
    assert main([*args[command], "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and "\n" not in err, err
    assert "holds a reproduction of the paper" in err and f"wm-bo {command} wrote" in err, err
    assert {p: p.stat().st_mtime_ns for p in out.rglob("*")} == before


def test_a_reproduction_committed_without_its_time_series_reruns_and_restores_them(
    tiny_paper, tmp_path
):
    """results/ leaves the runs' time series out; a rerun of such a folder re-simulates them
    (the same numbers: the simulation is deterministic) instead of failing on the figures."""
    out, _, configs = tiny_paper
    copy = tmp_path / "paper"
    shutil.copytree(out, copy)
    kept = {}
    for path in copy.glob("*/*_timeseries.csv"):
        kept[path.relative_to(copy)] = pd.read_csv(path)
        path.unlink()
    assert len(kept) == 2 * (len(PAPER_RESULTS) + 1)  # standard and best, each run
    histories = {p: p.stat().st_mtime_ns for p in copy.glob("*/history.csv")}
    reproduce(copy, configs_dir=configs, workers=2, duration=2.0, progress=False)
    assert {p: p.stat().st_mtime_ns for p in copy.glob("*/history.csv")} == histories
    for rel, series in kept.items():
        pd.testing.assert_frame_equal(pd.read_csv(copy / rel), series)


@pytest.mark.parametrize("point", ["best", "standard", "standard failed"])
def test_a_time_series_that_does_not_reproduce_its_run_is_refused(tiny_paper, tmp_path, point):
    """A re-simulated design whose objective is not the recorded one (another model or
    MuJoCo build) is an error naming the file, and nothing is written for it; a recorded
    failure is not checked (a fault records one for a design that simulates)."""
    out, _, configs = tiny_paper
    run = tmp_path / "run"
    shutil.copytree(out / STUDIES["case1"]["EI"], run)
    config = load_config(configs / f"{STUDIES['case1']['EI']}.toml")
    summary = json.loads((run / "summary.json").read_text())
    key, name = ("best", BEST_TIMESERIES) if point == "best" else ("standard", STANDARD_TIMESERIES)
    kept = pd.read_csv(run / name)
    for series in (BEST_TIMESERIES, STANDARD_TIMESERIES):
        (run / series).unlink()
    if point == "standard failed":
        summary[key]["objective_mm"] = None
    else:
        summary[key]["objective_mm"] += 0.01
    (run / "summary.json").write_text(json.dumps(summary))
    edited = RunSummary.from_json(run / "summary.json")
    if point == "standard failed":
        assert restore_timeseries(config, run, edited) == [STANDARD_TIMESERIES, BEST_TIMESERIES]
        pd.testing.assert_frame_equal(pd.read_csv(run / name), kept)
        return
    with pytest.raises(RunMismatchError, match=f"the design of {name} re-simulated gives an"):
        restore_timeseries(config, run, edited)
    assert not (run / name).exists() and not list(run.glob("*.tmp"))
