"""wm_bo.bo works on any black-box function: it must not know about washers or experiments."""

import ast
import subprocess
import sys
from pathlib import Path

import wm_bo.bo

PACKAGE = Path(wm_bo.bo.__file__).parent


def test_sources_import_only_wm_bo_bo():
    for path in PACKAGE.glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                names = [node.module or ""]
            else:
                continue
            for name in names:
                assert not name.startswith("wm_bo") or name.startswith("wm_bo.bo"), (path, name)


def test_importing_loads_nothing_else_of_wm_bo():
    code = "import sys, wm_bo.bo; print(sorted(m for m in sys.modules if m.startswith('wm_bo')))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    loaded = eval(out.stdout)
    assert all(m == "wm_bo" or m.startswith("wm_bo.bo") for m in loaded), loaded
