"""Real processes for the fault tests: start ``wm-bo``, find its workers, hurt them (Linux)."""

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from wm_bo.experiment.store import read_history

REPO = Path(__file__).resolve().parents[1]
SMOKE = REPO / "configs" / "smoke.toml"
N_ROWS = 1 + 4 + 2
"""Rows of a :func:`fault_config` run: the standard design, 4 LHS points, 2 infills."""
SHORT_S = 20.0
"""Simulated time (s) of the torn-file tests' runs: they hit no worker, so need no long ones."""
WM_BO = str(Path(sys.executable).with_name("wm-bo"))
DASK = str(Path(sys.executable).with_name("dask"))

linux_only = pytest.mark.skipif(
    not Path(f"/proc/self/task/{os.getpid()}/children").exists(),
    reason="needs Linux /proc/PID/task/TID/children",
)


def children(pid):
    """PIDs of a process's children."""
    found = []
    for task in Path(f"/proc/{pid}/task").glob("*"):
        try:
            found += [int(c) for c in (task / "children").read_text().split()]
        except OSError:  # the thread ended meanwhile
            pass
    return found


def cmdline(pid):
    try:
        return Path(f"/proc/{pid}/cmdline").read_text().replace("\0", " ")
    except OSError:
        return ""


def workers(pid):
    """The worker processes among a process's children (not multiprocessing's tracker)."""
    return [c for c in children(pid) if "resource_tracker" not in cmdline(c)]


def cpu_ticks(pid):
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return None
    return int(fields[11]) + int(fields[12])  # utime + stime


def busy_worker(parents, timeout_s=60.0):
    """A worker of one of ``parents`` that is computing now (its CPU time grows), or None.

    The look is short (50 ms, 2 ticks of 10 ms at least) against an evaluation of
    :func:`fault_config` (about 0.5 s): the worker found must still be computing when the
    caller hits it, or a SIGSTOP would hang an idle worker that no evaluation needs again.
    """
    deadline = time.time() + timeout_s
    while time.time() < deadline:
        pids = [p for parent in parents for p in workers(parent)]
        before = {p: cpu_ticks(p) for p in pids}
        time.sleep(0.05)
        for p in pids:
            after = cpu_ticks(p)
            if before[p] is not None and after is not None and after - before[p] >= 2:
                return p
    return None


def alive(pid):
    """Whether a process exists and is not a zombie."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def wait_gone(pids, timeout_s=30.0):
    deadline = time.time() + timeout_s
    while time.time() < deadline and any(alive(p) for p in pids):
        time.sleep(0.1)
    return [p for p in pids if alive(p)]


def rows(out):
    """Rows of ``out/history.csv`` written so far (complete lines)."""
    path = Path(out) / "history.csv"
    if not path.exists():
        return 0
    return max(0, path.read_text().count("\n") - 1)


def wait_rows(proc, out, n, timeout_s=120.0):
    deadline = time.time() + timeout_s
    while time.time() < deadline and proc.poll() is None and rows(out) < n:
        time.sleep(0.05)
    assert rows(out) >= n, f"the run wrote {rows(out)} rows, expected >= {n}"


def start(*args, **kw):
    """``wm-bo ARGS`` in the background, its output captured as text."""
    return subprocess.Popen(
        [WM_BO, *map(str, args)],
        **{"stdout": subprocess.PIPE, "stderr": subprocess.PIPE, "text": True, **kw},
    )


def hit_a_worker(out, args, sig, parents=None, after_rows=2):
    """Run ``wm-bo ARGS`` writing to ``out``; once it has written ``after_rows`` rows, send
    ``sig`` to a worker that is computing (one of the children of ``parents``, default the
    run's own). Returns ``(victim, status, stderr, whether the victim outlived the run)``."""
    proc = start(*args)
    victim = None
    try:
        wait_rows(proc, out, after_rows)
        victim = busy_worker(parents or [proc.pid])
        assert victim is not None, "no worker was computing"
        os.kill(victim, sig)
        status, _, err = finish(proc)
        survived = alive(victim)
    finally:
        if proc.poll() is None:
            proc.kill()
        if victim is not None and alive(victim):  # a stopped worker the run left behind
            os.kill(victim, signal.SIGKILL)
    return victim, status, err, survived


def finish(proc, timeout_s=300):
    out, err = proc.communicate(timeout=timeout_s)
    return proc.returncode, out, err


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def stop(proc, sig=signal.SIGTERM, timeout_s=30):
    """Stop a helper process (and wait for it); SIGKILL if it does not go."""
    if proc.poll() is None:
        proc.send_signal(sig)
        try:
            proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def history(out, drop=("sim_time_s", "fit_time_s", "acq_time_s")):
    return read_history(Path(out) / "history.csv").drop(columns=list(drop))


def fault_config(path, kind="process", duration=200.0, **evaluator):
    """The smoke study with 200 s runs (0.3-0.6 s each at RK4 4 ms) and 2 infills, on ``kind``.

    An evaluation lasts several times :func:`busy_worker`'s look even on a fast machine, so a
    worker found computing is still computing when it is hit. The tests of torn files, which
    hit no worker, pass a shorter ``duration`` (s).
    """
    table = {"kind": kind, "workers": 2, **evaluator}
    text = (
        SMOKE.read_text()
        .replace("n_iter = 3", "n_iter = 2")
        .replace("duration = 20.0", f"duration = {duration!r}")
        .replace('[evaluator]\nkind = "serial"', "[evaluator]\n" + _toml(table))
    )
    path.write_text(text)
    return path


def _toml(table):
    return "".join(f"{k} = {v!r}\n".replace("'", '"') for k, v in table.items())
