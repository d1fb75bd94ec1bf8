"""The ``wm-bo`` command end to end, through the installed console script and ``main``."""

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import mujoco
import numpy as np
import pandas as pd
import pytest

from wm_bo.cli import main
from wm_bo.design_space import DV_BY_NAME, make_design
from wm_bo.evaluators import MAX_WORKERS_PER_CORE, available_cores
from wm_bo.experiment.runner import TIMING_COLUMNS
from wm_bo.experiment.single import mjcf_header
from wm_bo.experiment.store import read_history
from wm_bo.washer.model import SolverSettings, build_model
from wm_bo.washer.parameters import DEFAULT_PARAMETERS
from wm_bo.washer.simulate import SimulationSettings, control_sequence, run_rollout

REPO = Path(__file__).resolve().parents[1]
SMOKE = REPO / "configs" / "smoke.toml"
WM_BO = [str(Path(sys.executable).with_name("wm-bo"))]


def wm_bo(*args, **kw):
    return subprocess.run([*WM_BO, *map(str, args)], capture_output=True, text=True, **kw)


def assert_one_line_error(stderr, *words):
    lines = stderr.strip().splitlines()
    assert len(lines) == 1, stderr
    assert lines[0].startswith("error: "), stderr
    assert "Traceback" not in stderr
    for word in words:
        assert word in lines[0], lines[0]


@pytest.fixture(scope="module")
def smoke_cli(tmp_path_factory):
    """``wm-bo optimize configs/smoke.toml`` then ``wm-bo figures`` on its folder."""
    out = tmp_path_factory.mktemp("cli") / "smoke"
    run = wm_bo("optimize", SMOKE, "--out", out)
    assert run.returncode == 0, run.stderr
    figs = wm_bo("figures", out)
    assert figs.returncode == 0, figs.stderr
    return out, run


@pytest.mark.parametrize("left_out", ["*_timeseries.csv", "standard_timeseries.csv"])
def test_figures_of_a_run_without_its_time_series_says_what_it_leaves_out(
    smoke_cli, left_out, tmp_path, capsys
):
    out, _ = smoke_cli
    copy = tmp_path / "smoke"
    shutil.copytree(out, copy, ignore=shutil.ignore_patterns("figures", left_out))
    assert main(["figures", str(copy)]) == 0
    assert (copy / "figures" / "convergence.png").exists()
    assert not (copy / "figures" / "standard_vs_optimum.png").exists()
    assert "standard_vs_optimum.png is not drawn" in capsys.readouterr().err
    assert main(["figures", str(out)]) == 0
    assert "note:" not in capsys.readouterr().err  # a run with them: no note
    # A run that never had a best design (every evaluation failed) has nothing to leave out.
    summary = json.loads((copy / "summary.json").read_text())
    (copy / "summary.json").write_text(json.dumps({**summary, "best": None}))
    assert main(["figures", str(copy)]) == 0
    assert "note:" not in capsys.readouterr().err


def test_optimize_smoke_end_to_end(smoke_cli):
    out, run = smoke_cli
    h = read_history(out / "history.csv")
    summary = json.loads((out / "summary.json").read_text())
    assert "best max |X|" in run.stdout
    best_row = h.loc[h["objective_mm"].idxmin()]
    # One numbering everywhere: the evaluation's, as history.csv and summary.json count it.
    assert f"at evaluation {best_row['iteration']} (" in run.stdout
    assert "best design: W = " in run.stdout and " rpm, " in run.stdout
    assert "it=" in run.stderr and "best=" in run.stderr  # the tqdm bar's fields
    assert summary["complete"] and len(h) == summary["n_evaluations"] == 8
    assert (np.diff(h["best_so_far_mm"]) <= 0).all()
    best = h.loc[h["objective_mm"].idxmin()]
    assert summary["best"]["iteration"] == best["iteration"]
    assert summary["best"]["objective_mm"] == best["objective_mm"]
    for name in summary["config"]["dvs"]:
        dv = DV_BY_NAME[name]
        assert h[name].between(dv.lower, dv.upper).all()
        assert summary["best"]["design"][name] == best[name]
    for name in ("convergence.png", "dv_traces.png", "standard_vs_optimum.png", "optimum.md"):
        assert (out / "figures" / name).stat().st_size > 0
    table = pd.read_csv(out / "figures" / "optimum.csv", index_col=0)
    assert float(table.loc["F_X", "smoke"]) == pytest.approx(best["objective_mm"], rel=1e-9)


def test_resume_after_a_kill_gives_the_uninterrupted_history(smoke_cli, tmp_path):
    out = tmp_path / "killed"
    proc = subprocess.Popen(
        [*WM_BO, "optimize", str(SMOKE), "--out", str(out), "--quiet"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    history = out / "history.csv"
    deadline = time.time() + 60
    # Kill it during the infill phase: the standard, 4 LHS points and one infill are done.
    while time.time() < deadline and proc.poll() is None:
        if history.exists() and len(history.read_text().splitlines()) >= 1 + 6:
            break
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    done = len(read_history(history))
    assert 6 <= done < 8, "the run should have been killed before it finished"
    # A killed run has no summary.json yet; its figures are drawn so far from its config.
    figs = wm_bo("figures", out)
    assert figs.returncode == 0, figs.stderr
    assert (out / "figures" / "convergence.png").stat().st_size > 0
    assert not (out / "figures" / "optimum.md").exists()
    run = wm_bo("optimize", SMOKE, "--out", out, "--resume", "--quiet")
    assert run.returncode == 0, run.stderr
    resumed = read_history(history).drop(columns=list(TIMING_COLUMNS))
    reference = read_history(smoke_cli[0] / "history.csv").drop(columns=list(TIMING_COLUMNS))
    pd.testing.assert_frame_equal(resumed, reference)


def test_a_folder_of_another_command_or_a_damaged_config_is_exit_2(smoke_cli, tmp_path, capsys):
    # In process, as the entry point calls main: each refusal comes before any work.
    def wm_bo_main(*args):
        status = main([str(a) for a in args])
        return status, capsys.readouterr().err

    run = tmp_path / "run"
    shutil.copytree(smoke_cli[0], run)
    summary = (run / "summary.json").read_text()
    # simulate into an optimize run's folder would overwrite its summary.json.
    status, err = wm_bo_main("simulate", "--duration", "1", "--out", run)
    assert status == 2
    assert_one_line_error(err, "holds an optimize run")
    assert (run / "summary.json").read_text() == summary
    # ... and optimize into a simulation's folder.
    sim = tmp_path / "sim"
    assert wm_bo_main("simulate", "--duration", "1", "--out", sim)[0] == 0
    status, err = wm_bo_main("optimize", SMOKE, "--out", sim, "--quiet")
    assert status == 2
    assert_one_line_error(err, "summary.json", "a new --out")
    # A damaged config.json: a one-line error, not a JSON traceback.
    for text in ("{", "", "[]"):
        (run / "config.json").write_text(text)
        status, err = wm_bo_main("optimize", SMOKE, "--out", run, "--resume", "--quiet")
        assert status == 2, err
        assert_one_line_error(err, "config.json")


def test_simulate_reruns_its_own_design_and_refuses_another_without_force(tmp_path, capsys):
    def wm_bo_main(*args):
        status = main([str(a) for a in args])
        return status, capsys.readouterr().err

    sim = tmp_path / "sim"
    assert wm_bo_main("simulate", "--duration", "0.5", "--out", sim)[0] == 0
    assert wm_bo_main("simulate", "--duration", "0.5", "--out", sim)[0] == 0  # a rerun
    first = json.loads((sim / "summary.json").read_text())
    for other in (["--set", "K=1.5"], ["--duration", "0.6"]):
        args = ["simulate", "--duration", "0.5", *other, "--out", sim]
        status, err = wm_bo_main(*args)
        assert status == 2
        assert_one_line_error(err, "holds another simulation", "--force")
        assert json.loads((sim / "summary.json").read_text()) == first  # untouched
    assert (
        wm_bo_main("simulate", "--duration", "0.5", "--set", "K=1.5", "--out", sim, "--force")[0]
        == 0
    )
    assert json.loads((sim / "summary.json").read_text())["design"]["K"] == 1.5


TINY_STUDY = 'name = "tiny"\nseeds = 1\nmethods = ["random"]\n[problems.branin]\n'


def _command_into(command, out, tmp):
    """``wm-bo COMMAND ... --out OUT``, each as short as it runs (or fails fast on old code)."""
    study = tmp / "tiny.toml"
    study.write_text(TINY_STUDY)
    none = tmp / "no-configs"  # a command that got past the check stops at its configs
    return {
        "simulate": ["simulate", "--duration", "1"],
        "sweep": ["sweep", "--duration", "1", "--workers", "1"],
        "optimize": ["optimize", SMOKE],
        "study": ["study", study, "--quick", "--jobs", "1"],
        "reproduce": ["reproduce", "--configs", none, "--duration", "1"],
        "variants": ["variants", "--configs", none, "--duration", "1"],
    }[command] + ["--out", out, "--quiet"]


@pytest.fixture(scope="module")
def command_folders(smoke_cli, tmp_path_factory):
    """A folder that each of simulate, sweep, optimize and study wrote."""
    tmp = tmp_path_factory.mktemp("folders")
    folders = {"optimize": smoke_cli[0]}
    for command in ("simulate", "sweep", "study"):
        folders[command] = tmp / command
        run = wm_bo(*_command_into(command, folders[command], tmp))
        assert run.returncode == 0, run.stderr
    return folders


def _files(folder):
    return {p: p.stat().st_mtime_ns for p in folder.rglob("*") if p.name != ".lock"}


@pytest.mark.parametrize(
    ("command", "holder", "what"),
    [
        # The pairs a user found mixed (exit 0), and the rest of each row.
        ("study", "simulate", "a simulation"),
        ("study", "optimize", "an optimize run"),
        ("optimize", "study", "a study"),
        ("optimize", "sweep", "a sweep"),
        ("sweep", "optimize", "an optimize run"),
        ("simulate", "sweep", "a sweep"),
        ("simulate", "study", "a study"),
        ("sweep", "simulate", "a simulation"),
        ("sweep", "study", "a study"),
        ("study", "sweep", "a sweep"),
        ("reproduce", "sweep", "a sweep"),
        ("reproduce", "optimize", "an optimize run"),
        ("variants", "simulate", "a simulation"),
        # These two were refused already.
        ("simulate", "optimize", "an optimize run"),
        ("optimize", "simulate", "a simulation"),
    ],
)
def test_a_folder_another_command_wrote_is_refused_by_every_command(
    command_folders, command, holder, what, tmp_path, capsys
):
    folder = tmp_path / holder
    shutil.copytree(command_folders[holder], folder)
    before = _files(folder)
    # In process (main, as the entry point calls it): a refusal comes before any work, and 15
    # interpreters importing torch would cost the suite half a minute.
    status = main([str(a) for a in _command_into(command, folder, tmp_path)])
    err = capsys.readouterr().err
    assert status == 2, err
    assert_one_line_error(err, f"holds {what}", "a new --out", f"wm-bo {command} wrote")
    assert _files(folder) == before  # nothing written, nothing mixed in


def test_figures_draws_a_study_and_its_test_function_runs(command_folders, tmp_path, capsys):
    study = tmp_path / "study"
    shutil.copytree(command_folders["study"], study)
    drawn = sorted((study / "figures").rglob("*.png"))
    assert drawn  # branin: convergence, final_best, ecdf, final_designs
    originals = {p.relative_to(study): p.read_bytes() for p in drawn}
    shutil.rmtree(study / "figures")
    run_dir = study / "runs" / "branin" / "random" / "seed_0"
    # Was: exit 2, "... is a study's run on the test function 'branin'" (and a study folder
    # had no history.csv, sweep.csv or timeseries.csv).
    assert main(["figures", str(study), str(run_dir)]) == 0
    printed = capsys.readouterr().out.split()
    # The study's figures again, from its tables: the very files wm-bo study drew.
    assert {p.relative_to(study): p.read_bytes() for p in (study / "figures").rglob("*.png")} == (
        originals
    )
    assert str(run_dir / "figures" / "convergence.png") in printed
    assert (run_dir / "figures" / "convergence.png").stat().st_size > 0
    assert not (run_dir / "figures" / "dv_traces.png").exists()  # x1, x2 are no washer DVs


@pytest.mark.parametrize("command", ["simulate", "sweep", "export"])
def test_an_empty_out_is_exit_2_and_writes_nothing(command, tmp_path):
    # Path("") is the current folder: simulate wrote its files there and printed "wrote ".
    args = [command] if command == "export" else [command, "--duration", "1"]
    run = wm_bo(*args, "--out", "", "--quiet", cwd=tmp_path)
    assert run.returncode == 2
    assert_one_line_error(run.stderr, "--out", "empty", "allowed")
    assert list(tmp_path.iterdir()) == [] and run.stdout == ""


@pytest.mark.parametrize(
    ("command", "extra"), [("simulate", []), ("optimize", ["--resume"]), ("study", ["--resume"])]
)
def test_a_commands_own_folder_is_still_rerun_or_resumed(command_folders, command, extra, tmp_path):
    folder = tmp_path / command
    shutil.copytree(command_folders[command], folder)
    run = wm_bo(*_command_into(command, folder, tmp_path), *extra)
    assert run.returncode == 0, run.stderr


def test_a_refused_resume_leaves_the_folder_as_it_was_without_a_lock(
    command_folders, tmp_path, capsys
):
    empty, new = tmp_path / "empty", tmp_path / "new"
    empty.mkdir()
    for out in (empty, new):
        assert main(["optimize", str(SMOKE), "--out", str(out), "--resume"]) == 2
        assert_one_line_error(capsys.readouterr().err, "--resume", "does not exist")
    assert list(empty.iterdir()) == []  # was: .lock
    assert not new.exists()
    # Any refusal: another command's folder, copied without the lock its own run left.
    folder = tmp_path / "simulate"
    shutil.copytree(command_folders["simulate"], folder, ignore=shutil.ignore_patterns(".lock"))
    before = sorted(p.name for p in folder.iterdir())
    assert main(["optimize", str(SMOKE), "--out", str(folder)]) == 2
    assert sorted(p.name for p in folder.iterdir()) == before


def test_mismatched_resume_exits_2(smoke_cli, tmp_path):
    out = smoke_cli[0]
    before = (out / "history.csv").read_text()
    run = wm_bo("optimize", SMOKE, "--out", out, "--resume", "--seed", "9")
    assert run.returncode == 2
    assert_one_line_error(run.stderr, "seed", "allowed")
    other = tmp_path / "other.toml"
    other.write_text(SMOKE.read_text().replace('dvs = ["K", "A", "C"]', 'dvs = ["K", "C"]'))
    run = wm_bo("optimize", other, "--out", out, "--resume")
    assert run.returncode == 2
    assert_one_line_error(run.stderr, "dvs")
    # A nested setting is named by its dotted path, not by its whole table.
    other.write_text(SMOKE.read_text().replace("max_generations = 30", "max_generations = 31"))
    run = wm_bo("optimize", other, "--out", out, "--resume")
    assert run.returncode == 2
    assert_one_line_error(run.stderr, "bo.ga.max_generations: run has 30, config has 31")
    assert (out / "history.csv").read_text() == before


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["simulate", "--set", "Q=1", "--out", "{tmp}/s"], ["Q", "allowed", "W, K"]),
        (["simulate", "--set", "k=0.8", "--out", "{tmp}/s"], ["did you mean 'K'?", "allowed"]),
        (["simulate", "--set", "W=fast", "--out", "{tmp}/s"], ["W", "not a number", "800"]),
        (["simulate", "--set", "W=2000", "--out", "{tmp}/s"], ["W", "out of range", "1700"]),
        (["simulate", "--set", "K", "--out", "{tmp}/s"], ["NAME=VALUE"]),
        (["simulate", "--duration", "0", "--out", "{tmp}/s"], ["--duration", "allowed"]),
        (["simulate", "--duration", "long", "--out", "{tmp}/s"], ["--duration", "not a number"]),
        # Shorter than a step: it crashed at the first peak (review).
        (["simulate", "--duration", "0.001", "--out", "{tmp}/s"], ["--duration", "0.05"]),
        (["export", "--out", "{tmp}"], ["--out", "is a folder"]),
        (["variants", "--out", "{tmp}/v", "--n-init", "0"], ["--n-init", ">= 1"]),
        (["study", "x.toml", "--out", "{tmp}/s", "--seeds", "0-999999999"], ["--seeds", "10000"]),
        (["export", "--set", "FA=99", "--out", "{tmp}/m.xml"], ["FA", "71.5"]),
        (
            ["optimize", "{tmp}/missing.toml", "--out", "{tmp}/o"],
            ["missing.toml", "does not exist"],
        ),
        (["optimize", "{tmp}/bad.toml", "--out", "{tmp}/o"], ["bad.toml", "bo.n_iter", ">= 0"]),
        (["optimize", str(SMOKE), "--out", "{tmp}/o", "--seed", "-1"], ["--seed", "allowed"]),
        (["figures", "{tmp}"], ["no history.csv", "allowed"]),
        (
            ["optimize", str(SMOKE), "--out", "{tmp}/o", "--resume"],
            ["--resume", "history.csv does not exist", "allowed", "no --resume"],
        ),
        (["sweep", "--out", "{tmp}/w", "--workers", "two"], ["--workers", "integer"]),
        (["nonsense"], ["invalid choice"]),
        ([], ["required"]),
    ],
)
def test_bad_input_exits_2_with_one_error_line(args, words, tmp_path, capsys):
    (tmp_path / "bad.toml").write_text(SMOKE.read_text().replace("n_iter = 3", "n_iter = -3"))
    argv = [a.replace("{tmp}", str(tmp_path)) for a in args]
    # A usage error leaves through argparse's SystemExit, a bad value through main's return.
    try:
        status = main(argv)
    except SystemExit as exit_:
        status = exit_.code
    assert status == 2
    err = capsys.readouterr().err
    assert_one_line_error(err, *words)


def test_bad_input_through_the_console_script(tmp_path):
    run = wm_bo("simulate", "--set", "C=-1", "--out", tmp_path)
    assert run.returncode == 2
    assert_one_line_error(run.stderr, "C", "allowed")


def test_simulate_writes_summary_timeseries_and_plot(tmp_path):
    assert (
        main(
            [
                "simulate",
                "--set",
                "K=0.8",
                "--set",
                "C=1.0",
                "--duration",
                "5",
                "--out",
                str(tmp_path),
                "--quiet",
            ]
        )
        == 0
    )
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["status"] == "ok" and summary["reason"] == ""
    assert summary["design"] == make_design({"K": 0.8, "C": 1.0})
    assert {"max_abs_x_mm", "max_abs_y_mm", "max_abs_z_mm"} <= set(summary["metrics"])
    ts = pd.read_csv(tmp_path / "timeseries.csv")
    assert list(ts.columns) == ["time_s", "speed_rpm", "x_mm", "y_mm", "z_mm"]
    assert summary["objective_mm"] == pytest.approx(np.abs(ts["x_mm"]).max(), rel=0.02)
    assert (tmp_path / "response.png").stat().st_size > 0


def test_export_is_the_model_simulate_runs(tmp_path, capsys):
    path = tmp_path / "washer.xml"
    assert main(["export", "--set", "A=9", "--set", "DFR=75", "--out", str(path)]) == 0
    loaded = mujoco.MjModel.from_xml_path(str(path))
    wm = build_model(make_design({"A": 9.0, "DFR": 75.0}), DEFAULT_PARAMETERS, SolverSettings())
    # The model simulate runs, after a comment that says what the file lacks: the spin profile.
    text = path.read_text()
    assert text == mjcf_header(wm.design) + wm.mjcf
    assert text.startswith("<!-- ") and "The spin profile is not in this file" in text
    assert "A = 9 deg" in text.split("-->")[0]
    from_string = mujoco.MjModel.from_xml_string(text)
    np.testing.assert_array_equal(from_string.body_mass, loaded.body_mass)
    with pytest.raises(SystemExit):
        main(["export", "--help"])
    assert "but not its spin profile" in " ".join(capsys.readouterr().out.split())
    assert loaded.opt.timestep == wm.model.opt.timestep
    assert loaded.opt.integrator == wm.model.opt.integrator
    np.testing.assert_allclose(loaded.body_mass, wm.model.body_mass)
    # The loaded model runs the same 1 s of spin-up to the last digit.
    settings = SimulationSettings(duration=1.0)
    control = control_sequence(wm.design, DEFAULT_PARAMETERS, settings)
    ref, _ = run_rollout(wm, control)
    got, _ = run_rollout(type(wm)(**{**wm.__dict__, "model": loaded}), control)
    np.testing.assert_allclose(got, ref, rtol=1e-9, atol=1e-12)


def test_sweep_command(tmp_path):
    run = wm_bo("sweep", "--out", tmp_path, "--duration", "1", "--workers", "2", "--quiet")
    assert run.returncode == 0, run.stderr
    sweep = pd.read_csv(tmp_path / "sweep.csv")
    assert len(sweep) == 45 and set(sweep["dv"]) == set(DV_BY_NAME)
    assert {"dv", "level", "value", "objective_mm", "status", "reason"} <= set(sweep.columns)
    assert sorted(set(sweep["level"])) == [0.0, 0.25, 0.5, 0.75, 1.0]
    assert (tmp_path / "sweep.png").stat().st_size > 0
    assert "direction" in run.stdout


# One more than the bound evaluator.workers has: a count that fills memory (review: 100000
# started thousands of processes), kept small here so that a regression costs little.
TOO_MANY = MAX_WORKERS_PER_CORE * available_cores() + 1


@pytest.mark.parametrize(
    "args",
    [
        ["sweep", "--duration", "1", "--workers", TOO_MANY],
        ["reproduce", "--duration", "1", "--workers", TOO_MANY],
        ["variants", "--duration", "1", "--workers", TOO_MANY],
        ["study", REPO / "configs" / "studies" / "quick.toml", "--jobs", TOO_MANY],
    ],
)
def test_workers_beyond_the_configs_bound_are_exit_2_before_any_work(args, tmp_path):
    out = tmp_path / "out"
    run = wm_bo(*args, "--out", out, "--quiet")
    assert run.returncode == 2
    option = "--jobs" if "--jobs" in args else "--workers"
    assert_one_line_error(run.stderr, option, f"[0, {TOO_MANY - 1}]", "per core")
    assert not out.exists() and run.stdout == ""


def test_help_lists_every_command():
    run = wm_bo("--help")
    assert run.returncode == 0, run.stderr
    listed = re.findall(r"^    ([\w-]+)", run.stdout, flags=re.M)  # one command a line
    commands = ["simulate", "export", "sweep", "optimize", "figures", "reproduce", "variants"]
    commands += ["study", "best-known", "study-time", "study-compare"]
    for command in commands:
        assert command in listed, run.stdout
        sub = wm_bo(command, "--help")
        assert sub.returncode == 0 and sub.stdout.startswith("usage: wm-bo " + command), sub


def _children(pid):
    """PIDs of a process's children (Linux /proc)."""
    found = []
    for task in Path(f"/proc/{pid}/task").glob("*"):
        children = (task / "children").read_text().split() if (task / "children").exists() else []
        found += [int(c) for c in children]
    return found


@pytest.mark.skipif(
    not Path(f"/proc/self/task/{os.getpid()}/children").exists(),
    reason="needs Linux /proc/PID/task/TID/children",
)
@pytest.mark.parametrize("signals", [1, 3])
def test_sigterm_stops_a_parallel_run_and_its_workers(tmp_path, signals):
    # signals = 3: more arrive while the first one's unwinding stops the workers.
    proc = subprocess.Popen(
        [*WM_BO, "sweep", "--out", str(tmp_path), "--duration", "30", "--workers", "2", "--quiet"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    deadline = time.time() + 60
    workers = []
    while time.time() < deadline and proc.poll() is None and len(workers) < 2:
        workers = _children(proc.pid)
        time.sleep(0.1)
    assert len(workers) >= 2, "the sweep's process pool never started"
    for k in range(signals):
        if k:
            time.sleep(0.02)
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM)
    assert proc.wait(timeout=60) == 128 + signal.SIGTERM
    deadline = time.time() + 30
    while time.time() < deadline and any(Path(f"/proc/{w}").exists() for w in workers):
        time.sleep(0.1)
    assert not any(Path(f"/proc/{w}").exists() for w in workers), "workers outlived the run"
