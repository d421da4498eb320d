"""The timing benchmarks' entry point (``benchmarks/run.py``): selection, printed ratios, the
CSV and the process each benchmark runs in, on fake benchmarks that measure nothing."""

import ast
import csv
import importlib.util
import os
import sys
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parents[1] / "benchmarks"


@pytest.fixture(scope="module")
def bench():
    """``benchmarks/run.py`` as a module (its folder on the path, as when run as a script)."""
    sys.path.insert(0, str(BENCH))
    try:
        spec = importlib.util.spec_from_file_location("benchmarks_run", BENCH / "run.py")
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        yield module
    finally:
        sys.path.remove(str(BENCH))


def fake_suite(bench, calls: list):
    """(registry, measure) of three fake benchmarks; ``measure`` records its calls."""
    Row, compared = bench.Row, sys.modules["row"].compared
    registry = {"alpha": "first", "beta": "second", "gamma": "third"}

    def measure(name: str, quick: bool):
        calls.append((name, quick))
        batch = 1 if quick else 256
        return [
            Row(name, f"MLP batch {batch}", 8.0, "ms"),
            compared(name, f"MPC batch {batch}", 16.0, "ms", "the MLP", 8.0),
        ]

    return registry, measure


def test_the_ratio_is_the_value_over_the_baseline_and_is_printed(bench):
    row = sys.modules["row"].compared("mpc", "N=2 batch 256 forward", 16.0, "ms", "the MLP", 8.0)
    assert row.ratio == pytest.approx(2.0)
    assert row.line() == "mpc N=2 batch 256 forward: 16.0 ms, 2.00x the MLP"
    assert bench.Row("mpc", "MLP forward", 0.0123, "ms").line() == "mpc MLP forward: 0.0123 ms"
    assert bench.Row.from_dict(row.as_dict()) == row


def test_only_runs_the_named_benchmarks_in_suite_order(bench, capsys):
    calls = []
    registry, measure = fake_suite(bench, calls)
    assert bench.main(["--only", "gamma", "alpha", "--quick"], registry, measure) == 0
    assert calls == [("alpha", True), ("gamma", True)]
    out = capsys.readouterr().out
    assert "alpha MPC batch 1: 16.0 ms, 2.00x the MLP" in out
    assert "beta" not in out


def test_an_unknown_name_is_refused_with_the_known_ones(bench, capsys):
    registry, measure = fake_suite(bench, [])
    with pytest.raises(SystemExit) as exit_:
        bench.main(["--only", "delta"], registry, measure)
    assert exit_.value.code == 2
    assert "alpha, beta, gamma" in capsys.readouterr().err


def test_the_csv_has_a_row_per_measurement(bench, tmp_path):
    registry, measure = fake_suite(bench, [])
    out = tmp_path / "bench.csv"
    assert bench.main(["--csv", str(out)], registry, measure) == 0
    with out.open() as f:
        reader = csv.DictReader(f)
        rows = list(reader)
    assert tuple(reader.fieldnames) == ("benchmark", "case", "value", "unit", "baseline", "ratio")
    assert [r["benchmark"] for r in rows] == ["alpha", "alpha", "beta", "beta", "gamma", "gamma"]
    baseline, mpc = rows[:2]
    assert (baseline["case"], baseline["baseline"], baseline["ratio"]) == ("MLP batch 256", "", "")
    assert mpc["baseline"] == "the MLP"
    assert float(mpc["value"]) / 8.0 == pytest.approx(float(mpc["ratio"]))


def test_a_failing_benchmark_is_reported_and_the_others_run(bench, tmp_path, capsys):
    calls = []
    registry, measure = fake_suite(bench, calls)

    def flaky(name, quick):
        if name == "beta":
            raise bench.BenchmarkFailed("beta: its process exited with status 1")
        return measure(name, quick)

    out = tmp_path / "bench.csv"
    assert bench.main(["--csv", str(out)], registry, flaky) == 1
    assert [c[0] for c in calls] == ["alpha", "gamma"]
    assert "failed: beta" in capsys.readouterr().err
    assert len(out.read_text().splitlines()) == 1 + 4


FAKE = """
from row import Row, compared


def rows(quick=False):
    n = 1 if quick else 4096
    return [Row("fake", f"batch {n}", 2.0, "ms"),
            compared("fake", f"MPC batch {n}", 3.0, "ms", "the MLP", 2.0)]
"""


def test_a_benchmark_runs_in_a_process_of_its_own(bench, tmp_path):
    (tmp_path / "fake_benchmark.py").write_text(FAKE)
    (tmp_path / "broken_benchmark.py").write_text("raise ImportError('no such thing')\n")
    env = {**os.environ, "PYTHONPATH": str(tmp_path)}
    rows = bench.rows_in_subprocess("fake_benchmark", True, env=env)
    assert [r.case for r in rows] == ["batch 1", "MPC batch 1"]
    assert rows[1].ratio == pytest.approx(1.5)
    assert bench.rows_in_subprocess("fake_benchmark", False, env=env)[0].case == "batch 4096"
    with pytest.raises(bench.BenchmarkFailed, match="broken_benchmark"):
        bench.rows_in_subprocess("broken_benchmark", True, env=env)


def test_every_listed_benchmark_is_a_module_here_with_rows(bench):
    for name in bench.BENCHMARKS:
        tree = ast.parse((BENCH / f"{name}.py").read_text())
        functions = {n.name for n in tree.body if isinstance(n, ast.FunctionDef)}
        assert "rows" in functions, name
    scripts = {p.stem for p in BENCH.glob("*.py")} - {"run", "row"}
    assert scripts == set(bench.BENCHMARKS), "benchmarks/ holds the timing benchmarks only"
