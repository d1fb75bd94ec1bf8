"""Signals to a whole run, with real processes: Ctrl-C and SIGTERM stop it cleanly and it
resumes; SIGKILL takes its workers along (a worker must not outlive its run).

Each run's history is compared with a serial run of the same config and seed.
"""

import os
import signal
import subprocess

import pandas as pd
import procs
import pytest
from procs import N_ROWS, fault_config

pytestmark = procs.linux_only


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
