"""The timing benchmarks, each against the baseline it times in the same process.

    python benchmarks/run.py [--quick] [--only NAME ...] [--csv OUT.csv] [--list]

Each benchmark is a module here with ``rows(quick) -> list[row.Row]`` (and a command line
of its own, ``python benchmarks/NAME.py --help``, with more settings). Every benchmark runs
in a Python process of its own, as when its script runs alone: several set process-wide
state before JAX starts (the CPU device count, XLA flags, XLA's optimizations, the
process's cores), which one shared process could not give each of them. Their processes
run one after the other, so they do not compete for the cores.

Prints each row as it comes ("mpc quadrotor batch 256 float32 forward: 16.0 ms, 2.10x the
MLP") and writes every row to ``--csv`` (columns benchmark, case, value, unit, baseline,
ratio; ratio = value / the baseline's value), rewritten after each benchmark so that an
interrupted run keeps what it measured. A benchmark that fails is reported and the others
still run; the exit status is then 1. ``--quick`` runs each at smaller settings (a smoke
run of the whole suite; the ratios are noisier). Absolute numbers depend on the machine
and its load; the ratios, measured in one process, much less.
"""

from __future__ import annotations

import argparse
import csv
import importlib
import json
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from row import COLUMNS, Row

HERE = Path(__file__).resolve().parent

BENCHMARKS = {
    "mpc": "the MPC solve against a 2x256 MLP actor, forward and forward + backward",
    "mpc_hessian": "the exact Hessian's differentiation modes against the first one",
    "mpc_soft": "the MPC with the evaders' soft state constraints against without",
    "mpc_program_size": "the backward pass's program (ops, compile time) against the forward's",
    "mpc_revision": "this checkout's interior point against git HEAD's",
    "envs": "each env's world-steps/s against crazyflow's bare step",
    "deploy_latency": "exported policies' batch-1 latency against the jitted training code",
    "host_cores": "one XLA device pinned to a core, or two devices, against all cores",
    "preset_throughput": "presets' training iterations against the 256x2 MLP preset's",
    "train_constraints": "a MAPPO iteration with soft state constraints against without",
    "train": "MAPPO iterations with MPC actors against MLP actors, per core placement",
}
"""Module name -> what it compares, in the order the suite runs them (quickest first)."""


class BenchmarkFailed(RuntimeError):
    """A benchmark's process failed (its own output says why)."""


def rows_in_process(name: str, quick: bool) -> list[Row]:
    """The rows of benchmark module ``name``, measured in this process."""
    if str(HERE) not in sys.path:
        sys.path.insert(0, str(HERE))
    module = importlib.import_module(name)
    rows = module.rows(quick=quick)
    if not all(isinstance(r, Row) for r in rows):
        raise TypeError(f"{name}.rows returned something other than Row objects")
    return rows


def rows_in_subprocess(name: str, quick: bool, env: dict[str, str] | None = None) -> list[Row]:
    """The rows of benchmark module ``name``, measured in a new Python process (its output
    goes to this one's)."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "rows.json"
        cmd = [sys.executable, str(Path(__file__).resolve()), "--rows-of", name, "--to", str(out)]
        done = subprocess.run(cmd + (["--quick"] if quick else []), env=env, check=False)
        if done.returncode != 0 or not out.exists():
            raise BenchmarkFailed(f"{name}: its process exited with status {done.returncode}")
        return [Row.from_dict(d) for d in json.loads(out.read_text())]


def write_csv(path: Path, rows: Sequence[Row]) -> None:
    """All rows as CSV with ``COLUMNS``; a row without a ratio leaves it empty."""
    with Path(path).open("w", newline="") as f:
        writer = csv.DictWriter(f, COLUMNS)
        writer.writeheader()
        for r in rows:
            writer.writerow({**r.as_dict(), "ratio": "" if r.ratio is None else r.ratio})


def parse_args(argv: Sequence[str] | None, names: Sequence[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        description=__doc__.splitlines()[0],
        epilog="benchmarks: " + ", ".join(names),
    )
    parser.add_argument("--quick", action="store_true", help="smaller settings (a smoke run)")
    parser.add_argument("--only", nargs="+", metavar="NAME", help="run just these benchmarks")
    parser.add_argument("--csv", type=Path, metavar="OUT.csv", help="write every row here")
    parser.add_argument("--list", action="store_true", help="list the benchmarks and exit")
    # One benchmark's rows measured in this process, written as JSON: how the suite runs
    # each benchmark in a process of its own.
    parser.add_argument("--rows-of", metavar="NAME", help=argparse.SUPPRESS)
    parser.add_argument("--to", type=Path, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    unknown = [n for n in args.only or () if n not in names]
    if unknown:
        parser.error(f"unknown benchmark(s) {', '.join(unknown)}; choose from {', '.join(names)}")
    if args.rows_of is not None and args.to is None:
        parser.error("--rows-of needs --to")
    return args


def main(
    argv: Sequence[str] | None = None,
    benchmarks: dict[str, str] | None = None,
    measure: Callable[[str, bool], list[Row]] = rows_in_subprocess,
) -> int:
    """Run the selected benchmarks (``measure(name, quick)`` gives one's rows), print their
    rows and write the CSV; returns the exit status (1 if any benchmark failed)."""
    benchmarks = BENCHMARKS if benchmarks is None else benchmarks
    args = parse_args(argv, list(benchmarks))
    if args.rows_of is not None:
        rows = rows_in_process(args.rows_of, args.quick)
        args.to.write_text(json.dumps([r.as_dict() for r in rows]))
        return 0
    if args.list:
        for name, what in benchmarks.items():
            print(f"{name:20s} {what}")
        return 0
    selected = [n for n in benchmarks if args.only is None or n in args.only]
    rows: list[Row] = []
    failed: list[str] = []
    for name in selected:
        print(f"== {name}: {benchmarks[name]}", flush=True)
        tic = time.perf_counter()
        try:
            new = measure(name, args.quick)
        except Exception as err:  # one benchmark's failure must not end the suite
            failed.append(name)
            print(f"{name} failed: {type(err).__name__}: {err}", file=sys.stderr, flush=True)
            continue
        for r in new:
            print(r.line(), flush=True)
        print(f"({name}: {time.perf_counter() - tic:.0f} s)", flush=True)
        rows += new
        if args.csv is not None:
            write_csv(args.csv, rows)
    if args.csv is not None:
        write_csv(args.csv, rows)
        print(f"{len(rows)} rows -> {args.csv}")
    if failed:
        print(f"failed: {', '.join(failed)}", file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
