"""Faults survived, with real processes: a killed or hung worker, Ctrl-C, a paused job, an
output folder that cannot be written or that another run holds (damaged files and second
writers: ``test_faults_history.py``).

The tests start ``wm-bo optimize`` as a process, find its pool's worker processes in /proc and
SIGKILL or SIGSTOP one while it computes (its CPU time grows): a real death and a real hang,
with no hook in the code under test. Each run's history is compared with a serial run of the
same config and seed.
"""

import os
import signal
import time

import pandas as pd
import procs
import pytest
from procs import N_ROWS, SMOKE, fault_config

from wm_bo.experiment.store import read_history

pytestmark = procs.linux_only


def test_a_killed_worker_is_retried_and_the_history_is_unchanged(reference, tmp_path):
    out = tmp_path / "run"
    args = ["optimize", fault_config(tmp_path / "c.toml"), "--out", out, "--quiet"]
    victim, status, err, _ = procs.hit_a_worker(out, args, signal.SIGKILL)
    assert status == 0, err
    assert f"worker process {victim} died; retrying it on a fresh worker" in err, err
    assert "Traceback" not in err
    pd.testing.assert_frame_equal(procs.history(out), reference)


def test_a_worker_killed_past_its_retries_is_a_failed_evaluation(reference, tmp_path):
    out = tmp_path / "run"
    args = ["optimize", fault_config(tmp_path / "c.toml", retries=0), "--out", out, "--quiet"]
    victim, status, err, _ = procs.hit_a_worker(out, args, signal.SIGKILL)
    assert status == 0, err
    h = read_history(out / "history.csv")
    assert len(h) == N_ROWS, "the run went on after the lost evaluation"
    failed = h[h["status"] != "ok"]
    assert len(failed) == 1, h[["status", "reason"]]
    lost = failed.index[0]
    assert failed["reason"].iloc[0] == f"worker lost: worker process {victim} died (1 attempt)"
    assert pd.isna(failed["objective_mm"].iloc[0])
    # Everything before the lost evaluation is what the fault-free run has.
    got = procs.history(out).iloc[:lost]
    pd.testing.assert_frame_equal(got, reference.iloc[:lost])


def test_a_hung_simulation_is_stopped_and_recorded_as_timeout(tmp_path):
    out = tmp_path / "run"
    args = ["optimize", fault_config(tmp_path / "c.toml", timeout_s=8.0), "--out", out, "--quiet"]
    # SIGSTOP: a real hang, the process is there and does nothing.
    victim, status, err, survived = procs.hit_a_worker(out, args, signal.SIGSTOP)
    assert status == 0, err
    assert "ran past evaluator.timeout_s = 8 s; its worker was stopped" in err, err
    h = read_history(out / "history.csv")
    assert len(h) == N_ROWS
    timed_out = h[h["reason"].str.startswith("timeout")]
    assert len(timed_out) == 1 and (timed_out["status"] == "failed").all(), h["reason"]
    assert timed_out["reason"].iloc[0] == "timeout: still running after 8 s"
    assert timed_out["sim_time_s"].iloc[0] >= 8.0
    assert (h.drop(index=timed_out.index)["status"] == "ok").all()
    assert not survived, "the hung worker was left behind"


def test_a_paused_job_is_not_a_hang_and_its_history_is_unchanged(reference, tmp_path):
    # Ctrl-Z or a batch scheduler's suspend: the run and its workers stop together, mid-
    # evaluation, for three times the time limit; continued, the evaluation finishes.
    out = tmp_path / "run"
    config = fault_config(tmp_path / "c.toml", timeout_s=3.0)
    proc = procs.start("optimize", config, "--out", out, "--quiet", start_new_session=True)
    try:
        procs.wait_rows(proc, out, 2)
        assert procs.busy_worker([proc.pid]) is not None, "no evaluation in flight"
        os.killpg(proc.pid, signal.SIGSTOP)
        time.sleep(9.0)
        os.killpg(proc.pid, signal.SIGCONT)
        status, _, err = procs.finish(proc)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert status == 0, err
    assert "timeout" not in err, err
    pd.testing.assert_frame_equal(procs.history(out), reference)


@pytest.mark.parametrize("command", ["optimize", "simulate", "sweep", "export"])
def test_an_output_folder_that_cannot_be_written_is_exit_2_before_any_simulation(tmp_path, command):
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    out = blocker / "run"
    args = {
        "optimize": ["optimize", SMOKE, "--out", out],
        "simulate": ["simulate", "--out", out],
        "sweep": ["sweep", "--out", out],
        "export": ["export", "--out", out / "m.xml"],
    }[command]
    status, stdout, err = procs.finish(procs.start(*args))
    assert status == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: --out "), err
    assert "cannot be written (Not a directory)" in lines[0]
    assert stdout == ""


@pytest.mark.skipif(os.geteuid() == 0, reason="root may write a read-only folder")
def test_a_read_only_output_folder_is_exit_2(tmp_path):
    folder = tmp_path / "ro"
    folder.mkdir(mode=0o500)
    status, _, err = procs.finish(procs.start("optimize", SMOKE, "--out", folder / "run"))
    assert status == 2 and "cannot be written (Permission denied)" in err


def test_a_folder_another_run_is_writing_is_refused(tmp_path):
    # Two processes appending to one history would interleave its rows (seen: two reproduce
    # runs started into one folder). The writer holds an OS lock on the folder; a second run
    # there is exit 2, whether it starts afresh or with --resume, and touches nothing.
    from wm_bo.experiment.store import run_lock

    out = tmp_path / "run"
    with run_lock(out):
        for extra in ([], ["--resume"]):
            status, _, err = procs.finish(procs.start("optimize", SMOKE, "--out", out, *extra))
            assert status == 2, err
            lines = err.strip().splitlines()
            assert len(lines) == 1 and "is in use by wm-bo process" in lines[0], err
        assert not (out / "history.csv").exists()
    # Released with its holder: a run now starts there.
    status, _, err = procs.finish(procs.start("optimize", SMOKE, "--out", out))
    assert status == 0, err


def test_a_pool_of_more_workers_than_the_bound_is_refused_before_any_starts():
    # The last guard for every caller (the CLI, a config, the library): 100000 workers started
    # thousands of processes at the first submit and ran the machine out of memory.
    from wm_bo.errors import UserInputError
    from wm_bo.evaluators import MAX_WORKERS_PER_CORE, ProcessEvaluator, available_cores

    most = MAX_WORKERS_PER_CORE * available_cores()
    before = set(procs.children(os.getpid()))
    with pytest.raises(UserInputError, match=rf"workers = {most + 1} is out of range.*per core"):
        ProcessEvaluator(most + 1)
    assert set(procs.children(os.getpid())) == before
    assert ProcessEvaluator(most).workers == most  # the bound itself is allowed


def test_a_fresh_pool_workers_imports_do_not_count_against_the_timeout():
    # Each call imports a module that takes 2 s to import in a worker, under a 1 s limit: the
    # first call on a fresh worker, and the one after a worker's death, on its replacement.
    import slow_import

    from wm_bo.evaluators import make_evaluator

    with make_evaluator("process", 1, retries=1, timeout_s=1.0) as evaluator:
        assert list(evaluator.imap(slow_import.double, [1.0, 2.0])) == [2.0, 4.0]
        first = evaluator.pids()
        os.kill(first[0], signal.SIGKILL)  # idle: its pool may learn of it only at the next call
        time.sleep(0.5)
        assert list(evaluator.imap(slow_import.double, [3.0])) == [6.0]
        assert evaluator.pids() != first


def test_a_sweep_records_a_hung_simulation_as_failed_and_goes_on(tmp_path):
    # A sweep point that outlasts the timeout costs only its own row (it used to stop the
    # sweep with EvaluationLostError): the point after it runs, on a fresh worker.
    from wm_bo.evaluators import make_evaluator
    from wm_bo.experiment.sweep import run_sweep
    from wm_bo.washer.simulate import SimulationSettings

    with make_evaluator("process", 1, retries=0, timeout_s=3.0) as evaluator:
        # An hour of spin-up (900 000 RK4 steps) takes ~9 s on a quiet core, three times the
        # limit.
        slow = run_sweep(
            tmp_path / "slow",
            settings=SimulationSettings(duration=3600.0),
            evaluator=evaluator,
            dvs=["W"],
            levels=[0.0, 1.0],
            progress=False,
        )
    assert list(slow["status"]) == ["failed", "failed"]
    assert (slow["reason"] == "timeout: still running after 3 s").all()
    assert (slow["sim_time_s"] >= 3.0).all()


def test_a_worker_that_hangs_as_it_starts_is_killed_without_waiting_for_it():
    """Its pid and its kill need no word from the worker (one stuck in its imports sends none)."""
    import threading

    from wm_bo.evaluators import _PoolWorker

    worker = _PoolWorker()
    (pid,) = worker.pool._processes  # the process the pool just spawned
    os.kill(pid, signal.SIGSTOP)  # stuck before it could report anything
    killer = threading.Thread(target=worker.kill, daemon=True)
    killer.start()
    killer.join(timeout=30)
    assert not killer.is_alive(), "kill() waited for a worker that never reports"
    deadline = time.time() + 10
    while time.time() < deadline:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            break
        time.sleep(0.05)
    else:
        pytest.fail(f"worker {pid} is still there")


ONE_RUN_STUDY = """name = "one_run"
seeds = [0]
methods = ["wmbo_ei"]

[problems.washer_5dv]
"""


def test_a_study_run_whose_pool_worker_dies_resumes_on_a_fresh_one(tmp_path):
    """A study's runs go through the evaluators' pool: its retry, then the run's own resume."""
    study = tmp_path / "study.toml"
    study.write_text(ONE_RUN_STUDY)

    def args(out):
        return ["study", study, "--out", out, "--quick", "--jobs", "1", "--quiet"]

    def run(out):
        return out / "runs" / "washer_5dv" / "wmbo_ei" / "seed_0"

    clean = tmp_path / "clean"
    status, _, err = procs.finish(procs.start(*args(clean)))
    assert status == 0, err
    out = tmp_path / "killed"
    # Once the run has rows on disk and is in its infills, kill its worker.
    victim, status, err, _ = procs.hit_a_worker(run(out), args(out), signal.SIGKILL, after_rows=5)
    assert status == 0, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    assert lines[0].startswith(
        f"warning: run washer_5dv/wmbo_ei/seed_0: worker process {victim} died; retrying it on "
        "a fresh worker (retry 1 of 1); it resumes from its last row"
    ), err
    pd.testing.assert_frame_equal(procs.history(run(out)), procs.history(run(clean)))
