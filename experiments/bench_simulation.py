"""Benchmark of one washer evaluation. Medians, measured side by side.

Goals: our code adds at most 10 % to a bare rollout (ratio <= 1.1); a 120 s evaluation at
the converged setting of ``experiments/convergence_study.py`` costs at most 1 s on one core;
2 workers give at least 1.8x the throughput of one. Measured:

- wall time of a full 120 s ``simulate`` call (model build + rollout + metrics) and steps/s;
- its ratio to a bare ``mujoco.rollout`` of the same compiled model and control sequence;
- the bare rollout against one of the same model with MuJoCo's constraint stage run (the
  model skips it when the dampers have no friction, its only constraint: the steps are the
  same bit for bit);
- throughput (evaluations/s) of a process pool with 2 workers against 1, and as a control the
  same for bare rollouts (no wm-bo code): what the machine's two cores give to any
  CPU-bound MuJoCo job, so the two ratios separate our overhead from the hardware's scaling.

    .venv/bin/python experiments/bench_simulation.py [--repeats 5] [--jobs 8]
"""

from __future__ import annotations

import argparse
import statistics
import time
from concurrent.futures import ProcessPoolExecutor

import mujoco
from mujoco import rollout

from wm_bo.design_space import nominal_design
from wm_bo.washer.model import build_model
from wm_bo.washer.parameters import DEFAULT_PARAMETERS
from wm_bo.washer.simulate import SimulationSettings, control_sequence, initial_state, simulate


def evaluate(_: int) -> float:
    return simulate(nominal_design(), timeseries=False).objective_mm


_BARE: tuple | None = None


def bare_rollout(_: int) -> float:
    """One bare ``mujoco.rollout`` of the nominal model (built once per worker)."""
    global _BARE
    if _BARE is None:
        settings, design = SimulationSettings(), nominal_design()
        wm = build_model(design, DEFAULT_PARAMETERS, settings.solver)
        control = control_sequence(design, DEFAULT_PARAMETERS, settings)[None]
        _BARE = (wm.model, mujoco.MjData(wm.model), initial_state(wm)[None], control)
    _, sensordata = rollout.rollout(*_BARE)
    return float(sensordata[0, -1, 0])


def throughput(workers: int, jobs: int, job=evaluate) -> float:
    with ProcessPoolExecutor(workers) as pool:
        list(pool.map(job, range(workers)))  # warm the workers (imports, model)
        start = time.perf_counter()
        list(pool.map(job, range(jobs), chunksize=1))
        return jobs / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--jobs", type=int, default=8)
    args = parser.parse_args()
    settings = SimulationSettings()
    design = nominal_design()
    wm = build_model(design, DEFAULT_PARAMETERS, settings.solver)
    control = control_sequence(design, DEFAULT_PARAMETERS, settings)[None]
    state0 = initial_state(wm)[None]
    data = mujoco.MjData(wm.model)
    # The same model with the constraint stage run, although it has nothing to solve.
    staged = mujoco.MjModel.from_xml_string(wm.mjcf)
    staged.opt.disableflags &= ~int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)
    staged_data = mujoco.MjData(staged)
    bare, full, with_stage = [], [], []
    simulate(design, timeseries=False)  # warm-up
    for _ in range(args.repeats):
        start = time.perf_counter()
        rollout.rollout(wm.model, data, state0, control)
        bare.append(time.perf_counter() - start)
        start = time.perf_counter()
        simulate(design, timeseries=False)
        full.append(time.perf_counter() - start)
        start = time.perf_counter()
        rollout.rollout(staged, staged_data, state0, control)
        with_stage.append(time.perf_counter() - start)
    b, f = statistics.median(bare), statistics.median(full)
    s = statistics.median(with_stage)
    print(
        f"solver: {settings.solver.integrator}, dt = {settings.solver.timestep * 1e3:g} ms, "
        f"{settings.nstep} steps per 120 s run"
    )
    print(f"bare mujoco.rollout      median {b:.3f} s  ({settings.nstep / b / 1e3:.0f} k steps/s)")
    print(
        f"simulate (build+run+metrics) median {f:.3f} s  ({settings.nstep / f / 1e3:.0f} k steps/s)"
    )
    print(f"ratio simulate / bare rollout: {f / b:.3f}")
    print(
        f"bare rollout with the constraint stage run: median {s:.3f} s, "
        f"ratio skipped / run {b / s:.3f}"
    )
    one = throughput(1, args.jobs)
    two = throughput(2, args.jobs)
    print(
        f"throughput 1 worker {one:.2f} eval/s, 2 workers {two:.2f} eval/s, ratio {two / one:.2f}"
    )
    one_bare = throughput(1, args.jobs, bare_rollout)
    two_bare = throughput(2, args.jobs, bare_rollout)
    print(
        f"control, bare rollouts: 1 worker {one_bare:.2f}/s, 2 workers {two_bare:.2f}/s, "
        f"ratio {two_bare / one_bare:.2f}"
    )


if __name__ == "__main__":
    main()
