"""The documentation site builds with ``mkdocs build --strict`` (any warning fails it: a
broken link, a page missing from the nav, a docstring the API reference cannot parse) with
the API reference's signatures wrapped to fit their code boxes, every shipped policy has a
model card that quotes its checkpoint's world-steps and level, and no page a user reads
cites a project issue by number (a reader has no access to the tracker; a page says what
it means instead).
"""

import html
import importlib.util
import json
import os
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
HAVE_MKDOCS = all(
    importlib.util.find_spec(m) is not None for m in ("mkdocs", "material", "mkdocstrings")
)


@pytest.mark.slow
@pytest.mark.skipif(
    not HAVE_MKDOCS, reason='mkdocs is not installed: pip install -e ".[docs]" (or ".[test]")'
)
def test_site_builds_strict_without_warnings(tmp_path):
    env = {**os.environ, "NO_MKDOCS_2_WARNING": "1"}
    out = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(tmp_path)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        env=env,
        timeout=600,
    )
    log = out.stdout + out.stderr
    assert out.returncode == 0, log
    warnings = [line for line in log.splitlines() if "WARNING" in line or "ERROR" in line]
    assert not warnings, "\n".join(warnings)
    # mkdocstrings only logs this (INFO), and then leaves every signature one line long.
    assert "Formatting signatures requires" not in log, log
    for page in ("index.html", "reference/mpc/index.html", "policies/landing_mpc/index.html"):
        assert (tmp_path / page).is_file(), page
    # The API reference rendered the package and its submodules, not an empty page.
    mpc = (tmp_path / "reference/mpc/index.html").read_text()
    for name in ("marlmpc.mpc.OCP", "marlmpc.mpc.LSCost", "marlmpc.mpc.solve.solve"):
        assert f'id="{name}"' in mpc, name
    # Every signature was wrapped at mkdocs.yml's line_length (ruff, the docs extra), so
    # none is cut off at the edge of its code box.
    line_length = int(LINE_LENGTH.search((ROOT / "mkdocs.yml").read_text())[1])
    lines = signature_lines(tmp_path)
    assert len(lines) > 100, "no signatures found: mkdocstrings' HTML changed?"
    too_long = [line for line in lines if len(line) > line_length]
    assert not too_long, "\n".join(too_long[:20])


SIGNATURE = re.compile(r'<div class="doc-signature highlight"><pre>(.*?)</pre>', re.S)
"""A signature's code box in a page of the API reference (mkdocstrings' HTML)."""
LINE_LENGTH = re.compile(r"^\s*line_length: (\d+)", re.M)


def signature_lines(site: Path) -> list[str]:
    """Every line of every signature in the built site's API reference, as displayed."""
    return [
        line
        for page in sorted((site / "reference").glob("*/index.html"))
        for box in SIGNATURE.findall(page.read_text())
        for line in html.unescape(re.sub(r"<[^>]+>", "", box)).splitlines()
    ]


def test_the_docs_extra_installs_a_signature_formatter():
    """mkdocstrings wraps signatures with black or ruff, if one is installed."""
    extras = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    docs = extras["optional-dependencies"]["docs"]
    assert any(re.match(r"(ruff|black)\b", requirement) for requirement in docs), docs


def test_every_shipped_policy_has_a_model_card():
    shipped = sorted(p.name for p in (ROOT / "pretrained").iterdir() if p.is_dir())
    cards = ROOT / "docs" / "policies"
    assert shipped == sorted(p.stem for p in cards.glob("*.md") if p.stem != "index")
    nav = (ROOT / "mkdocs.yml").read_text()
    index = (cards / "index.md").read_text()
    for name in shipped:
        card = (cards / f"{name}.md").read_text()
        checkpoint = json.loads((ROOT / "pretrained" / name / "checkpoint.json").read_text())
        assert f"{checkpoint['world_steps']:,} world-steps" in card, name
        assert f"| level | {checkpoint['level']} of " in card, name
        assert f"policies/{name}.md" in nav and f"({name}.md)" in index, name


ISSUE = re.compile(r"\bissues? #?\d+", re.I)


def user_facing_pages() -> list[Path]:
    """The pages a user reads: the site's Markdown, the README and any model card kept
    beside a shipped policy (the CHANGELOG, a record of the work, may cite issues)."""
    pages = [*(ROOT / "docs").rglob("*.md"), ROOT / "README.md"]
    return sorted(pages + list((ROOT / "pretrained").glob("*/*.md")))


def test_the_issue_pattern():
    hits = ["issue 34", "Issue 12's cap", "issues 33", "issue #7"]
    misses = ["the issue's cap", "tissue 3", "issued 4 commands"]
    assert all(ISSUE.search(text) for text in hits)
    assert not any(ISSUE.search(text) for text in misses)


def test_user_facing_pages_cite_no_issue_numbers():
    cited = [
        f"{page.relative_to(ROOT)}:{i}: {line.strip()}"
        for page in user_facing_pages()
        for i, line in enumerate(page.read_text().splitlines(), 1)
        if ISSUE.search(line)
    ]
    assert not cited, "say what is meant, not the issue's number:\n" + "\n".join(cited)
