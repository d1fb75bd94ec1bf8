"""Faults survived, with real processes: a killed or hung worker, Ctrl-C, power lost mid-write,
an output folder that cannot be written.

The tests start ``wm-bo optimize`` as a process, find its pool's worker processes in /proc and
SIGKILL or SIGSTOP one while it computes (its CPU time grows): a real death and a real hang,
with no hook in the code under test. Each run's history is compared with a serial run of the
same config and seed.
"""

import math
import os
import signal
import subprocess
import time

import pandas as pd
import procs
import pytest
from procs import N_ROWS, SHORT_S, SMOKE, fault_config

from wm_bo.experiment.store import RunStore, read_history, read_json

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


def _partial_copy(reference_out, out, n_rows):
    """A run folder as the reference run left it after ``n_rows`` rows."""
    out.mkdir()
    (out / "config.json").write_text((reference_out / "config.json").read_text())
    lines = (reference_out / "history.csv").read_text().splitlines(keepends=True)
    (out / "history.csv").write_text("".join(lines[: 1 + n_rows]))
    return out / "history.csv"


@pytest.mark.parametrize("kind", ["process", "dask"])
def test_ctrl_c_stops_cleanly_and_the_run_resumes(reference, tmp_path, kind):
    # SIGTERM takes the same path (tests/test_cli.py stops a sweep with it).
    if kind == "dask":
        pytest.importorskip("distributed")
    sig = signal.SIGINT
    out = tmp_path / "run"
    config = fault_config(tmp_path / "c.toml", kind)
    # A session of its own, so that the signal reaches the whole process group, as Ctrl-C in
    # a terminal does: the workers get it too.
    proc = procs.start("optimize", config, "--out", out, "--quiet", start_new_session=True)
    procs.wait_rows(proc, out, 2)
    assert procs.busy_worker([proc.pid]) is not None, "no worker was computing"
    workers = procs.workers(proc.pid)
    os.killpg(proc.pid, sig)
    status, _, err = procs.finish(proc, timeout_s=60)
    assert status == 128 + sig, err
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err
    assert procs.wait_gone(workers) == [], "workers outlived the run"
    done = procs.rows(out)
    assert 2 <= done < N_ROWS
    text = (out / "history.csv").read_text()
    assert text.endswith("\n"), "a row was left half-written"
    status, _, err = procs.finish(procs.start("optimize", config, "--out", out, "--resume"))
    assert status == 0, err
    pd.testing.assert_frame_equal(procs.history(out), reference)


def _resumes_with_one_warning(config, out, expected, warning):
    """``--resume`` in ``out`` succeeds with one ``warning:`` line, and history ``expected``."""
    status, _, err = procs.finish(procs.start("optimize", config, "--out", out, "--resume"))
    assert status == 0, err
    warnings = [line for line in err.splitlines() if line.startswith("warning: ")]
    assert len(warnings) == 1 and warning in warnings[0], err
    pd.testing.assert_frame_equal(procs.history(out), expected)


@pytest.mark.parametrize("tear", ["cut", "nul"])
def test_a_torn_last_row_is_dropped_with_a_warning_and_redone(short_run, short, tmp_path, tear):
    out = tmp_path / "run"
    config = fault_config(tmp_path / "c.toml", "serial", SHORT_S)
    path = _partial_copy(short_run, out, 5)
    text = path.read_text()
    last = text.rstrip("\n").rfind("\n") + 1
    cut = last + (len(text) - last) // 2
    # Power lost mid-write: the row is cut short, or (ext4 after a crash) its tail reads as
    # NUL bytes; either way the file's last line is not a row.
    torn = text[:cut] if tear == "cut" else text[:cut] + "\0" * (len(text) - cut)
    path.write_text(torn)
    _resumes_with_one_warning(config, out, short, "the last row (5) is torn")


@pytest.mark.parametrize("tear", ["empty", "cut", "nul"])
def test_a_torn_header_is_written_again_with_a_warning(short_run, short, tmp_path, tear):
    """Power lost as the run wrote its first line: no row was written, so nothing is lost."""
    out = tmp_path / "run"
    config = fault_config(tmp_path / "c.toml", "serial", SHORT_S)
    path = _partial_copy(short_run, out, 0)
    header = path.read_bytes()
    cut = header[: len(header) // 2]
    torn = {"empty": b"", "cut": cut, "nul": cut + b"\0" * (len(header) - len(cut))}[tear]
    path.write_bytes(torn)
    _resumes_with_one_warning(config, out, short, "the header is torn")


def test_a_run_stopped_between_its_config_and_its_history_resumes(short_run, short, tmp_path):
    """Killed after config.json was written and before history.csv: nothing to lose."""
    out = tmp_path / "run"
    config = fault_config(tmp_path / "c.toml", "serial", SHORT_S)
    _partial_copy(short_run, out, 0).unlink()
    _resumes_with_one_warning(config, out, short, "is missing")


def test_another_runs_header_is_refused(short_run, tmp_path):
    out = tmp_path / "run"
    config = fault_config(tmp_path / "c.toml", "serial", SHORT_S)
    path = _partial_copy(short_run, out, 0)
    path.write_text("iteration,phase,X1\n")
    status, _, err = procs.finish(procs.start("optimize", config, "--out", out, "--resume"))
    assert status == 2 and "has columns" in err, err


def test_a_torn_row_before_the_last_is_refused(short_run, tmp_path):
    out = tmp_path / "run"
    config = fault_config(tmp_path / "c.toml", "serial", SHORT_S)
    path = _partial_copy(short_run, out, 3)
    lines = path.read_text().splitlines(keepends=True)
    lines[1] = lines[1][:20] + "\n"
    path.write_text("".join(lines))
    status, _, err = procs.finish(procs.start("optimize", config, "--out", out, "--resume"))
    assert status == 2
    assert err.strip().splitlines() == [err.strip()] and "row 1 is not a row wm-bo wrote" in err


def _rewritten(run, out, n_rows, edit):
    """A run folder with ``run``'s first ``n_rows`` rows, passed through ``edit(records)`` and
    written as a run writes rows (each with its CRC): damage the CRC cannot see."""
    out.mkdir()
    (out / "config.json").write_text((run / "config.json").read_text())
    records = read_history(run / "history.csv").iloc[:n_rows].to_dict("records")
    store = RunStore(out, list(records[0]))
    store.start({})
    (out / "config.json").write_text((run / "config.json").read_text())
    for record in edit(records):
        store.append(record)
    return out


def _one_error_line(config, out):
    status, _, err = procs.finish(procs.start("optimize", config, "--out", out, "--resume"))
    lines = err.strip().splitlines()
    assert status == 2 and len(lines) == 1 and lines[0].startswith("error: "), err
    return lines[0]


def _replace(k, **cells):
    return lambda records: [{**r, **cells} if i == k else r for i, r in enumerate(records)]


@pytest.mark.parametrize("value", [math.nan, math.inf], ids=["nan", "inf"])
def test_an_ok_row_without_a_finite_objective_before_the_last_is_refused(
    short_run, tmp_path, value
):
    config = fault_config(tmp_path / "c.toml", "serial", SHORT_S)
    out = _rewritten(short_run, tmp_path / "run", 5, _replace(2, objective_mm=value))
    assert "row 3 is not a row wm-bo wrote (status ok" in _one_error_line(config, out)


def test_a_repeated_row_is_refused(short_run, tmp_path):
    config = fault_config(tmp_path / "c.toml", "serial", SHORT_S)
    twice = lambda records: [*records[:4], records[3], *records[4:]]  # noqa: E731
    out = _rewritten(short_run, tmp_path / "run", 5, twice)
    assert "row 5 is not a row wm-bo wrote (iteration 3 after 3)" in _one_error_line(config, out)


def test_a_row_outside_the_unit_box_is_refused(short_run, tmp_path):
    config = fault_config(tmp_path / "c.toml", "serial", SHORT_S)
    u = next(c for c in read_history(short_run / "history.csv").columns if c.startswith("u_"))
    out = _rewritten(short_run, tmp_path / "run", 5, _replace(2, **{u: 1.5}))
    assert f"{u} = 1.5 outside the unit box" in _one_error_line(config, out)


def test_a_changed_cell_fails_its_crc_and_is_refused(short_run, tmp_path):
    config = fault_config(tmp_path / "c.toml", "serial", SHORT_S)
    path = _partial_copy(short_run, tmp_path / "run", 5)
    lines = path.read_text().splitlines(keepends=True)
    cells = lines[3].split(",")
    cells[4] = repr(float(cells[4]) * 1.001)  # a DV's value, nowhere else checked
    lines[3] = ",".join(cells)
    path.write_text("".join(lines))
    assert "row 3 is not a row wm-bo wrote (its crc32 does not match" in _one_error_line(
        config, path.parent
    )


@pytest.mark.parametrize("reason", ["timeout: still running after 4 s", "worker lost: died"])
def test_an_evaluation_lost_to_a_fault_is_redone_on_resume(short_run, short, tmp_path, reason):
    # Not the design's doing: the row and the rows after it (proposed knowing it) are redone.
    config = fault_config(tmp_path / "c.toml", "serial", SHORT_S)
    lost = _replace(3, status="failed", reason=reason, objective_mm=math.nan)
    out = _rewritten(short_run, tmp_path / "run", 6, lost)
    _resumes_with_one_warning(config, out, short, "row 4 was lost to a fault")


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


def test_the_workers_of_a_run_killed_by_sigkill_end_with_it(tmp_path):
    # SIGKILL (or the kernel's out-of-memory kill) gives the run no chance to stop its pool:
    # the workers, idle or computing, must notice that their parent is gone and end.
    out = tmp_path / "run"
    # Output to /dev/null, not to pipes: workers left behind would hold a pipe open, and
    # reading it to its end would wait for them.
    args = ["optimize", fault_config(tmp_path / "c.toml"), "--out", out, "--quiet"]
    proc = procs.start(*args, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        procs.wait_rows(proc, out, 2)
        pool = procs.workers(proc.pid)
        assert len(pool) == 2, pool
    finally:
        proc.kill()
        proc.wait()
    # A worker looks once a second (PARENT_POLL_S); one computing ends at the next look too.
    left = procs.wait_gone(pool, timeout_s=15.0)
    for pid in left:  # not to leave them behind when the test fails
        os.kill(pid, signal.SIGKILL)
    assert left == [], "workers outlived the killed run"


def test_a_history_without_its_first_row_is_refused(short_run, tmp_path):
    config = fault_config(tmp_path / "c.toml", "serial", SHORT_S)
    out = _rewritten(short_run, tmp_path / "run", 5, lambda records: records[1:])
    assert "row 1 is not a row wm-bo wrote (iteration 1 first)" in _one_error_line(config, out)


def _refused_in_use(args):
    status, _, err = procs.finish(procs.start(*args))
    lines = err.strip().splitlines()
    assert status == 2 and len(lines) == 1 and "is in use by wm-bo process" in lines[0], err


def test_a_second_simulate_into_a_folder_being_written_is_refused(tmp_path):
    # Seen: the second exited 0 with "wrote ...", then the first overwrote its files.
    out = tmp_path / "sim"
    first = procs.start("simulate", "--set", "K=0.7", "--duration", "1500", "--out", out)
    try:
        deadline = time.time() + 60
        while not (out / ".lock").exists() and time.time() < deadline:
            time.sleep(0.05)
        _refused_in_use(["simulate", "--set", "K=1.7", "--duration", "1", "--out", out])
        status, _, err = procs.finish(first)
    finally:
        if first.poll() is None:
            first.kill()
    assert status == 0, err
    assert read_json(out / "summary.json")["design"]["K"] == 0.7


def test_a_second_study_into_a_folder_being_written_is_refused(tmp_path):
    from wm_bo.experiment.store import run_lock

    study = tmp_path / "s.toml"
    study.write_text('name = "s"\nseeds = 1\n[problems.branin]\nmethods = ["random"]\n')
    out = tmp_path / "study"
    with run_lock(out):  # a study in progress holds its folder for as long as it runs
        _refused_in_use(["study", study, "--out", out, "--quick"])
        assert not (out / "study.json").exists()


def test_a_refused_resume_leaves_no_folder_behind(tmp_path):
    out = tmp_path / "new"
    status, _, err = procs.finish(procs.start("optimize", SMOKE, "--out", out, "--resume"))
    assert status == 2, err
    assert not out.exists()


@pytest.mark.parametrize("command", ["simulate", "optimize"])
def test_an_out_that_is_a_dangling_link_is_one_error_line(tmp_path, command):
    link = tmp_path / "dangling"
    link.symlink_to(tmp_path / "gone")
    args = ["simulate", "--duration", "1"] if command == "simulate" else ["optimize", SMOKE]
    status, _, err = procs.finish(procs.start(*args, "--out", link))
    lines = err.strip().splitlines()
    assert status == 2 and len(lines) == 1, err
    assert lines[0].startswith("error: --out") and "symbolic link" in lines[0], err
    assert link.is_symlink() and not (tmp_path / "gone").exists()


@pytest.mark.parametrize("tear", ["cut", "nul"])
def test_figures_of_a_run_killed_mid_write_draw_its_whole_rows(short_run, tmp_path, tear):
    # The state after a power cut, before --resume: the figures of what is whole, and a
    # warning naming what was left out; the files as they were.
    out = tmp_path / "run"
    path = _partial_copy(short_run, out, 5)
    text = path.read_text()
    cut = len(text) - len(text.rstrip("\n").rsplit("\n", 1)[1]) // 2 - 1
    torn = text[:cut] + ("\0" * (len(text) - cut) if tear == "nul" else "")
    path.write_text(torn)
    status, printed, err = procs.finish(procs.start("figures", out))
    assert status == 0, err
    assert "warning:" in err and "the last row (5) is torn" in err and "left out" in err, err
    assert (out / "figures" / "convergence.png").stat().st_size > 0
    assert path.read_text() == torn


def test_figures_of_a_run_with_a_torn_config_is_one_error_line(short_run, tmp_path):
    out = tmp_path / "run"
    _partial_copy(short_run, out, 3)
    (out / "config.json").write_text((out / "config.json").read_text()[:40])
    status, _, err = procs.finish(procs.start("figures", out))
    lines = err.strip().splitlines()
    assert status == 2 and len(lines) == 1 and "config.json cannot be read as JSON" in err, err
