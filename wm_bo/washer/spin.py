"""The drum's speed profile over a spin-up run (the paper's Fig 3), a documented family.

The speed rises monotonically from rest. With ``params.distribution_phase`` it first follows the
knots of ``params.spin_knots`` (a laundry-distribution phase near 100 rpm); then it ramps to the
target speed W and holds W to the end. ``params.spin_profile`` picks the ramp:

- ``"fixed_duration"`` (default): W is reached at the fixed time ``params.ramp_end_s`` whatever W
  is, along Adams' ``STEP`` (a cubic with zero slope at both ends), so W sets how fast the drum
  crosses the suspension's resonances. This is how the paper's evidence reads (W acts on the
  transient peak in its Fig 9 and Fig 12a; ``docs/model.md``, "Spin profile").
- ``"fixed_rate"``: a straight ramp at the preset slope ``params.ramp_rate_rpm_s``, as washer
  controllers set it; the history below W is then the same for every W.
"""

from __future__ import annotations

import numpy as np

from wm_bo.washer.parameters import WasherParameters

RPM_TO_RAD_S = 2.0 * np.pi / 60.0


def distribution_knots(params: WasherParameters) -> tuple[np.ndarray, np.ndarray]:
    """Breakpoints ``(times s, speeds rpm)`` before the ramp: the distribution phase or rest."""
    if not params.distribution_phase:
        return np.zeros(1), np.zeros(1)
    knots = np.asarray(params.spin_knots, dtype=float)
    return knots[:, 0], knots[:, 1]


def ramp_end_time(w_rpm: float, params: WasherParameters) -> float:
    """Time (s) at which the profile reaches W.

    Raises:
        ValueError: if W is not above the distribution phase's last speed.

    """
    t_knots, w_knots = distribution_knots(params)
    if w_rpm <= w_knots[-1]:
        raise ValueError(f"W={w_rpm:g} rpm must exceed the profile's last knot {w_knots[-1]:g} rpm")
    if params.spin_profile == "fixed_rate":
        return float(t_knots[-1] + (w_rpm - w_knots[-1]) / params.ramp_rate_rpm_s)
    return params.ramp_end_s


def adams_step(t: np.ndarray, t0: float, h0: float, t1: float, h1: float) -> np.ndarray:
    """Adams' ``STEP(t, t0, h0, t1, h1)``: a cubic from ``h0`` at ``t0`` to ``h1`` at ``t1``.

    Constant outside ``[t0, t1]``; slope zero at both ends (MSC Adams' function reference).
    """
    s = np.clip((np.asarray(t, dtype=float) - t0) / (t1 - t0), 0.0, 1.0)
    return h0 + (h1 - h0) * s * s * (3.0 - 2.0 * s)


def speed_rpm(t: np.ndarray, w_rpm: float, params: WasherParameters) -> np.ndarray:
    """Drum speed (rpm) at times ``t`` (s, any shape) for target speed ``w_rpm``."""
    t = np.asarray(t, dtype=float)
    t_knots, w_knots = distribution_knots(params)
    t_end = ramp_end_time(w_rpm, params)
    early = np.interp(t, t_knots, w_knots)
    if params.spin_profile == "fixed_rate":
        ramp = np.interp(t, [t_knots[-1], t_end], [w_knots[-1], w_rpm])
    else:
        ramp = adams_step(t, t_knots[-1], w_knots[-1], t_end, w_rpm)
    return np.where(t <= t_knots[-1], early, ramp)
