"""Seconds per test from pytest's ``--durations=0`` report, as ``tests/durations.txt``.

``tests/conftest.py`` starts the files with the most measured seconds first, so that on two
xdist workers a long file does not run alone at the end. Refresh the file after a full
cold-cache run whenever tests are added or change much::

    pytest -q --durations=0 > /tmp/pytest.log
    python tests/durations.py /tmp/pytest.log > tests/durations.txt

Each test's call, setup and teardown times are summed; tests are listed longest first.
"""

from __future__ import annotations

import re
import sys
from collections import defaultdict

_LINE = re.compile(r"^\s*([0-9.]+)s (call|setup|teardown)\s+(\S+)")


def parse(text: str) -> dict[str, float]:
    """{node id: seconds} from the text of a pytest run with ``--durations=0``."""
    seconds: dict[str, float] = defaultdict(float)
    for line in text.splitlines():
        m = _LINE.match(line)
        if m:
            seconds[m.group(3)] += float(m.group(1))
    return dict(seconds)


def main(path: str) -> None:
    with open(path) as f:
        seconds = parse(f.read())
    if not seconds:
        sys.exit(f"{path}: no '--durations=0' lines (run pytest with --durations=0)")
    print("# seconds per test (call + setup + teardown), from pytest --durations=0;")
    print("# written by tests/durations.py, read by tests/conftest.py to order files")
    for nodeid, s in sorted(seconds.items(), key=lambda kv: -kv[1]):
        print(f"{s:8.1f} {nodeid}")


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit("usage: python tests/durations.py PYTEST_LOG")
    main(sys.argv[1])
