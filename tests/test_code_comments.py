"""The package's comments and docstrings say what the code does and why, not when it
changed: no dates, no issue numbers and no pointers into the results pages (a comment
that rests on a measurement gives the measurement, not the page that reports it)."""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

PATTERNS = {
    "a date": re.compile(r"\b20\d\d-\d\d-\d\d\b"),
    "an issue number": re.compile(r"\bissues? #?\d+|(?<![\w:#&])#\d{2,}\b", re.I),
    "a results page": re.compile(r"docs/results"),
}


def hits(text: str) -> list[str]:
    """The names of the patterns ``text`` matches."""
    return [name for name, pattern in PATTERNS.items() if pattern.search(text)]


def test_the_patterns():
    assert hits("a run of 2026-12-17") == ["a date"]
    assert hits("issue 31's target") == ["an issue number"]
    assert hits("as Issues 33 says") == ["an issue number"]
    assert hits("fixed in #34") == ["an issue number"]
    assert hits("(see docs/results/training_cost.md)") == ["a results page"]
    misses = [
        "color:#444",  # a CSS colour in marlmpc.viz.report
        "the issue's cap",
        "tissue 3",
        "# 12 worlds",
        "a 2,834 s suite",
        "seed 2026",
    ]
    assert not any(hits(text) for text in misses)


def test_package_comments_cite_no_dates_issues_or_results_pages():
    found = [
        f"{path.relative_to(ROOT)}:{i}: {name}: {line.strip()}"
        for path in sorted((ROOT / "marlmpc").rglob("*.py"))
        for i, line in enumerate(path.read_text().splitlines(), 1)
        for name in hits(line)
    ]
    assert not found, "say what and why, not when or where it was reported:\n" + "\n".join(found)
