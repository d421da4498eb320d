"""A report as a list of blocks, written both as Markdown (figures linked) and as a single
self-contained HTML file (figures embedded as base64 PNGs)."""

from __future__ import annotations

import base64
import html
from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class Block:
    """One piece of a report: kind "h1", "h2", "p", "md" (Markdown table or list) or
    "img" (text = path of a PNG, caption = alt text)."""

    kind: str
    text: str
    caption: str = ""


def to_markdown(blocks: list[Block], base: Path) -> str:
    """Markdown with image paths relative to ``base`` (the report's folder)."""
    out = []
    for b in blocks:
        if b.kind == "h1":
            out.append(f"# {b.text}")
        elif b.kind == "h2":
            out.append(f"## {b.text}")
        elif b.kind in ("p", "md"):
            out.append(b.text)
        elif b.kind == "img":
            out.append(f"![{b.caption}]({_relative(Path(b.text), base)})")
            if b.caption:
                out.append(f"*{b.caption}*")
        else:
            raise ValueError(f"unknown report block kind {b.kind!r}")
    return "\n\n".join(out) + "\n"


def to_html(blocks: list[Block], title: str) -> str:
    """One HTML page; Markdown tables become <table>s and bullet lists <ul>s, images are
    embedded."""
    body = []
    for b in blocks:
        if b.kind in ("h1", "h2"):
            body.append(f"<{b.kind}>{html.escape(b.text)}</{b.kind}>")
        elif b.kind == "p":
            body.append(f"<p>{_inline(b.text)}</p>")
        elif b.kind == "md":
            body.append(_md_to_html(b.text))
        elif b.kind == "img":
            data = base64.b64encode(Path(b.text).read_bytes()).decode()
            alt = html.escape(b.caption)
            body.append(
                f'<figure><img alt="{alt}" src="data:image/png;base64,{data}">'
                f"<figcaption>{alt}</figcaption></figure>"
            )
    style = (
        "body{font-family:sans-serif;max-width:1100px;margin:2em auto;padding:0 1em}"
        "table{border-collapse:collapse;margin:1em 0}td,th{border:1px solid #bbb;padding:3px 8px}"
        "img{max-width:100%}figcaption{font-style:italic;color:#444}"
    )
    return (
        f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>{html.escape(title)}</title>"
        f"<style>{style}</style></head><body>\n" + "\n".join(body) + "\n</body></html>\n"
    )


def write_report(blocks: list[Block], out_dir: Path, title: str) -> tuple[Path, Path]:
    """Write ``report.md`` and ``report.html`` into ``out_dir``."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    md, page = out_dir / "report.md", out_dir / "report.html"
    md.write_text(to_markdown(blocks, out_dir))
    page.write_text(to_html(blocks, title))
    return md, page


def _relative(path: Path, base: Path) -> str:
    try:
        return str(path.resolve().relative_to(base.resolve()))
    except ValueError:
        return str(path.resolve())


def _inline(text: str) -> str:
    """Escape, then turn **bold** pairs into <b>."""
    parts = html.escape(text).split("**")
    return "".join(f"<b>{p}</b>" if i % 2 else p for i, p in enumerate(parts))


LIST_MARKS = ("- ", "* ")
"""Line starts of a Markdown bullet."""


def _md_to_html(text: str) -> str:
    """Markdown pipe tables to <table>, runs of bullet lines ("- ", "* ") to one <ul>;
    other lines to paragraphs."""
    out, rows, items = [], [], []

    def flush():
        if rows:
            head, *rest = rows
            cells = "".join(f"<th>{_inline(c)}</th>" for c in head)
            lines = [f"<tr>{cells}</tr>"]
            lines += ["<tr>" + "".join(f"<td>{_inline(c)}</td>" for c in r) + "</tr>" for r in rest]
            out.append("<table>" + "".join(lines) + "</table>")
            rows.clear()
        if items:
            out.append("<ul>" + "".join(f"<li>{_inline(i)}</li>" for i in items) + "</ul>")
            items.clear()

    for line in text.splitlines():
        s = line.strip()
        if s.startswith("|"):
            if items:
                flush()
            cells = [c.strip() for c in s.strip("|").split("|")]
            if not all(set(c) <= set("-: ") for c in cells):
                rows.append(cells)
            continue
        if s.startswith(LIST_MARKS):
            if rows:
                flush()
            items.append(s[2:].strip())
            continue
        flush()
        if s:
            out.append(f"<p>{_inline(s)}</p>")
    flush()
    return "\n".join(out)
