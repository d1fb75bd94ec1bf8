"""Benchmark: a batch of q designs as one threaded ``mujoco.rollout`` against a process pool.

``mujoco.rollout`` takes a list of models of equal sizes and runs them on threads
(``nthread``), so a batch of q designs could run in one process on 2 threads instead of on 2
pool workers. Measured side by side in one run, wall time per batch, medians over rounds in
which the two alternate: the designs of a batch built once each (the model build and the
metrics stay under the GIL either way), then either one 2-thread rollout of all q, or the q
designs' builds and rollouts on a 2-worker pool (workers warm, each sending back a hash of its
trajectory, as an evaluation sends back a few numbers). The trajectories are compared bit for
bit.

    .venv/bin/python experiments/bench_batch_rollout.py [--q 4 8] [--rounds 5]
"""

from __future__ import annotations

import argparse
import hashlib
import statistics
import time
from concurrent.futures import ProcessPoolExecutor

import mujoco
import numpy as np
from mujoco import rollout
from scipy.stats import qmc

from wm_bo.design_space import DESIGN_VARIABLES, make_design
from wm_bo.washer.model import build_model
from wm_bo.washer.parameters import DEFAULT_PARAMETERS
from wm_bo.washer.simulate import SimulationSettings, control_sequence, run_rollout

SETTINGS = SimulationSettings()


def designs(q: int, seed: int) -> list[dict[str, float]]:
    unit = qmc.LatinHypercube(d=len(DESIGN_VARIABLES), seed=seed).random(q)
    # Damped enough not to collide: every rollout runs its whole length in both ways.
    out = []
    for x in unit:
        values = {dv.name: dv.from_unit(u) for dv, u in zip(DESIGN_VARIABLES, x, strict=True)}
        out.append(make_design({**values, "C": 1.0}))
    return out


def digest(sensordata: np.ndarray) -> str:
    """A hash of a trajectory: what a worker sends back (as an evaluation's few numbers)."""
    return hashlib.sha256(np.ascontiguousarray(sensordata).tobytes()).hexdigest()


def one_design(design: dict[str, float]) -> str:
    """A pool worker's job: build the model and roll it out whole."""
    wm = build_model(design, DEFAULT_PARAMETERS, SETTINGS.solver)
    sensordata, _ = run_rollout(wm, control_sequence(design, DEFAULT_PARAMETERS, SETTINGS))
    return digest(sensordata)


def threaded(batch: list[dict[str, float]], nthread: int) -> list[str]:
    """Build every model here, then one ``mujoco.rollout`` of all of them on ``nthread``."""
    models = [build_model(d, DEFAULT_PARAMETERS, SETTINGS.solver) for d in batch]
    control = np.stack([control_sequence(d, DEFAULT_PARAMETERS, SETTINGS) for d in batch])
    state = np.stack([wm.initial_state for wm in models])
    data = [mujoco.MjData(models[0].model) for _ in range(nthread)]
    _, sensordata = rollout.rollout([wm.model for wm in models], data, state, control)
    return [digest(s) for s in sensordata]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--q", type=int, nargs="+", default=[4, 8])
    parser.add_argument("--rounds", type=int, default=5)
    args = parser.parse_args()
    print(f"wall time per batch of q designs, medians of {args.rounds} alternating rounds")
    with ProcessPoolExecutor(2) as pool:
        list(pool.map(one_design, designs(2, 99)))  # warm the workers
        for q in args.q:
            batch = designs(q, q)
            pooled, threads = [], []
            for _ in range(args.rounds):
                start = time.perf_counter()
                by_pool = list(pool.map(one_design, batch))
                pooled.append(time.perf_counter() - start)
                start = time.perf_counter()
                by_threads = threaded(batch, 2)
                threads.append(time.perf_counter() - start)
            same = by_pool == by_threads
            p, t = statistics.median(pooled), statistics.median(threads)
            print(
                f"q = {q}: process pool (2 workers) {p:.3f} s, one rollout on 2 threads "
                f"{t:.3f} s, ratio threads / pool {t / p:.2f} [{min(threads) / max(pooled):.2f}"
                f"-{max(threads) / min(pooled):.2f}]; bit-identical: {same}"
            )


if __name__ == "__main__":
    main()
