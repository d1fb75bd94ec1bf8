"""Runs the README's and docs/bo.md's Python examples of ``wm_bo.bo``, as a user would."""

from pathlib import Path

import torch
from doc_blocks import python_blocks

ROOT = Path(__file__).resolve().parents[2]


def test_the_readmes_black_box_examples_run_and_find_branins_minimum(capsys):
    blocks = python_blocks(ROOT / "README.md")
    assert len(blocks) == 2  # the plain EI run, then the settings the study found best
    namespace = {"__name__": "readme"}
    exec(compile(blocks[0], "README.md", "exec"), namespace)
    first = namespace["result"]
    assert first.X.shape == (28, 2) and "tensor" in capsys.readouterr().out
    exec(compile(blocks[1], "README.md", "exec"), namespace)
    result = namespace["result"]
    assert result.X.shape == (30, 2)
    f = namespace["f"]
    assert torch.equal(result.X[0], f.bounds.mean(dim=0))  # the centre first
    # Branin's minimum is 0.397887; the study's median regret at this budget is 0.00035.
    assert result.best_y - f.optimal_value < 0.01


def test_the_first_example_of_docs_bo_runs():
    block = python_blocks(ROOT / "docs" / "bo.md")[0]
    namespace = {"__name__": "bo_md"}
    exec(compile(block, "docs/bo.md", "exec"), namespace)
    result = namespace["result"]
    assert result.X.shape == (30, 3)
    assert (result.best_x - 0.3).abs().max() < 0.1  # f's minimum is at 0.3 in every input
