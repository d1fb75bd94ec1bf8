"""``wm-bo study``: the study file's checks, and a --quick study end to end, killed and resumed."""

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from wm_bo.cli import main
from wm_bo.experiment.config import ConfigError
from wm_bo.experiment.records import HistoryRow
from wm_bo.experiment.store import read_history
from wm_bo.experiment.study import load_study, study_from_dict

REPO = Path(__file__).resolve().parents[2]
WM_BO = str(Path(sys.executable).with_name("wm-bo"))

# The committed quick study, with fewer methods so that the kill-and-resume test stays short;
# it keeps one test function, both washer problems and both claims.
QUICK = """
name = "quick_test"
seeds = 2
methods = ["wmbo_ei", "wmbo_lb", "random", "ga_direct"]
[problems.branin]
[problems.washer_5dv]
[problems.washer_9dv]
methods = ["wmbo_ei", "wmbo_lb"]
[[claims]]
kind = "paired_faster"
a = "wmbo_ei"
b = "wmbo_lb"
name = "EI faster than LB"
title = "EI converges faster than LB"
labels = ["EI", "LB"]
[[claims]]
kind = "lower_final"
a = "washer_9dv"
b = "washer_5dv"
name = "9 DVs lower than 5"
title = "9 DVs reach a lower displacement than 5"
labels = ["9 DV", "5 DV"]
"""


def write(tmp_path, text, name="study.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


# --- validation ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("text", "words"),
    [
        ('name = "s"\nmethods = ["wmbo_ei"]\ncolour = 1\n[problems.branin]', ["study.colour"]),
        ('name = "s"\nmethods = ["wmbo_ei"]', ["problems", "missing"]),
        ('methods = ["wmbo_ei"]\n[problems.branin]', ["study.name", "missing"]),
        ('name = "s"\nmethods = ["nope"]\n[problems.branin]', ["methods", "'nope'", "wmbo_ei"]),
        ('name = "s"\nmethods = ["wmbo_ei"]\n[problems.nope]', ["problems.nope", "branin"]),
        ('name = "s"\nmethods = ["wmbo_ei"]\nseeds = 0\n[problems.branin]', ["seeds", ">= 1"]),
        ('name = "s"\nmethods = ["wmbo_ei"]\nseeds = [1, 1]\n[problems.branin]', ["seeds"]),
        (
            'name = "s"\nmethods = ["wmbo_ei"]\n[problems.branin]\nn_init = 0',
            ["problems.branin.n_init", ">= 1"],
        ),
        (
            'name = "s"\nmethods = ["wmbo_ei"]\n[problems.branin]\nduration = 5.0',
            ["problems.branin.duration", "not a washer"],
        ),
        (
            'name = "s"\nmethods = ["wmbo_ei"]\n[problems.washer_5dv]\nduration = -1.0',
            ["problems.washer_5dv.duration"],
        ),
        ('name = "s"\n[problems.branin]', ["problems.branin.methods", "missing"]),
        (
            'name = "s"\nmethods = ["wmbo_ei"]\n[problems.branin]\nmethods = []',
            ["problems.branin.methods", "non-empty"],
        ),
        (
            'name = "s"\nmethods = ["wmbo_ei"]\n[problems.branin]\nwhat = 1',
            ["problems.branin.what", "n_init"],
        ),
        (
            'name = "s"\nmethods = ["wmbo_ei"]\nbest_known = "none.json"\n[problems.branin]',
            ["best_known", "does not exist"],
        ),
        (
            'name = "s"\nmethods = ["wmbo_ei"]\n[problems.mine]\nconfig = "none.toml"',
            ["none.toml", "does not exist"],
        ),
        ('name = "s"\nmethods = ["wmbo_ei"\n', ["not a readable TOML"]),
        # The id names the run folders: it would have written outside --out.
        (
            'name = "s"\nmethods = ["random"]\n[problems."../../escaped"]\nconfig = "c.toml"',
            ["problems.'../../escaped'", "letters, digits"],
        ),
    ],
)
def test_a_bad_study_file_exits_2_with_one_error_line(tmp_path, capsys, text, words):
    path = write(tmp_path, text)
    assert main(["study", str(path), "--out", str(tmp_path / "out"), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: "), err
    assert "Traceback" not in err[0]
    for word in words:
        assert word in err[0], err[0]
    assert not (tmp_path / "out").exists()
    assert not (tmp_path.parent.parent / "escaped").exists()


def test_resume_of_a_folder_that_holds_no_study_is_exit_2(tmp_path, capsys):
    quick = Path(__file__).resolve().parents[2] / "configs" / "studies" / "quick.toml"
    args = ["study", str(quick), "--out", str(tmp_path), "--resume", "--quick", "--quiet"]
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "study.json does not exist" in err[0], err


def test_study_file_defaults_and_problem_options(tmp_path):
    config = tmp_path / "case.toml"
    config.write_text((REPO / "configs" / "smoke.toml").read_text())
    (tmp_path / "best.json").write_text(json.dumps({"mine": {"value": 1.5, "source": "a search"}}))
    study = load_study(
        write(
            tmp_path,
            'name = "s"\nmethods = ["wmbo_ei", "random"]\nbest_known = "best.json"\n'
            "[problems.washer_9dv]\n[problems.branin]\nn_init = 3\nn_iter = 2\n"
            'methods = ["random"]\n[problems.mine]\nconfig = "case.toml"\nduration = 4.0\n',
        )
    )
    assert study.seeds == tuple(range(10))
    nine, branin, mine = study.problems
    assert (nine.n_init, nine.n_iter, nine.dim) == (50, 70, 9)  # the paper's case 2
    assert (branin.n_init, branin.n_iter, branin.optimum) == (3, 2, pytest.approx(0.397887))
    assert study.methods == {
        "washer_9dv": ("wmbo_ei", "random"),
        "branin": ("random",),
        "mine": ("wmbo_ei", "random"),
    }
    assert mine.names == ("K", "A", "C") and mine.config.simulation.duration == 4.0
    assert study.best_known["mine"].value == 1.5 and "a search" in study.best_known["mine"].source
    assert len(study.tasks()) == 10 * (2 + 1 + 2)
    quick = study.quick()
    assert quick.seeds == (0, 1)
    assert all(p.n_init <= 4 and p.n_iter <= 3 for p in quick.problems)
    assert quick.problems[0].config.simulation.duration == 5.0


def test_a_built_in_id_with_a_config_is_refused(tmp_path):
    with pytest.raises(ConfigError, match="problems.branin.config"):
        study_from_dict(
            {"name": "s", "methods": ["random"], "problems": {"branin": {"config": "x.toml"}}},
            tmp_path,
        )


# --- a quick study end to end ----------------------------------------------------------------


def _rows_on_disk(out):
    """Complete lines of every history.csv under a study folder, by run."""
    found = {}
    for path in (out / "runs").glob("*/*/seed_*/history.csv"):
        text = path.read_text()
        found[path.parent] = text[: text.rfind("\n") + 1]
    return found


@pytest.fixture(scope="module")
def killed_and_resumed(tmp_path_factory):
    """The quick study: killed (the study process, SIGKILL) mid-run, then resumed to the end."""
    tmp = tmp_path_factory.mktemp("study")
    study = write(tmp, QUICK)
    out = tmp / "out"
    args = [WM_BO, "study", str(study), "--out", str(out), "--quick", "--jobs", "2", "--quiet"]
    proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 120
    partial = []
    while time.time() < deadline and proc.poll() is None:
        # Kill once a run has finished and another has rows on disk but no summary yet.
        histories = list((out / "runs").glob("*/*/seed_*/history.csv"))
        done = [p for p in histories if (p.parent / "summary.json").exists()]
        partial = [
            p.parent
            for p in histories
            if p.read_text().count("\n") >= 3 and not (p.parent / "summary.json").exists()
        ]
        if partial and done:
            break
        time.sleep(0.02)
    assert proc.poll() is None, "the study ended before it could be killed"
    os.kill(proc.pid, signal.SIGKILL)  # only the study process: its workers must notice
    proc.wait(timeout=30)
    before = _rows_on_disk(out)
    finished_before = {p for p in before if (p / "summary.json").exists()}
    resumed = subprocess.run([*args, "--resume"], capture_output=True, text=True, timeout=300)
    return out, resumed, before, finished_before, partial


def test_quick_study_resumes_after_a_kill_with_nothing_lost(killed_and_resumed):
    out, resumed, before, finished_before, partial = killed_and_resumed
    assert resumed.returncode == 0, resumed.stderr
    assert partial and before
    after = _rows_on_disk(out)
    for run, text in before.items():
        assert after[run].startswith(text), f"{run}: rows written before the kill were lost"
    runs = pd.read_csv(out / "runs.csv")
    assert len(runs) == 2 * (4 + 4 + 2) and runs["complete"].all()
    for run in after:
        h = read_history(run / "history.csv")
        steps = h["iteration"].to_numpy()
        assert (steps == np.arange(steps[0], steps[0] + len(h))).all(), f"{run}: rows repeated"
    assert finished_before  # some runs had finished before the kill ...
    report = (out / "REPORT.md").read_text()
    # ... and were reused as they were (with any run a worker finished as it noticed the kill).
    reused = int(re.search(r"(\d+) reused", report).group(1))
    assert len(finished_before) <= reused < len(runs)


def test_quick_study_outputs(killed_and_resumed):
    out = killed_and_resumed[0]
    runs = pd.read_csv(out / "runs.csv")
    assert set(runs["problem"]) == {"branin", "washer_5dv", "washer_9dv"}
    branin = runs[runs["problem"] == "branin"]
    assert np.allclose(branin["best_known"], 0.397887)
    assert (branin["regret"] >= 0).all()
    washer = runs[runs["problem"] == "washer_5dv"]
    assert (washer["best_known_source"] == "best seen in this study").all()
    assert washer["best_known"].iloc[0] == washer["final_best"].min()
    assert (runs["n_evaluations"] == 7).all()
    # Each run's final best is its history's lowest value over the budget.
    for _, r in runs.iterrows():
        h = read_history(out / r["run_dir"] / "history.csv")
        h = h[h["phase"] != "standard"]
        # Branin's values have no unit, the washer's are in mm: the columns say so.
        objective = "objective_mm" if r["problem"].startswith("washer") else "objective"
        assert r["final_best"] == h[objective].min()
    curves = pd.read_csv(out / "curves.csv")
    c = curves[(curves["problem"] == "branin") & (curves["method"] == "random")]
    assert list(c["evaluation"]) == list(range(1, 8)) and (c["n_runs"] == 2).all()
    assert (c["q25"] <= c["median"]).all() and (c["median"] <= c["q75"]).all()
    assert (np.diff(c["median"]) <= 0).all()
    for problem in ("branin", "washer_5dv", "washer_9dv"):
        for name in ("convergence", "final_best", "ecdf", "final_designs"):
            assert (out / "figures" / problem / f"{name}.png").stat().st_size > 5000
    claims = pd.read_csv(out / "claims.csv")
    assert set(claims["claim"]) == {"EI faster than LB", "9 DVs lower than 5"}
    assert (claims["p_holm"] >= claims["p_value"]).all()
    ei_lb = claims[claims["claim"] == "EI faster than LB"]
    assert set(ei_lb["subject"]) == {"branin", "washer_5dv", "washer_9dv"}
    assert (ei_lb["note"] == "LHS identical in 2 of 2 pairs").all()
    report = (out / "REPORT.md").read_text()
    for heading in ("## Definitions", "## Best known values", "## Claim 1", "## Claim 2"):
        assert heading in report
    assert "supported" in report and "wm-bo study" in report
    assert "--quick --resume" in report  # the command that made it: the last was a resume
    # Values are labelled in their problem's unit: Branin's have none, the washer's are mm.
    assert re.search(r"^### branin \(2 variables, budget ", report, flags=re.M)
    assert "### washer_5dv (5 variables, max |X| in mm, budget " in report
    # Claim 2 at equal evaluations: here both washers have the same budget, so it is the
    # claim's own test again, p for p.
    assert "At equal evaluations" in report
    nine_five = claims[claims["claim"] == "9 DVs lower than 5"]
    for _, r in nine_five.iterrows():
        assert f"- {r['subject']}: one-sided p = {r['p_value']:.3g}" in report


def test_curves_and_medians_count_every_run_at_every_evaluation(killed_and_resumed):
    import dataclasses

    from wm_bo.experiment.study_report import curves_table, load_run, method_summary

    out = killed_and_resumed[0]
    study = load_study(killed_and_resumed[0].parent / "study.toml").quick()
    task = next(t for t in study.tasks() if t.problem.id == "branin" and t.method == "random")
    run = load_run(out, task)
    # A run whose first three evaluations failed, beside one that succeeded at once.
    failed_first = dataclasses.replace(run, values=np.r_[[np.nan] * 3, run.values[3:]])
    curves = curves_table([run, failed_first])
    assert (curves["n_runs"] == 2).all()
    worst = np.nanmax(failed_first.values)
    first = np.fmin.accumulate(run.values)[:3]
    np.testing.assert_allclose(curves["median"].to_numpy()[:3], (first + worst) / 2)
    assert (np.diff(curves["median"]) <= 0).all()  # over the same runs, it never rises
    # A run with no success at all counts too, at the worst value of the method's runs.
    never = dataclasses.replace(run, values=np.full(len(run.values), np.nan))
    three = curves_table([run, failed_first, never])
    assert (three["n_runs"] == 3).all()
    stand_in = np.full(len(run.values), max(np.nanmax(run.values), worst))
    np.testing.assert_allclose(
        three["q75"].to_numpy(),
        np.percentile(
            [np.fmin.accumulate(run.values), curves_table([failed_first])["median"], stand_in],
            75,
            axis=0,
        ),
    )
    # A run that misses a target counts as budget + 1 in the median evaluations to it.
    table = pd.DataFrame(
        {
            "problem": "p",
            "method": "m",
            "complete": True,
            "budget": 7,
            "final_best": 1.0,
            "regret": 0.0,
            "evals_to_1pct": np.nan,
            "evals_to_5pct": [3.0, np.nan, np.nan],
            "area": 0.0,
            "n_failed": 0,
            "wall_time_s": 1.0,
        }
    )
    assert method_summary(table)["median evals to 5 %"].iloc[0] == "> 7"
    table.loc[1, "evals_to_5pct"] = 5.0
    assert method_summary(table)["median evals to 5 %"].iloc[0] == "5"


def test_a_study_run_folder_is_drawn_by_wm_bo_figures(killed_and_resumed):
    out = killed_and_resumed[0]
    for method in ("wmbo_ei", "random"):
        run = out / "runs" / "washer_5dv" / method / "seed_0"
        assert main(["figures", str(run)]) == 0
        assert (run / "figures" / "dv_traces.png").exists()


def test_wm_bo_figures_redraws_the_studys_figures_from_its_folder(killed_and_resumed, tmp_path):
    out = tmp_path / "out"
    shutil.copytree(killed_and_resumed[0], out)  # the fixture's folder is shared
    originals = {p.relative_to(out): p.read_bytes() for p in (out / "figures").rglob("*.png")}
    assert len(originals) == 3 * 4  # branin and both washers: four figures each
    shutil.rmtree(out / "figures")
    assert main(["figures", str(out)]) == 0
    redrawn = {p.relative_to(out): p.read_bytes() for p in (out / "figures").rglob("*.png")}
    assert redrawn == originals  # the figures wm-bo study drew, to the byte


def test_an_existing_study_needs_resume(killed_and_resumed, capsys):
    out = killed_and_resumed[0]
    study = out.parent / "study.toml"
    assert main(["study", str(study), "--out", str(out), "--quick", "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and "--resume" in err


def test_a_piece_of_the_study_reports_its_seeds_and_reuses_their_runs(
    killed_and_resumed, tmp_path, capsys
):
    out = tmp_path / "out"
    shutil.copytree(killed_and_resumed[0], out)  # the fixture's folder is shared
    study = str(killed_and_resumed[0].parent / "study.toml")
    args = ["study", study, "--out", str(out), "--quick", "--quiet", "--resume"]
    assert main([*args, "--seeds", "1"]) == 0
    runs = pd.read_csv(out / "runs.csv")
    assert set(runs["seed"]) == {1} and len(runs) == 10  # 4 + 4 + 2 methods, seed 1
    report = (out / "REPORT.md").read_text()
    assert "0 runs run or resumed now, 10 reused" in report and "--seeds 1`" in report
    assert main([*args]) == 0 and set(pd.read_csv(out / "runs.csv")["seed"]) == {0, 1}
    capsys.readouterr()
    for bad, words in (("7", "not one of the study's"), ("3-1", "allowed"), ("0,0", "distinct")):
        try:  # a bad value leaves through main's return, a usage error through SystemExit
            code = main([*args, "--seeds", bad])
        except SystemExit as exit_:
            code = exit_.code
        assert code == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith("error: ") and "--seeds" in err and words in err
        assert len(err.splitlines()) == 1


def test_sigterm_stops_the_study_and_its_workers(tmp_path):
    out = tmp_path / "out"
    args = [WM_BO, "study", str(write(tmp_path, QUICK)), "--out", str(out), "--quick", "--quiet"]
    proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 120
    while time.time() < deadline and proc.poll() is None and not _rows_on_disk(out):
        time.sleep(0.05)
    assert proc.poll() is None, "the study ended before it could be stopped"
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(timeout=60) == 128 + signal.SIGTERM
    stopped = _rows_on_disk(out)
    time.sleep(2.0)  # a worker left running would go on writing rows
    assert _rows_on_disk(out) == stopped
    assert not (out / "runs.csv").exists()


@pytest.mark.parametrize(
    "path", sorted((REPO / "configs" / "studies").glob("*.toml")), ids=lambda p: p.stem
)
def test_the_committed_study_files_load(path):
    study = load_study(path)
    assert study.tasks() and all(study.methods[p.id] for p in study.problems)


def test_the_committed_best_known_values_apply_only_at_their_settings():
    import tomllib

    committed = json.loads((REPO / "results" / "best_known.json").read_text())
    base = 'name = "x"\nmethods = ["random"]\n[problems.washer_9dv]\n[problems.washer_5dv]\n'
    study = study_from_dict(tomllib.loads(base))
    assert study.best_known["washer_9dv"].value == committed["washer_9dv"]["value"]
    assert study.best_known["washer_5dv"].value == committed["washer_5dv"]["value"]
    # Named relative to the repository: a committed report carries no machine's path.
    assert study.best_known["washer_9dv"].source.startswith("file: results/best_known.json (")
    # 5 s runs are another function: neither a duration override nor --quick uses the file.
    short = study_from_dict(tomllib.loads(base + "duration = 5.0\n"))
    assert "washer_5dv" not in short.best_known and "washer_9dv" in short.best_known
    assert not {"washer_9dv", "washer_5dv"} & set(study.quick().best_known)


@pytest.mark.parametrize(
    ("method", "refused", "why", "allowed"),
    [
        # Hartmann-6's optimum is -3.32: f < 0 has no log.
        ("wmbo_lb_centre_logy", "hartmann6", "optimum is >= 0", "levy9"),
    ],
)
def test_a_method_is_refused_on_a_problem_it_cannot_run(tmp_path, method, refused, why, allowed):
    raw = {"name": "s", "problems": {refused: {"methods": [method]}}}
    with pytest.raises(ConfigError, match=f"problems.{refused}.methods has '{method}'.*{why}"):
        study_from_dict(raw, tmp_path)
    raw["problems"] = {allowed: {"methods": [method]}}
    assert study_from_dict(raw, tmp_path).methods[allowed] == (method,)


def _toy_runs(hits):
    """Runs of a problem with optimum 0: method to the evaluation (1-based) at which each seed's
    run first reaches 0, with falling values before it; the same LHS for each seed."""
    from wm_bo.experiment.problems import Problem
    from wm_bo.experiment.study import Task
    from wm_bo.experiment.study_report import RunData

    problem = Problem("toy", ("x1", "x2"), n_init=3, n_iter=17, function="toy", optimum=0.0)
    runs = []
    for method, by_seed in hits.items():
        for seed, hit in enumerate(by_seed):
            values = np.full(problem.budget, 5.0)
            values[: hit - 1] = 10.0 / np.arange(1, hit)  # falling towards 0, never within 1 %
            values[hit - 1] = 0.0
            initial = np.random.default_rng(seed).random((problem.n_init, 2))
            task = Task(problem, method, seed)
            runs.append(RunData(task, values, problem.budget, initial, initial[0], 0, 1.0, True))
    return runs


def test_claim_one_tests_ei_against_lb_in_that_direction():
    from wm_bo.experiment.claims import Claim, claim_tests
    from wm_bo.experiment.study import BestKnown
    from wm_bo.experiment.study_report import runs_table

    EI, LB = "wmbo_ei", "wmbo_lb"
    claim = Claim("paired_faster", EI, LB, "EI faster than LB", "EI converges faster", ("EI", "LB"))

    # EI reaches the optimum at evaluation 4 on every seed, LB 2 to 9 evaluations later (all
    # the differences distinct, so no ties): EI is faster on every one of the 8 seeds.
    fast, slow = [4] * 8, [6 + s for s in range(8)]
    best = {"toy": BestKnown(0.0, "known optimum")}
    for hits, faster in [({EI: fast, LB: slow}, True), ({EI: slow, LB: fast}, False)]:
        runs = _toy_runs(hits)
        claims = claim_tests(runs_table(runs, best), runs, [claim]).set_index("metric")
        assert list(claims.index) == ["evals_to_1pct", "area"]
        assert (claims["claim"] == "EI faster than LB").all()
        assert (claims["note"] == "LHS identical in 8 of 8 pairs").all()
        for metric in ("evals_to_1pct", "area"):
            r = claims.loc[metric]
            if faster:
                # Every one of 8 paired differences has the claimed sign: the exact one-sided
                # Wilcoxon p is 1 / 2^8 = 0.0039. The effect is EI − LB, and the report defines
                # rank_effect as negative in the claim's direction: -1 when every pair agrees.
                assert r["p_value"] == pytest.approx(2.0**-8), metric
                assert r["effect"] < 0 and r["rank_effect"] == -1.0, metric
                assert r["supported"]
            else:
                # The same runs with the labels swapped: LB faster on every seed, so the test
                # that EI is faster finds nothing (p = 1 - 2^-8) and the effects flip sign.
                assert r["p_value"] > 0.99, metric
                assert r["effect"] > 0 and r["rank_effect"] == 1.0, metric
                assert not r["supported"]


def test_the_cache_simulates_each_shared_design_once_and_changes_no_history(tmp_path):
    import tomllib

    from wm_bo.experiment.study import CACHE, available_methods, run_study

    # At one seed these four start from the same 4-point LHS (the wm-bo runs also from the
    # standard design; Optuna's is enqueued one point at a time); random search's points are
    # infill points, not kept.
    text = 'name = "cache"\nseeds = [0]\n[problems.washer_5dv]\nn_init = 4\nn_iter = 1\n'
    text += "duration = 5.0\n"
    text += 'methods = ["wmbo_lb", "wmbo_ei", "ga_direct", "optuna_tpe", "random"]\n'
    study = study_from_dict(tomllib.loads(text))
    study, _ = available_methods(study)
    kept, each = tmp_path / "kept", tmp_path / "each"
    run_study(study, kept, jobs=2, progress=False)
    run_study(study, each, jobs=2, progress=False, cache=False)
    assert not (each / CACHE).exists()
    (folder,) = (kept / CACHE).iterdir()
    assert len(list(folder.glob("*.json"))) == 1 + 4  # the standard design and the LHS, once
    for run in (each / "runs").glob("*/*/seed_*"):
        a = read_history(run / "history.csv")
        b = read_history(kept / run.relative_to(each) / "history.csv")
        cols = [c for c in a.columns if c not in HistoryRow.TIMING_COLUMNS]
        assert list(a.columns) == list(b.columns)
        pd.testing.assert_frame_equal(a[cols], b[cols])

    def simulated(out):  # per shared row (standard, then the LHS): how many runs simulated it
        runs = ["wmbo_lb", "wmbo_ei", "ga_direct", "optuna_tpe"]
        paths = [out / "runs" / "washer_5dv" / m / "seed_0" / "history.csv" for m in runs]
        times = [read_history(p).query("phase != 'infill'")["sim_time_s"].to_numpy() for p in paths]
        # The baselines have no standard row: line the LHS rows up at the end.
        spent = np.zeros((len(runs), 5), dtype=int)
        for k, t in enumerate(times):
            spent[k, 5 - len(t) :] = t > 0
        return spent.sum(axis=0).tolist()

    # A row the cache answered has sim_time_s 0: each shared design was simulated by one run.
    assert simulated(kept) == [1, 1, 1, 1, 1]
    assert simulated(each) == [2, 4, 4, 4, 4]
