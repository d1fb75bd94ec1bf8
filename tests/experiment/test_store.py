import json
import math

import numpy as np

from wm_bo.experiment.store import RunStore, read_json, write_json


def test_rows_round_trip_exactly(tmp_path):
    store = RunStore(tmp_path / "run", ["iteration", "phase", "x", "reason"])
    store.start({"seed": 0})
    values = [0.1 + 0.2, 1 / 3, 9.3749e-06, math.pi * 1e5]
    for i, v in enumerate(values):
        store.append({"iteration": i, "phase": "initial", "x": v, "reason": "a, b" if i else ""})
    store.append({"iteration": 4, "phase": "infill", "x": math.nan, "reason": "diverged"})
    df = store.load()
    assert df["x"].iloc[:4].tolist() == values  # bit-identical
    assert math.isnan(df["x"].iloc[4])
    assert df["reason"].tolist() == ["", "a, b", "a, b", "a, b", "diverged"]


def test_cut_off_last_line_is_dropped(tmp_path):
    store = RunStore(tmp_path, ["iteration", "x"])
    store.start({})
    store.append({"iteration": 0, "x": 1.5})
    with open(store.history_path, "a") as fh:
        fh.write("1,2.7")  # killed mid-write: no newline
    df = store.load()
    assert df["iteration"].tolist() == [0]
    assert store.history_path.read_text().endswith("1.5\n")


def test_json_has_no_nan(tmp_path):
    write_json(tmp_path / "s.json", {"a": math.nan, "b": (1.0, np.float64(2.0).item())})
    assert read_json(tmp_path / "s.json") == {"a": None, "b": [1.0, 2.0]}
    json.loads((tmp_path / "s.json").read_text())
