"""The drum's speed profile over a spin-up run (the paper's Fig 3).

The speed rises monotonically from rest: through the knots of ``params.spin_knots`` (a
distribution phase near 100 rpm), then linearly at the fixed rate ``params.ramp_rate_rpm_s`` up
to the target speed W, and holds W to the end. A fixed rate (not a fixed ramp duration) is what
washer controllers use (a preset slope), so W does not change how fast the drum crosses the
suspension's resonances; see ``docs/model.md``.
"""

from __future__ import annotations

import numpy as np

from wm_bo.washer.parameters import WasherParameters

RPM_TO_RAD_S = 2.0 * np.pi / 60.0


def profile_knots(w_rpm: float, params: WasherParameters) -> tuple[np.ndarray, np.ndarray]:
    """Breakpoints ``(times s, speeds rpm)`` of the piecewise-linear profile up to speed W.

    Raises:
        ValueError: if W is not above the last knot's speed, or is not reached within
            ``params.duration``.

    """
    t_knots = np.array([k[0] for k in params.spin_knots], dtype=float)
    w_knots = np.array([k[1] for k in params.spin_knots], dtype=float)
    if w_rpm <= w_knots[-1]:
        raise ValueError(f"W={w_rpm:g} rpm must exceed the profile's last knot {w_knots[-1]:g} rpm")
    t_reach = t_knots[-1] + (w_rpm - w_knots[-1]) / params.ramp_rate_rpm_s
    if t_reach > params.duration:
        raise ValueError(
            f"W={w_rpm:g} rpm is not reached within {params.duration:g} s at "
            f"{params.ramp_rate_rpm_s:g} rpm/s"
        )
    return np.append(t_knots, t_reach), np.append(w_knots, w_rpm)


def speed_rpm(t: np.ndarray, w_rpm: float, params: WasherParameters) -> np.ndarray:
    """Drum speed (rpm) at times ``t`` (s, any shape) for target speed ``w_rpm``."""
    tk, wk = profile_knots(w_rpm, params)
    return np.interp(np.asarray(t, dtype=float), tk, wk, right=w_rpm)
