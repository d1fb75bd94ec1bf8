"""Scale-out, measured side by side in one run: throughput, Dask's overhead, batch BO in wall time.

1. **Throughput.** ``--jobs`` evaluations of the standard design (``--duration`` s of spin-up)
   through each evaluator, after a warm-up batch that starts the workers: serial, the process
   pool on 1 and 2 workers, a Dask ``LocalCluster`` on 1 and 2 workers, and as the ceiling
   two bare processes with no evaluator (each handed half the evaluations at once).
   ``--repeats`` repeats, each running every evaluator; the ratio to serial is taken within
   a repeat (the host's speed drifts between repeats) and its median reported, with the
   compute time per evaluation against serial's (on a shared host two busy cores slow each
   other down, which caps every evaluator alike). Goal: 2 workers give at least 1.7x
   serial, for the pool and for Dask.
2. **Dask's overhead per evaluation**, 1 Dask worker against serial, *interleaved*: serial,
   a 1-worker process pool and the Dask worker stay open, and each of ``--rounds`` rounds
   runs ``--round-size`` evaluations on each, the rounds cycling through the six orders; the
   end-to-end overhead is the median over rounds of Dask's wall time over serial's, minus 1,
   with a bootstrap interval (the host's speed drifts by tens of % within minutes, more than
   the overhead sought, so evaluators timed minutes apart cannot be compared, and even
   interleaved rounds scatter by about +-12 %). The same for the process pool against serial
   and Dask against the pool tells what simulating in another process costs any evaluator
   from what Dask adds to it.
   Measured directly, with far less scatter: the time a worker is not evaluating, per
   evaluation, from part 1 (wall time minus the evaluations' own compute time, which each
   task measures on its worker: dispatch, the result's way back, the start event), plus how
   much longer the evaluating thread is off the CPU in a Dask worker than serially (its
   event loop taking the GIL); and, as a control, the round trip of an empty task. Goal:
   under 5 % of one evaluation.
3. **Best-so-far against wall time** for q = 1, 2, 4 on the 9-DV washer (``case2_9dv_ei``'s
   acquisition, GA and GP settings; ``--n-init`` LHS points + ``--n-iter`` infills, the same
   budget for every q), ``--seeds`` seeds each, on a process pool of ``--workers`` workers;
   for q = 2 and 4 both batch strategies (``bo.batch_strategy``): the Monte-Carlo batch
   acquisition (``q=4``, qEI) and the Kriging believer (``q=4 KB``, analytic EI per point).
   The time of each evaluation is when its result reached the run (an evaluator wrapper
   stamps it). Printed: the median best-so-far over the seeds at fixed wall times. Goal: at
   q = 4 on 2 workers, at least as good as q = 1 at a fixed wall time (the time at which the
   first run of any series and seed ends: every run is still going, or just ended, there).
4. **Projection to 8-64 workers**, from the costs measured in 1-3 (the model is in
   :func:`project`): per evaluation, the simulation's wall time ``c`` and Dask's overhead
   ``o``; per batch, the BO overhead ``b(q)`` (GP fit + acquisition optimisation, measured
   at q = 1, 2, 4, linear between them and on along the last segment's slope; acquisition
   optimisation grows with q). With ``W`` workers and ``q = W``, a batch takes
   ``b(W) + ceil(q / W) (c + o)``. Printed: evaluations per minute, the BO overhead's
   share, and the first W at which the BO overhead, not the simulations, sets the pace
   (``b(W) > c + o``); once for each batch strategy.

    .venv/bin/python experiments/bench_parallel.py [--out results/bench]

Defaults (``--jobs 16 --repeats 5 --duration 120 --seeds 5 --n-init 20 --n-iter 40``): about
17 min on an otherwise idle 2-core machine, most of it part 3's runs (their Monte-Carlo
batches' acquisition optimisation above all). A quick look that the script runs (about 2 min):
``--jobs 2 --repeats 1 --duration 5 --seeds 1 --n-init 4 --n-iter 4``.
``--throughput-only`` runs parts 1 and 2 alone (about 7 min at 5 repeats). Writes
``parallel.txt`` (the report), ``parallel_throughput.csv``, ``parallel_repeats.csv`` (part 1,
one row per evaluator and repeat, in the order they ran) and ``parallel_runs.csv`` (one row
per evaluation of part 3: q, seed, time, best so far).
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import math
import multiprocessing
import statistics
import tempfile
import time
import warnings
from collections.abc import Callable, Iterable, Iterator
from functools import partial
from pathlib import Path
from typing import Any, Literal

import numpy as np
import pandas as pd
import scipy.stats
from botorch.exceptions.warnings import NumericsWarning

from wm_bo.design_space import nominal_design
from wm_bo.evaluators import Failed, make_evaluator
from wm_bo.experiment.config import load_config
from wm_bo.experiment.paper import code_version
from wm_bo.experiment.runner import run_optimization
from wm_bo.objective import Evaluation, evaluate_design
from wm_bo.washer.simulate import SimulationSettings

REPO = Path(__file__).resolve().parents[1]
CASE2 = REPO / "configs" / "case2_9dv_ei.toml"
QS = (1, 2, 4)
SERIES: tuple[tuple[int, Literal["mc", "believer"]], ...] = (
    (1, "mc"),
    (2, "mc"),
    (4, "mc"),
    (2, "believer"),
    (4, "believer"),
)
"""Part 3's runs: (q, batch strategy); at q = 1 both strategies are the same run."""


def label(q: int, strategy: str) -> str:
    """A series' name in the report: ``q=4`` (Monte-Carlo batch) or ``q=4 KB`` (believer)."""
    return f"q={q}" + (" KB" if strategy == "believer" else "")


KINDS = (("serial", 1), ("process", 1), ("process", 2), ("dask", 1), ("dask", 2), ("bare", 2))
"""Part 1's evaluators and worker counts; ``bare``: processes with no evaluator (the ceiling)."""
SETTLE_S = 2.0
"""Pause (s) between an evaluator's warm-up and its timed evaluations: the previous
evaluator's processes may still be exiting (a Dask cluster's nannies take a second or two)."""


# --- 1, 2: throughput and Dask's overhead ----------------------------------------------------


def stamped(design: Any, duration: float) -> tuple[Evaluation, float, float]:
    """One evaluation, how long (s) it took on its worker, and its thread's CPU time (s) in it.

    The two times differ by what took the evaluating thread off the CPU while it ran: other
    threads holding the GIL (a Dask worker's event loop), other processes.
    """
    start, cpu = time.perf_counter(), time.thread_time()
    result = evaluate_design(design, settings=SimulationSettings(duration=duration))
    return result, time.perf_counter() - start, time.thread_time() - cpu


def throughput_s(kind: str, workers: int, jobs: int, duration: float) -> tuple[float, float]:
    """Wall time (s) of ``jobs`` evaluations on a warm evaluator, and their summed compute time.

    The difference, per evaluation, is what the evaluator adds beyond the evaluations: its
    workers' idle time between them (dispatch, the result's way back). Unlike the difference
    to the serial wall time, it does not mix in how fast this worker process happens to
    compute (a few % from one process to the next on this machine, either way).
    """
    fn = partial(stamped, duration=duration)
    designs = [nominal_design()] * jobs
    with make_evaluator(kind, workers) as ev:
        list(ev.imap(fn, designs[:workers]))  # start the workers
        time.sleep(SETTLE_S)
        start = time.perf_counter()
        results = list(ev.imap(fn, designs))
        elapsed = time.perf_counter() - start
    assert all(r.status == "ok" for r, _, _ in results), [r.reason for r, _, _ in results]
    return elapsed, sum(busy for _, busy, _ in results)


def _bare_worker(n: int, duration: float, ready: Any, go: Any, out: Any) -> None:
    """Evaluate once (imports, warm-up), wait for ``go``, evaluate ``n`` times, send the times."""
    stamped(nominal_design(), duration)
    ready.put(None)
    go.wait()
    out.put([stamped(nominal_design(), duration)[1] for _ in range(n)])


def bare_s(workers: int, jobs: int, duration: float) -> tuple[float, float]:
    """Like :func:`throughput_s`, on ``workers`` bare processes with no evaluator between.

    Each process gets ``jobs / workers`` evaluations at once and runs them in a loop: no
    dispatch, no result messages while they run. What this reaches is what the host gives
    ``workers`` processes that compute side by side, the ceiling of any evaluator on it.
    """
    ctx = multiprocessing.get_context("spawn")
    ready, out, go = ctx.Queue(), ctx.Queue(), ctx.Event()
    shares = [jobs // workers + (i < jobs % workers) for i in range(workers)]
    procs = [ctx.Process(target=_bare_worker, args=(n, duration, ready, go, out)) for n in shares]
    for p in procs:
        p.start()
    for _ in procs:
        ready.get()
    time.sleep(SETTLE_S)
    start = time.perf_counter()
    go.set()
    busy = [t for _ in procs for t in out.get()]
    elapsed = time.perf_counter() - start
    for p in procs:
        p.join()
    return elapsed, sum(busy)


@dataclasses.dataclass(frozen=True)
class Paired:
    """Part 2's end-to-end measure.

    Attributes:
        ratios: Per pair (``"dask/serial"``, ``"process/serial"``, ``"dask/process"``): the
            median over rounds of the first's wall time over the second's, minus 1, and its
            95 % percentile bootstrap interval, ``(median, low, high)``.
        stolen_s: The median time per evaluation that the evaluating thread spent off the
            CPU (wall minus thread CPU time in the task), Dask's minus serial's.
        rounds: One row per round and evaluator: ``round``, ``position`` in the round's
            order, ``evaluator``, ``wall_s``.

    """

    ratios: dict[str, tuple[float, float, float]]
    stolen_s: float
    rounds: pd.DataFrame


def paired_overhead(rounds: int, batch: int, duration: float) -> Paired:
    """Dask's overhead end to end, measured in interleaved rounds on the same clock.

    A 1-worker Dask ``LocalCluster``, a 1-worker process pool and the serial evaluator stay
    open side by side; each round runs ``batch`` evaluations on each, the rounds cycling
    through all six orders of the three, so that no pair always runs in one order and none
    always follows another. The host's speed drifts by tens of % within minutes (noisy
    neighbours on a shared machine), so two runs minutes apart differ by more than the
    overhead sought; a round's three parts are seconds apart. The process pool separates
    what any evaluator that simulates in another process costs from what Dask adds to that
    (its scheduler, its event loop beside the evaluation). The serial evaluator shares this
    process with the ``LocalCluster``'s scheduler (in a thread here) and the pool's driver
    threads, as a run with those evaluators would not: Dask against the pool is the cleaner
    comparison.

    Args:
        rounds: Number of rounds (a multiple of 6 gives every order equally often).
        batch: Evaluations per evaluator per round (the Dask evaluator keeps two in flight
            per worker, the pool one, serial one).
        duration: Simulated spin-up (s) of each evaluation.

    Returns:
        The pairwise ratios, the off-CPU time and every round's wall times.

    """
    fn = partial(stamped, duration=duration)
    designs = [nominal_design()] * batch
    names = ("serial", "process", "dask")
    orders = list(itertools.permutations(names))
    walls: dict[str, list[float]] = {name: [] for name in names}
    off_cpu: dict[str, list[float]] = {name: [] for name in names}
    rows: list[dict[str, Any]] = []
    with (
        make_evaluator("serial") as serial,
        make_evaluator("process", 1) as process,
        make_evaluator("dask", 1) as dask,
    ):
        evaluators = {"serial": serial, "process": process, "dask": dask}
        list(process.imap(fn, designs[:1]))  # start the workers
        list(dask.imap(fn, designs[:1]))
        for i in range(rounds):
            for position, name in enumerate(orders[i % len(orders)]):
                start = time.perf_counter()
                results = list(evaluators[name].imap(fn, designs))
                wall = time.perf_counter() - start
                walls[name].append(wall)
                off_cpu[name] += [busy - cpu for _, busy, cpu in results]
                rows.append({"round": i, "position": position, "evaluator": name, "wall_s": wall})
    ratios: dict[str, tuple[float, float, float]] = {}
    for a, b in (("dask", "serial"), ("process", "serial"), ("dask", "process")):
        r = np.asarray(walls[a]) / np.asarray(walls[b]) - 1
        ci = scipy.stats.bootstrap(
            (r,), np.median, method="percentile", n_resamples=10_000, rng=np.random.default_rng(0)
        ).confidence_interval
        ratios[f"{a}/{b}"] = (float(np.median(r)), float(ci.low), float(ci.high))
    stolen = statistics.median(off_cpu["dask"]) - statistics.median(off_cpu["serial"])
    return Paired(ratios, stolen, pd.DataFrame(rows))


def noop_round_trip_s(repeats: int = 50) -> float:
    """Median round trip (s) of an empty task on a 1-worker Dask LocalCluster."""
    from dask.distributed import Client, LocalCluster

    with LocalCluster(n_workers=1, threads_per_worker=1, dashboard_address=None) as cluster:
        with Client(cluster) as client:
            client.submit(int, 0, pure=False).result()
            times = []
            for i in range(repeats):
                start = time.perf_counter()
                client.submit(int, i, pure=False).result()
                times.append(time.perf_counter() - start)
    return statistics.median(times)


# --- 3: batch BO against wall time -----------------------------------------------------------


class TimedEvaluator:
    """An evaluator that stamps each result with the time it reached the run (s from start).

    The runner writes history rows in the order the evaluator yields them, so stamp ``i``
    belongs to history row ``i``.
    """

    def __init__(self, inner: Any) -> None:
        self.inner = inner
        self.workers = inner.workers
        self.start = time.perf_counter()
        self.stamps: list[float] = []

    def imap(
        self, fn: Callable[[Any], Any], items: Iterable[Any], failed: Failed | None = None
    ) -> Iterator[Any]:
        for result in self.inner.imap(fn, items, failed):
            self.stamps.append(time.perf_counter() - self.start)
            yield result

    def close(self) -> None:
        self.inner.close()

    def __enter__(self) -> TimedEvaluator:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def batch_runs(args: argparse.Namespace) -> pd.DataFrame:
    """Every evaluation of every (series, seed) run: series, q, seed, t_s, best so far, times."""
    base = load_config(CASE2)
    bo = dataclasses.replace(
        base.bo, n_init=args.n_init, n_iter=args.n_iter, optimizer=args.optimizer
    )
    sim = dataclasses.replace(
        base.simulation, values={**base.simulation.values, "duration": args.duration}
    )
    frames = []
    with tempfile.TemporaryDirectory() as tmp:
        for q, strategy in SERIES:
            for seed in range(args.seeds):
                config = dataclasses.replace(
                    base,
                    bo=dataclasses.replace(bo, q=q, batch_strategy=strategy),
                    simulation=sim,
                    seed=seed,
                )
                with TimedEvaluator(make_evaluator("process", args.workers)) as ev:
                    out = Path(tmp) / f"q{q}_{strategy}_s{seed}"
                    run_optimization(config, out, evaluator=ev, progress=False)
                    h = pd.read_csv(out / "history.csv")
                assert len(ev.stamps) == len(h)
                frames.append(
                    pd.DataFrame(
                        {
                            "series": label(q, strategy),
                            "q": q,
                            "seed": seed,
                            "phase": h["phase"],
                            "t_s": ev.stamps,
                            "best_so_far_mm": h["best_so_far_mm"],
                            "sim_time_s": h["sim_time_s"],
                            "fit_time_s": h["fit_time_s"],
                            "acq_time_s": h["acq_time_s"],
                        }
                    )
                )
                print(f"  {label(q, strategy)}, seed {seed}: {ev.stamps[-1]:.1f} s", flush=True)
    return pd.concat(frames, ignore_index=True)


def best_at(runs: pd.DataFrame, series: str, t: float) -> float:
    """Median over seeds of the best-so-far at wall time ``t`` (NaN where none yet)."""
    values = []
    for _, run in runs[runs["series"] == series].groupby("seed"):
        done = run[run["t_s"] <= t]["best_so_far_mm"]
        values.append(done.iloc[-1] if len(done) else math.nan)
    return float(np.median(values))


def bo_overhead_per_batch(runs: pd.DataFrame) -> dict[int, float]:
    """Median BO overhead (fit + acquisition, s) of one infill batch, for each q of ``runs``.

    The loop records a batch's fit and acquisition time on each of its rows.
    """
    out = {}
    infill = runs[runs["phase"] == "infill"]
    for q, rows in infill.groupby("q"):
        per_batch = rows.iloc[:: int(q)]
        out[int(q)] = float((per_batch["fit_time_s"] + per_batch["acq_time_s"]).median())
    return out


# --- 4: the projection -----------------------------------------------------------------------


def project(c: float, o: float, b: dict[int, float], workers: Iterable[int]) -> pd.DataFrame:
    """Evaluations per minute with ``W`` workers and batches of ``q = W``.

    Model: a batch of ``q`` costs the BO overhead ``b(q)`` (GP fit and acquisition
    optimisation, the measured medians, linear between the measured q and on along the last
    segment's slope beyond them, never falling; the fit's growth with the number of points is
    averaged over the run) plus ``ceil(q / W)`` rounds of one evaluation ``c`` and its
    dispatch overhead ``o``. Batches do not overlap (the loop waits for a batch before it
    fits), and the workers are assumed to be as fast as the measuring machine's cores.
    """
    qs = np.array(sorted(b), dtype=float)
    measured = np.array([b[int(q)] for q in qs])
    # Through the measured q, then on along the last segment's slope (never falling).
    slope = max(0.0, (measured[-1] - measured[-2]) / (qs[-1] - qs[-2])) if len(qs) > 1 else 0.0

    def overhead_of(q: int) -> float:
        if q <= qs[-1]:
            return float(np.interp(q, qs, measured))
        return float(measured[-1] + slope * (q - qs[-1]))

    rows = []
    for W in workers:
        q = W
        overhead = overhead_of(q)
        batch = overhead + math.ceil(q / W) * (c + o)
        rows.append(
            {
                "workers": W,
                "q": q,
                "bo_overhead_s": overhead,
                "batch_s": batch,
                "evals_per_min": 60 * q / batch,
                "bo_share": overhead / batch,
                "bo_sets_pace": overhead > c + o,
            }
        )
    return pd.DataFrame(rows)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--jobs", type=int, default=16)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument(
        "--rounds", type=int, default=60, help="interleaved rounds of part 2's paired measure"
    )
    parser.add_argument(
        "--round-size", type=int, default=4, help="evaluations per evaluator and round"
    )
    parser.add_argument("--duration", type=float, default=120.0)
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--n-init", type=int, default=20)
    parser.add_argument("--n-iter", type=int, default=40)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument(
        "--optimizer",
        choices=("ga", "lbfgsb"),
        default="ga",
        help="acquisition optimiser of part 3 (case2_9dv_ei's is the GA)",
    )
    parser.add_argument(
        "--throughput-only", action="store_true", help="parts 1 and 2 only (no batch BO runs)"
    )
    parser.add_argument("--out", type=Path, default=Path("results/bench"))
    args = parser.parse_args()
    # qEI (what "ei" is for q > 1) warns about its numerics on every batch; the config asks
    # for it, as the paper's EI.
    warnings.filterwarnings("ignore", category=NumericsWarning)
    args.out.mkdir(parents=True, exist_ok=True)
    lines: list[str] = []

    def say(text: str = "") -> None:
        print(text, flush=True)
        lines.append(text)

    say(
        f"bench_parallel: {'--throughput-only ' * args.throughput_only}--jobs {args.jobs} "
        f"--repeats {args.repeats} --rounds {args.rounds} --round-size {args.round_size} "
        f"--duration {args.duration:g} --seeds {args.seeds} --n-init {args.n_init} "
        f"--n-iter {args.n_iter} --workers {args.workers} --optimizer {args.optimizer}"
    )
    say(f"code: {code_version()}")
    # 1, 2: every repeat runs every evaluator, so that load changes hit all of them alike, and
    # the ratios to serial are taken within a repeat (minutes apart the host's speed differs
    # by more than what separates the evaluators).
    times: dict[tuple[str, int], list[float]] = {k: [] for k in KINDS}
    idle: dict[tuple[str, int], list[float]] = {k: [] for k in KINDS}
    compute: dict[tuple[str, int], list[float]] = {k: [] for k in KINDS}
    measured: list[dict[str, Any]] = []
    for repeat in range(args.repeats):
        # Each repeat starts one evaluator later in the list, so that none always follows the
        # same one (whose shutdown may overlap its start) or sits at the same point of a drift.
        for kind, workers in KINDS[repeat % len(KINDS) :] + KINDS[: repeat % len(KINDS)]:
            if kind == "bare":
                wall, busy = bare_s(workers, args.jobs, args.duration)
            else:
                wall, busy = throughput_s(kind, workers, args.jobs, args.duration)
            times[(kind, workers)].append(wall)
            idle[(kind, workers)].append((workers * wall - busy) / args.jobs)
            compute[(kind, workers)].append(busy / args.jobs)
            measured.append(
                {
                    "repeat": repeat,
                    "evaluator": kind,
                    "workers": workers,
                    "wall_s": wall,
                    "compute_s_per_eval": busy / args.jobs,
                }
            )
    pd.DataFrame(measured).to_csv(args.out / "parallel_repeats.csv", index=False)
    med = {k: statistics.median(v) for k, v in times.items()}
    gap = {k: statistics.median(v) for k, v in idle.items()}
    serial = med[("serial", 1)]
    per_eval = serial / args.jobs

    def per_repeat(values: dict[tuple[str, int], list[float]], k: tuple[str, int]) -> list[float]:
        """Per repeat, serial's value over ``k``'s (times: speed-up; compute: 1 / slowdown)."""
        return [a / b for a, b in zip(values[("serial", 1)], values[k], strict=True)]

    say(
        f"\n1. throughput, {args.jobs} evaluations of {args.duration:g} s, {args.repeats} "
        "repeats; x serial: median (min-max) of the per-repeat ratios; compute: an evaluation's "
        "compute time against serial's in the same repeat (above 1: the cores slow each other "
        "down); idle: a worker's time not evaluating, per evaluation; bare: processes with no "
        "evaluator, each handed its share at once (what the host gives, the ceiling)"
    )
    say(
        f"  {'evaluator':<10} {'workers':>7} {'evals/min':>10} {'x serial':>9} {'(range)':>12} "
        f"{'compute':>8} {'idle ms':>8}"
    )
    rows = []
    speedup: dict[tuple[str, int], float] = {}
    for (kind, workers), t in med.items():
        rate = 60 * args.jobs / t
        ratios = per_repeat(times, (kind, workers))
        speedup[(kind, workers)] = statistics.median(ratios)
        slowdown = statistics.median(1 / r for r in per_repeat(compute, (kind, workers)))
        g = gap[(kind, workers)]
        span = f"({min(ratios):.2f}-{max(ratios):.2f})"
        say(
            f"  {kind:<10} {workers:>7} {rate:>10.1f} {speedup[(kind, workers)]:>9.2f} "
            f"{span:>12} {slowdown:>8.3f} {g * 1e3:>8.1f}"
        )
        rows.append(
            {
                "evaluator": kind,
                "workers": workers,
                "wall_s": t,
                "evals_per_min": rate,
                "x_serial": speedup[(kind, workers)],
                "x_serial_min": min(ratios),
                "x_serial_max": max(ratios),
                "compute_x_serial": slowdown,
                "idle_s_per_eval": g,
            }
        )
    ceiling = speedup[("bare", 2)]
    say(
        f"  2 workers against the host's ceiling (2 bare processes, {ceiling:.2f}x): process "
        f"pool {100 * speedup[('process', 2)] / ceiling:.0f} %, Dask "
        f"{100 * speedup[('dask', 2)] / ceiling:.0f} %"
    )
    pd.DataFrame(rows).to_csv(args.out / "parallel_throughput.csv", index=False)
    o = gap[("dask", 1)]
    noop = noop_round_trip_s()
    paired = paired_overhead(args.rounds, args.round_size, args.duration)
    stolen = paired.stolen_s
    paired.rounds.to_csv(args.out / "paired_rounds.csv", index=False)

    orders = (
        "every order of the three alike"
        if args.rounds % 6 == 0
        else "the six orders cycled, not all alike (rounds not a multiple of 6)"
    )

    def pair(key: str) -> str:
        median, low, high = paired.ratios[key]
        return f"{100 * median:+.1f} % (95 % CI {100 * low:+.1f} to {100 * high:+.1f} %)"

    say(
        f"\n2. Dask overhead per evaluation, 1 worker against serial. Directly: the worker's "
        f"idle time {o * 1e3:.1f} ms (part 1; the process pool's {gap[('process', 1)] * 1e3:.1f}"
        f" ms) + the evaluating thread off the CPU {stolen * 1e3:.1f} ms more than serially "
        f"(Dask's threads taking the GIL) = {100 * (o + stolen) / per_eval:.1f} % of one "
        f"evaluation ({per_eval:.3f} s). End to end, interleaved in {args.rounds} rounds of "
        f"{args.round_size} evaluations on each of serial, a 1-worker process pool and 1 Dask "
        f"worker, {orders} (median of the per-round wall-time ratios; "
        f"serial shares its process with the cluster's scheduler): Dask against serial "
        f"{pair('dask/serial')}; the process pool against serial {pair('process/serial')}; "
        f"Dask against the process pool {pair('dask/process')}. Empty-task round trip "
        f"{noop * 1e3:.1f} ms"
    )
    # The absolute times, for the projection's c and o; across repeats they follow the host.
    say(
        "  compute per evaluation in part 1 (median, s): "
        + ", ".join(
            f"{kind} {workers}: {statistics.median(compute[(kind, workers)]):.4f} s"
            for kind, workers in KINDS
        )
    )
    if args.throughput_only:
        (args.out / "parallel.txt").write_text("\n".join(lines) + "\n")
        return

    say(
        f"\n3. best-so-far (mm, median of {args.seeds} seeds) against wall time, 9 DVs, "
        f"{args.workers} workers"
    )
    runs = batch_runs(args)
    runs.to_csv(args.out / "parallel_runs.csv", index=False)
    ends = runs.groupby(["series", "seed"])["t_s"].max()
    t_end = float(ends.min())
    names = [label(q, strategy) for q, strategy in SERIES]
    say(f"  {'t (s)':>8} " + " ".join(f"{n:>9}" for n in names))
    for frac in (0.25, 0.5, 0.75, 1.0):
        t = frac * t_end
        say(f"  {t:>8.1f} " + " ".join(f"{best_at(runs, n, t):>9.4f}" for n in names))
    say(
        "  run wall time (s, median): "
        + ", ".join(f"{n}: {ends.loc[n].median():.1f}" for n in names)
    )
    q1 = best_at(runs, "q=1", t_end)
    for n in ("q=4", "q=4 KB"):
        q4 = best_at(runs, n, t_end)
        say(
            f"  at t = {t_end:.1f} s: {n} {q4:.4f} mm vs q=1 {q1:.4f} mm "
            f"({'at least as good' if q4 <= q1 else 'worse'})"
        )

    c = float(runs["sim_time_s"].median())
    say(f"\n4. projection: c = {c:.3f} s per evaluation, o = {o * 1e3:.1f} ms")
    for strategy, name in (("mc", "Monte-Carlo batches"), ("believer", "Kriging believer")):
        # q = 1 is the same run under both strategies.
        chosen = runs[(runs["q"] == 1) | (runs["series"].isin([label(q, strategy) for q in QS]))]
        b = bo_overhead_per_batch(chosen)
        say(
            f"  {name}: BO overhead per batch "
            + ", ".join(f"b({q}) = {v:.3f} s" for q, v in b.items())
        )
        proj = project(c, o, b, (1, 2, 4, 8, 16, 32, 64))
        say(proj.to_string(index=False, float_format=lambda v: f"{v:.3f}"))
        paced = proj[proj["bo_sets_pace"]]
        first = int(paced["workers"].iloc[0]) if len(paced) else None
        say(
            f"  {name}: the BO overhead sets the pace from {first} workers on"
            if first
            else f"  {name}: the simulations set the pace up to 64 workers"
        )
    (args.out / "parallel.txt").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
