"""Every example of the API reference runs as written.

The API reference (``docs/reference/*.md``) renders, with mkdocstrings, each package named
by a ``::: marlmpc.<name>`` line with all its public submodules, classes, functions and
attributes. In their docstrings an *example* is

- an indented code block (Markdown's: lines indented at least four spaces beyond the text
  before them, after a blank line or a line ending in ``:`` or ``::``) whose first line is
  ``import ...`` or ``from ... import ...``: a snippet that imports what it uses, offered
  for pasting. Other indented blocks (formulas, data formats, sketches with placeholder
  names such as ``CostGroup(...)``) illustrate and are not run;
- a ```python fence;
- the ``>>>`` lines of a docstring, run as a doctest (outputs compared, ``...`` matching
  anything).

The ```python fences of the reference pages themselves count too. One docstring's (or
page's) examples run in order in one namespace, as a reader would paste them into a fresh
Python session: in a subprocess of their own (this file run as a script), in an empty
working folder, as ``tests/test_docs_snippets.py`` runs the guides. An example must be
small (a few episodes, a tiny training): each docstring's examples get ``TIMEOUT_S``.
"""

import ast
import doctest
import inspect
import re
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
REFERENCE = ROOT / "docs" / "reference"
DIRECTIVE = re.compile(r"^::: (marlmpc(?:\.\w+)*)\s*$", re.M)
FENCE = re.compile(r"^[ \t]*```python\n(.*?)^[ \t]*```", re.S | re.M)
IMPORT = re.compile(r"(import|from)\s")
TIMEOUT_S = 300
"""Seconds for one docstring's examples, imports and compilation included."""

Example = tuple[str, str]
"""(kind, code): kind ``"script"`` runs with ``exec``, ``"doctest"`` with doctest."""


def _indent(line: str) -> int:
    return len(line) - len(line.lstrip())


def indented_blocks(doc: str) -> list[tuple[int, str]]:
    """(first line, code) of each indented code block of a (cleaned) docstring, dedented."""
    lines = doc.splitlines()
    blocks, text_indent, previous, i = [], 0, "", 0
    while i < len(lines):
        line = lines[i]
        opens = not previous.strip() or previous.rstrip().endswith(":")
        if line.strip() and _indent(line) >= text_indent + 4 and opens:
            j = i + 1
            while j < len(lines) and (not lines[j].strip() or _indent(lines[j]) >= _indent(line)):
                j += 1
            blocks.append((i, textwrap.dedent("\n".join(lines[i:j])).strip("\n") + "\n"))
            previous, i = lines[j - 1], j
            continue
        if line.strip():
            text_indent = _indent(line)
        previous, i = line, i + 1
    return blocks


def fenced_blocks(text: str) -> list[tuple[int, str]]:
    """(first line, code) of each ```python block of a docstring or page, dedented."""
    return [(text.count("\n", 0, m.start()), textwrap.dedent(m[1])) for m in FENCE.finditer(text)]


def docstring_examples(doc: str) -> list[Example]:
    """A docstring's examples by the convention above: its scripts in order, then its
    doctest."""
    scripts = [(i, b) for i, b in indented_blocks(doc) if IMPORT.match(b)] + fenced_blocks(doc)
    found = [("script", b) for _, b in sorted(scripts)]
    if any(line.lstrip().startswith(">>>") for line in doc.splitlines()):
        found.append(("doctest", doc))
    return found


def reference_modules() -> list[str]:
    """The packages and modules the reference pages render (``::: name``)."""
    return sorted(
        {m for page in REFERENCE.glob("*.md") for m in DIRECTIVE.findall(page.read_text())}
    )


def source_files(name: str) -> list[tuple[str, Path]]:
    """(module name, file) of ``name`` and, for a package, of its public submodules."""
    path = ROOT / name.replace(".", "/")
    if not path.is_dir():
        return [(name, path.with_suffix(".py"))]
    found = []
    for file in sorted(path.rglob("*.py")):
        parts = file.relative_to(ROOT).with_suffix("").parts
        if parts[-1] == "__init__":
            parts = parts[:-1]
        if not any(part.startswith("_") for part in parts):
            found.append((".".join(parts), file))
    return found


def _documented(body: list[ast.stmt], prefix: str):
    """(qualified name, docstring) of the public classes, functions and attributes in
    ``body``, recursing into classes."""
    for k, node in enumerate(body):
        if isinstance(node, ast.ClassDef | ast.FunctionDef | ast.AsyncFunctionDef):
            if node.name.startswith("_") and node.name != "__init__":
                continue
            if doc := ast.get_docstring(node):
                yield f"{prefix}.{node.name}", doc
            if isinstance(node, ast.ClassDef):
                yield from _documented(node.body, f"{prefix}.{node.name}")
        elif isinstance(node, ast.Assign | ast.AnnAssign) and k + 1 < len(body):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            nxt = body[k + 1]
            names = [t.id for t in targets if isinstance(t, ast.Name)]
            if names and not names[0].startswith("_") and isinstance(nxt, ast.Expr):
                if isinstance(nxt.value, ast.Constant) and isinstance(nxt.value.value, str):
                    yield f"{prefix}.{names[0]}", inspect.cleandoc(nxt.value.value)


def collect() -> dict[str, list[Example]]:
    """{where (a docstring's qualified name or a reference page): its examples}."""
    examples: dict[str, list[Example]] = {}
    for name in reference_modules():
        for module, file in source_files(name):
            tree = ast.parse(file.read_text())
            documented = list(_documented(tree.body, module))
            if doc := ast.get_docstring(tree):
                documented.insert(0, (module, doc))
            for where, doc in documented:
                if found := docstring_examples(doc):
                    examples[where] = found
    for page in sorted(REFERENCE.glob("*.md")):
        if blocks := fenced_blocks(page.read_text()):
            examples[str(page.relative_to(ROOT))] = [("script", b) for _, b in blocks]
    return examples


def execute(where: str, examples: list[Example]) -> None:
    """Run ``examples`` (those of ``where``) in order in one namespace, in this process."""
    namespace: dict = {"__name__": "__main__"}
    for i, (kind, code) in enumerate(examples, 1):
        print(f"--- {where}, example {i}", flush=True)
        if kind == "script":
            exec(compile(code, f"{where} (example {i})", "exec"), namespace)
            continue
        test = doctest.DocTestParser().get_doctest(code, namespace, where, where, 0)
        runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS)
        runner.run(test)
        if runner.failures:
            raise SystemExit(f"{where}: {runner.failures} doctest example(s) failed")


EXAMPLES = collect()


def test_a_doctest_compares_outputs(capsys):
    execute("ok", [("script", "x = 2\n"), ("doctest", ">>> x + 1\n3\n")])
    with pytest.raises(SystemExit, match="1 doctest example"):
        execute("wrong", [("doctest", ">>> 1 + 1\n3\n")])


def test_the_convention():
    doc = textwrap.dedent("""\
        Summary.

            import math
            print(math.pi)

        A formula:

            y = a x + b

        Data, one line a frame::

            {"pos": [x, y, z]}

        Args:
            n: how many.

        ```python
        from math import tau
        ```

        >>> 1 + 1
        2
        """)
    assert docstring_examples(doc) == [
        ("script", "import math\nprint(math.pi)\n"),
        ("script", "from math import tau\n"),
        ("doctest", doc),
    ]


def test_the_reference_renders_the_public_packages():
    packages = {"marlmpc.api", "marlmpc.mpc", "marlmpc.policies", "marlmpc.envs"}
    assert packages | {"marlmpc.mappo", "marlmpc.deploy"} <= set(reference_modules())


def test_the_api_module_example_is_found():
    """The front door's module docstring, the example atop the API reference."""
    assert "marlmpc.api" in EXAMPLES
    code = "".join(code for _, code in EXAMPLES["marlmpc.api"])
    assert "marlmpc.load_policy(" in code and "policy.act(" in code


@pytest.mark.parametrize("where", sorted(EXAMPLES))
def test_reference_example_runs(where, tmp_path):
    try:
        out = subprocess.run(
            [sys.executable, __file__, where],
            cwd=tmp_path,
            capture_output=True,
            text=True,
            timeout=TIMEOUT_S,
        )
    except subprocess.TimeoutExpired as e:
        output = [s.decode() if isinstance(s, bytes) else s or "" for s in (e.stdout, e.stderr)]
        pytest.fail(
            f"{where}: its examples ran past {TIMEOUT_S} s; an example must be small (a few"
            f" episodes, a tiny training):\n" + "\n".join(output)
        )
    assert out.returncode == 0, f"{where}:\n{out.stdout}\n{out.stderr}"
    assert out.stdout.count(f"--- {where}, example") == len(EXAMPLES[where])


if __name__ == "__main__":
    execute(sys.argv[1], collect()[sys.argv[1]])
