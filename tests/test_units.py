"""DV C's unit is one thing everywhere: :data:`wm_bo.design_space.DAMPING_UNIT`.

Table 1 prints kgf·s/mm; the model reads the number as N·s/mm (docs/model.md, "Damping
units"). Every message, axis label and table names the unit through the one constant, so that
no output says one and another output the other.
"""

import re
from pathlib import Path

import pytest

from wm_bo.design_space import (
    DAMPING_UNIT,
    DV_BY_NAME,
    LITERAL_DAMPING_UNIT,
    DesignError,
    design_text,
    make_design,
)
from wm_bo.washer.parameters import DAMPING_UNITS, DEFAULT_PARAMETERS

PACKAGE = Path(__file__).resolve().parents[1] / "wm_bo"
# kgf.s/mm, N·s/mm, N*s/mm, ...: a damping unit per mm (N·s/m, the SI one, is not C's).
UNIT = re.compile(r"\b(N|kgf)\s*[.·*]\s*s\s*/\s*mm\b")


def test_no_module_but_design_space_spells_a_damping_unit():
    spelled = [
        f"{path.relative_to(PACKAGE.parent)}:{n}: {line.strip()}"
        for path in sorted(PACKAGE.rglob("*.py"))
        if path.name != "design_space.py" or path.parent != PACKAGE
        for n, line in enumerate(path.read_text().splitlines(), 1)
        if UNIT.search(line)
    ]
    assert not spelled, "\n".join(spelled)


def test_every_output_names_the_one_unit(capsys):
    assert DV_BY_NAME["C"].unit == DAMPING_UNIT == DEFAULT_PARAMETERS.damping_unit
    assert set(DAMPING_UNITS) == {DAMPING_UNIT, LITERAL_DAMPING_UNIT}
    with pytest.raises(DesignError) as err:
        make_design({"C": 2.0})
    assert str(err.value).endswith(f"[0, 1.5] {DAMPING_UNIT}")
    assert f"C = 0.5 {DAMPING_UNIT}" in design_text(make_design())

    from wm_bo.cli import main
    from wm_bo.experiment.records import RunSummary
    from wm_bo.figures import optimum_table

    with pytest.raises(SystemExit):
        main(["simulate", "--help"])
    assert f"C ({DAMPING_UNIT})" in " ".join(capsys.readouterr().out.split())
    summary = RunSummary.from_dict(
        {
            "name": "r",
            "complete": True,
            "seed": 0,
            "n_evaluations": 1,
            "n_failed": 0,
            "best": None,
            "standard": None,
            "config": {},
        }
    )
    table = optimum_table({"r": summary}, ["C"])
    assert table.loc["C", "definition"] == f"Damping coefficient ({DAMPING_UNIT})"
