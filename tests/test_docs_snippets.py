"""Every Python snippet of the library guide and the MPC-layer tutorial runs (the README's
runs twice in tests/test_first_hour.py).

Each page's ```python blocks run in order in one namespace, as a reader would paste them
into a fresh Python session: in a subprocess of their own (this file run as a script), in
an empty working folder (so ``runs/`` of a training snippet lands there). The subprocess
inherits the JAX settings of ``tests/conftest.py`` through the environment.
"""

import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FENCE = re.compile(r"^```python\n(.*?)^```", re.S | re.M)


def python_blocks(page: Path) -> list[str]:
    """The ```python blocks of a Markdown page, in order."""
    return FENCE.findall(page.read_text())


def run_page(page: Path) -> None:
    """Execute the page's blocks in order in one namespace (in this process)."""
    namespace: dict = {"__name__": "__main__"}
    blocks = python_blocks(page)
    if not blocks:
        raise SystemExit(f"{page} has no python snippets")
    for i, block in enumerate(blocks, 1):
        print(f"--- {page.name}, snippet {i}", flush=True)
        exec(compile(block, f"{page.name} (snippet {i})", "exec"), namespace)


def run_page_fresh(page: Path, cwd: Path) -> str:
    """Run the page's snippets in a fresh interpreter in ``cwd``; its output."""
    out = subprocess.run(
        [sys.executable, __file__, str(page)],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert out.returncode == 0, f"{page.relative_to(ROOT)}:\n{out.stdout}\n{out.stderr}"
    assert out.stdout.count(f"--- {page.name}, snippet") == len(python_blocks(page))
    return out.stdout


def test_the_fence_pattern_finds_blocks():
    text = "a\n```python\nx = 1\n```\n```bash\nls\n```\n```python\ny = 2\n```\n"
    assert FENCE.findall(text) == ["x = 1\n", "y = 2\n"]


def test_mpc_layer_tutorial_runs(tmp_path):
    run_page_fresh(ROOT / "docs" / "guide" / "mpc_layer.md", tmp_path)


def test_library_guide_runs(tmp_path):
    run_page_fresh(ROOT / "docs" / "guide" / "library.md", tmp_path)
    assert (tmp_path / "runs" / "tiny" / "checkpoint.npz").exists()


if __name__ == "__main__":
    run_page(Path(sys.argv[1]))
