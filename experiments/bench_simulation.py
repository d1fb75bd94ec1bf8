"""Benchmark of one washer evaluation against MuJoCo's own speed. Medians, side by side.

Goals: ``simulate()`` costs at most 1.15x the CPU time of a C-speed rollout of the same
model (``mujoco.rollout`` of the exported MJCF, MuJoCo's stage timers off); 2 workers give
at least 1.8x the throughput of one. Measured, in interleaved rounds, as thread CPU time of
this process (so another process on the machine slows every variant alike):

- µs per step of the bare rollout of the exported MJCF (``wm-bo export``'s model: no wm-bo
  code in the loop, the whole trajectory written out, as ``mujoco.rollout`` does by default);
- µs per step of ``simulate()`` of the same design (model build, rollout in pieces, checks,
  metrics) and its ratio to the bare rollout;
- the bare rollout with MuJoCo's stage timers on (the clock the Python bindings install at
  import, which ``wm_bo.washer.runtime`` clears), against off;
- a design that strikes the cabinet at about 26 s, simulated with and without the stop at the
  first collision (``simulate(..., stop_at_collision=False)``);
- throughput (evaluations/s, wall time) of a process pool with 2 workers against 1, medians
  over fresh pools, and as a control the same for bare rollouts: what the machine's two cores
  give any CPU-bound MuJoCo job, which separates our overhead from the hardware's scaling.

    .venv/bin/python experiments/bench_simulation.py [--repeats 9] [--jobs 8] [--rounds 5]
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor

import mujoco
from mujoco import rollout

from wm_bo.design_space import make_design, nominal_design
from wm_bo.washer.model import build_model
from wm_bo.washer.parameters import DEFAULT_PARAMETERS
from wm_bo.washer.runtime import configure_mujoco
from wm_bo.washer.simulate import (
    SimulationSettings,
    control_sequence,
    initial_state,
    simulate,
    stage_timers,
)

COLLIDING = {"C": 0.1, "K": 0.65}
"""Soft springs, little damping: the tub strikes the cabinet's side at about 26 s."""


def evaluate(_: int) -> float:
    return simulate(nominal_design(), timeseries=False).objective_mm


_BARE: tuple | None = None


def exported_rollout_inputs(design: dict[str, float]) -> tuple:
    """``(model, data, state, control)`` of a bare rollout of the exported MJCF of a design."""
    settings = SimulationSettings()
    wm = build_model(design, DEFAULT_PARAMETERS, settings.solver)
    model = mujoco.MjModel.from_xml_string(wm.mjcf)  # what `wm-bo export` writes, read back
    control = control_sequence(design, DEFAULT_PARAMETERS, settings)[None]
    return model, mujoco.MjData(model), initial_state(wm)[None], control


def bare_rollout(_: int) -> float:
    """One bare ``mujoco.rollout`` of the nominal model (built once per worker)."""
    global _BARE
    if _BARE is None:
        _BARE = exported_rollout_inputs(nominal_design())
    _, sensordata = rollout.rollout(*_BARE)
    return float(sensordata[0, -1, 0])


def throughput(workers: int, jobs: int, job: Callable[[int], float] = evaluate) -> float:
    with ProcessPoolExecutor(workers) as pool:
        list(pool.map(job, range(workers)))  # warm the workers (imports, model)
        start = time.perf_counter()
        list(pool.map(job, range(jobs), chunksize=1))
        return jobs / (time.perf_counter() - start)


def cpu_time(fn: Callable[[], object]) -> float:
    start = time.thread_time()
    fn()
    return time.thread_time() - start


def timers_on() -> None:
    """The bindings' own clock, as after ``import mujoco`` (``set_mjcb_time(None)`` puts it)."""
    mujoco.set_mjcb_time(None)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--jobs", type=int, default=8)
    parser.add_argument("--rounds", type=int, default=5)
    args = parser.parse_args()
    settings = SimulationSettings()
    design = nominal_design()
    bare_inputs = exported_rollout_inputs(design)
    colliding = make_design(COLLIDING)
    hit = simulate(colliding, timeseries=False)
    assert hit.reason.startswith("collision"), hit.reason
    timers_on()
    assert stage_timers()[0] > 0.0
    configure_mujoco()
    assert stage_timers()[0] == 0.0

    cases: dict[str, Callable[[], object]] = {
        "bare": lambda: rollout.rollout(*bare_inputs),
        "simulate": lambda: simulate(design, timeseries=False),
        "bare_timers_on": lambda: (timers_on(), rollout.rollout(*bare_inputs), configure_mujoco()),
        "collide_stop": lambda: simulate(colliding, timeseries=False),
        "collide_full": lambda: simulate(colliding, timeseries=False, stop_at_collision=False),
    }
    for fn in cases.values():  # warm-up
        fn()
    times: dict[str, list[float]] = {name: [] for name in cases}
    for _ in range(args.repeats):
        for name, fn in cases.items():
            times[name].append(cpu_time(fn))
    med = {name: statistics.median(t) for name, t in times.items()}
    us = {name: 1e6 * t / settings.nstep for name, t in med.items()}
    print(
        f"solver: {settings.solver.integrator}, dt = {settings.solver.timestep * 1e3:g} ms, "
        f"{settings.nstep} steps per 120 s run; thread CPU time, medians of {args.repeats}"
    )
    print(f"bare rollout of the exported MJCF, timers off: {us['bare']:.2f} us/step")
    print(f"simulate() of the same design:                 {us['simulate']:.2f} us/step")
    print(f"ratio simulate / bare rollout: {med['simulate'] / med['bare']:.3f}")
    print(
        f"bare rollout with MuJoCo's stage timers on: {us['bare_timers_on']:.2f} us/step, "
        f"ratio off / on {med['bare'] / med['bare_timers_on']:.3f}"
    )
    print(
        f"a design that collides at {hit.reason.rsplit('t = ', 1)[1]}: stopped there "
        f"{med['collide_stop']:.3f} s, run to the end {med['collide_full']:.3f} s, "
        f"ratio {med['collide_stop'] / med['collide_full']:.3f}"
    )
    # Fresh pools, 1 and 2 workers alternately, several rounds: a pool's speed varies from
    # one start to the next on a shared host (a process's pages, its core), so one
    # back-to-back pair says little.
    rates: dict[tuple[str, int], list[float]] = {}
    for _ in range(args.rounds):
        for name, job in (("simulate", evaluate), ("bare", bare_rollout)):
            for workers in (1, 2):
                rates.setdefault((name, workers), []).append(throughput(workers, args.jobs, job))
    rate = {key: statistics.median(values) for key, values in rates.items()}
    one, two = rate[("simulate", 1)], rate[("simulate", 2)]
    print(
        f"throughput (wall, medians of {args.rounds} pools each) 1 worker {one:.2f} eval/s, "
        f"2 workers {two:.2f} eval/s, ratio {two / one:.2f}"
    )
    one_bare, two_bare = rate[("bare", 1)], rate[("bare", 2)]
    print(
        f"control, bare rollouts: 1 worker {one_bare:.2f}/s, 2 workers {two_bare:.2f}/s, "
        f"ratio {two_bare / one_bare:.2f}"
    )


if __name__ == "__main__":
    main()
