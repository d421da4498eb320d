"""The documentation site builds with ``mkdocs build --strict`` (any warning fails it: a
broken link, a page missing from the nav, a docstring the API reference cannot parse) with
the API reference's signatures wrapped to fit their code boxes, every shipped policy has a
model card that quotes its checkpoint's world-steps and level, and no page a user reads
cites a project issue by number (a reader has no access to the tracker; a page says what
it means instead). The results' data are curated: no checkpoint under docs/, docs/results
within its budget, every file there named by a page or read by the code, and every results
page short.
"""

import fnmatch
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


RESULTS = ROOT / "docs" / "results"
RESULTS_LIMIT_BYTES = 5 * 2**20
"""The published data's budget: the results pages' figures, tables and run records, not
checkpoints (a shipped policy's checkpoint lives in ``pretrained/``)."""
PAGE_LINES = 260
"""A results page answers its question first and stays short; history goes to the
CHANGELOG."""
READERS = ("tests", "benchmarks", "studies", "marlmpc")
"""The sources whose mention of a data file (its name or path) keeps it under docs/results."""
SOURCE_SUFFIXES = {".py", ".md", ".txt", ".yaml", ".yml", ".toml", ".sh"}
BEFORE = r"(?:^|(?<=[^\w./-]))(?:(?:\.\./)*(?:docs/)?results/)?"
"""Where a path may start: not inside a longer path, optionally after ``docs/results/``,
``results/`` or ``../results/``."""
AFTER = r"(?![\w-])"
GLOB = re.compile(r"docs/results/[^\s`'\"()]*\*[^\s`'\"()]*")
"""A command's glob over data files (``--evals docs/results/.../eval_*_seed1.json``)."""
TOKEN = re.compile(r"[\w./*{}\[\],-]+")


def expand(token: str) -> list[str]:
    """The names a page's shorthand stands for: ``a_{x,y}.json`` is ``a_x.json`` and
    ``a_y.json``; ``a[_transfer].json`` is ``a.json`` and ``a_transfer.json``."""
    if m := re.search(r"\{([^{}]*)\}", token):
        return [
            t
            for alt in m[1].split(",")
            for t in expand(token[: m.start()] + alt + token[m.end() :])
        ]
    if m := re.search(r"\[(_[\w.-]+)\]", token):
        return [
            t for alt in ("", m[1]) for t in expand(token[: m.start()] + alt + token[m.end() :])
        ]
    return [token]


def mentions_of_data() -> tuple[str, list[str]]:
    """(text, globs): every docs/ page and every reader source, with the pages' shorthands
    expanded; and the pages' globs over docs/results."""
    pages = "\n".join(p.read_text() for p in sorted((ROOT / "docs").rglob("*.md")))
    expanded = "\n".join(
        t for tok in TOKEN.findall(pages) if "{" in tok or "[" in tok for t in expand(tok)
    )
    sources = "\n".join(
        p.read_text(errors="replace")
        for folder in READERS
        if (ROOT / folder).is_dir()
        for p in sorted((ROOT / folder).rglob("*"))
        if p.is_file() and p.suffix in SOURCE_SUFFIXES
    )
    return "\n".join((pages, expanded, sources)), GLOB.findall(pages + "\n" + expanded)


def unreferenced_data(files: list[Path], text: str, globs: list[str]) -> list[str]:
    """The files under docs/results that nothing names: not by their path below
    docs/results, not by their name where it is unique there, not by their folder where
    that is a run's (``pursuit_evasion/runs/pe_mpc_pub_s1``: its config and metrics), and
    matched by no glob of a page's command."""
    names = [f.name for f in files]
    missing = []
    for f in files:
        rel = f.relative_to(RESULTS).as_posix()
        folder = f.parent.relative_to(RESULTS).as_posix()
        patterns = [BEFORE + re.escape(rel) + AFTER]
        if names.count(f.name) == 1:
            patterns.append(r"(?<![\w.-])" + re.escape(f.name) + AFTER)
        if "/" in folder:
            patterns.append(BEFORE + re.escape(folder) + AFTER)
        full = f.relative_to(ROOT).as_posix()
        if not any(re.search(p, text) for p in patterns) and not any(
            fnmatch.fnmatch(full, g) for g in globs
        ):
            missing.append(rel)
    return missing


def test_the_data_reference_rules():
    assert expand("eval_{a,b}_s{1,2}[_transfer].json") == [
        f"eval_{x}_s{s}{t}.json" for x in "ab" for s in "12" for t in ("", "_transfer")
    ]
    files = [RESULTS / "landing" / "x.json", RESULTS / "fidelity" / "landing" / "x.json"]
    # A path inside a longer path is not a mention, the same path from a page is.
    assert unreferenced_data(files, "see fidelity/landing/x.json", []) == ["landing/x.json"]
    assert (
        unreferenced_data(files, "[a](landing/x.json) ../results/fidelity/landing/x.json", []) == []
    )
    run = [RESULTS / "pursuit_evasion" / "runs" / "r_s1" / "metrics.csv"]
    assert unreferenced_data(run, "docs/results/pursuit_evasion/runs/r_s10", []) == [
        "pursuit_evasion/runs/r_s1/metrics.csv"
    ]
    assert unreferenced_data(run, "plot docs/results/pursuit_evasion/runs/r_s1 --out", []) == []
    assert unreferenced_data(run, "", ["docs/results/pursuit_evasion/runs/*"]) == []


def test_no_checkpoints_under_docs():
    found = sorted(p.relative_to(ROOT).as_posix() for p in (ROOT / "docs").rglob("*.npz"))
    assert not found, "a checkpoint belongs in pretrained/ or in git's history:\n" + "\n".join(
        found
    )


def test_the_results_data_fit_the_budget():
    sizes = {p: p.stat().st_size for p in RESULTS.rglob("*") if p.is_file()}
    total = sum(sizes.values())
    largest = sorted(sizes, key=sizes.get, reverse=True)[:10]
    assert total <= RESULTS_LIMIT_BYTES, (
        f"docs/results holds {total / 2**20:.2f} MiB: "
        + ", ".join(f"{p.relative_to(RESULTS)} {sizes[p] // 1024} KiB" for p in largest)
    )


def test_every_results_file_is_referenced():
    """A data file under docs/results is named by a page (a link, an image, a path in the
    text or in a command) or read by the code; anything else is left over and goes."""
    files = sorted(
        p
        for p in RESULTS.rglob("*")
        if p.is_file() and not (p.parent == RESULTS and p.suffix == ".md")
    )
    missing = unreferenced_data(files, *mentions_of_data())
    assert not missing, "referenced by no page and read by no code:\n" + "\n".join(missing)


def test_results_pages_stay_short():
    long = {
        p.name: n
        for p in sorted(RESULTS.glob("*.md"))
        if (n := len(p.read_text().splitlines())) > PAGE_LINES
    }
    assert not long, f"results pages over {PAGE_LINES} lines (history goes to CHANGELOG.md): {long}"
