"""Evaluation counts the MPC actors' solves: steps, non-converged ones and, with state
constraints, the steps whose solve violated them (``evaluate.solver_report``)."""

import shutil

from marlmpc.cli.tasks import solver_line
from marlmpc.eval.evaluate import evaluate_run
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
    plain_report, _ = evaluate_run(plain, episodes=2, level=10, seed=3)
    assert "constrained_steps" not in plain_report["mpc"]
    assert plain_report["mpc"]["steps"] > 0
