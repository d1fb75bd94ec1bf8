"""How far does a split step move the objective over the design box, and what does it save?

A run integrates RK4 at 4 ms throughout. With ``SimulationSettings(split_step=True)`` it takes
6 ms steps until 45 s and 4 ms steps after: 26 250 steps instead of 30 000. This simulates a
9-DV Latin hypercube under both spin profiles, a smaller one under every other model variant of
``wm-bo variants`` (the designs of ``results/steady_stop/peak_times.py``), and the two
best-known designs, each with and without the split, and compares the objective (peak |X|),
the X-peak windows and the failures. Variants that run at a finer step of their own
(``VARIANT_TIMESTEP_S``) are compared at that step against the same split scaled to it (1.5x
the step until 45 s); the fixed-rate profile is compared at 4 ms as well. The cost is thread
CPU time, the two settings interleaved in one process on a subset of designs.

    .venv/bin/python results/split_step/split_step.py --out results/split_step [--n 300]
        [--n-variant 40] [--workers 2] [--timing-designs 20] [--timing-repeats 5]
        [--refine-worst 5]

Rows go to ``runs.csv`` as they finish; a rerun with the same ``--out`` resumes from them. The
designs the split moves most are then run at half the fine step (``refine.csv``), to set the
split's error beside the reference step's own.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import statistics
import subprocess
import time
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.stats import qmc

from wm_bo.design_space import DESIGN_VARIABLES, DV_NAMES, make_design
from wm_bo.experiment.variants import VARIANT_TIMESTEP_S, VARIANTS
from wm_bo.washer.model import SolverSettings
from wm_bo.washer.parameters import DEFAULT_PARAMETERS, WasherParameters
from wm_bo.washer.simulate import X_PEAK_WINDOWS, SimulationResult, SimulationSettings, simulate

REPO = Path(__file__).resolve().parents[2]
SWITCH_S = 45.0
"""The split's switch time (s), as the speed review proposed it."""
COARSE_FACTOR = 1.5
"""The coarse step against the fine one (6 ms against 4 ms)."""
NEAR_OPTIMUM_C = 0.88
"""The optimum lies at C = 1.5 (``results/best_known.json``); the designs with C at or above
this (the upper 41 % of its range) are reported apart."""
KEY = ["model", "case", "source", "index"]
WINDOWS = [f"max_abs_x_mm_window_{k}" for k in range(X_PEAK_WINDOWS)]
WINDOW_ERRS = [f"window_{k}_rel_err_pct" for k in range(X_PEAK_WINDOWS)]

Job = tuple[str, str, str, int, float, dict[str, float]]
"""(model, case, source, index, fine step in s, design)."""


def designs(n: int, seed: int) -> list[dict[str, float]]:
    """The Latin hypercube of ``results/steady_stop/peak_times.py``."""
    unit = qmc.LatinHypercube(d=len(DESIGN_VARIABLES), seed=seed).random(n)
    return [
        make_design({dv.name: dv.from_unit(u) for dv, u in zip(DESIGN_VARIABLES, x, strict=True)})
        for x in unit
    ]


def settings_of(dt: float, split: bool) -> SimulationSettings:
    """The default run at fine step ``dt`` (s), with or without the split."""
    return SimulationSettings(
        solver=SolverSettings(dt),
        split_step=split,
        coarse_timestep_s=COARSE_FACTOR * dt,
        coarse_until_s=SWITCH_S,
    )


def params_of(model: str) -> WasherParameters:
    return DEFAULT_PARAMETERS.with_(**VARIANTS[model][1])


def _kind(reason: str) -> str:
    """The failure's kind (``collision``, ``diverged``, ``servo``), or ``ok``."""
    return reason.split(":", 1)[0] if reason else "ok"


def _failure_time(reason: str) -> float:
    hit = re.search(r"at t = ([0-9.]+) s", reason)
    return float(hit.group(1)) if hit else math.nan


def _timed(
    design: dict[str, float], params: WasherParameters, settings: SimulationSettings
) -> tuple[SimulationResult, float]:
    start = time.thread_time()
    result = simulate(design, params, settings, timeseries=False)
    return result, time.thread_time() - start


def one(job: Job) -> dict[str, object]:
    """Both runs of one design, in an order that alternates with the index."""
    model, case, source, index, dt, design = job
    params = params_of(model)
    order = (False, True) if index % 2 == 0 else (True, False)
    runs = {split: _timed(design, params, settings_of(dt, split)) for split in order}
    (ref, ref_cpu), (spl, spl_cpu) = runs[False], runs[True]
    row: dict[str, object] = {
        "model": model,
        "case": case,
        "source": source,
        "index": index,
        "fine_step_ms": 1e3 * dt,
        "coarse_step_ms": 1e3 * COARSE_FACTOR * dt,
        **design,
        "status_ref": ref.status,
        "status_split": spl.status,
        "reason_ref": ref.reason,
        "reason_split": spl.reason,
        "failure_time_ref_s": _failure_time(ref.reason),
        "failure_time_split_s": _failure_time(spl.reason),
        "peak_ref_mm": ref.objective_mm,
        "peak_split_mm": spl.objective_mm,
        "rel_err_pct": 100.0 * abs(spl.objective_mm / ref.objective_mm - 1.0),
        "abs_err_mm": abs(spl.objective_mm - ref.objective_mm),
        "time_of_peak_ref_s": ref.metrics.get("time_of_max_x_s", math.nan),
        "time_of_peak_split_s": spl.metrics.get("time_of_max_x_s", math.nan),
        **{
            f"window_{k}_rel_err_pct": 100.0 * abs(spl.metrics[w] / ref.metrics[w] - 1.0)
            if w in ref.metrics and w in spl.metrics and ref.metrics[w] > 0.0
            else math.nan
            for k, w in enumerate(WINDOWS)
        },
        "cpu_ref_s": ref_cpu,
        "cpu_split_s": spl_cpu,
    }
    return row


def jobs(n: int, n_variant: int) -> Iterator[Job]:
    """Every comparison: the box under each model, then the best-known designs."""
    for model in VARIANTS:
        own = VARIANT_TIMESTEP_S.get(model)
        # Both spin profiles over the large design; every other variant over a smaller one
        # (the designs, seeds and sizes of peak_times.py).
        count, seed = (n, 0) if model in ("default", "fixed_rate") else (n_variant, 1)
        box = designs(count, seed)
        # The split as proposed (6 ms, then 4 ms) wherever 4 ms is a step the model converges
        # at: not with friction (22 % at 4 ms) nor the kgf.s/mm dampers (diverges at C = 1.5).
        cases = [] if model in ("friction", "kgf_damping") else [("4ms", 4e-3)]
        if own is not None:
            cases.append(("own", own))
        for case, dt in cases:
            for i, design in enumerate(box):
                yield model, case, f"lhs{count}_seed{seed}", i, dt, design
    best = json.loads((REPO / "results" / "best_known.json").read_text())
    for i, problem in enumerate(sorted(best)):
        yield (
            "default",
            "4ms",
            f"best_known_{problem}",
            i,
            4e-3,
            make_design(best[problem]["design"]),
        )


def _read(path: Path) -> pd.DataFrame:
    if not path.exists():
        return pd.DataFrame(columns=KEY)
    runs = pd.read_csv(path)
    for column in ("reason_ref", "reason_split"):
        runs[column] = runs[column].fillna("")  # an ok run's empty reason, not a missing one
    return runs


def run_all(out: Path, todo: list[Job], workers: int) -> pd.DataFrame:
    """Simulate the jobs not yet in ``runs.csv``, appending each row as it comes."""
    path = out / "runs.csv"
    done = _read(path)
    have = set(map(tuple, done[KEY].astype(str).to_numpy())) if len(done) else set()
    left = [j for j in todo if tuple(map(str, j[:4])) not in have]
    print(f"{len(todo) - len(left)} comparisons in {path}, {len(left)} to run", flush=True)
    if left:
        with ProcessPoolExecutor(workers) as pool, path.open("a") as f:
            for k, row in enumerate(pool.map(one, left, chunksize=2), 1):
                pd.DataFrame([row]).to_csv(f, header=f.tell() == 0, index=False)
                f.flush()
                if k % 50 == 0:
                    print(f"  {k}/{len(left)}", flush=True)
    runs = _read(path)
    order = {j[:4]: k for k, j in enumerate(todo)}
    runs = runs[[tuple(r) in order for r in runs[KEY].itertuples(index=False)]]
    runs = runs.iloc[np.argsort([order[tuple(r)] for r in runs[KEY].itertuples(index=False)])]
    runs.to_csv(path, index=False)
    return runs.reset_index(drop=True)


def half_step(job: tuple[str, str, int, float, dict[str, float]]) -> dict[str, object]:
    """The objective of one design at half the fine step (no split)."""
    model, case, index, dt, design = job
    result = simulate(design, params_of(model), settings_of(dt / 2.0, False), timeseries=False)
    return {"model": model, "case": case, "index": index, "peak_half_mm": result.objective_mm}


def refine(out: Path, runs: pd.DataFrame, worst: int, workers: int) -> pd.DataFrame:
    """The designs the split moves most, against the reference's own step error.

    For each model and case, the ``worst`` designs of the box with the largest relative error
    are run once more at half the fine step; the split's error and the reference's own (both
    against that) say whether the split's error is more than the step's. Resumes from
    ``refine.csv``.
    """
    path = out / "refine.csv"
    lhs = runs[runs["source"].str.startswith("lhs") & runs["rel_err_pct"].notna()]
    top = lhs.sort_values("rel_err_pct", ascending=False).groupby(["model", "case"]).head(worst)
    done = pd.read_csv(path) if path.exists() else pd.DataFrame(columns=["model", "case", "index"])
    have = set(zip(done["model"], done["case"], done["index"], strict=True))
    todo = [
        (
            r.model,
            r.case,
            int(r.index),
            1e-3 * r.fine_step_ms,
            {n: float(getattr(r, n)) for n in DV_NAMES},
        )
        for r in top.itertuples(index=False)
        if (r.model, r.case, int(r.index)) not in have
    ]
    if todo:
        with ProcessPoolExecutor(workers) as pool:
            rows = list(pool.map(half_step, todo))
        done = pd.concat([done, pd.DataFrame(rows)], ignore_index=True)
        done.to_csv(path, index=False)
    merged = top.merge(done, on=["model", "case", "index"])
    merged["ref_err_vs_half_pct"] = (
        100.0 * (merged["peak_ref_mm"] / merged["peak_half_mm"] - 1.0).abs()
    )
    merged["split_err_vs_half_pct"] = (
        100.0 * (merged["peak_split_mm"] / merged["peak_half_mm"] - 1.0).abs()
    )
    rank = {name: k for k, name in enumerate(VARIANTS)}
    merged["rank"] = merged["model"].map(rank)
    merged = merged.sort_values(["rank", "case", "rel_err_pct"], ascending=[True, True, False])
    return merged.drop(columns="rank")


def timing(runs: pd.DataFrame, n_designs: int, repeats: int) -> pd.DataFrame:
    """CPU time of both settings on default-model designs that run ok, interleaved here."""
    ok = runs[
        (runs["model"] == "default")
        & (runs["case"] == "4ms")
        & runs["source"].str.startswith("lhs")
        & (runs["status_ref"] == "ok")
        & (runs["status_split"] == "ok")
    ].head(n_designs)
    params = params_of("default")
    rows = []
    for _, r in ok.iterrows():
        design = {name: float(r[name]) for name in DV_NAMES}
        times: dict[bool, list[float]] = {False: [], True: []}
        for k in range(repeats):
            for split in (False, True) if k % 2 == 0 else (True, False):
                times[split].append(_timed(design, params, settings_of(4e-3, split))[1])
        ref, spl = statistics.median(times[False]), statistics.median(times[True])
        rows.append(
            {"index": int(r["index"]), "cpu_ref_s": ref, "cpu_split_s": spl, "ratio": spl / ref}
        )
    return pd.DataFrame(rows)


def _pct(values: pd.Series, q: float) -> float:
    return float(np.percentile(values, q)) if len(values) else math.nan


def summarise(runs: pd.DataFrame) -> pd.DataFrame:
    """Per model and case: failures, changes of feasibility, the objective's relative error."""
    lhs = runs[runs["source"].str.startswith("lhs")]
    rows = []
    for (model, case), g in lhs.groupby(["model", "case"], sort=False):
        both = g[(g["status_ref"] == "ok") & (g["status_split"] == "ok")]
        err = both["rel_err_pct"]
        best = both[both["peak_ref_mm"] <= both["peak_ref_mm"].quantile(0.1)]
        kinds = g["reason_ref"].map(_kind) != g["reason_split"].map(_kind)
        rows.append(
            {
                "model": model,
                "case": case,
                "steps_ms": f"{g['coarse_step_ms'].iloc[0]:g}/{g['fine_step_ms'].iloc[0]:g}",
                "designs": len(g),
                "ok_ref": int((g["status_ref"] == "ok").sum()),
                "ok_split": int((g["status_split"] == "ok").sum()),
                "status_changed": int((g["status_ref"] != g["status_split"]).sum()),
                "failure_kind_changed": int(kinds.sum()),
                "median_err_pct": _pct(err, 50),
                "p99_err_pct": _pct(err, 99),
                "max_err_pct": float(err.max()) if len(err) else math.nan,
                "over_0.1pct": int((err > 0.1).sum()),
                f"max_err_C>={NEAR_OPTIMUM_C:g}_pct": float(
                    both.loc[both["C"] >= NEAR_OPTIMUM_C, "rel_err_pct"].max()
                ),
                "max_err_best_decile_pct": float(best["rel_err_pct"].max()),
                "max_abs_err_mm": float(both["abs_err_mm"].max()),
                "max_window_err_pct": float(both[WINDOW_ERRS].max().max()),
                "peaks_before_switch": int((both["time_of_peak_ref_s"] < SWITCH_S).sum()),
                "max_err_peak_before_pct": float(
                    both.loc[both["time_of_peak_ref_s"] < SWITCH_S, "rel_err_pct"].max()
                ),
                "max_err_peak_after_pct": float(
                    both.loc[both["time_of_peak_ref_s"] >= SWITCH_S, "rel_err_pct"].max()
                ),
            }
        )
    return pd.DataFrame(rows)


def _commit() -> str:
    try:
        out = subprocess.run(
            ["git", "-C", str(REPO), "rev-parse", "--short", "HEAD"],
            capture_output=True,
            text=True,
            check=True,
        )
        return out.stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--n", type=int, default=300)
    parser.add_argument("--n-variant", type=int, default=40)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--timing-designs", type=int, default=20)
    parser.add_argument("--timing-repeats", type=int, default=5)
    parser.add_argument("--refine-worst", type=int, default=5)
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    runs = run_all(args.out, list(jobs(args.n, args.n_variant)), args.workers)
    table = summarise(runs)
    refined = refine(args.out, runs, args.refine_worst, args.workers)
    cost = timing(runs, args.timing_designs, args.timing_repeats)
    cost.to_csv(args.out / "timing.csv", index=False)
    ok = runs[(runs["status_ref"] == "ok") & (runs["status_split"] == "ok")]
    pool_ratio = (ok["cpu_split_s"] / ok["cpu_ref_s"]).groupby(
        [ok["model"], ok["case"]], sort=False
    )
    best = runs[runs["source"].str.startswith("best_known")]
    lhs = runs[runs["source"].str.startswith("lhs")]
    changed = lhs[lhs["status_ref"] != lhs["status_split"]]
    both = lhs[(lhs["status_ref"] == "ok") & (lhs["status_split"] == "ok")]
    windows = both.groupby(["model", "case"], sort=False)[WINDOW_ERRS].max()
    windows.columns = [f"w{k} (s {20 * k}-{20 * k + 20})" for k in range(X_PEAK_WINDOWS)]
    with pd.option_context("display.width", 250, "display.max_columns", 30):
        lines = [
            "$ .venv/bin/python results/split_step/split_step.py --out results/split_step "
            f"--n {args.n} --n-variant {args.n_variant} --workers {args.workers} "
            f"--timing-designs {args.timing_designs} --timing-repeats {args.timing_repeats} "
            f"--refine-worst {args.refine_worst}",
            f"(at {_commit()}; this invocation {time.perf_counter() - started:.0f} s)",
            "",
            f"split: RK4 at {COARSE_FACTOR:g}x the step until {SWITCH_S:g} s, then the step; "
            "reference: the step throughout. Relative error |split / reference - 1| of the "
            "objective (peak |X|), in %, over the designs that end ok under both:",
            "",
            table.to_string(index=False, float_format=lambda v: f"{v:.4g}"),
            "",
            "largest relative error (%) of each X-peak window (the composite's outputs; 20 s "
            "each of a 120 s run):",
            "",
            windows.to_string(float_format=lambda v: f"{v:.3g}"),
            "",
            "designs whose feasibility changed:",
            changed[KEY + ["reason_ref", "reason_split"]].to_string(index=False)
            if len(changed)
            else "  none",
            "",
            f"the {args.refine_worst} designs per model and case that the split moves most, "
            "against half the fine step (no split): the reference's own error beside the "
            "split's (%):",
            refined[
                [
                    "model",
                    "case",
                    "index",
                    "time_of_peak_ref_s",
                    "rel_err_pct",
                    "ref_err_vs_half_pct",
                    "split_err_vs_half_pct",
                ]
            ].to_string(index=False, float_format=lambda v: f"{v:.4g}"),
            "",
            "best-known designs (default model, 6/4 ms against 4 ms):",
            best[
                ["source", "peak_ref_mm", "peak_split_mm", "rel_err_pct", "time_of_peak_ref_s"]
            ].to_string(index=False, float_format=lambda v: f"{v:.6g}"),
            "",
            f"cost, default model, 4 ms: thread CPU time of split / reference, {len(cost)} designs "
            f"x {args.timing_repeats} repeats interleaved in one process (medians per design):",
            f"  median {cost['ratio'].median():.3f}, range {cost['ratio'].min():.3f}-"
            f"{cost['ratio'].max():.3f}; reference median {cost['cpu_ref_s'].median():.3f} s, "
            f"split {cost['cpu_split_s'].median():.3f} s per run; steps 26250 / 30000 = 0.875",
            "cost in the pool's workers (each design's two runs back to back, every ok design), "
            "median ratio per model and case:",
            pool_ratio.median().to_string(float_format=lambda v: f"{v:.3f}"),
        ]
    (args.out / "summary.txt").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
