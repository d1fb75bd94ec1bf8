"""Evidence for the reading of Table 1's damping unit (DESIGN.md's trap; docs/model.md).

For both readings (N*s/mm, the plausibility reading; kgf*s/mm, Table 1 read literally) and
C at its nominal 0.5 and upper bound 1.5: modal damping ratios of the suspension (from the
independent linear model), the standard run's max |dX| and the dampers' peak force.

    .venv/bin/python results/damping_units/damping_units.py
"""

from __future__ import annotations

import numpy as np

from wm_bo.design_space import make_design
from wm_bo.experiment.variants import variant_settings
from wm_bo.washer.linear import linear_model
from wm_bo.washer.parameters import DAMPING_UNITS, DEFAULT_PARAMETERS
from wm_bo.washer.simulate import SimulationSettings, simulate


def modal_damping(design, params) -> tuple[list[str], int]:
    """Underdamped modes as "f Hz / zeta" strings, and the number of overdamped roots."""
    freq_hz, zeta = linear_model(design, params).damped_modes()
    modes = [f"{f:.2f} Hz/{z:.2f}" for f, z in zip(freq_hz, zeta, strict=True) if f > 0]
    return modes, int(np.sum(freq_hz == 0))


def main() -> None:
    for unit in DAMPING_UNITS:
        params = DEFAULT_PARAMETERS.with_(damping_unit=unit)
        # The literal reading's stiff dampers need the kgf_damping variant's finer step.
        settings = SimulationSettings()
        if unit != DEFAULT_PARAMETERS.damping_unit:
            settings = variant_settings(settings, "kgf_damping")
        for c in (0.5, 1.5):
            design = make_design({"C": c})
            modes, overdamped = modal_damping(design, params)
            res = simulate(design, params, settings, timeseries=False)
            if res.status != "ok":
                print(f"{unit:9s} C={c}: failed at dt = {settings.solver.timestep} s: {res.reason}")
                continue
            peak = max(v for k, v in res.metrics.items() if k.startswith("peak_damper_"))
            print(
                f"{unit:9s} C={c}: {c * params.damping_factor:7.0f} N*s/m per damper | "
                f"modes (f/zeta) {', '.join(modes)}; {overdamped} overdamped roots | "
                f"max|dX| {res.objective_mm:6.2f} mm | peak damper force {peak:6.0f} N | "
                f"steady X {res.metrics['steady_x_amplitude_mm']:.2f} mm"
            )


if __name__ == "__main__":
    main()
