"""How the command line's help reads: tyro builds it from the commands' and configs'
docstrings, which are wrapped at 100 columns and written in reStructuredText.

``install()`` adapts two of tyro's text helpers for the rest of the process:

* a docstring's wrapped lines become one paragraph (tyro keeps a line break before an
  indented continuation line, so help sentences broke mid-line), and ````code```` marks
  show as 'code';
* an optional value's metavar shows only its type (``PATH``, not ``{None}|PATH``); its
  help says what leaving it out means.

tyro has no public setting for either; if its helpers move, help stays as tyro makes it
(``tests/cli/test_cli_help.py`` notices).
"""

from __future__ import annotations

import re

_CODE = re.compile(r"``([^`]+)``")


def paragraphs(text: str) -> str:
    """``text`` with each run of non-blank lines joined into one line (blank lines stay
    paragraph breaks) and ````x```` written 'x'."""
    out, current = [], []
    for line in text.splitlines():
        if line.strip():
            current.append(line.strip())
        elif current:
            out.append(" ".join(current))
            current = []
    if current:
        out.append(" ".join(current))
    return _CODE.sub(r"'\1'", "\n\n".join(out))


def flat_args(doc: str | None) -> str | None:
    """A Google-style docstring whose ``Args:`` entries each sit on one line (tyro reads a
    function's argument help as written, line breaks included), ````x```` written 'x'."""
    if not doc:
        return doc
    import inspect

    lines, out, in_args, indent = inspect.cleandoc(doc).splitlines(), [], False, None
    for line in lines:
        stripped = line.strip()
        if stripped in ("Args:", "Arguments:"):
            in_args, indent = True, None
            out.append(line)
            continue
        if in_args and stripped and not line.startswith(" "):
            in_args = False  # the next section
        if in_args and stripped:
            depth = len(line) - len(line.lstrip())
            if indent is None or depth <= indent:
                indent = depth
                out.append(line)
            else:
                out[-1] += " " + stripped
            continue
        out.append(line)
    return _CODE.sub(r"'\1'", "\n".join(out))


def metavar(parts) -> str:
    """tyro's union metavar without the ``{None}`` alternative of optional values."""
    parts = [p for p in parts if p not in ("{None}", "None", "NONE")] or list(parts)
    return _JOIN(parts)


_JOIN = None


def install() -> None:
    """Use ``paragraphs`` and ``metavar`` in tyro's help (idempotent)."""
    global _JOIN
    try:
        from tyro import _strings
    except ImportError:  # another tyro layout: leave its help as it is
        return
    if getattr(_strings.remove_single_line_breaks, "_marlmpc", False):
        return
    if hasattr(_strings, "join_union_metavars"):
        _JOIN = _strings.join_union_metavars
        metavar._marlmpc = True  # type: ignore[attr-defined]
        _strings.join_union_metavars = metavar
    paragraphs._marlmpc = True  # type: ignore[attr-defined]
    _strings.remove_single_line_breaks = paragraphs
