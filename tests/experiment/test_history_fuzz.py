"""Property-based: a damaged ``history.csv`` is never resumed as if it were whole.

Hypothesis mutates a valid history (a cell, a row, the rows' order, its bytes) and resumes it
as ``--resume`` does (:meth:`RunStore.check`, then :meth:`RunStore.load`). Every mutation must
end in one of three ways: read back as the rows it still holds whole (the original's first
rows, value for value: a resumed run redoes the rest), with a warning where bytes were cut
off; or refused with a :class:`~wm_bo.errors.UserInputError` (exit status 2, one line).
Anything else (other rows, other values, another exception) fails.
"""

import math
import warnings

import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from wm_bo.errors import FaultWarning, UserInputError
from wm_bo.experiment.store import RunStore

COLUMNS = [
    "iteration", "infill_iteration", "phase", "K", "C", "objective_mm", "best_so_far_mm",
    "acquisition", "acq_value", "status", "reason", "sim_time_s", "u_K", "u_C",
]  # fmt: skip
RUN_CONFIG = {"seed": 0, "bo": {"n_init": 4}}


def _rows():
    rows = []
    best = math.inf
    for i in range(9):
        failed = i == 5
        y = math.nan if failed else 3.0 + math.sin(i) / (i + 1)
        best = min(best, y) if not failed else best
        phase = "standard" if i == 0 else "initial" if i <= 4 else "infill"
        rows.append(
            {
                "iteration": i,
                "infill_iteration": max(0, i - 4),
                "phase": phase,
                "K": 0.65 + 0.1 * i,
                "C": 1.5 / (i + 1),
                "objective_mm": y,
                "best_so_far_mm": best,
                "acquisition": "ei" if phase == "infill" else "",
                "acq_value": -0.01 * i if phase == "infill" else math.nan,
                "status": "failed" if failed else "ok",
                "reason": "collision: lateral, at t = 3 s" if failed else "",
                "sim_time_s": 0.3 + i / 100,
                "u_K": i / 10,
                "u_C": 1 / (i + 1),
            }
        )
    return rows


@pytest.fixture(scope="module")
def original(tmp_path_factory):
    """A valid history's bytes and its rows as read back."""
    store = RunStore(tmp_path_factory.mktemp("h") / "run", COLUMNS)
    store.start(RUN_CONFIG)
    for row in _rows():
        store.append(row)
    return store.history_path.read_bytes(), store.load()


def _resume(folder, data):
    """``data`` as a history resumed: ``("refused", None)`` or ``(warned, frame)``."""
    store = RunStore(folder, COLUMNS)
    store.start(RUN_CONFIG)
    store.history_path.write_bytes(data)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            store.check(RUN_CONFIG)
            frame = store.load()
        except UserInputError:
            return "refused", None
    return any(issubclass(w.category, FaultWarning) for w in caught), frame


def _holds(original, data, outcome):
    """The property: refused, or the original's first rows, with a warning if bytes were cut."""
    full_bytes, full = original
    warned, frame = outcome
    if warned == "refused":
        return
    assert len(frame) <= len(full)
    pd.testing.assert_frame_equal(frame, full.iloc[: len(frame)], check_exact=True)
    if len(frame) < len(full) and not warned:
        # Nothing was cut but whole rows at the end: the file is the original's first lines.
        lines = full_bytes.splitlines(keepends=True)
        assert data in (b"".join(lines[: 1 + len(frame)]),), "rows lost without a warning"


FUZZ = settings(
    max_examples=200,
    derandomize=True,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)


def _lines(data):
    return data.splitlines(keepends=True)


@FUZZ
@given(row=st.integers(1, 9), col=st.integers(0, len(COLUMNS)), text=st.text(max_size=12))
def test_a_changed_cell(tmp_path, original, row, col, text):
    lines = _lines(original[0])
    cells = lines[row].rstrip(b"\r\n").decode().split(",")
    cells[col % len(cells)] = text.replace("\n", " ").replace("\r", " ").replace(",", ";")
    lines[row] = ",".join(cells).encode() + b"\r\n"
    data = b"".join(lines)
    _holds(original, data, _resume(tmp_path / "run", data))


@FUZZ
@given(
    kind=st.sampled_from(["delete", "repeat", "insert"]),
    row=st.integers(1, 9),
    other=st.integers(1, 9),
)
def test_a_row_deleted_repeated_or_moved(tmp_path, original, kind, row, other):
    lines = _lines(original[0])
    if kind == "delete":
        del lines[row]
    elif kind == "repeat":
        lines.insert(other, lines[row])
    else:
        lines.insert(other, lines.pop(row))
    data = b"".join(lines)
    _holds(original, data, _resume(tmp_path / "run", data))


@FUZZ
@given(order=st.permutations(list(range(1, 10))))
def test_the_rows_reordered(tmp_path, original, order):
    lines = _lines(original[0])
    data = b"".join([lines[0], *(lines[k] for k in order)])
    _holds(original, data, _resume(tmp_path / "run", data))


@FUZZ
@given(
    kind=st.sampled_from(["flip", "insert", "delete", "truncate", "nul_tail"]),
    at=st.floats(0.0, 1.0),
    byte=st.integers(0, 255),
)
def test_the_bytes_changed(tmp_path, original, kind, at, byte):
    data = bytearray(original[0])
    k = min(len(data) - 1, int(at * len(data)))
    if kind == "flip":
        data[k] ^= byte or 1
    elif kind == "insert":
        data.insert(k, byte)
    elif kind == "delete":
        del data[k]
    elif kind == "truncate":
        del data[k:]
    else:  # ext4 after a crash: the tail reads as NUL bytes
        data[k:] = b"\0" * (len(data) - k)
    data = bytes(data)
    _holds(original, data, _resume(tmp_path / "run", data))
