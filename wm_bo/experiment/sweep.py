"""The one-at-a-time parametric analysis of the paper's Fig 9.

Each of the nine DVs is set to the normalised levels 0, 0.25, 0.5, 0.75 and 1 of its range
with every other DV nominal; the simulations run in parallel through an evaluator.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from tqdm.auto import tqdm

from wm_bo.design_space import DV_BY_NAME, DV_NAMES, make_design
from wm_bo.evaluators import Evaluator, SerialEvaluator
from wm_bo.experiment.store import made_with, made_with_path, write_json
from wm_bo.files import atomic_write
from wm_bo.objective import Evaluation, evaluate_design, failed_evaluation
from wm_bo.washer.parameters import DEFAULT_PARAMETERS, WasherParameters
from wm_bo.washer.simulate import SimulationSettings

LEVELS: tuple[float, ...] = (0.0, 0.25, 0.5, 0.75, 1.0)
SWEEP_CSV = "sweep.csv"
SWEEP_PLOT = "sweep.png"

# The paper's reading of its Fig 9: max X grows with these DVs ...
PAPER_TRENDS: dict[str, str] = {
    **dict.fromkeys(("W", "K", "DFR", "DRR", "FA"), "grows"),
    # ... and falls with these.
    **dict.fromkeys(("A", "RA", "MD", "C"), "falls"),
}


def sweep_designs(
    dvs: Sequence[str] = DV_NAMES, levels: Sequence[float] = LEVELS
) -> list[tuple[str, float, dict[str, float]]]:
    """``(dv, level, full design)`` for each DV at each normalised level, the rest nominal."""
    return [
        (name, float(u), make_design({name: DV_BY_NAME[name].from_unit(u)}))
        for name in dvs
        for u in levels
    ]


def run_sweep(
    out_dir: str | Path,
    *,
    settings: SimulationSettings | None = None,
    params: WasherParameters = DEFAULT_PARAMETERS,
    evaluator: Evaluator | None = None,
    dvs: Sequence[str] = DV_NAMES,
    levels: Sequence[float] = LEVELS,
    progress: bool = True,
) -> pd.DataFrame:
    """Run the sweep and write ``sweep.csv`` (``figures_for_dir`` draws Fig 9 from it).

    Beside it, ``sweep.made_with.json`` records the settings and model it was made with
    (:func:`~wm_bo.experiment.store.made_with`), which ``reproduce`` and ``variants`` check
    before they reuse a sweep. An older record is deleted first and the new one written just
    after the table, so a record always describes the table beside it: a sweep stopped in
    between leaves a table without one, which is refused, never reused as made otherwise.

    Returns:
        One row per simulation: ``dv, level, value, objective_mm, status, reason``, the
        sensor's ``max_abs_y_mm``/``max_abs_z_mm``, the dampers' floor-end Z (mm) and
        ``sim_time_s``.

    """
    evaluator = evaluator or SerialEvaluator()
    settings = settings or SimulationSettings()
    out = Path(out_dir)
    record = made_with_path(out / SWEEP_CSV)
    record.unlink(missing_ok=True)
    points = sweep_designs(dvs, levels)
    fn = partial(evaluate_design, params=params, settings=settings)
    # A design lost to a dead or hung worker is a failed row with its reason, not a lost sweep.
    results = evaluator.imap(fn, [design for _, _, design in points], failed=failed_evaluation)
    bar = tqdm(
        zip(points, results, strict=True), total=len(points), disable=not progress, desc="sweep"
    )
    rows = [_row(name, level, design, ev) for (name, level, design), ev in bar]
    sweep = pd.DataFrame(rows)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write(out / SWEEP_CSV, lambda p: sweep.to_csv(p, index=False))
    write_json(record, made_with(settings, params))
    return sweep


SWEEP_METRICS = ("max_abs_y_mm", "max_abs_z_mm", "front_damper_z_mm", "rear_damper_z_mm")
"""The metrics a sweep row carries besides the objective (NaN where the simulation failed)."""


def _row(name: str, level: float, design: Mapping[str, float], ev: Evaluation) -> dict[str, Any]:
    """The ``sweep.csv`` row of DV ``name`` at ``level``, simulated as ``ev``."""
    return {
        "dv": name,
        "level": level,
        "value": design[name],
        "objective_mm": ev.objective_mm,
        "status": ev.status,
        "reason": ev.reason,
        **{k: ev.metrics.get(k, np.nan) for k in SWEEP_METRICS},
        "sim_time_s": ev.sim_time_s,
    }


def trend_directions(sweep: pd.DataFrame) -> pd.DataFrame:
    """Each DV's effect on max |X| in a sweep, beside the paper's reading of Fig 9.

    Returns:
        Indexed by DV: ``direction`` ("grows"/"falls"/"flat": the sign of the least-squares
        slope over the levels that ran; "mixed" where the values are not monotone and the
        slope's sign is not that of ``change_mm``, a zig-zag with no direction; "failed" with
        fewer than two), ``monotone``, ``change_mm`` (the value at the highest level that ran
        minus that at the lowest: level 1 minus level 0 unless one of them failed), the
        ``paper`` direction and whether they ``agree``.

    """
    out = {}
    for key, g in sweep.groupby("dv", sort=False):
        name = str(key)
        g = g.sort_values("level")
        y = g["objective_mm"].to_numpy(float)
        ok = np.isfinite(y)
        slope = np.polyfit(g["level"].to_numpy(float)[ok], y[ok], 1)[0] if ok.sum() > 1 else 0.0
        # A DV with no effect at all (W before the drum reaches it) is "flat", not a trend;
        # steps at rounding level count as no change.
        scale = np.abs(y[ok]).max() if ok.any() else 0.0
        steps = np.diff(y[ok])
        steps[np.abs(steps) <= 1e-9 * scale] = 0.0
        monotone = bool((steps >= 0).all() or (steps <= 0).all())
        change = float(y[ok][-1] - y[ok][0]) if ok.any() else np.nan
        if ok.sum() < 2:
            direction = "failed"  # too few runs that did not fail to show a direction
        elif abs(slope) <= 1e-9 * scale:
            direction = "flat"
        elif not monotone and np.sign(slope) != np.sign(change):
            direction = "mixed"
        else:
            direction = "grows" if slope > 0 else "falls"
        out[name] = {
            "direction": direction,
            "monotone": monotone,
            "change_mm": change,
            "paper": PAPER_TRENDS.get(name, ""),
            "agree": direction == PAPER_TRENDS.get(name, ""),
        }
    return pd.DataFrame.from_dict(out, orient="index")
