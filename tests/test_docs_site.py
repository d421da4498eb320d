"""The documentation site builds with ``mkdocs build --strict`` (any warning fails it: a
broken link, a page missing from the nav, a docstring the API reference cannot parse), and
every shipped policy has a model card that quotes its checkpoint's world-steps and level.
"""

import importlib.util
import json
import os
import subprocess
import sys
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
    for page in ("index.html", "reference/mpc/index.html", "policies/landing_mpc/index.html"):
        assert (tmp_path / page).is_file(), page
    # The API reference rendered the package and its submodules, not an empty page.
    mpc = (tmp_path / "reference/mpc/index.html").read_text()
    for name in ("marlmpc.mpc.OCP", "marlmpc.mpc.LSCost", "marlmpc.mpc.solve.solve"):
        assert f'id="{name}"' in mpc, name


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
