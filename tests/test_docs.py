"""The docs name what exists: every test the reliability contract cites is there."""

import re
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def test_every_test_the_reliability_contract_names_exists():
    text = (REPO / "docs" / "reliability.md").read_text()
    cited = re.findall(r"`(tests/[\w/]+\.py)(?:::(\w+))?`", text)
    assert len(cited) >= 30
    missing = []
    for path, name in cited:
        source = REPO / path
        if not source.exists() or (name and f"def {name}(" not in source.read_text()):
            missing.append(f"{path}::{name}" if name else path)
    assert not missing, missing


CITED_PATH = re.compile(
    r"(?<![\w./-])((?:experiments|results|configs|docs|scripts|tests)/[\w./*<>…-]*)"
)
SYS_PATH_EDIT = re.compile(r"sys\.path\.\w|sys\.path\s*(\+?=|\[)")


def _a_file(path: str) -> bool:
    """Whether a cited path names one file or folder (not a pattern or a placeholder)."""
    parts = path.rstrip("./").split("/")
    return not any(c in path for c in "*<>…") and not any(p.isupper() for p in parts)


def test_every_script_and_result_the_docs_cite_exists():
    """A moved or deleted file leaves no reference behind in the README, docs or reports."""
    texts = [REPO / "README.md", *(REPO / "docs").glob("*.md")]
    texts += (REPO / "results").glob("*/REPORT.md")
    missing = set()
    for text in texts:
        for path in CITED_PATH.findall(text.read_text()):
            path = path.rstrip(".")
            if _a_file(path) and not (REPO / path).exists():
                missing.add(f"{text.relative_to(REPO)}: {path}")
    assert not missing, sorted(missing)


def test_experiments_holds_benchmarks_that_import_only_the_package():
    """One-off probes live beside their results; no script edits sys.path."""
    scripts = sorted((REPO / "experiments").glob("*.py"))
    assert scripts and all(p.name.startswith("bench_") for p in scripts), scripts
    probes = sorted((REPO / "results").glob("*/*.py"))
    assert not [p for p in scripts + probes if SYS_PATH_EDIT.search(p.read_text())]


README = REPO / "README.md"


def test_the_readme_is_a_guide_of_at_most_200_lines():
    """The README is the user's guide; the findings, cluster and study notes live in docs/."""
    assert len(README.read_text().splitlines()) <= 200


def _section(text: str, heading: str) -> str:
    """The body of the ``## heading`` section of a Markdown text."""
    match = re.search(rf"^## {re.escape(heading)}\n(.*?)(?=^## |\Z)", text, flags=re.S | re.M)
    assert match, f"no section '## {heading}'"
    return match.group(1)


def _table_rows(section: str) -> list[list[str]]:
    """The cells of a Markdown table's body rows (header and rule left out)."""
    lines = [line for line in section.splitlines() if line.startswith("|")]
    return [[cell.strip() for cell in line.strip("|").split("|")] for line in lines[2:]]


def test_the_readmes_design_variable_table_is_design_space():
    """Names, meanings, units, nominal values and bounds as wm_bo.design_space has them."""
    from wm_bo.design_space import DAMPING_UNIT, DESIGN_VARIABLES, LITERAL_DAMPING_UNIT, SUBSETS
    from wm_bo.washer.parameters import WasherParameters

    section = _section(README.read_text(), "The design variables")
    rows = _table_rows(section)
    assert [row[0] for row in rows] == [dv.name for dv in DESIGN_VARIABLES]
    for (name, meaning, unit, nominal, bounds), dv in zip(rows, DESIGN_VARIABLES, strict=True):
        assert meaning.lower().startswith(dv.label.lower()), (name, meaning)
        assert unit.split()[0] == dv.unit, (name, unit)
        assert float(nominal) == dv.nominal, (name, nominal)
        lower, upper = bounds.split(" to ")
        assert (float(lower), float(upper)) == (dv.lower, dv.upper), (name, bounds)
    # C is in the unit the model reads it in by default; the paper's literal one is named too.
    (c_unit,) = [row[2] for row in rows if row[0] == "C"]
    assert c_unit == WasherParameters().damping_unit == DAMPING_UNIT
    assert f"Table 1 gives C in {LITERAL_DAMPING_UNIT.replace('.', '·')}" in " ".join(
        section.split()
    )
    # The 5-DV subset the text names.
    assert f"vary {', '.join(SUBSETS['5dv'][:-1])} and {SUBSETS['5dv'][-1]}," in " ".join(
        section.split()
    )


MD_LINK = re.compile(r"\]\(([^)\s]+)\)")


def test_every_relative_link_of_the_readme_and_docs_resolves():
    """A Markdown link to a file of the repository names one that exists (anchors aside)."""
    broken = []
    for text in [README, *(REPO / "docs").glob("*.md")]:
        for target in MD_LINK.findall(text.read_text()):
            if "://" in target or target.startswith("#"):
                continue
            path = (text.parent / target.split("#")[0]).resolve()
            if not path.exists():
                broken.append(f"{text.relative_to(REPO)}: {target}")
    assert not broken, broken
