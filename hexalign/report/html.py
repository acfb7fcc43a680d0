"""The report: ``report.md`` and a self-contained ``report.html`` (figures embedded as PNG data),
the figures also as PNG files. Markdown is the source; the HTML is rendered from it by a small
converter for the subset the report uses (headings, paragraphs, tables, images)."""

from __future__ import annotations

import base64
import html
import re
from pathlib import Path

from ..outputs import atomic_write_text

__all__ = ["markdown_to_html", "write_report"]

_CSS = """body{font-family:system-ui,sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;color:#222}
table{border-collapse:collapse;margin:1em 0;font-size:0.9em}th,td{border:1px solid #bbb;padding:3px 8px;
text-align:right}th{background:#eee}td:first-child,th:first-child{text-align:left}img{max-width:100%}
code{background:#f3f3f3;padding:0 3px}"""


def _inline(text: str) -> str:
    out = html.escape(text)
    out = re.sub(r"\*\*(.+?)\*\*", r"<strong>\1</strong>", out)
    return re.sub(r"`(.+?)`", r"<code>\1</code>", out)


def markdown_to_html(markdown: str, images: dict[str, bytes], title: str) -> str:
    """HTML of the report's markdown; ``![alt](name.png)`` become embedded images from ``images``."""
    lines = markdown.splitlines()
    body: list[str] = []
    i = 0
    while i < len(lines):
        line = lines[i]
        if line.startswith("#"):
            level = len(line) - len(line.lstrip("#"))
            body.append(f"<h{level}>{_inline(line[level:].strip())}</h{level}>")
        elif line.startswith("|"):
            rows = []
            while i < len(lines) and lines[i].startswith("|"):
                rows.append([c.strip() for c in lines[i].strip().strip("|").split("|")])
                i += 1
            body.append("<table>")
            body.append("<tr>" + "".join(f"<th>{_inline(c)}</th>" for c in rows[0]) + "</tr>")
            for row in rows[2:]:
                body.append("<tr>" + "".join(f"<td>{_inline(c)}</td>" for c in row) + "</tr>")
            body.append("</table>")
            continue
        elif (m := re.fullmatch(r"!\[(.*)\]\((.+)\)", line.strip())):
            data = base64.b64encode(images[m.group(2)]).decode()
            body.append(f'<figure><img alt="{html.escape(m.group(1))}" src="data:image/png;base64,{data}">'
                        f"<figcaption>{_inline(m.group(1))}</figcaption></figure>")
        elif line.strip():
            body.append(f"<p>{_inline(line)}</p>")
        i += 1
    # marks how many figures the browser decoded (read by the headless-browser test)
    script = ("<script>window.addEventListener('load',()=>{const n=[...document.images].filter("
              "i=>i.complete&&i.naturalWidth>0).length;document.body.setAttribute('data-images-rendered',n)})"
              "</script>")
    return (f"<!DOCTYPE html>\n<html><head><meta charset='utf-8'><title>{html.escape(title)}</title>"
            f"<style>{_CSS}</style></head><body>\n" + "\n".join(body) + f"\n{script}\n</body></html>\n")


def write_report(out: Path, markdown: str, images: dict[str, bytes], title: str) -> list[Path]:
    """Write the figures, ``report.md`` and ``report.html`` into ``out`` (each atomically)."""
    files = []
    for name, data in images.items():
        tmp = out / f".{name}.tmp"
        tmp.write_bytes(data)
        tmp.replace(out / name)
        files.append(out / name)
    files.append(atomic_write_text(out / "report.md", markdown))
    files.append(atomic_write_text(out / "report.html", markdown_to_html(markdown, images, title)))
    return files
