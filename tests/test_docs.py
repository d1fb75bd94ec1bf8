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
