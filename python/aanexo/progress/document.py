"""A report as a list of blocks, written as Markdown and as one self-contained HTML file.

The blocks are few — headings, paragraphs, lists, tables, figures, a note — and the text inside
them plain, but for ``code`` in back-quotes. Figures are PNG files: Markdown links them by their
path relative to the report; HTML embeds them (base64), so the HTML file is the whole report
and opens without the folder or a network.
"""

from __future__ import annotations

import base64
import html
import re
from dataclasses import dataclass, field
from pathlib import Path


@dataclass
class Document:
    title: str
    blocks: list[tuple] = field(default_factory=list)

    def h2(self, text: str) -> None:
        self.blocks.append(("h2", text))

    def h3(self, text: str) -> None:
        self.blocks.append(("h3", text))

    def p(self, text: str) -> None:
        self.blocks.append(("p", text))

    def note(self, text: str) -> None:
        """A paragraph set apart: what the reader must not misread."""
        self.blocks.append(("note", text))

    def ul(self, items: list[str]) -> None:
        if items:
            self.blocks.append(("ul", list(items)))

    def table(self, header: list[str], rows: list[list[str]], align: str = "") -> None:
        """``align``: one letter a column, ``l`` or ``r`` (default: the first left, the rest
        right)."""
        a = align or "l" + "r" * (len(header) - 1)
        self.blocks.append(("table", list(header), [list(r) for r in rows], a))

    def figure(self, path: Path, caption: str) -> None:
        self.blocks.append(("figure", Path(path), caption))

    # --- Markdown -----------------------------------------------------------------------------
    def markdown(self, base: Path) -> str:
        out = [f"# {self.title}", ""]
        for b in self.blocks:
            kind = b[0]
            if kind == "h2":
                out += [f"## {b[1]}", ""]
            elif kind == "h3":
                out += [f"### {b[1]}", ""]
            elif kind == "p":
                out += [b[1], ""]
            elif kind == "note":
                out += [f"> {b[1]}", ""]
            elif kind == "ul":
                out += [f"- {item}" for item in b[1]] + [""]
            elif kind == "table":
                _, header, rows, align = b
                out.append("| " + " | ".join(_cell(h) for h in header) + " |")
                out.append("| " + " | ".join("---:" if a == "r" else "---" for a in align) + " |")
                out += ["| " + " | ".join(_cell(c) for c in r) + " |" for r in rows]
                out.append("")
            elif kind == "figure":
                _, path, caption = b
                rel = path.relative_to(base) if path.is_relative_to(base) else path
                out += [f"![{caption}]({rel.as_posix()})", "", f"*{caption}*", ""]
        return "\n".join(out)

    # --- HTML ---------------------------------------------------------------------------------
    def html(self) -> str:
        body = [f"<h1>{_inline(self.title)}</h1>"]
        for b in self.blocks:
            kind = b[0]
            if kind in ("h2", "h3"):
                body.append(f"<{kind}>{_inline(b[1])}</{kind}>")
            elif kind == "p":
                body.append(f"<p>{_inline(b[1])}</p>")
            elif kind == "note":
                body.append(f'<p class="note">{_inline(b[1])}</p>')
            elif kind == "ul":
                body.append("<ul>" + "".join(f"<li>{_inline(i)}</li>" for i in b[1]) + "</ul>")
            elif kind == "table":
                _, header, rows, align = b
                cls = ['class="r"' if a == "r" else "" for a in align]
                head = "".join(
                    f"<th {c}>{_inline(h)}</th>" for h, c in zip(header, cls, strict=True)
                )
                trs = "".join(
                    "<tr>"
                    + "".join(f"<td {c}>{_inline(x)}</td>" for x, c in zip(r, cls, strict=True))
                    + "</tr>"
                    for r in rows
                )
                body.append(f"<table><thead><tr>{head}</tr></thead><tbody>{trs}</tbody></table>")
            elif kind == "figure":
                _, path, caption = b
                data = base64.b64encode(Path(path).read_bytes()).decode("ascii")
                body.append(
                    f'<figure><img alt="{html.escape(caption)}" '
                    f'src="data:image/png;base64,{data}"><figcaption>{_inline(caption)}'
                    "</figcaption></figure>"
                )
        return (
            '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
            f"<title>{html.escape(self.title)}</title><style>{_CSS}</style></head><body>\n"
            + "\n".join(body)
            + "\n</body></html>\n"
        )


_CSS = (
    "body{font-family:system-ui,-apple-system,'Segoe UI',sans-serif;max-width:62rem;"
    "margin:2rem auto;padding:0 1rem;line-height:1.45;color:#222}"
    "table{border-collapse:collapse;margin:0.5rem 0 1rem;font-size:0.9rem}"
    "th,td{border-bottom:1px solid #ddd;padding:0.25rem 0.6rem;text-align:left}"
    "th{background:#f3f3f3}.r{text-align:right}"
    ".note{background:#fff7e0;border-left:4px solid #e0a800;padding:0.5rem 0.8rem}"
    "figure{margin:1rem 0}img{max-width:100%}figcaption{font-size:0.9rem;color:#555}"
    "code{background:#f3f3f3;padding:0 0.2rem}"
)


def _cell(text: str) -> str:
    return str(text).replace("|", "/").replace("\n", " ")


def _inline(text: str) -> str:
    """Escaped text, ``code`` in back-quotes as <code>."""
    parts = re.split(r"`([^`]*)`", str(text))
    return "".join(
        f"<code>{html.escape(p)}</code>" if k % 2 else html.escape(p) for k, p in enumerate(parts)
    )
