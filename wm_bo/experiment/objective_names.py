"""The names a run folder gives its objective, from the unit of the problem's objective.

``history.csv`` has an objective column and a best-so-far column, and ``summary.json``'s
``best`` (and ``standard``) table an objective key. Their names follow the problem's unit
(:attr:`wm_bo.experiment.problems.Problem.unit`), by :func:`objective_columns` alone:

- a unit that is a plain identifier (ASCII letters, digits and ``_``, starting with a
  letter: the washer's ``mm``, a user's ``N`` or ``kWh``) is in the names:
  ``objective_<unit>`` and ``best_so_far_<unit>``. The washer's columns are
  ``objective_mm`` and ``best_so_far_mm``, as they have always been;
- no unit (the test functions), or one that is not an identifier (``N·m``, ``m/s^2``,
  ``%``: in a column name it would need quoting in every tool that reads the CSV, and
  ``objective_m/s^2`` reads as arithmetic): ``objective`` and ``best_so_far``. A study
  run's ``summary.json`` then records the unit as ``config.unit`` (:func:`unit_note`).

wm-bo before the names followed the unit wrote ``objective_mm`` and ``best_so_far_mm`` for
every problem (:data:`LEGACY_UNIT`); :func:`wm_bo.experiment.records.migrate_objective_names`
renames them in a run folder, and a study does so for each of its runs before it reuses or
resumes it.

Kept apart from :mod:`wm_bo.experiment.records`: :mod:`wm_bo.experiment.store`, which checks
a history's rows by their objective column, is imported by it, and :mod:`wm_bo.figures`
reads the washer's columns without loading the experiment layer.
"""

from __future__ import annotations

import re
from collections.abc import Iterable

OBJECTIVE = "objective"
"""The objective column's name without a unit."""
BEST_SO_FAR = "best_so_far"
"""The best-so-far column's name without a unit."""
LEGACY_UNIT = "mm"
"""The unit in every run folder's names before they followed the problem's (any problem)."""

_IDENTIFIER = re.compile(r"[A-Za-z][A-Za-z0-9_]*")


def names_carry_unit(unit: str) -> bool:
    """Whether ``unit`` goes into the column names: a plain ASCII identifier."""
    return _IDENTIFIER.fullmatch(unit) is not None


def objective_columns(unit: str) -> tuple[str, str]:
    """The objective's and the best so far's column names for the unit ``unit``.

    The names of ``history.csv``'s two columns and of ``summary.json``'s objective key (the
    first), for every run folder wm-bo writes (the module docstring has the rule).

    Args:
        unit: The problem's unit (``""``: none).

    Returns:
        ``("objective_<unit>", "best_so_far_<unit>")`` for an identifier unit, else
        ``("objective", "best_so_far")``.

    """
    if names_carry_unit(unit):
        return f"{OBJECTIVE}_{unit}", f"{BEST_SO_FAR}_{unit}"
    return OBJECTIVE, BEST_SO_FAR


def unit_of_columns(columns: Iterable[str]) -> str | None:
    """The unit that a history's header (or a summary table's keys) names its objective in.

    The inverse of :func:`objective_columns`: ``"mm"`` for ``objective_mm``, ``""`` for
    ``objective`` (no unit, or one that is not in the names); None where no column is an
    objective's. The first such column counts.
    """
    prefix = f"{OBJECTIVE}_"
    for column in columns:
        if column == OBJECTIVE:
            return ""
        if column.startswith(prefix) and names_carry_unit(column[len(prefix) :]):
            return column[len(prefix) :]
    return None


def renamed_columns(columns: Iterable[str], unit: str, to: str) -> list[str]:
    """``columns`` with the objective's two named for the unit ``to`` in place of ``unit``'s.

    A history header written under one unit's names (:func:`objective_columns`) as another
    unit's would write it; every other column as it is.
    """
    rename = dict(zip(objective_columns(unit), objective_columns(to), strict=True))
    return [rename.get(c, c) for c in columns]


def unit_note(unit: str) -> dict[str, str]:
    """What a study run's ``summary.json`` adds to its ``config`` for the unit ``unit``.

    ``{"unit": unit}`` where the names do not carry it (a unit that is not an identifier),
    so the run folder still says what its values are in; else nothing.
    """
    return {"unit": unit} if unit and not names_carry_unit(unit) else {}
