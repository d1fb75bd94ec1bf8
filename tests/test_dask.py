"""Dask for real: a LocalCluster, and a scheduler plus two workers started as separate
processes (``dask scheduler``, ``dask worker``) on the loopback interface, reached through
``--scheduler``. Same config and seed, same history as serial and the process pool; a worker
killed mid-evaluation is retried; a scheduler that goes away is a clear error, and
``--resume`` afterwards loses nothing.
"""

import os
import signal
import subprocess
import time
import warnings

import pandas as pd
import procs
import pytest
from procs import N_ROWS, fault_config

from wm_bo.errors import FaultWarning, RunStoppedError
from wm_bo.evaluators import WORKER_ENVIRON, WORKER_INTERVALS, WORKER_PROFILE, DaskEvaluator
from wm_bo.experiment.config import load_config
from wm_bo.experiment.runner import run_optimization
from wm_bo.experiment.store import read_history
from wm_bo.washer.simulate import stage_timers

distributed = pytest.importorskip("distributed")
pytestmark = procs.linux_only

DASK_CONFIG = procs.REPO / "configs" / "dask"

# The scheduler settings docs/cluster.md gives: evaluator.retries is the only retry count,
# and a worker holds no queued task that its death would take along.
SCHEDULER_ENV = {
    "DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES": "0",
    "DASK_DISTRIBUTED__SCHEDULER__WORKER_SATURATION": "1.0",
}


class Cluster:
    """``dask scheduler`` and ``n`` ``dask worker`` processes on 127.0.0.1."""

    def __init__(self, n_workers=2, nanny=True):
        self.port = procs.free_port()
        self.address = f"tcp://127.0.0.1:{self.port}"
        env = {**os.environ, **SCHEDULER_ENV}
        quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL, "env": env}
        self.scheduler = subprocess.Popen(
            [procs.DASK, "scheduler", "--host", "127.0.0.1", "--port", str(self.port)]
            + ["--no-dashboard", "--no-show"],
            **quiet,
        )
        # As docs/cluster.md starts workers: with the project's Dask config (their environment).
        quiet_worker = {**quiet, "env": {**env, "DASK_CONFIG": str(DASK_CONFIG)}}
        self._quiet_worker = quiet_worker
        self.workers = [self.start_worker(nanny) for _ in range(n_workers)]
        with distributed.Client(self.address, timeout=60) as client:
            client.wait_for_workers(n_workers, timeout=120)

    def start_worker(self, nanny=True):
        """One more ``dask worker`` process (not waited for)."""
        return subprocess.Popen(
            [procs.DASK, "worker", self.address, "--nthreads", "1", "--nworkers", "1"]
            + ["--host", "127.0.0.1", "--no-dashboard"]
            + ([] if nanny else ["--no-nanny"]),
            **self._quiet_worker,
        )

    @property
    def nanny_pids(self):
        return [w.pid for w in self.workers]

    def close(self):
        for proc in [*self.workers, self.scheduler]:
            procs.stop(proc)


@pytest.fixture(scope="module")
def cluster():
    c = Cluster()
    yield c
    c.close()


@pytest.mark.parametrize("kind", ["process", "dask"])
def test_same_history_on_every_evaluator(reference, tmp_path, kind):
    """Serial (the reference), the process pool and a Dask LocalCluster of 2 workers."""
    config = load_config(fault_config(tmp_path / "c.toml", kind))
    run_optimization(config, tmp_path / "run", progress=False)
    pd.testing.assert_frame_equal(procs.history(tmp_path / "run"), reference)


def test_a_separate_scheduler_and_workers_through_scheduler_option(cluster, reference, tmp_path):
    out = tmp_path / "run"
    config = fault_config(tmp_path / "c.toml")  # kind = process: --scheduler overrides it
    run = subprocess.run(
        [procs.WM_BO, "optimize", config, "--out", out, "--scheduler", cluster.address],
        capture_output=True,
        text=True,
    )
    assert run.returncode == 0, run.stderr
    pd.testing.assert_frame_equal(procs.history(out), reference)
    summary = (out / "summary.json").read_text()
    assert f'"address": "{cluster.address}"' in summary and '"kind": "dask"' in summary


def test_a_killed_dask_worker_is_retried_and_the_history_is_unchanged(cluster, reference, tmp_path):
    # A worker seen computing can finish its evaluation before the signal lands (a colliding
    # design stops within milliseconds), and a worker killed between tasks leaves nothing to
    # retry: up to three tries, each run's history the reference's, one of them retried.
    retried = []
    for attempt in range(3):
        out = tmp_path / f"run{attempt}"
        args = ["optimize", fault_config(tmp_path / "c.toml"), "--out", out, "--quiet"]
        args += ["--scheduler", cluster.address]
        # The worker processes are the children of the `dask worker` processes (their nannies).
        victim, status, err, _ = procs.hit_a_worker(
            out, args, signal.SIGKILL, parents=cluster.nanny_pids
        )
        assert status == 0, err
        pd.testing.assert_frame_equal(procs.history(out), reference)
        with distributed.Client(cluster.address, timeout=30) as client:
            client.wait_for_workers(2, timeout=60)  # the nanny replaced it
        retried.append("its Dask worker died; retrying it on a fresh worker (retry 1 of 1)" in err)
        if retried[-1]:
            break
    assert any(retried), err


def test_a_hung_dask_worker_is_stopped_and_recorded_as_timeout(cluster, tmp_path):
    out = tmp_path / "run"
    config = fault_config(tmp_path / "c.toml", timeout_s=8.0)
    args = ["optimize", config, "--out", out, "--quiet", "--scheduler", cluster.address]
    victim, status, err, survived = procs.hit_a_worker(
        out, args, signal.SIGSTOP, parents=cluster.nanny_pids
    )
    assert status == 0, err
    h = read_history(out / "history.csv")
    assert len(h) == N_ROWS
    assert h["reason"].str.startswith("timeout").sum() == 1, h["reason"]
    assert not survived, "the hung worker was left behind"
    with distributed.Client(cluster.address, timeout=30) as client:
        client.wait_for_workers(2, timeout=60)  # its nanny replaced it


def test_a_lost_scheduler_is_a_clear_error_and_resume_loses_nothing(reference, tmp_path):
    lost = Cluster(n_workers=1)
    out = tmp_path / "run"
    config = fault_config(tmp_path / "c.toml")
    try:
        proc = procs.start("optimize", config, "--out", out, "--quiet", "--scheduler", lost.address)
        procs.wait_rows(proc, out, 2)
        lost.scheduler.kill()
        t0 = time.monotonic()
        status, _, err = procs.finish(proc, timeout_s=120)
        stopped_after_s = time.monotonic() - t0
    finally:
        lost.close()
    assert status == 1, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: lost the Dask scheduler at"), err
    assert "--resume" in lines[0]
    assert stopped_after_s < 60
    done = read_history(out / "history.csv")
    assert 2 <= len(done) < N_ROWS
    pd.testing.assert_frame_equal(procs.history(out), reference.iloc[: len(done)])
    # Resumed on the config's own evaluator (the local process pool).
    run = subprocess.run(
        [procs.WM_BO, "optimize", config, "--out", out, "--resume", "--quiet"],
        capture_output=True,
        text=True,
    )
    assert run.returncode == 0, run.stderr
    pd.testing.assert_frame_equal(procs.history(out), reference)


# --- a second task waits on each worker: it is neither charged for a death nor timed ---


def _lost(item, reason, elapsed_s):
    return f"lost: {reason}"


def test_a_task_waiting_behind_a_killed_one_is_not_charged_an_attempt():
    """One worker holds both tasks (capacity 2); the first kills the worker. With retries = 0
    the first is lost, and the second, which waited behind it, runs on the fresh worker."""

    def task(item):  # local, so that Dask pickles it by value
        if item == "die":
            time.sleep(0.5)  # past its start event
            os.kill(os.getpid(), signal.SIGKILL)
        return item

    with DaskEvaluator(workers=1, retries=0) as ev, warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        assert ev.capacity() == 2
        out = list(ev.imap(task, ["die", "waits"], failed=_lost))
    assert out[0] == "lost: worker lost: its Dask worker died (1 attempt)"
    assert out[1] == "waits"
    assert not [w for w in seen if issubclass(w.category, FaultWarning)]


def test_the_timeout_counts_from_a_tasks_start_not_from_its_wait():
    """The second 2 s task ends 4 s after its submission, past the 3 s limit, and is not
    timed out; the last waits behind the hung one, whose worker is restarted, and then runs."""

    def task(seconds):
        time.sleep(seconds)
        return seconds

    with DaskEvaluator(workers=1, timeout_s=3.0) as ev, warnings.catch_warnings():
        warnings.simplefilter("ignore", FaultWarning)
        out = list(ev.imap(task, [2.0, 2.0, 60.0, 0.1], failed=_lost))
    assert out[:2] == [2.0, 2.0]
    assert out[2] == "lost: timeout: still running after 3 s"
    assert out[3] == 0.1


def test_a_hung_task_ends_its_worker_without_a_nanny_and_no_worker_left_stops_the_run(
    monkeypatch,
):
    """A worker started with --no-nanny cannot be restarted: the timed-out task's worker is
    ended (its thread would hold the task for ever) and the run goes on on the others; a
    frozen one (SIGSTOP), which cannot end itself, is dropped from the scheduler instead;
    once no worker is left, the run stops with a clear error instead of waiting for ever."""

    def task(item):
        if item == "freeze":
            time.sleep(0.5)  # past its start event
            os.kill(os.getpid(), signal.SIGSTOP)
        time.sleep(item if isinstance(item, float) else 60.0)
        return item

    def warned(seen, text):
        return any(text in str(w.message) for w in seen if issubclass(w.category, FaultWarning))

    bare = Cluster(n_workers=3, nanny=False)
    try:
        with DaskEvaluator(bare.address, timeout_s=3.0) as ev:
            with warnings.catch_warnings(record=True) as seen:
                warnings.simplefilter("always")
                out = list(ev.imap(task, [60.0, 0.1, 0.2], failed=_lost))
            assert out == ["lost: timeout: still running after 3 s", 0.1, 0.2]
            assert warned(seen, "so it was ended to stop the evaluation")
            deadline = time.monotonic() + 30
            while all(w.poll() is None for w in bare.workers) and time.monotonic() < deadline:
                time.sleep(0.2)
            assert sum(w.poll() is not None for w in bare.workers) == 1, "no worker was ended"

            start = time.monotonic()
            with warnings.catch_warnings(record=True) as seen:
                warnings.simplefilter("always")
                out = list(ev.imap(task, ["freeze", 0.3], failed=_lost))
            assert out == ["lost: timeout: still running after 3 s", 0.3]
            assert warned(seen, "the scheduler was told to drop it"), [str(w.message) for w in seen]
            assert time.monotonic() - start < 30
            with distributed.Client(bare.address, timeout=30) as client:
                assert len(client.nthreads()) == 1  # the frozen one is out of the cluster

            monkeypatch.setattr("wm_bo.evaluators.NO_WORKERS_S", 2.0)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", FaultWarning)
                start = time.monotonic()
                with pytest.raises(RunStoppedError, match="has had no worker for 2 s"):
                    list(ev.imap(task, [60.0, 0.1], failed=_lost))
            assert time.monotonic() - start < 30

            # The clock counts while evaluations wait, from the batch's start: an idle spell
            # with no worker (a long GP fit) does not count, so a worker that joins within the
            # limit after the batch starts is in time.
            monkeypatch.setattr("wm_bo.evaluators.NO_WORKERS_S", 12.0)
            time.sleep(13.0)
            bare.workers.append(bare.start_worker(nanny=False))
            assert list(ev.imap(task, [0.1], failed=_lost)) == [0.1]
    finally:
        for w in bare.workers:
            if w.poll() is None:
                w.kill()  # the frozen worker ignores SIGTERM until it is continued
        bare.close()


# --- a study's runs on the cluster (wm-bo study --scheduler) ---

DASK_STUDY = """name = "on_dask"
seeds = 2
methods = ["wmbo_ei", "random"]

[problems.washer_5dv]
"""
RUN_COLUMNS = ["problem", "method", "seed", "n_evaluations", "complete", "final_best", "n_failed"]


def _study(tmp_path, out, *extra, text=DASK_STUDY):
    study = tmp_path / "study.toml"
    study.write_text(text)
    return [procs.WM_BO, "study", study, "--out", out, "--quick", "--quiet", *extra]


def _runs(out):
    runs = pd.read_csv(out / "runs.csv")
    return runs[RUN_COLUMNS].sort_values(["method", "seed"]).reset_index(drop=True)


@pytest.fixture(scope="module")
def pool_study(tmp_path_factory):
    """The study on the local process pool: the reference."""
    tmp = tmp_path_factory.mktemp("pool_study")
    run = subprocess.run(_study(tmp, tmp / "out", "--jobs", "2"), capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    return _runs(tmp / "out")


def test_a_study_on_a_dask_cluster_gives_the_runs_of_the_pool(cluster, pool_study, tmp_path):
    out = tmp_path / "out"
    run = subprocess.run(
        _study(tmp_path, out, "--scheduler", cluster.address), capture_output=True, text=True
    )
    assert run.returncode == 0, run.stderr
    runs = _runs(out)
    assert len(runs) == 4 and runs["complete"].all()
    pd.testing.assert_frame_equal(runs, pool_study)
    assert f"--scheduler {cluster.address}" in (out / "REPORT.md").read_text()


def test_a_study_run_whose_dask_worker_dies_resumes_on_another(cluster, pool_study, tmp_path):
    out = tmp_path / "out"
    # One run (seed 0's EI), so that the one busy worker is the one computing it.
    one = DASK_STUDY.replace("seeds = 2", "seeds = [0]").replace(', "random"', "")
    proc = subprocess.Popen(
        _study(tmp_path, out, "--scheduler", cluster.address, text=one),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    history = out / "runs" / "washer_5dv" / "wmbo_ei" / "seed_0" / "history.csv"
    victim = None
    try:
        # Once the run has rows on disk and is still going (its infills), kill its worker.
        procs.wait_rows(proc, history.parent, 5)
        assert not (history.parent / "summary.json").exists(), "the run ended before the kill"
        victim = procs.busy_worker(cluster.nanny_pids)
        assert victim is not None, "no worker was computing"
        os.kill(victim, signal.SIGKILL)
        status, _, err = procs.finish(proc)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert status == 0, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    assert lines[0].startswith("warning: run washer_5dv/wmbo_ei/seed_0: its Dask worker died")
    assert "it resumes from its last row" in lines[0]
    expected = pool_study[(pool_study["method"] == "wmbo_ei") & (pool_study["seed"] == 0)]
    pd.testing.assert_frame_equal(_runs(out), expected.reset_index(drop=True))
    with distributed.Client(cluster.address, timeout=30) as client:
        client.wait_for_workers(2, timeout=60)  # the nanny replaced it


def test_no_scheduler_at_the_address_is_exit_2_for_a_run_and_a_study(tmp_path):
    """Each command waits ``CONNECT_TIMEOUT_S`` for the scheduler; side by side they wait once."""
    config = fault_config(tmp_path / "c.toml")
    commands = {
        "optimize": [procs.WM_BO, "optimize", config, "--out", tmp_path / "o"],
        "study": _study(tmp_path, tmp_path / "out"),
    }
    started = {}
    for name, command in commands.items():
        address = f"tcp://127.0.0.1:{procs.free_port()}"
        started[name] = (
            address,
            subprocess.Popen(
                [*command, "--scheduler", address],
                stdout=subprocess.PIPE,
                stderr=subprocess.PIPE,
                text=True,
            ),
        )
    for name, (address, proc) in started.items():
        _, err = proc.communicate(timeout=120)
        assert proc.returncode == 2, (name, err)
        lines = err.strip().splitlines()
        assert len(lines) == 1, (name, err)
        assert lines[0].startswith(f"error: no Dask scheduler answers at {address}"), (name, err)


def _worker_settings(client):
    def read():
        import dask

        environ = {k: os.environ.get(k) for k in WORKER_ENVIRON}
        intervals = {k: dask.config.get(k) for k in WORKER_INTERVALS}
        return environ, dask.config.get("distributed.worker.profile.enabled"), intervals

    return list(client.run(read).values())


def test_workers_get_the_malloc_thresholds_of_a_pool_worker_and_no_profiler(cluster):
    """Dask's default MALLOC_TRIM_THRESHOLD_ costs each evaluation page faults (see
    WORKER_ENVIRON), its profiler the GIL every 10 ms (WORKER_PROFILE), its periodic checks
    CPU (WORKER_INTERVALS); a local cluster and workers started as docs/cluster.md says both
    replace them."""
    import yaml

    shipped = yaml.safe_load((DASK_CONFIG / "wm-bo.yaml").read_text())
    assert shipped["distributed"]["nanny"]["pre-spawn-environ"] == WORKER_ENVIRON
    assert shipped["distributed"]["worker"]["profile"]["enabled"] is WORKER_PROFILE is False
    for key, value in WORKER_INTERVALS.items():
        node = shipped
        for part in key.split("."):
            node = node[part]
        assert node == value, key
    expected = ({k: str(v) for k, v in WORKER_ENVIRON.items()}, False, WORKER_INTERVALS)
    with DaskEvaluator(workers=1) as local:
        assert _worker_settings(local._client) == [expected]
    with distributed.Client(cluster.address, timeout=30) as client:
        assert _worker_settings(client) == [expected] * 2


def test_dask_workers_simulate_with_the_stage_timers_off(cluster):
    # Workers started by hand (as docs/cluster.md says) and a local cluster's alike.
    for evaluator in (DaskEvaluator(cluster.address), DaskEvaluator(workers=1)):
        with evaluator:
            for seconds, calls in evaluator.imap(stage_timers, [0.04, 0.04]):
                assert seconds == 0.0 and calls > 0
