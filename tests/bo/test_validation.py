"""The one-value checks of wm_bo.bo.validation: the rules and lines of a settings table's."""

import math

import pytest

from wm_bo.bo.validation import (
    SettingsError,
    check_bool,
    check_float,
    check_int,
    check_one_of,
    check_present,
    check_str,
    check_table,
    typed_table,
)


class OwnError(ValueError):
    """A caller's error class (a record reader's RecordError, say)."""


@pytest.mark.parametrize(
    ("check", "good", "bad", "allowed"),
    [
        (check_int, 3, [True, 1.0, "3", None], "an integer"),
        (check_bool, False, [0, 1, "true", None], "true or false"),
        (check_str, "", [1, b"x", None], "a string"),
        (check_float, 2.5, [True, "2.5", None], "a number"),
        (check_table, {"a": 1}, [[("a", 1)], "a", None], "a table"),
    ],
)
def test_a_value_of_the_wrong_type_is_one_line_naming_the_field_and_what_is_allowed(
    check, good, bad, allowed
):
    assert check(good, "summary.json: seed") == good
    for value in bad:
        with pytest.raises(SettingsError) as err:
            check(value, "summary.json: seed")
        assert str(err.value) == (
            f"summary.json: seed = {value!r} has the wrong type; allowed: {allowed}"
        )


def test_the_line_is_the_one_a_settings_table_gives():
    with pytest.raises(SettingsError) as table_err:
        typed_table({"q": True}, {"q": int}, "bo")
    with pytest.raises(SettingsError) as value_err:
        check_int(True, "bo.q")
    assert str(table_err.value) == str(value_err.value)


def test_the_callers_error_class_is_raised_with_the_same_line():
    with pytest.raises(OwnError, match=r"^x = 'a' has the wrong type; allowed: an integer$"):
        check_int("a", "x", error=OwnError)
    with pytest.raises(OwnError, match="x = 'infil' is not known .did you mean 'infill'.."):
        check_one_of("x", "infil", ["standard", "initial", "infill"], error=OwnError)
    with pytest.raises(OwnError, match=r"^f: seed is missing; allowed: a file written by wm-bo$"):
        check_present({}, "seed", "f: seed", allowed="a file written by wm-bo", error=OwnError)
    assert check_present({"seed": 0}, "seed", "f: seed", allowed="-") == 0


def test_a_number_keeps_its_type_and_null_is_nan_only_when_allowed():
    # A reader writes back what it read: an int stays an int.
    assert type(check_float(3, "x")) is int
    assert math.isnan(check_float(None, "x", null=True))
    with pytest.raises(SettingsError, match=r"allowed: a number or null$"):
        check_float("nan", "x", null=True)
    with pytest.raises(SettingsError, match=r"allowed: a number$"):
        check_float(None, "x")


def test_a_tables_keys_come_back_as_strings():
    assert check_table({1: "a", "b": 2}, "t") == {"1": "a", "b": 2}
