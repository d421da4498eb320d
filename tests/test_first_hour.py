"""A newcomer's first hour, scripted: a fresh virtual environment with a non-editable
install, used from an empty folder.

The README's commands and its Python snippet run twice in a row (the quickstart with a
shorter budget than its default six minutes), ``marlmpc policies``, ``eval`` and
``trajectories`` of a shipped policy; then wrong invocations, on the command line and in
Python, each of which must end in one line that names the problem (Python: an exception of
marlmpc's own type), with a non-zero exit, quickly and without compiling a program.

The environment is new but not downloaded: its ``.pth`` file lends it this interpreter's
installed dependencies (plain paths, so this checkout's editable install is not among
them), and the package goes in as a wheel built from the checkout.
"""

import os
import re
import site
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
FENCE = re.compile(r"^```python\n(.*?)^```", re.S | re.M)


@pytest.fixture(scope="module")
def venv(tmp_path_factory) -> Path:
    """A fresh venv with marlmpc installed from a wheel; its ``bin`` folder."""
    tmp = tmp_path_factory.mktemp("firsthour")
    env_dir, wheels = tmp / "venv", tmp / "wheels"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(env_dir)], check=True)
    python = env_dir / "bin" / "python"
    target = subprocess.run(
        [str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
        capture_output=True, text=True, check=True,
    ).stdout.strip()  # fmt: skip
    lent = [p for p in site.getsitepackages() if Path(p).is_dir()]
    (Path(target) / "lent_dependencies.pth").write_text("\n".join(lent) + "\n")
    pip = [sys.executable, "-m", "pip"]
    subprocess.run([*pip, "wheel", "--no-deps", "-q", "-w", str(wheels), str(ROOT)], check=True)
    wheel = next(wheels.glob("marlmpc-*.whl"))
    # The venv's own interpreter runs pip (lent), so the package lands in the venv.
    install = [str(python), "-m", "pip", "install", "--no-deps", "-q", str(wheel)]
    subprocess.run(install, check=True, cwd=tmp)
    return env_dir / "bin"


def _run(bin_dir: Path, cwd: Path, *argv: str, timeout: int = 900):
    env = {
        **os.environ,
        "PATH": f"{bin_dir}{os.pathsep}{os.environ['PATH']}",
        "MARLMPC_JAX_CACHE": str(cwd.parent / "jax-cache"),
        "COLUMNS": "100",
    }
    env.pop("PYTHONPATH", None)
    return subprocess.run(
        list(argv), cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout
    )


@pytest.mark.slow
@pytest.mark.integration
def test_the_first_hour_has_no_papercut(venv, tmp_path):
    work = tmp_path / "work"
    work.mkdir()
    where = _run(venv, work, "python", "-c", "import marlmpc; print(marlmpc.__file__)")
    assert where.returncode == 0 and str(ROOT) not in where.stdout, where.stdout + where.stderr

    snippet = work / "readme_snippet.py"
    snippet.write_text("\n".join(FENCE.findall((ROOT / "README.md").read_text())))
    for attempt in (1, 2):
        quick = _run(venv, work, "marlmpc", "quickstart", "--minutes", "0.1")
        assert quick.returncode == 0, f"quickstart {attempt}: {quick.stdout}{quick.stderr}"
        assert "landing rate" in quick.stdout and "Traceback" not in quick.stderr
        assert "--ppo" not in quick.stdout  # it names no flag it does not take
        ran = _run(venv, work, "python", str(snippet))
        assert ran.returncode == 0, f"README snippet, run {attempt}:\n{ran.stdout}{ran.stderr}"
    assert (work / "runs" / "quickstart" / "training_curve.png").exists()
    assert (work / "runs" / "mine" / "checkpoint.npz").exists()

    listed = _run(venv, work, "marlmpc", "policies")
    assert listed.returncode == 0
    for name in ("landing_mpc_robust", "pe_mpc_256x2", "pe_mlp_512x2", "landing_mlp_256x2"):
        assert name in listed.stdout
    shown = _run(venv, work, "marlmpc", "eval", "landing_mlp_256x2", "--episodes", "4")
    assert shown.returncode == 0 and "wrote" in shown.stdout, shown.stderr
    drawn = _run(venv, work, "marlmpc", "trajectories", "landing_mlp_256x2", "--trials", "2")
    assert drawn.returncode == 0 and drawn.stdout.strip().endswith(".png"), drawn.stderr

    _wrong_invocations_are_one_line(venv, work)
    _wrong_python_calls_raise_our_errors(venv, work)


def _wrong_invocations_are_one_line(venv: Path, work: Path) -> None:
    corrupt = work / "corrupt"
    corrupt.mkdir()
    (corrupt / "config.yaml").write_text((work / "runs" / "mine" / "config.yaml").read_text())
    (corrupt / "checkpoint.npz").write_bytes(os.urandom(2048))
    text = work / "text_run"
    text.mkdir()
    (text / "config.yaml").write_text((work / "runs" / "mine" / "config.yaml").read_text())
    (text / "checkpoint.npz").write_text("not a checkpoint\n")
    wrong = {
        ("nope",): "unknown command 'nope'",
        ("train",): "name a preset",
        ("train", "landing_mpcc"): "unknown preset 'landing_mpcc'",
        ("train", "landing_mlp", "--total-world-steps", "0"): "--total-world-steps must be",
        ("train", "landing_mlp", "--ppo.n-worlds", "-3"): "--ppo.n-worlds must be",
        ("train", "landing_mlp", "--ppo.lr", "0"): "--ppo.lr must be",
        ("train", "landing_mlp", "--max-minutes", "-1"): "--max-minutes must be",
        (
            "train",
            "landing_mlp",
            "--ppo.learning-rate",
            "3",
        ): "see marlmpc train landing_mlp --help",
        ("train", "landing_mlp", "--name", "mine"): "already exists",
        ("train", "--resume", "no_such_run"): "cannot resume no_such_run",
        ("train", "--resume", "corrupt"): "not a marlmpc checkpoint",
        ("train", "--resume", "text_run"): "not a marlmpc checkpoint",
        ("train", "--config", "missing.yaml"): "missing.yaml does not exist",
        ("quickstart", "--minutes", "-1"): "--minutes must be positive",
        ("quickstart", "--minutes", "0"): "--minutes must be positive",
        ("eval", "landing_mcp"): "neither a run directory nor a shipped policy",
        ("eval", "landing_mpc", "--episodes", "0"): "--episodes must be at least 1",
        ("eval", "landing_mpc", "--episodes", "many"): "Error parsing --episodes",
        ("eval", "landing_mpc", "--epsiodes", "3"): "did you mean --episodes?",
        ("eval", "landing_mpc", "--level", "0"): "--level must be at least 1",
        ("eval", "landing_mpc", "--seed", "-2"): "--seed must be at least 0",
        ("eval", "corrupt"): "not a marlmpc checkpoint",
        ("eval",): "Missing from marlmpc eval",
        ("report",): "name at least one run",
        ("report", "landing_mpc", "--episodes", "0"): "--episodes must be at least 1",
        ("plot",): "name at least one run",
        ("trajectories", "landing_mpc", "--trials", "0"): "--trials must be at least 1",
        ("sweep-mass", "pe_mpc_256x2", "--episodes", "0"): "--episodes must be at least 1",
        ("render", "landing_mpc", "--every", "0"): "--every must be at least 1",
        ("export", "no_such_policy", "--out", "out"): "neither a run directory",
        ("bench", "inference"): "name at least one run",
    }
    for argv, expected in wrong.items():
        tic = time.perf_counter()
        out = _run(venv, work, "marlmpc", *argv, timeout=120)
        seconds = time.perf_counter() - tic
        lines = [line for line in out.stderr.splitlines() if line.strip()]
        said = " ".join(argv)
        assert out.returncode != 0, f"marlmpc {said}: exit 0\n{out.stdout}"
        assert len(lines) == 1 and lines[0].startswith("marlmpc"), f"marlmpc {said}: {lines}"
        assert expected in lines[0], f"marlmpc {said}: {lines[0]}"
        assert "compiling" not in out.stdout and seconds < 60, f"marlmpc {said}: {seconds:.0f} s"
    assert not (work / "runs" / "landing_mlp").exists()  # no refused call made a run


PYTHON_CALLS = """
import marlmpc
from marlmpc.errors import MarlmpcError
calls = [
    lambda: marlmpc.train("landing_mlp", name="mine"),
    lambda: marlmpc.train("landing_mlp", name="mine", total_world_steps=0),
    lambda: marlmpc.train("landing_mlp", name="x", ppo={"n_worlds": 0}),
    lambda: marlmpc.train("landing_mlp", name="x", ppo={"learning_rate": 1.0}),
    lambda: marlmpc.train("landing_mlp", name="x", max_minutes="soon"),
    lambda: marlmpc.train("landing_mlp", name="never_trained", resume=True),
    lambda: marlmpc.train(42),
    lambda: marlmpc.evaluate("landing_mpc", episodes=0),
    lambda: marlmpc.evaluate("landing_mpc", episodes="10"),
    lambda: marlmpc.evaluate("landing_mcp"),
    lambda: marlmpc.evaluate("landing_mpc", transfer="yes"),
    lambda: marlmpc.load_policy("corrupt"),
    lambda: marlmpc.load_policy(3.5),
    lambda: marlmpc.make("landin"),
    lambda: marlmpc.make("landing", n_worlds=-1),
]
for call in calls:
    try:
        call()
    except MarlmpcError as err:
        print(type(err).__name__, "|", err)
    else:
        print("NO ERROR")
"""


def _wrong_python_calls_raise_our_errors(venv: Path, work: Path) -> None:
    out = _run(venv, work, "python", "-c", PYTHON_CALLS, timeout=300)
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    assert len(lines) == PYTHON_CALLS.count("lambda:"), out.stdout
    assert "NO ERROR" not in out.stdout
    assert "force=True" in lines[0] and "resume=True" in lines[0] and "--" not in lines[0]
    assert "total_world_steps must be at least 1" in lines[1]
    assert "not a marlmpc checkpoint" in lines[11]
