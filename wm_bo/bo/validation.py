"""Checks of a settings table (TOML or a dict): known keys, typed values, ranges, choices.

The one home of the checks that every table of wm-bo goes through: a run config's tables, a
study file's, a method's and ``minimize``'s keyword settings (:mod:`wm_bo.bo.settings`). Each
failure is one line that names the field and what is allowed, raised as
:class:`SettingsError`; the config and study loaders re-raise it as their own bad-input error
(exit status 2 from the CLI).
"""

from __future__ import annotations

import difflib
import math
import types
import typing
from collections.abc import Iterable, Mapping
from typing import Any


class SettingsError(ValueError):
    """A settings table that is not valid; the message names the field and what is allowed."""


def suggestion(word: str, choices: Iterable[str]) -> str:
    """`` (did you mean 'x'?)`` for the choice closest to a mistyped ``word``, or ``""``.

    A choice that differs only in case comes first (``k`` for ``K``); then ``difflib``'s
    closest match, if it is close enough (ratio >= 0.6).
    """
    choices = [str(c) for c in choices]
    close = [c for c in choices if c.lower() == str(word).lower()]
    close = close or difflib.get_close_matches(str(word), choices, n=1, cutoff=0.6)
    return f" (did you mean {close[0]!r}?)" if close else ""


def type_name(hint: Any) -> str:
    """How an error line names a type hint's values (``an integer``, ``one of 'a', 'b'``)."""
    if typing.get_origin(hint) is typing.Literal:
        return "one of " + ", ".join(repr(a) for a in typing.get_args(hint))
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        return " or ".join(type_name(a) for a in typing.get_args(hint) if a is not type(None))
    return {int: "an integer", float: "a number", bool: "true or false", str: "a string"}.get(
        hint, getattr(hint, "__name__", str(hint))
    )


def matches(value: Any, hint: Any) -> bool:
    """Whether a TOML value fits a type hint (an int is a float, a bool is not an int)."""
    origin = typing.get_origin(hint)
    if origin is typing.Literal:
        return value in typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        return any(matches(value, a) for a in typing.get_args(hint) if a is not type(None))
    if hint is float:
        return isinstance(value, int | float) and not isinstance(value, bool)
    if hint is int:
        return isinstance(value, int) and not isinstance(value, bool)
    if hint is Any:  # an option the factory did not annotate: any TOML value
        return True
    return isinstance(value, hint)


def typed_table(table: Any, hints: Mapping[str, Any], where: str) -> dict[str, Any]:
    """Check a table's keys against ``hints`` and its values against their types.

    Raises:
        SettingsError: naming the first unknown key (and the known ones) or mistyped value.

    """
    if not isinstance(table, Mapping):
        raise SettingsError(f"{where} must be a table")
    out: dict[str, Any] = {}
    for key, value in table.items():
        if key not in hints:
            raise SettingsError(
                f"{where}.{key} is not a known key{suggestion(key, hints)}; allowed: "
                f"{', '.join(sorted(hints))}"
            )
        if not matches(value, hints[key]):
            # A string outside a Literal's values is the right type, just not a known value.
            choices = typing.get_origin(hints[key]) is typing.Literal
            problem = "is not known" if choices and isinstance(value, str) else "has the wrong type"
            if problem == "is not known":
                problem += suggestion(value, typing.get_args(hints[key]))
            raise SettingsError(
                f"{where}.{key} = {value!r} {problem}; allowed: {type_name(hints[key])}"
            )
        out[key] = float(value) if hints[key] is float else value
    return out


def check_range(where: str, value: float, ok: bool, allowed: str) -> None:
    """Refuse a value that is not ``ok`` (or a non-finite float), naming ``where`` and the range.

    Raises:
        SettingsError: ``<where> = <value> is out of range; allowed: <allowed>``.

    """
    if not ok or (isinstance(value, float) and not math.isfinite(value)):
        raise SettingsError(f"{where} = {value!r} is out of range; allowed: {allowed}")


def check_one_of(where: str, value: str, allowed: Iterable[str]) -> None:
    """Refuse a value outside ``allowed``, naming ``where`` and the choices.

    Raises:
        SettingsError: ``<where> = <value> is not known; allowed: <the choices>``.

    """
    allowed = list(allowed)
    if value not in allowed:
        raise SettingsError(
            f"{where} = {value!r} is not known{suggestion(value, allowed)}; allowed: "
            f"{', '.join(allowed)}"
        )
