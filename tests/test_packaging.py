"""A non-editable install works from another folder: the presets and shipped policies are
package data, a shipped policy is evaluated by name into the working folder, and one's own
preset file trains (``marlmpc train --config``)."""

import os
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_the_package_list_names_every_package():
    listed = set(
        tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"]
    )
    found = {
        ".".join(p.parent.relative_to(ROOT).parts) for p in (ROOT / "marlmpc").rglob("__init__.py")
    }
    assert listed - {"marlmpc._configs", "marlmpc._pretrained"} == found


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """The package built as a wheel and installed (without dependencies, which this
    environment has) into a folder of its own."""
    tmp = tmp_path_factory.mktemp("install")
    wheel_dir, site = tmp / "wheel", tmp / "site"
    build = [
        sys.executable,
        "-m",
        "pip",
        "wheel",
        "--no-deps",
        "-q",
        "-w",
        str(wheel_dir),
        str(ROOT),
    ]
    subprocess.run(build, check=True, cwd=tmp, timeout=600)
    wheel = next(wheel_dir.glob("marlmpc-*.whl"))
    install = [sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target", str(site)]
    subprocess.run([*install, str(wheel)], check=True, cwd=tmp, timeout=600)
    return site


def _marlmpc(site: Path, cwd: Path, *args: str, timeout: int = 900):
    env = {**os.environ, "PYTHONPATH": str(site), "MARLMPC_JAX_CACHE": "off"}
    code = "import sys; from marlmpc.cli import main; main(sys.argv[1:])"
    return subprocess.run(
        [sys.executable, "-c", code, *args],
        capture_output=True,
        text=True,
        cwd=cwd,
        env=env,
        timeout=timeout,
    )


def test_an_installed_package_has_its_presets_and_policies(installed, tmp_path):
    import json

    where = _marlmpc(installed, tmp_path, "--version")
    assert where.returncode == 0, where.stderr
    probe = subprocess.run(
        [
            sys.executable,
            "-c",
            "import marlmpc, marlmpc.resources as r; print(marlmpc.__file__);"
            " print(r.preset_dir()); print(r.shipped_policies())",
        ],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        env={**os.environ, "PYTHONPATH": str(installed)},
    )
    lines = probe.stdout.splitlines()
    assert lines[0].startswith(str(installed)), probe.stdout + probe.stderr
    assert lines[1].startswith(str(installed))
    assert "pe_mpc_256x2" in lines[2] and "landing_mpc" in lines[2]

    helped = _marlmpc(installed, tmp_path, "train", "pursuit_evasion_mpc", "--help")
    assert helped.returncode == 0 and "--ppo.lr" in helped.stdout, helped.stderr

    out = _marlmpc(installed, tmp_path, "eval", "pe_mpc_256x2", "--episodes", "2", "--seed", "3")
    assert out.returncode == 0, out.stderr
    written = tmp_path / "eval" / "pe_mpc_256x2" / "eval_level10_seed3.json"
    assert json.loads(written.read_text())["table"]["episodes"] == 2
    assert not list((installed / "marlmpc" / "_pretrained").rglob("eval"))  # package untouched

    wrong = _marlmpc(installed, tmp_path, "train", "no_such_preset")
    assert wrong.returncode != 0 and "unknown preset 'no_such_preset'" in wrong.stderr
    assert "pursuit_evasion_mpc" in wrong.stderr and "Traceback" not in wrong.stderr


@pytest.mark.slow
def test_an_installed_package_trains_ones_own_preset_file(installed, tmp_path):
    preset = tmp_path / "my_landing.yaml"
    preset.write_text(
        "env: landing\nactor: {kind: mlp, hidden: [16]}\ncritic: {hidden: [16]}\n"
        "ppo: {n_worlds: 8, rollout_length: 8, minibatches: 1, epochs: 1}\n"
        "total_world_steps: 128\ncurriculum: false\n"
    )
    out = _marlmpc(installed, tmp_path, "train", "--config", str(preset), "--seed", "1")
    assert out.returncode == 0, out.stdout + out.stderr
    run = tmp_path / "runs" / "my_landing"
    assert (run / "checkpoint.npz").exists() and (run / "metrics.csv").exists()
    again = _marlmpc(installed, tmp_path, "train", "--config", str(preset))
    assert again.returncode != 0 and "exists" in again.stderr and "Traceback" not in again.stderr
    missing = _marlmpc(installed, tmp_path, "train", "--config", str(tmp_path / "nope.yaml"))
    assert missing.returncode != 0 and "nope.yaml does not exist" in missing.stderr
