"""Methods as data: a study file's ``[methods.<id>]`` tables, beside the built-in ones.

A study file may declare methods of its own, each a table::

    [methods.my_ucb]
    kind = "wmbo"                              # wm-bo's loop, with these settings:
    acquisition = "mylab.acq:gp_ucb"           # a registered name or "package.module:attribute"
    acquisition_options = { beta = 4.0 }       # the factory's keyword options
    q = 1                                      # points per batch
    trust_region = false                       # true, or a table of TrustRegion's fields
    gp = { winsorize = true }                  # GPOptions fields
    initial_design = "lhs"                     # or "centre": the box centre first
    small_init = false                         # an LHS of max(5, d + 1) points ...
    small_init_factor = 1                      # ... times this, the rest of the budget infills
    description = "GP-UCB, beta = 4"

Any other field of a run config's ``[bo]`` table (:class:`~wm_bo.bo.settings.BOSettings`) may
be set too, but the budget: ``failure_policy``, ``optimizer``, ``batch_strategy``,
``composite``, ``ga``. A field the method does not set is the problem's own.

    [methods.tpe_again]
    kind = "optuna_tpe"                        # a built-in method under another id

``kind`` is ``"wmbo"`` or the id of a built-in method (:data:`METHODS`), whose settings a
wm-bo method's table then changes; a peer's table takes a ``description`` only. The fields
are checked as a run config's ``[bo]`` table is: an acquisition is imported and its options
are its factory's keyword arguments, so a typo is one ``error:`` line before any run starts.

The built-in methods are tables of the same kind, in the packaged ``methods.toml``, read
through the same function: a preset is data, not a flag in the code.
"""

from __future__ import annotations

import dataclasses
import sys
from collections.abc import Mapping
from importlib import resources
from typing import Any

from wm_bo.bo.settings import TABLE_HINTS
from wm_bo.experiment.baselines import KINDS, WMBO_KIND, Method
from wm_bo.experiment.config import ConfigError, check_bo_fields, check_range, typed_table

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

PRESETS = "methods.toml"
"""The packaged file of the built-in methods, beside this module."""
_METHOD_FIELDS: dict[str, Any] = {
    "kind": str,
    "description": str,
    "small_init": bool,
    "small_init_factor": int,
}
"""The keys of a wm-bo method's table besides :data:`~wm_bo.bo.settings.TABLE_HINTS`' (a
method has no budget: the problem's is split by ``small_init``)."""


def declared_method(method_id: str, table: Any) -> Method:
    """The method a study file's ``[methods.<method_id>]`` table declares.

    Raises:
        ConfigError: naming the offending key and what is allowed.

    """
    if method_id in METHODS:
        raise ConfigError(
            f"methods.{method_id}: {method_id!r} is a built-in method's id; allowed: another id "
            "(use the built-in as it is by naming it in a problem's methods)"
        )
    return _method(method_id, table, {**KINDS, **METHODS}, f"methods.{method_id}")


def _method(method_id: str, table: Any, kinds: Mapping[str, Method], where: str) -> Method:
    """The method ``table`` declares, its ``kind`` one of ``kinds``; ``where`` names it."""
    allowed = ", ".join(dict.fromkeys([WMBO_KIND, *kinds]))
    if not isinstance(table, Mapping) or "kind" not in table:
        raise ConfigError(f"{where}.kind is missing; allowed: {allowed}")
    kind = table["kind"]
    if kind not in kinds:
        raise ConfigError(f"{where}.kind = {kind!r} is not known; allowed: {allowed}")
    base = kinds[kind]
    settable = base.settings is not None  # not a peer's, nor a run config's own
    hints = (
        {**_METHOD_FIELDS, **_SETTINGS_FIELDS} if settable else {"kind": str, "description": str}
    )
    fields = typed_table(table, hints, where)
    description = fields.pop("description", base.description or f"wm-bo ({kind})")
    method = dataclasses.replace(base, id=method_id, description=description)
    if not settable:
        return method
    factor = fields.pop("small_init_factor", method.small_init_factor)
    check_range(f"{where}.small_init_factor", factor, 1 <= factor <= 100, "an integer in [1, 100]")
    small_init = fields.pop("small_init", method.small_init)
    del fields["kind"]
    given = {**(base.settings or {}), **fields}
    if "acquisition" in fields and "acquisition_options" not in fields:
        given["acquisition_options"] = {}  # another acquisition's options do not carry over
    bo = check_bo_fields(where, given)
    settings = {k: getattr(bo, k) for k in ("acquisition", "acquisition_options", "q", *given)}
    return dataclasses.replace(
        method, settings=settings, small_init=small_init, small_init_factor=factor
    )


def _presets() -> dict[str, Method]:
    """The built-in methods of :data:`PRESETS`, in its order."""
    text = resources.files("wm_bo.experiment").joinpath(PRESETS).read_text()
    return {k: _method(k, v, KINDS, f"{PRESETS}: {k}") for k, v in tomllib.loads(text).items()}


_SETTINGS_FIELDS = {k: v for k, v in TABLE_HINTS.items() if k not in ("n_init", "n_iter")}

METHODS: dict[str, Method] = _presets()
"""Method id to built-in method, in report order (the presets of :data:`PRESETS`)."""


def method_catalog(tables: Mapping[str, Any]) -> dict[str, Method]:
    """The built-in methods and those a study file declares, by id.

    Raises:
        ConfigError: for a declared method that is not valid.

    """
    return {**METHODS, **{k: declared_method(k, v) for k, v in tables.items()}}
