"""What each of the model's open constants does to the standard design's peak.

The paper leaves masses, attachment points and more open; ``docs/model.md`` gives each of our
values a source where one exists. For every open constant this module perturbs it by +-10 %
(each component of a point separately; an absolute step for a constant that is zero) and
simulates the standard design: the change of its peak max |X| and the elasticity
(relative change of the peak over relative change of the constant) are the sensitivity result
for a constant that has no source.
"""

from __future__ import annotations

import dataclasses
from functools import partial

import numpy as np
import pandas as pd

from wm_bo.design_space import nominal_design
from wm_bo.evaluators import Evaluator, SerialEvaluator
from wm_bo.objective import Evaluation, evaluate_design, failed_evaluation
from wm_bo.washer.parameters import WasherParameters
from wm_bo.washer.simulate import SimulationSettings

# Our choices (docs/model.md), as WasherParameters fields; the paper fixes the rest.
OPEN_CONSTANTS: tuple[str, ...] = (
    "tub_mass",
    "tub_size",
    "motor_mass",
    "motor_size",
    "drum_mass",
    "drum_size",
    "drum_axial",
    "unbalance_mass",
    "unbalance_radius",
    "unbalance_axial",
    "unbalance_size",
    "cw_front_axial",
    "cw_front_radial",
    "cw_front_section",
    "cw_rear_axial",
    "cw_rear_radial",
    "cw_rear_volume",
    "cw_rear_section",
    "spring_cabinet",
    "front_damper_floor",
    "rear_damper_floor",
    "front_damper_z_nominal",
    "rear_damper_z_nominal",
    "sensor_axial",
    "sensor_radial",
    "servo_gain",
    "spring_damping",
)
RELATIVE_STEP = 0.10
ABSOLUTE_STEPS = {"spring_damping": 50.0}  # N*s/m per spring, for a constant that is 0


def perturbations(params: WasherParameters) -> list[tuple[str, float, float, WasherParameters]]:
    """``(label, value, perturbed value, params)`` for every open constant, -10 % and +10 %."""
    out = []
    for name in OPEN_CONSTANTS:
        value = getattr(params, name)
        components: list[tuple[str, int | None, float]] = (
            [(name, None, float(value))]
            if isinstance(value, int | float)
            else [(f"{name}[{i}]", i, float(v)) for i, v in enumerate(value)]
        )
        for label, index, base in components:
            steps = (
                (ABSOLUTE_STEPS[name],)
                if name in ABSOLUTE_STEPS
                else (-RELATIVE_STEP * base, RELATIVE_STEP * base)
            )
            for step in steps:
                new = base + step
                if index is None:
                    changed = params.with_(**{name: new})
                else:
                    changed = params.with_(
                        **{name: tuple(new if i == index else v for i, v in enumerate(value))}
                    )
                out.append((label, base, new, changed))
    return out


def _evaluate(params: WasherParameters, settings: SimulationSettings) -> Evaluation:
    """The standard design under ``params`` (module level: picklable for process pools)."""
    return evaluate_design(nominal_design(), params, settings)


def _lost(params: WasherParameters, reason: str, elapsed_s: float) -> Evaluation:
    """The standard design's record when its worker died or hung: failed, with the reason."""
    return failed_evaluation(nominal_design(), reason, elapsed_s)


def constant_sensitivity(
    params: WasherParameters,
    settings: SimulationSettings,
    evaluator: Evaluator | None = None,
) -> pd.DataFrame:
    """The standard design's peak under each open constant's -10 % and +10 %.

    Returns:
        One row per perturbation: ``constant, value, perturbed, peak_mm, change_pct,
        elasticity, status, reason``, and a first row ``baseline``.

    """
    evaluator = evaluator or SerialEvaluator()
    cases = perturbations(params)
    all_params = [params] + [p for *_, p in cases]
    results = list(evaluator.imap(partial(_evaluate, settings=settings), all_params, failed=_lost))
    base = results[0].objective_mm
    rows = [
        {
            "constant": "baseline",
            "value": np.nan,
            "perturbed": np.nan,
            "peak_mm": base,
            "change_pct": 0.0,
            "elasticity": np.nan,
            "status": results[0].status,
            "reason": results[0].reason,
        }
    ]
    for (label, value, new, _), ev in zip(cases, results[1:], strict=True):
        change = ev.objective_mm / base - 1.0
        rel = (new - value) / value if value else np.nan
        rows.append(
            {
                "constant": label,
                "value": value,
                "perturbed": new,
                "peak_mm": ev.objective_mm,
                "change_pct": 100.0 * change,
                "elasticity": change / rel if rel else np.nan,
                "status": ev.status,
                "reason": ev.reason,
            }
        )
    return pd.DataFrame(rows)


def unbounded(settings: SimulationSettings, limit_mm: float) -> SimulationSettings:
    """``settings`` with the collision bounds lifted to ``limit_mm``."""
    return dataclasses.replace(settings, max_displacement_mm=limit_mm, max_lateral_mm=limit_mm)
