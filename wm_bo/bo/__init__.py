"""Bayesian optimisation of a black-box function on a box (BoTorch GP, LB/EI, our GA).

Knows nothing of washing machines: ``minimize(f, bounds, ...)`` works on any function of an
``n x d`` tensor. See ``docs/bo.md`` and ``docs/extending.md``.

The names below load on first use (PEP 562), so that a torch-free part (``wm_bo.bo.validation``)
can be imported without torch and BoTorch: the checks of bad input answer before they load.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from wm_bo.bo.acquisition import (
        AcquisitionContext,
        AcquisitionFactory,
        Capabilities,
        available_acquisitions,
        build_acquisition,
        capabilities,
        get_acquisition,
        register_acquisition,
    )
    from wm_bo.bo.failures import training_data
    from wm_bo.bo.ga import GAOptions, GAResult, ga_maximize, gen_candidates_ga, optimize_acqf_ga
    from wm_bo.bo.initial import latin_hypercube, unit_bounds
    from wm_bo.bo.loop import BOResult, EvaluationRecord, minimize, recorded_hyperparameters
    from wm_bo.bo.seeds import derive_seed
    from wm_bo.bo.settings import BOSettings, settings_from_table
    from wm_bo.bo.surrogate import (
        FittedGP,
        GPFitWarning,
        GPHyperparameters,
        GPOptions,
        build_gp,
        fit_gp,
    )
    from wm_bo.bo.trust_region import TrustRegion

_LAZY = {
    "AcquisitionContext": "wm_bo.bo.acquisition",
    "AcquisitionFactory": "wm_bo.bo.acquisition",
    "Capabilities": "wm_bo.bo.acquisition",
    "available_acquisitions": "wm_bo.bo.acquisition",
    "build_acquisition": "wm_bo.bo.acquisition",
    "capabilities": "wm_bo.bo.acquisition",
    "get_acquisition": "wm_bo.bo.acquisition",
    "register_acquisition": "wm_bo.bo.acquisition",
    "training_data": "wm_bo.bo.failures",
    "GAOptions": "wm_bo.bo.ga",
    "GAResult": "wm_bo.bo.ga",
    "ga_maximize": "wm_bo.bo.ga",
    "gen_candidates_ga": "wm_bo.bo.ga",
    "optimize_acqf_ga": "wm_bo.bo.ga",
    "latin_hypercube": "wm_bo.bo.initial",
    "unit_bounds": "wm_bo.bo.initial",
    "BOResult": "wm_bo.bo.loop",
    "EvaluationRecord": "wm_bo.bo.loop",
    "minimize": "wm_bo.bo.loop",
    "recorded_hyperparameters": "wm_bo.bo.loop",
    "derive_seed": "wm_bo.bo.seeds",
    "BOSettings": "wm_bo.bo.settings",
    "settings_from_table": "wm_bo.bo.settings",
    "FittedGP": "wm_bo.bo.surrogate",
    "GPFitWarning": "wm_bo.bo.surrogate",
    "GPHyperparameters": "wm_bo.bo.surrogate",
    "GPOptions": "wm_bo.bo.surrogate",
    "build_gp": "wm_bo.bo.surrogate",
    "fit_gp": "wm_bo.bo.surrogate",
    "TrustRegion": "wm_bo.bo.trust_region",
}
"""Each public name and the module that defines it."""


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value  # found directly from now on
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted([*globals(), *_LAZY])


__all__ = [
    "AcquisitionContext",
    "AcquisitionFactory",
    "Capabilities",
    "BOResult",
    "BOSettings",
    "EvaluationRecord",
    "FittedGP",
    "GAOptions",
    "GAResult",
    "GPFitWarning",
    "GPHyperparameters",
    "GPOptions",
    "available_acquisitions",
    "build_acquisition",
    "build_gp",
    "capabilities",
    "derive_seed",
    "fit_gp",
    "ga_maximize",
    "gen_candidates_ga",
    "get_acquisition",
    "latin_hypercube",
    "minimize",
    "optimize_acqf_ga",
    "recorded_hyperparameters",
    "register_acquisition",
    "settings_from_table",
    "training_data",
    "TrustRegion",
    "unit_bounds",
]
