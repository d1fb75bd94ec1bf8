"""When does a run's peak come? Evidence for (or against) ending runs soon after the ramp.

A run holds W from the ramp's end to 120 s. If no design's peak |X| (the objective) and no
design's first collision came after the ramp's end, a run could stop there, 16 % cheaper.
This simulates a 9-DV Latin hypercube under both spin profiles and a smaller one under every
model variant of ``wm-bo variants`` (their own profiles, unbalances and dampers), to their
ends, and counts the designs whose peak or first collision comes after the ramp's end plus
``--margin`` seconds.

    .venv/bin/python results/steady_stop/peak_times.py --out results/steady_stop [--n 300]
        [--n-variant 40] [--margin 0.5] [--workers 2]
"""

from __future__ import annotations

import argparse
import re
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import pandas as pd
from scipy.stats import qmc

from wm_bo.design_space import DESIGN_VARIABLES, make_design
from wm_bo.experiment.variants import VARIANT_TIMESTEP_S, VARIANTS
from wm_bo.washer.model import SolverSettings
from wm_bo.washer.parameters import DEFAULT_PARAMETERS, WasherParameters
from wm_bo.washer.simulate import SimulationSettings, simulate
from wm_bo.washer.spin import ramp_end_time


def designs(n: int, seed: int) -> list[dict[str, float]]:
    unit = qmc.LatinHypercube(d=len(DESIGN_VARIABLES), seed=seed).random(n)
    return [
        make_design({dv.name: dv.from_unit(u) for dv, u in zip(DESIGN_VARIABLES, x, strict=True)})
        for x in unit
    ]


def one(job: tuple[str, WasherParameters, dict[str, float]]) -> dict[str, object]:
    model, params, design = job
    # Each variant at the step its convergence check chose (wm-bo variants runs it there).
    settings = SimulationSettings(solver=SolverSettings(VARIANT_TIMESTEP_S.get(model, 4e-3)))
    r = simulate(design, params, settings, timeseries=False, stop_at_collision=False)
    hit = re.search(r"at t = ([0-9.]+) s", r.reason)
    return {
        "model": model,
        **design,
        "status": r.status,
        "reason": r.reason,
        "ramp_end_s": ramp_end_time(design["W"], params),
        "peak_mm": r.objective_mm,
        "time_of_peak_s": r.metrics.get("time_of_max_x_s", float("nan")),
        "first_failure_s": float(hit.group(1)) if hit else float("nan"),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--n", type=int, default=300)
    parser.add_argument("--n-variant", type=int, default=40)
    parser.add_argument("--margin", type=float, default=0.5)
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    jobs = []
    for name, (_, overrides) in VARIANTS.items():
        params = DEFAULT_PARAMETERS.with_(**overrides)
        # Both spin profiles over the large design; every other variant over a smaller one.
        n, seed = (args.n, 0) if name in ("default", "fixed_rate") else (args.n_variant, 1)
        jobs += [(name, params, d) for d in designs(n, seed)]
    with ProcessPoolExecutor(args.workers) as pool:
        rows = list(pool.map(one, jobs, chunksize=4))
    runs = pd.DataFrame(rows)
    args.out.mkdir(parents=True, exist_ok=True)
    runs.to_csv(args.out / "runs.csv", index=False)
    late = runs["ramp_end_s"] + args.margin
    runs["late_peak"] = runs["time_of_peak_s"] > late
    runs["late_failure"] = runs["first_failure_s"] > late
    table = runs.groupby("model", sort=False).agg(
        designs=("status", "size"),
        ok=("status", lambda s: int((s == "ok").sum())),
        late_peaks=("late_peak", "sum"),
        late_failures=("late_failure", "sum"),
        latest_peak_after_ramp_s=(
            "time_of_peak_s",
            lambda s: float((s - runs.loc[s.index, "ramp_end_s"]).max()),
        ),
    )
    lines = [
        "$ .venv/bin/python results/steady_stop/peak_times.py --out results/steady_stop "
        f"--n {args.n} --n-variant {args.n_variant} --margin {args.margin:g}",
        "",
        f"designs whose peak |X| or first collision comes later than {args.margin:g} s after "
        "the ramp reaches W (runs simulated to their ends):",
        "",
        table.to_string(),
        "",
        f"all: {int(runs['late_peak'].sum())} late peaks of {int((runs.status == 'ok').sum())} "
        f"runs that end ok, {int(runs['late_failure'].sum())} late failures of "
        f"{int((runs.status != 'ok').sum())} failed runs",
    ]
    (args.out / "peak_times.txt").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
