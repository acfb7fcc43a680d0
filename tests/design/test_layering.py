"""The layers of the house, read from the source: design/ imports nothing above models/, and nothing
below hexalign/ imports the application."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
ABOVE = {"design": ("verify", "synthesis", "hexalign"), "models": ("verify", "synthesis", "design", "hexalign"),
         "synthesis": ("verify", "hexalign"), "verify": ("hexalign",)}
"""For each stage folder, the stages it must not import (data flows hexalign -> verify -> synthesis -> models,
and design/ reads files and imports nothing above models/)."""


def _imported(path: Path, folder: str) -> list[tuple[int, str]]:
    """(line, stage) of every import in ``path`` (module level or inside a function), resolved to the stage
    folder it reaches: relative imports through the package layout (hexalign.<stage> -> <stage>/)."""
    out = []
    depth_of_file = len(path.relative_to(ROOT / folder).parts) - 1     # subpackages of the stage
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            if node.level == 0:
                parts = (node.module or "").split(".")
                stage = parts[1] if parts[0] == "hexalign" and len(parts) > 1 else parts[0]
                stage = "hexalign" if parts == ["hexalign"] else stage
            else:
                up = node.level - 1 - depth_of_file          # packages above the stage folder: 1 is hexalign
                target = (node.module or "").split(".")[0]
                stage = folder if up <= 0 else (target if up == 1 and target else "hexalign")
            out.append((node.lineno, stage))
        elif isinstance(node, ast.Import):
            for alias in node.names:
                parts = alias.name.split(".")
                if parts[0] == "hexalign":
                    out.append((node.lineno, parts[1] if len(parts) > 1 else "hexalign"))
    return out


@pytest.mark.parametrize("folder", sorted(ABOVE))
def test_no_stage_imports_a_stage_above_it(folder):
    bad = [f"{path.relative_to(ROOT)}:{line} imports {stage}"
           for path in sorted((ROOT / folder).rglob("*.py"))
           for line, stage in _imported(path, folder) if stage in ABOVE[folder]]
    assert not bad, "\n".join(bad)


def test_the_layering_check_sees_an_upward_import(tmp_path, monkeypatch):
    # the check itself: a design module importing verify (relative, inside a function) is found
    fake = ROOT / "design" / "_layering_probe.py"
    fake.write_text("def f():\n    from ..verify.loop import simulate\n    return simulate\n")
    try:
        found = [stage for _, stage in _imported(fake, "design")]
    finally:
        fake.unlink()
    assert found == ["verify"]
