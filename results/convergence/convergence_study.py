"""Integrator and timestep convergence study for the 120 s spin-up.

Goal: choose the integrator and timestep by evidence, not habit: the cheapest setting whose
objective is within 0.5 % of the half-timestep result on at least 20 designs, the box's
corners among them (``docs/model.md`` gives the result and the choice).

For each integrator and timestep, every design's objective (max |dX|, mm) is compared with the
same integrator at half the timestep; a setting converges when all designs agree within 0.5 %.
Designs: the two all-lower/all-upper corners, 6 other distinct random corners of the 9-DV box,
the nominal design and 15 random designs, 24 in all (seeded). A design that fails (a collision
with the cabinet, see docs/model.md) agrees with its half-step run when that fails too.

    .venv/bin/python results/convergence/convergence_study.py --out results/convergence

``--variant NAME`` checks one model variant of ``wm-bo variants`` instead (RK4 only, 4 ms down
to 0.25 ms, 8 designs: the all-lower and all-upper corners, the nominal and 5 random designs,
seed 7), for the step the variant runs at (``VARIANT_TIMESTEP_S``, ``docs/model.md``). Its runs
record peaks beyond the cabinet's clearance, as the variants' sweeps do (the V lean collides on
every design):

    .venv/bin/python results/convergence/convergence_study.py --variant friction \
        --out results/convergence/friction
"""

from __future__ import annotations

import argparse
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import pandas as pd

from wm_bo.design_space import DV_BY_NAME, make_design, nominal_design
from wm_bo.experiment.sensitivity import unbounded
from wm_bo.experiment.variants import UNBOUNDED_MM, VARIANTS
from wm_bo.washer.model import SolverSettings
from wm_bo.washer.parameters import DEFAULT_PARAMETERS, WasherParameters
from wm_bo.washer.simulate import SimulationSettings, simulate

INTEGRATORS = ("euler", "implicitfast", "rk4")
TIMESTEPS = (4e-3, 2e-3, 1e-3, 5e-4, 2.5e-4)
TOLERANCE = 0.005


def study_designs(n_random: int = 15, n_corners: int = 6, seed: int = 0) -> list[dict]:
    rng = np.random.default_rng(seed)
    dvs = list(DV_BY_NAME.values())
    picks = {(0,) * len(dvs), (1,) * len(dvs)}
    corners = [tuple([0] * len(dvs)), tuple([1] * len(dvs))]
    while len(corners) < n_corners + 2:
        pick = tuple(int(b) for b in rng.integers(2, size=len(dvs)))
        if pick not in picks:
            picks.add(pick)
            corners.append(pick)
    designs = [
        make_design({d.name: (d.lower, d.upper)[b] for d, b in zip(dvs, c, strict=True)})
        for c in corners
    ]
    designs.append(nominal_design())
    for _ in range(n_random):
        designs.append(make_design({d.name: rng.uniform(d.lower, d.upper) for d in dvs}))
    return designs


def run_one(args: tuple[int, dict, str, float, WasherParameters, bool]) -> dict:
    i, design, integrator, dt, params, bounded = args
    settings = SimulationSettings(solver=SolverSettings(dt, integrator))
    if not bounded:
        settings = unbounded(settings, UNBOUNDED_MM)
    res = simulate(design, params, settings=settings, timeseries=False)
    return {
        "design": i,
        "integrator": integrator,
        "timestep": dt,
        "status": res.status,
        "objective_mm": res.objective_mm,
        "wall_s": res.wall_time_s,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("results/convergence"))
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--variant", choices=sorted(VARIANTS), help="a model variant's check")
    args = parser.parse_args()
    if args.variant:
        params = DEFAULT_PARAMETERS.with_(**VARIANTS[args.variant][1])
        designs, integrators, finest = study_designs(5, 0, seed=7), ("rk4",), 2.5e-4
    else:
        params, designs, integrators, finest = (
            DEFAULT_PARAMETERS,
            study_designs(),
            INTEGRATORS,
            5e-4,
        )
    jobs = [
        (i, d, integ, dt, params, not args.variant)
        for i, d in enumerate(designs)
        for integ in integrators
        for dt in TIMESTEPS
        if not (integ == "rk4" and dt < finest)
    ]
    start = time.perf_counter()
    with ProcessPoolExecutor(args.workers) as pool:
        rows = list(pool.map(run_one, jobs, chunksize=4))
    df = pd.DataFrame(rows)
    args.out.mkdir(parents=True, exist_ok=True)
    df.to_csv(args.out / "runs.csv", index=False)
    table = []
    for integ in integrators:
        sub = df[df.integrator == integ].pivot(
            index="design", columns="timestep", values="objective_mm"
        )
        for dt in sorted(sub.columns, reverse=True):
            half = dt / 2
            if half not in sub.columns:
                continue
            both_failed = sub[dt].isna() & sub[half].isna()
            err = ((sub[dt] - sub[half]).abs() / sub[half].abs()).where(~both_failed, 0.0)
            err = err.fillna(np.inf)  # one failed, the other not: disagreement
            wall = df[(df.integrator == integ) & (df.timestep == dt)].wall_s.median()
            ok_at_both = int((sub[dt].notna() & sub[half].notna()).sum())
            table.append(
                {
                    "integrator": integ,
                    "timestep_ms": dt * 1e3,
                    "max_rel_err_vs_half_%": 100 * err.max(),
                    "median_rel_err_%": 100 * err.median(),
                    # A setting where every design fails agrees with itself and shows nothing.
                    "converged": bool(err.max() <= TOLERANCE and ok_at_both > 0),
                    "failed_runs": int(sub[dt].isna().sum()),
                    "designs_ok_at_both": ok_at_both,
                    "median_wall_s_per_120s": wall,
                }
            )
    summary = pd.DataFrame(table)
    ref = df[(df.integrator == "rk4") & (df.timestep == 5e-4)].set_index("design").objective_mm
    summary["max_rel_err_vs_rk4_0.5ms_%"] = [
        100
        * (
            (
                df[(df.integrator == r.integrator) & (df.timestep == r.timestep_ms / 1e3)]
                .set_index("design")
                .objective_mm
                - ref
            ).abs()
            / ref
        ).max()
        for r in summary.itertuples()
    ]
    summary.to_csv(args.out / "summary.csv", index=False)
    (args.out / "summary.txt").write_text(summary.to_string(index=False) + "\n")
    print(summary.to_string(index=False))
    print(f"{len(designs)} designs, {len(jobs)} runs, {time.perf_counter() - start:.0f} s wall")


if __name__ == "__main__":
    main()
