"""Runs the worked examples of docs/extending.md, block by block, as a user would."""

import math
from pathlib import Path

from doc_blocks import python_blocks

from wm_bo.bo import acquisition

DOC = Path(__file__).resolve().parents[2] / "docs" / "extending.md"


def test_worked_examples_run_end_to_end(capsys):
    blocks = python_blocks(DOC)
    assert len(blocks) >= 2
    before = dict(acquisition._REGISTRY)
    namespace = {"__name__": "extending_md"}
    try:
        for block in blocks:
            exec(compile(block, str(DOC), "exec"), namespace)
    finally:
        acquisition._REGISTRY.clear()
        acquisition._REGISTRY.update(before)
    result = namespace["result"]
    assert result.X.shape == (12, 2)
    infill = result.history[6:]
    assert all(r.acquisition == "annealed_lb" for r in infill)
    assert all(r.fit_ok and math.isfinite(r.acq_value) for r in infill)
    assert "best" in capsys.readouterr().out
