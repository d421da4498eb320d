"""The package's set-up contract: CI runs the README's command, lint passes, imports stay light."""

import re
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
TEST_COMMAND = 'pip install -e ".[test]" && pytest -q'
MAIN_COMMAND = "pip install -e . && marlmpc quickstart"


def _readme_commands() -> list[str]:
    text = (ROOT / "README.md").read_text()
    blocks = re.findall(r"```(?:bash|sh|console)?\n(.*?)```", text, flags=re.S)
    return [line.strip() for block in blocks for line in block.splitlines() if line.strip()]


def test_ci_runs_the_readme_test_command_verbatim():
    ci_lines = [line.strip() for line in (ROOT / ".ci" / "run").read_text().splitlines()]
    readme = _readme_commands()
    assert TEST_COMMAND in readme, "README lost its test command"
    assert TEST_COMMAND in ci_lines, ".ci/run does not run the README's test command"
    # Any pytest invocation in .ci/run must be one the README shows.
    ci_pytest = [line for line in ci_lines if "pytest" in line and not line.startswith("#")]
    assert ci_pytest and all(line in readme for line in ci_pytest), ci_pytest


def test_readme_starts_with_the_two_setup_commands():
    readme = _readme_commands()
    assert readme[:2] == [MAIN_COMMAND, TEST_COMMAND]


def test_ci_script_is_strict_bash():
    text = (ROOT / ".ci" / "run").read_text()
    assert text.startswith("#!/usr/bin/env bash")
    assert "set -euo pipefail" in text


@pytest.mark.parametrize("args", [["check", "."], ["format", "--check", "."]])
def test_ruff(args):
    result = subprocess.run(
        [sys.executable, "-m", "ruff", *args], cwd=ROOT, capture_output=True, text=True
    )
    assert result.returncode == 0, result.stdout + result.stderr


def test_import_is_fast_and_lazy():
    code = (
        "import sys, time; t = time.perf_counter(); import marlmpc, marlmpc.cli; "
        "print(time.perf_counter() - t); "
        "print(any(m.split('.')[0] in ('jax', 'crazyflow', 'matplotlib') for m in sys.modules))"
    )
    start = time.perf_counter()
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    wall = time.perf_counter() - start
    elapsed, heavy = out.stdout.split()
    assert wall < 3.0, f"python -c 'import marlmpc' took {wall:.2f} s"
    assert float(elapsed) < 1.0
    assert heavy == "False", "importing marlmpc pulled in jax, crazyflow or matplotlib"


def test_cli_help_and_version():
    from marlmpc import __version__

    run = [sys.executable, "-m", "marlmpc.cli"]
    out = subprocess.run([*run, "--version"], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == f"marlmpc {__version__}"
    out = subprocess.run([*run, "--help"], capture_output=True, text=True, check=True)
    assert "usage: marlmpc" in out.stdout
    bad = subprocess.run([*run, "no-such-command"], capture_output=True, text=True)
    assert bad.returncode != 0 and "no-such-command" in bad.stderr
