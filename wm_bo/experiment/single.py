"""One design: simulate it into a folder (summary, time series) or export its MJCF.

The folder's plot (Fig 8) is drawn from those files by
:func:`wm_bo.experiment.run_figures.figures_for_dir`.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from wm_bo.design_space import design_text, make_design
from wm_bo.errors import UserInputError
from wm_bo.experiment.records import SimulationSummary
from wm_bo.experiment.store import (
    HISTORY,
    RUN_CONFIG,
    OutputFolderError,
    RunMismatchError,
    writable_folder,
)
from wm_bo.files import atomic_write
from wm_bo.washer.model import SolverSettings, build_model
from wm_bo.washer.parameters import DEFAULT_PARAMETERS, WasherParameters
from wm_bo.washer.simulate import SimulationResult, SimulationSettings, simulate

SUMMARY = "summary.json"
TIMESERIES = "timeseries.csv"
RESPONSE_PLOT = "response.png"


def simulate_to_dir(
    values: Mapping[str, float] | None,
    out_dir: str | Path,
    *,
    settings: SimulationSettings | None = None,
    params: WasherParameters = DEFAULT_PARAMETERS,
    force: bool = False,
) -> SimulationResult:
    """Simulate a design and write ``summary.json`` and ``timeseries.csv``.

    A folder that holds this design simulated with these settings is written again (a
    rerun); one that holds another design or other settings is refused unless ``force``.

    Args:
        values: DV name to value (Table 1 units); missing DVs are nominal.
        out_dir: Output folder (created if missing).
        settings: Simulation settings (default: the paper's 120 s run).
        params: Model constants.
        force: Replace a folder that holds another design's simulation.

    Returns:
        The simulation result (``status`` may be ``"failed"``; the files are written anyway).

    Raises:
        DesignError: for an unknown DV, an out-of-range value or an infeasible geometry.
        RunMismatchError: if ``out_dir`` holds an ``optimize`` run, or (without ``force``)
            another design's or other settings' simulation.

    """
    settings = settings or SimulationSettings()
    out = Path(out_dir)
    if (out / HISTORY).exists() or (out / RUN_CONFIG).exists():
        # An optimize run's folder: its summary.json would be overwritten.
        raise RunMismatchError(f"--out {out} holds an optimize run; allowed: a new --out")
    run_settings = {
        "duration_s": settings.duration,
        "timestep_s": settings.solver.timestep,
        "integrator": settings.solver.integrator,
        "damping_unit": params.damping_unit,
        "spin_profile": params.spin_profile,
    }
    if settings.split_step:
        # Only when on, so that the summaries written before the setting still match a rerun.
        run_settings["coarse_timestep_s"] = settings.coarse_timestep_s
        run_settings["coarse_until_s"] = settings.coarse_until_s
    if not force and (out / SUMMARY).exists():
        _check_same(out, make_design(values), run_settings)
    result = simulate(values, params, settings)
    out.mkdir(parents=True, exist_ok=True)
    SimulationSummary.from_dict({**result.to_dict(), "settings": run_settings}).write(out / SUMMARY)
    series = result.timeseries
    assert series is not None  # simulate() was asked for it
    atomic_write(out / TIMESERIES, lambda p: series.to_csv(p, index=False))
    return result


def _check_same(out: Path, design: Mapping[str, float], settings: Mapping[str, Any]) -> None:
    """Refuse ``out`` if its ``summary.json`` is of another design or other settings."""
    allowed = "allowed: the same design and settings (a rerun), a new --out, or --force"
    try:
        stored = SimulationSummary.from_json(out / SUMMARY)
    except UserInputError:
        raise RunMismatchError(
            f"--out {out} holds a {SUMMARY} that is not a simulation's; {allowed}"
        ) from None
    changed = [
        f"{name} = {stored.design.get(name)!r} there, {value!r} here"
        for name, value in design.items()
        if stored.design.get(name) != value
    ]
    changed += [
        f"{key} = {stored.settings.get(key)!r} there, {value!r} here"
        for key, value in settings.items()
        if stored.settings.get(key) != value
    ]
    # A key that only some runs write (the split step's) is a difference when it is gone too.
    changed += [
        f"{key} = {value!r} there, not set here"
        for key, value in stored.settings.items()
        if key not in settings
    ]
    if changed:
        raise RunMismatchError(
            f"--out {out} holds another simulation ({'; '.join(changed[:3])}); {allowed}"
        )


def export_mjcf(
    values: Mapping[str, float] | None,
    path: str | Path,
    *,
    params: WasherParameters = DEFAULT_PARAMETERS,
    solver: SolverSettings | None = None,
) -> Path:
    """Write the exact MJCF model (options included) that :func:`simulate` runs for a design.

    The file is :attr:`WasherModel.mjcf` after an XML comment (:func:`mjcf_header`) that names
    the design and says what the file lacks: the spin profile, which the simulation sets as the
    drum servo's target speed at every step, so that in MuJoCo's viewer the drum stands still.

    Raises:
        DesignError: for an unknown DV, an out-of-range value or an infeasible geometry.
        OutputFolderError: if ``path`` is a folder, or its folder cannot be written.

    """
    wm = build_model(make_design(values), params, solver or SolverSettings())
    path = Path(path)
    if path.is_dir() or not path.name:
        raise OutputFolderError(
            f"--out {str(path)!r} is a folder; allowed: the path of the MJCF file to write"
        )
    writable_folder(path.parent)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(mjcf_header(wm.design) + wm.mjcf)
    return path


def mjcf_header(design: Mapping[str, float]) -> str:
    """The XML comment at the top of an exported MJCF file (it ends in a newline)."""
    # "--" may not appear inside an XML comment; no design text has one.
    items = list(design.items())
    chunks = [dict(items[i : i + 5]) for i in range(0, len(items), 5)]
    lines = "\n".join(f"     {design_text(chunk)}" for chunk in chunks)
    return (
        "<!-- wm-bo export: the MuJoCo model that wm-bo simulate runs for the design\n"
        f"{lines}.\n"
        "     The spin profile is not in this file: a simulation sets the drum servo's target\n"
        "     speed (actuator drum_servo, ctrl in rad/s) at every step from\n"
        "     wm_bo.washer.spin.speed_rpm, so in MuJoCo's viewer the drum stands still until\n"
        "     that control is set (the viewer's Control panel). -->\n"
    )
