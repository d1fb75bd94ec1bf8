"""docs/extending.md's study of one's own acquisition and problem, run as a user would.

Every block of the page whose first line is ``# file: PATH`` is written to PATH in a fresh
folder, and the page's ``wm-bo study`` command runs there as a process: the acquisition and
the problem live in a package beside the study file, outside ``wm_bo``.
"""

import re
import shlex
import subprocess
import sys
from pathlib import Path

import pandas as pd

from wm_bo.experiment.store import read_history

DOC = Path(__file__).resolve().parents[2] / "docs" / "extending.md"
WM_BO = str(Path(sys.executable).with_name("wm-bo"))


def _files_and_command(text):
    blocks = re.findall(r"^```(\w+)\n(.*?)^```", text, flags=re.S | re.M)
    files = {}
    command = None
    for lang, body in blocks:
        first, _, rest = body.partition("\n")
        if first.startswith("# file: "):
            files[first.removeprefix("# file: ").strip()] = rest
        elif lang == "bash" and body.startswith("wm-bo study"):
            command = shlex.split(body.strip())
    return files, command


def test_the_docs_study_of_ones_own_acquisition_and_problem_runs(tmp_path):
    files, command = _files_and_command(DOC.read_text())
    assert {"mylab/acq.py", "mylab/problems.py", "lab.toml"} <= set(files) and command
    for name, body in files.items():
        path = tmp_path / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(body)
    done = subprocess.run(
        [WM_BO, *command[1:], "--quiet"], cwd=tmp_path, capture_output=True, text=True
    )
    assert done.returncode == 0, done.stderr
    out = tmp_path / command[command.index("--out") + 1]
    runs = pd.read_csv(out / "runs.csv")
    assert set(runs["method"]) == {"ucb4", "wmbo_ei", "random"}
    assert runs["complete"].all() and len(runs) == 6  # 3 methods x 2 seeds
    # The user's acquisition ran under its own name, with the user's option.
    h = read_history(out / "runs" / "bumpy3" / "ucb4" / "seed_0" / "history.csv")
    assert set(h.loc[h["phase"] == "infill", "acquisition"]) == {"gp_ucb"}
    # Its values are in the problem's unit, J: the columns are named for it.
    assert {"objective_J", "best_so_far_J"} <= set(h.columns) and "objective_mm" not in h
    report = (out / "REPORT.md").read_text()
    assert "## Claim" not in report and "Not tested" not in report  # no paper claims
    assert "bumpy3 (3 variables, f in J" in report and "- ucb4: GP-UCB, beta = 4" in report
    assert (runs["best_known_source"] == "known optimum").all()
    for figure in ("convergence", "final_best", "ecdf", "final_designs"):
        assert (out / "figures" / "bumpy3" / f"{figure}.png").stat().st_size > 5000
