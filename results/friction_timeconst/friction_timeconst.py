"""What the friction dampers' constraint time constant changes: a sensitivity run.

MuJoCo's tendon friction is a soft constraint that pulls a damper's speed to 0 with a time
constant (``WasherParameters.damper_friction_timeconst_s``, MuJoCo's default 20 ms). At 20 ms it
takes 64 % of an ideal Coulomb force's decrement at the spin's 20 Hz; at two timesteps it is
Coulomb's (``tests/washer/test_model_choices.py``). No source gives the value (a real friction
damper's pad has its own pre-sliding compliance), so this script shows what it changes: the
standard design's peak (the ``friction`` variant of ``wm-bo variants``, 100 N per damper, 120 s)
at each time constant, each at two timesteps (the finer half the coarser) to separate the
model's change from the integrator's, and the peak's change for a 0.1 % change of the spring
stiffness K, at 20 ms and at 1 ms.

    .venv/bin/python results/friction_timeconst/friction_timeconst.py \
        --out results/friction_timeconst/friction_timeconst.txt
"""

from __future__ import annotations

import argparse
import multiprocessing
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import pandas as pd

from wm_bo.design_space import nominal_design
from wm_bo.experiment.variants import VARIANT_TIMESTEP_S, VARIANTS
from wm_bo.washer.model import SolverSettings
from wm_bo.washer.parameters import DEFAULT_PARAMETERS
from wm_bo.washer.simulate import SimulationSettings, simulate

TIMECONSTS_S = (0.02, 0.004, 0.002, 0.001, 0.0005, 0.00025)
K_FACTORS = (0.999, 1.001)
K_TIMECONSTS_S = (0.02, 0.001)


def run_one(job: tuple[float, float, float]) -> dict:
    timeconst, dt, k_factor = job
    params = DEFAULT_PARAMETERS.with_(
        **VARIANTS["friction"][1], damper_friction_timeconst_s=timeconst
    )
    design = nominal_design()
    design["K"] *= k_factor
    settings = SimulationSettings(solver=SolverSettings(timestep=dt))
    res = simulate(design, params, settings, timeseries=False)
    return {
        "timeconst_ms": timeconst * 1e3,
        "timestep_ms": dt * 1e3,
        "K_factor": k_factor,
        "status": res.status,
        "peak_mm": res.objective_mm,
        "time_of_peak_s": res.metrics.get("time_of_max_x_s", float("nan")),
        "wall_s": res.wall_time_s,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--out", type=Path, default=Path("results/friction_timeconst/friction_timeconst.txt")
    )
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    step = VARIANT_TIMESTEP_S["friction"]
    jobs = []
    for tc in TIMECONSTS_S:
        coarse = min(step, tc / 2)  # MuJoCo would raise a time constant below two steps
        jobs += [(tc, coarse, 1.0), (tc, coarse / 2, 1.0)]
    jobs += [(tc, step, f) for tc in K_TIMECONSTS_S for f in K_FACTORS]
    start = time.perf_counter()
    # spawn: this process holds torch's thread pools, which a fork would copy broken.
    with ProcessPoolExecutor(args.workers, mp_context=multiprocessing.get_context("spawn")) as pool:
        df = pd.DataFrame(list(pool.map(run_one, jobs)))
    wall = time.perf_counter() - start
    conv = df[df.K_factor == 1.0].sort_values(["timeconst_ms", "timestep_ms"], ascending=False)
    sens = df[df.K_factor != 1.0]
    lines = [
        "The friction variant's standard design (100 N per damper, 120 s, RK4) at each friction",
        "time constant, at two timesteps; then K changed by 0.1 % at 20 ms and at 1 ms",
        f"(at {step * 1e3:g} ms).",
        "Command: .venv/bin/python results/friction_timeconst/friction_timeconst.py "
        f"--out {args.out}",
        f"{len(jobs)} runs, {wall:.0f} s wall on {args.workers} workers.",
        "",
        conv.drop(columns="K_factor").to_string(index=False),
        "",
        sens.to_string(index=False),
        "",
    ]
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text("\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
