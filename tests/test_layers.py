"""The package's layers: no import back up a layer, and no private name imported across modules.

Bottom to top: the shared basics; the physics (``wm_bo.washer``) and the BO engine
(``wm_bo.bo``), which know nothing of each other; the evaluation of designs (the evaluators and
the objective); the experiments, their records and figures; the CLI. A module may import its
own layer and those below. The physics imports nothing but the basics, and the engine nothing
of the package outside itself: ``wm_bo.bo`` never knows it optimises a washer.
"""

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "wm_bo"

LAYERS = {
    "wm_bo.errors": 0,
    "wm_bo.files": 0,
    "wm_bo.run_clock": 0,
    "wm_bo.design_space": 0,
    "wm_bo.washer": 1,
    "wm_bo.bo": 1,
    "wm_bo.evaluators": 2,
    "wm_bo.parent_watch": 2,
    "wm_bo.evaluation_cache": 2,
    "wm_bo.objective": 2,
    "wm_bo.figures": 3,
    "wm_bo.study_figures": 3,
    "wm_bo.render": 3,
    "wm_bo.experiment": 3,
    "wm_bo.cli": 4,
    "wm_bo": 4,  # the package's __init__
}
OWN_ONLY = {"wm_bo.washer": ("wm_bo.washer",), "wm_bo.bo": ("wm_bo.bo",)}
"""What the physics and the engine may import of the package besides the basics (layer 0);
the engine not even those."""
ENGINE = "wm_bo.bo"


def _module(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _group(module: str) -> str:
    """The longest prefix of ``module`` that :data:`LAYERS` names."""
    candidates = [p for p in LAYERS if module == p or module.startswith(p + ".")]
    if not candidates:
        raise AssertionError(f"{module} is in no layer: add it to tests/test_layers.py")
    return max(candidates, key=len)


def _imports(path: Path) -> list[tuple[str, str, int]]:
    """``(imported module, imported name or "", line)`` of every wm_bo import in ``path``."""
    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            if node.module.split(".")[0] == "wm_bo":
                out += [(node.module, a.name, node.lineno) for a in node.names]
        elif isinstance(node, ast.Import):
            out += [(a.name, "", node.lineno) for a in node.names if a.name.startswith("wm_bo")]
    return out


SOURCES = sorted(PACKAGE.rglob("*.py"))


def test_every_module_has_a_layer():
    assert len(SOURCES) > 40
    for path in SOURCES:
        _group(_module(path))


@pytest.mark.parametrize("path", SOURCES, ids=lambda p: _module(p))
def test_no_import_goes_up_a_layer_and_no_private_name_crosses_modules(path):
    module = _module(path)
    group = _group(module)
    for imported, name, line in _imports(path):
        where = f"{path.relative_to(PACKAGE.parent)}:{line}"
        target = _group(imported)
        assert LAYERS[target] <= LAYERS[group], f"{where}: {module} imports {imported}, above it"
        if group in OWN_ONLY and LAYERS[target] > 0:
            assert target in OWN_ONLY[group], f"{where}: {group} imports {imported}"
        if group == ENGINE:
            assert target == ENGINE, f"{where}: the BO engine imports {imported}"
        private = name.startswith("_") and not name.startswith("__")
        assert not private, f"{where}: {module} imports the private {imported}.{name}"


MAX_FUNCTION_LINES = 60
"""The longest a function of the package may be, docstring included: past it, it does more
than one job (``docs/architecture.md``)."""


def test_no_function_is_longer_than_sixty_lines():
    long = []
    for path in sorted(PACKAGE.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                lines = node.end_lineno - node.lineno + 1
                if lines > MAX_FUNCTION_LINES:
                    long.append(f"{path.relative_to(PACKAGE.parent)}:{node.lineno} {node.name}")
    assert not long, f"over {MAX_FUNCTION_LINES} lines: {long}"
