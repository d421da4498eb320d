"""Evaluation counts the MPC actors' solves: steps, non-converged ones and, with state
constraints, the steps whose solve violated them (``evaluate.solver_report``)."""

import shutil

import numpy as np

from marlmpc.cli.tasks import solver_line
from marlmpc.eval.evaluate import evaluate_run, solver_report
from marlmpc.resources import pretrained_dir


def test_an_evaluation_reports_the_mpc_solves_and_constraint_violations(tmp_path):
    plain = pretrained_dir() / "pe_mpc_256x2"
    safe = tmp_path / "pe_safe"
    shutil.copytree(plain, safe)
    config = (safe / "config.yaml").read_text()
    assert "mpc_constraints" not in config
    (safe / "config.yaml").write_text(
        config.replace(
            "  mpc_iterations: null\n", "  mpc_iterations: null\n  mpc_constraints: safe\n"
        )
    )
    report, _ = evaluate_run(safe, episodes=2, level=10, seed=3)
    mpc = report["mpc"]
    assert mpc["steps"] > 0 and mpc["constrained_steps"] == mpc["steps"]
    assert 0 <= mpc["constraint_violated"] <= mpc["constrained_steps"]
    assert mpc["constraint_violated_share"] == mpc["constraint_violated"] / mpc["steps"]
    assert "state constraints violated in" in solver_line(mpc)
    # Without constraints the report counts the solves alone; without MPC actors, nothing.
    counts = {"mpc_steps": np.array([5, 7]), "mpc_nonconverged": np.array([0, 1])}
    assert solver_report(counts) == {"mpc": {"steps": 12, "nonconverged": 1}}
    assert solver_report({"captures": np.array([1])}) == {}
