"""Column alignment of the report's Markdown tables: text columns left (``:---``), number columns
right (``---:``), decided from the cells, so that every table of the report follows one rule."""

from __future__ import annotations

import re

__all__ = ["align_tables", "is_number_cell", "alignments"]

# a cell of numbers: digits with signs, decimal points, exponents, units-free separators, the report's
# marks (✓ ✗), arrows and brackets ("94.0; 92.1 ✗", "+0.0012", "1e+07", "97.9 → 98.4 (96.5)")
_NUMBER = re.compile(r"[-+−]?\d[\d.]*(e[-+]?\d+)?")
_NEUTRAL = {"", "-", "—", "–"}


def is_number_cell(cell: str) -> bool:
    """Whether a table cell holds numbers only (with the report's marks and separators)."""
    rest = _NUMBER.sub("", cell.replace("✓", "").replace("✗", ""))
    return any(ch.isdigit() for ch in cell) and re.fullmatch(r"[\s.,;:/()→%]*", rest) is not None


def _cells(line: str) -> list[str]:
    return [c.strip() for c in line.strip().strip("|").split("|")]


def alignments(rows: list[str]) -> list[str]:
    """``left`` or ``right`` per column of a table's body rows (Markdown lines): right when every
    cell that is not empty or a dash holds numbers."""
    body = [_cells(r) for r in rows]
    width = max(len(r) for r in body)
    out = []
    for j in range(width):
        shown = [r[j] for r in body if j < len(r) and r[j] not in _NEUTRAL]
        out.append("right" if shown and all(is_number_cell(c) for c in shown) else "left")
    return out


def align_tables(markdown: str) -> str:
    """``markdown`` with each plain separator row (``|---|---|``) replaced by one that aligns text
    columns left and number columns right; separator rows that already align are kept."""
    lines = markdown.split("\n")
    for i, line in enumerate(lines):
        if not re.fullmatch(r"\|(-{3,}\|)+", line.strip()) or i == 0:
            continue
        end = i + 1
        while end < len(lines) and lines[end].startswith("|"):
            end += 1
        cols = len(_cells(line))
        found = alignments(lines[i + 1:end]) if end > i + 1 else ["left"] * cols
        found += ["left"] * (cols - len(found))
        lines[i] = "|" + "".join(":---|" if a == "left" else "---:|" for a in found[:cols])
    return "\n".join(lines)
