"""The linear model's account of a response: the critical mode and the forcing at a speed.

The reports (``REPORT.md`` of ``wm-bo reproduce`` and ``wm-bo variants``) explain each Fig 9
direction with these numbers, computed in the run that writes them.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import pandas as pd

from wm_bo.design_space import DV_BY_NAME, DV_NAMES, make_design
from wm_bo.washer.linear import linear_model, unbalance_response
from wm_bo.washer.parameters import WasherParameters
from wm_bo.washer.spin import speed_rpm

RPM_PER_HZ = 60.0


def critical_mode(
    design: Mapping[str, float], params: WasherParameters, speed: float
) -> tuple[float, float]:
    """The linear model's damped mode that amplifies most at ``speed`` (rpm).

    Each oscillating mode is taken as a single degree of freedom: its amplification at the
    speed is 1 / sqrt((1 - r^2)^2 + (2 zeta r)^2), r = speed / its frequency. The mode nearest
    in frequency alone could be a heavily damped one beside a lightly damped one at nearly the
    same frequency (two modes at 116 rpm with zeta 0.13 and 0.70 at DFR's lower bound), and
    would then not follow one mode from a DV's lower to its upper bound.

    Returns:
        ``(frequency rpm, zeta)``.

    """
    freq_hz, zeta = linear_model(design, params).damped_modes()
    oscillating = freq_hz > 0
    freq_rpm, zeta = freq_hz[oscillating] * RPM_PER_HZ, zeta[oscillating]
    r = speed / freq_rpm
    amplification = 1.0 / np.sqrt((1.0 - r**2) ** 2 + (2.0 * zeta * r) ** 2)
    i = int(np.argmax(amplification))
    return float(freq_rpm[i]), float(zeta[i])


def mechanism(
    design: Mapping[str, float], params: WasherParameters, speed: float
) -> dict[str, float]:
    """The linear model's account of a design's response at drum speed ``speed`` (rpm).

    Returns:
        ``mode_rpm``, ``mode_zeta`` (the damped mode that amplifies most at the speed),
        ``steady_x_mm`` (the steady X amplitude of the front-top sensor at that speed,
        viscous dampers only) and
        ``gravity_share`` (the weight's part of the two forcings' X responses,
        ``|x_g| / (|x_c| + |x_g|)``).

    """
    mode, zeta = critical_mode(design, params, speed)
    x_c = abs(unbalance_response(design, params, speed_rpm=speed, forcing=("centrifugal",))[0])
    x_g = abs(unbalance_response(design, params, speed_rpm=speed, forcing=("gravity",))[0])
    x = abs(unbalance_response(design, params, speed_rpm=speed)[0])
    return {
        "mode_rpm": mode,
        "mode_zeta": zeta,
        "steady_x_mm": float(x),
        "gravity_share": float(x_g / (x_c + x_g)),
    }


def mechanism_table(params: WasherParameters, speed: float) -> pd.DataFrame:
    """:func:`mechanism` at each DV's lower and upper bound (the rest nominal), by DV."""
    rows = {}
    for name in DV_NAMES:
        dv = DV_BY_NAME[name]
        lo, hi = (mechanism(make_design({name: v}), params, speed) for v in (dv.lower, dv.upper))
        rows[name] = {f"{k}_{end}": v for end, m in (("lo", lo), ("hi", hi)) for k, v in m.items()}
    return pd.DataFrame.from_dict(rows, orient="index")


def mechanism_text(name: str, row: pd.Series) -> str:
    """One line: what the linear model says moves between a DV's bounds."""
    return (
        f"{name}: the mode that the peak speed excites most {row['mode_rpm_lo']:.0f} -> "
        f"{row['mode_rpm_hi']:.0f} rpm, its damping ratio {row['mode_zeta_lo']:.3f} -> "
        f"{row['mode_zeta_hi']:.3f}; "
        f"steady |X| at the peak speed {row['steady_x_mm_lo']:.2f} -> "
        f"{row['steady_x_mm_hi']:.2f} mm, the weight's share of the forcing "
        f"{row['gravity_share_lo']:.2f} -> {row['gravity_share_hi']:.2f}"
    )


def peak_speed(result_metrics: Mapping[str, float], w: float, params: WasherParameters) -> float:
    """Drum speed (rpm) at the time of the largest |X|."""
    return float(speed_rpm(np.array([result_metrics["time_of_max_x_s"]]), w, params)[0])
