"""One measurement of a timing benchmark, as ``benchmarks/run.py`` prints and writes it.

Every benchmark module here has ``rows(quick: bool = False) -> list[Row]``: its
measurements, each compared with the baseline the benchmark times in the same process
(the MLP beside the MPC, the uncompiled training code beside the exported program, ...).
A row without a baseline is a measurement of its own (a baseline's time, a compile time).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

COLUMNS = ("benchmark", "case", "value", "unit", "baseline", "ratio")


@dataclass(frozen=True)
class Row:
    """One measurement.

    Attributes:
        benchmark: the module that measured it (``mpc``, ``train``, ...).
        case: what was measured, e.g. "quadrotor batch 256 float32 forward".
        value: the measurement, in ``unit``.
        unit: "ms", "s", "world-steps/s", "ops", ...
        baseline: what ``ratio`` compares the value with, e.g. "the MLP" ("" for none).
        ratio: value / the baseline's value in the same unit (None without a baseline).
    """

    benchmark: str
    case: str
    value: float
    unit: str
    baseline: str = ""
    ratio: float | None = None

    def line(self) -> str:
        """The row as one printed line: "case: value unit, ratio x the baseline"."""
        text = f"{self.benchmark} {self.case}: {_number(self.value)} {self.unit}"
        if self.ratio is not None:
            text += f", {self.ratio:.2f}x {self.baseline}"
        return text

    def as_dict(self) -> dict:
        """{column: value} in ``COLUMNS`` order."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> Row:
        """The row of ``as_dict``'s output (read back from a benchmark's process)."""
        missing = [c for c in COLUMNS[:4] if c not in data]
        if missing:
            raise ValueError(f"a benchmark row needs {missing}: {data!r}")
        ratio = data.get("ratio")
        return cls(
            str(data["benchmark"]),
            str(data["case"]),
            float(data["value"]),
            str(data["unit"]),
            str(data.get("baseline") or ""),
            None if ratio is None else float(ratio),
        )


def compared(
    benchmark: str, case: str, value: float, unit: str, baseline: str, baseline_value: float
) -> Row:
    """A row with its ratio to the baseline's value (same unit): value / baseline_value."""
    ratio = value / baseline_value if baseline_value else math.nan
    return Row(benchmark, case, float(value), unit, baseline, ratio)


def _number(value: float) -> str:
    """Three significant digits, no exponent for everyday magnitudes (0.0123, 16.0, 4,096)."""
    if value == 0 or not math.isfinite(value):
        return f"{value:g}"
    if abs(value) >= 1000:
        return f"{value:,.0f}"
    digits = max(0, 2 - math.floor(math.log10(abs(value))))
    return f"{value:.{digits}f}"
