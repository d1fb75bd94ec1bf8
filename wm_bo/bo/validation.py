"""Checks of a settings table (TOML or a dict): known keys, typed values, ranges, choices.

The one home of the checks that every table of wm-bo goes through: a run config's tables, a
study file's, a method's and ``minimize``'s keyword settings (:mod:`wm_bo.bo.settings`). Each
failure is one line that names the field and what is allowed, raised as
:class:`SettingsError`; the config and study loaders re-raise it as their own bad-input error
(exit status 2 from the CLI).

The one-value checks (:func:`check_int`, :func:`check_float`, :func:`check_bool`,
:func:`check_str`, :func:`check_table`, :func:`check_present`) are for readers of what wm-bo
wrote (a run's records): the same rules and lines, raised as the caller's ``error`` class.
Why this module and not pydantic: ``docs/development.md``, "Validation: our own, not pydantic".
"""

from __future__ import annotations

import difflib
import math
import types
import typing
from collections.abc import Callable, Iterable, Mapping
from typing import Any


class SettingsError(ValueError):
    """A settings table that is not valid; the message names the field and what is allowed."""


ErrorClass = Callable[[str], Exception]
"""The exception a check raises, called with its one line (:class:`SettingsError` unless the
caller names its own, e.g. a record reader's ``RecordError``)."""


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
            if typing.get_origin(hints[key]) is typing.Literal and isinstance(value, str):
                raise SettingsError(
                    f"{where}.{key} = {value!r} is not known"
                    f"{suggestion(value, typing.get_args(hints[key]))}; allowed: "
                    f"{type_name(hints[key])}"
                )
            raise wrong_type(f"{where}.{key}", value, type_name(hints[key]))
        out[key] = float(value) if hints[key] is float else value
    return out


def check_range(where: str, value: float, ok: bool, allowed: str) -> None:
    """Refuse a value that is not ``ok`` (or a non-finite float), naming ``where`` and the range.

    Raises:
        SettingsError: ``<where> = <value> is out of range; allowed: <allowed>``.

    """
    if not ok or (isinstance(value, float) and not math.isfinite(value)):
        raise SettingsError(f"{where} = {value!r} is out of range; allowed: {allowed}")


def check_one_of(
    where: str, value: Any, allowed: Iterable[str], *, error: ErrorClass = SettingsError
) -> None:
    """Refuse a value outside ``allowed``, naming ``where`` and the choices.

    Raises:
        SettingsError: (or ``error``) ``<where> = <value> is not known (did you mean ...?);
            allowed: <the choices>``.

    """
    allowed = list(allowed)
    if value not in allowed:
        raise error(
            f"{where} = {value!r} is not known{suggestion(value, allowed)}; allowed: "
            f"{', '.join(allowed)}"
        )


# --- one value: the readers of what wm-bo wrote ----------------------------------------------


def wrong_type(
    where: str, value: Any, allowed: str, error: ErrorClass = SettingsError
) -> Exception:
    """The error ``<where> = <value> has the wrong type; allowed: <allowed>`` (to raise)."""
    return error(f"{where} = {value!r} has the wrong type; allowed: {allowed}")


def check_present(
    data: Mapping[str, Any], key: str, name: str, *, allowed: str, error: ErrorClass = SettingsError
) -> Any:
    """``data[key]``; a missing key is ``<name> is missing; allowed: <allowed>``."""
    if key not in data:
        raise error(f"{name} is missing; allowed: {allowed}")
    return data[key]


def check_int(value: Any, where: str, *, error: ErrorClass = SettingsError) -> int:
    """``value`` if it is an integer (a bool is not); else the wrong-type line."""
    if not matches(value, int):
        raise wrong_type(where, value, type_name(int), error)
    return value


def check_bool(value: Any, where: str, *, error: ErrorClass = SettingsError) -> bool:
    """``value`` if it is true or false (not 0 or 1); else the wrong-type line."""
    if not matches(value, bool):
        raise wrong_type(where, value, type_name(bool), error)
    return value


def check_str(value: Any, where: str, *, error: ErrorClass = SettingsError) -> str:
    """``value`` if it is a string; else the wrong-type line."""
    if not matches(value, str):
        raise wrong_type(where, value, type_name(str), error)
    return value


def check_float(
    value: Any, where: str, *, null: bool = False, error: ErrorClass = SettingsError
) -> float:
    """``value`` if it is a number (an int too, returned as it is; a bool is not).

    With ``null``, None (JSON's ``null``, how a non-finite float is written) is NaN and the
    line's allowed values say ``a number or null``.
    """
    if null and value is None:
        return math.nan
    if not matches(value, float):
        raise wrong_type(where, value, "a number or null" if null else type_name(float), error)
    return value


def check_table(value: Any, where: str, *, error: ErrorClass = SettingsError) -> dict[str, Any]:
    """``value`` with its keys as strings if it is a table (a mapping); else the wrong-type line."""
    if not isinstance(value, Mapping):
        raise wrong_type(where, value, "a table", error)
    return {str(k): v for k, v in value.items()}
