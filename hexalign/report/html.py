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

_CSS = """body{font-family:system-ui,sans-serif;max-width:1100px;margin:1em auto;padding:0 1em;color:#222}
table{border-collapse:collapse;margin:1em 0;font-size:0.9em}th,td{border:1px solid #bbb;padding:3px 8px;
vertical-align:top}th{background:#eee}.l{text-align:left}.r{text-align:right}.c{text-align:center}
img{max-width:100%}code{background:#f3f3f3;padding:0 3px}
#summary{border:2px solid #555;padding:0 1em;margin:0.5em 0 1.5em;font-size:0.85em}#summary h2{margin:0.4em 0}
#summary table{margin:0.4em 0;font-size:0.95em}#summary p{margin:0.4em 0}"""

_ALIGN = {(True, False): "l", (False, True): "r", (True, True): "c", (False, False): "l"}


def _alignment(separator: list[str]) -> list[str]:
    """CSS class per column from a Markdown separator row (``:---`` left, ``---:`` right,
    ``:---:`` centred, ``---`` left)."""
    return [_ALIGN[(c.startswith(":"), c.endswith(":"))] for c in separator]


def _table(rows: list[list[str]]) -> list[str]:
    """A Markdown table (header, separator, body rows; cells split) as HTML lines."""
    align = _alignment(rows[1]) if len(rows) > 1 else []

    def cells(row: list[str], tag: str) -> str:
        return "".join(f'<{tag} class="{align[j] if j < len(align) else "l"}">{_inline(c)}</{tag}>'
                       for j, c in enumerate(row))
    return ["<table>", f"<tr>{cells(rows[0], 'th')}</tr>", *(f"<tr>{cells(r, 'td')}</tr>" for r in rows[2:]),
            "</table>"]


def _slug(title: str) -> str:
    """An HTML id from a heading ("Nine working conditions (Tables 5-7)" -> "nine-working-conditions-tables-5-7")."""
    return re.sub(r"[^a-z0-9]+", "-", title.lower()).strip("-")


def _inline(text: str) -> str:
    out = html.escape(text)
    out = re.sub(r"\*\*(.+?)\*\*", r"<strong>\1</strong>", out)
    return re.sub(r"`(.+?)`", r"<code>\1</code>", out)


def markdown_to_html(markdown: str, images: dict[str, bytes], title: str) -> str:
    """HTML of the report's markdown; ``![alt](name.png)`` become embedded images from ``images``."""
    lines = markdown.splitlines()
    body: list[str] = []
    i, opened = 0, 0
    while i < len(lines):
        line = lines[i]
        if line.startswith("#"):
            level = len(line) - len(line.lstrip("#"))
            title = line[level:].strip()
            if level == 2:          # each level-2 section in its own <section id=...>
                body += ["</section>"] * opened + [f'<section id="{_slug(title)}">']
                opened = 1
            body.append(f"<h{level}>{_inline(title)}</h{level}>")
        elif line.startswith("|"):
            rows = []
            while i < len(lines) and lines[i].startswith("|"):
                rows.append([c.strip() for c in lines[i].strip().strip("|").split("|")])
                i += 1
            body += _table(rows)
            continue
        elif (m := re.fullmatch(r"!\[(.*)\]\((.+)\)", line.strip())):
            data = base64.b64encode(images[m.group(2)]).decode()
            body.append(f'<figure><img alt="{html.escape(m.group(1))}" src="data:image/png;base64,{data}">'
                        f"<figcaption>{_inline(m.group(1))}</figcaption></figure>")
        elif line.strip():
            body.append(f"<p>{_inline(line)}</p>")
        i += 1
    body += ["</section>"] * opened
    # marks how many figures the browser decoded and where the summary and the first section after it
    # were laid out (px from the top of the page; read by the headless-browser test)
    script = ("<script>window.addEventListener('load',()=>{const n=[...document.images].filter("
              "i=>i.complete&&i.naturalWidth>0).length;const b=document.body;b.setAttribute('data-images-rendered',n);"
              "const s=document.getElementById('summary');if(s){const r=s.getBoundingClientRect();"
              "b.setAttribute('data-summary-top',Math.round(r.top+scrollY));"
              "b.setAttribute('data-summary-bottom',Math.round(r.bottom+scrollY));const x=s.nextElementSibling;"
              "if(x){b.setAttribute('data-after-summary',x.id);"
              "b.setAttribute('data-after-summary-top',Math.round(x.getBoundingClientRect().top+scrollY))}}})"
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
