"""A run's stored fingerprint (``config.json``), migrated from the schema it was written in.

A run folder's ``config.json`` is what its history depends on: for ``wm-bo optimize`` (and a
wm-bo method on a washer problem) the run config's
:meth:`~wm_bo.experiment.config.ExperimentConfig.result_fields`, for any other study run
``{"problem", "method", "seed"}`` (:func:`wm_bo.experiment.study_run.run_fingerprint`). Both
write the settings that differ from the defaults of a schema version
(:data:`~wm_bo.bo.settings.SETTINGS_SCHEMA`) and the version as ``"schema"``.

:func:`migrate` turns a fingerprint of any version into the current one, so that a resumed or
reused run compares like with like. Version 1, written before the version was, has no
``"schema"`` key: every GA and GP option written out, the options added later left out when
off, a method's wm-bo settings as fields of its own (``acq_options``, ``centre``,
``gp_options``, …). ``tests/experiment/test_fingerprints.py`` migrates every committed run.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from wm_bo.bo.settings import SETTINGS_SCHEMA, BOSettings
from wm_bo.experiment.config import SimulationConfig


def migrate(stored: Any) -> Any:
    """``stored`` (a run's ``config.json``) in the current schema; anything else as it is.

    A fingerprint of an unknown shape is returned unchanged: the caller's comparison then
    names what differs.
    """
    if not isinstance(stored, Mapping) or stored.get("schema") == SETTINGS_SCHEMA:
        return stored
    if "schema" in stored:
        return stored  # a newer (or damaged) record: compared as it is, and so refused
    if "bo" in stored:
        return {"schema": SETTINGS_SCHEMA, **_run_config_v1(stored)}
    if "method" in stored and "problem" in stored:
        out = dict(stored)
        if isinstance(stored["method"], Mapping):
            out["method"] = _method_v1(stored["method"])
        problem = stored["problem"]
        if isinstance(problem, Mapping) and isinstance(problem.get("washer"), Mapping):
            out["problem"] = {**problem, "washer": _run_config_v1(problem["washer"])}
        return {"schema": SETTINGS_SCHEMA, **out}
    return stored


def _run_config_v1(stored: Mapping[str, Any]) -> dict[str, Any]:
    """A version-1 run config's result fields, as the current ``result_fields`` writes them."""
    out = dict(stored)
    bo = dict(stored.get("bo") or {})
    include_standard = bo.pop("include_standard", False)
    try:
        bo = BOSettings(**bo).fingerprint()
    except (TypeError, ValueError):
        return out  # not a version-1 record after all: compared as it is
    if include_standard:
        bo["include_standard"] = True
    out["bo"] = bo
    simulation = stored.get("simulation")
    if isinstance(simulation, Mapping):
        defaults = SimulationConfig.defaults()
        out["simulation"] = {k: v for k, v in simulation.items() if defaults.get(k) != v}
    return out


_V1_SETTINGS = {
    "acquisition": "acquisition",
    "q": "q",
    "acq_options": "acquisition_options",
    "trust_region": "trust_region",
    "gp_options": "gp",
}
"""A version-1 method's wm-bo fields and the settings field each became."""


def _method_v1(stored: Mapping[str, Any]) -> dict[str, Any]:
    """A version-1 method's fingerprint, as :meth:`Method.fingerprint` writes it now."""
    out = {k: v for k, v in stored.items() if k not in (*_V1_SETTINGS, "centre")}
    if stored.get("acquisition") is None:  # a peer's, or a run config's own settings
        return out
    fields = {new: stored[old] for old, new in _V1_SETTINGS.items() if old in stored}
    if stored.get("centre"):
        fields["initial_design"] = "centre"
    fingerprint = BOSettings(1, 0, **fields).fingerprint()
    settings = {k: v for k, v in fingerprint.items() if k not in ("n_init", "n_iter")}
    return {"id": stored["id"], "settings": settings, **{k: out[k] for k in out if k != "id"}}
