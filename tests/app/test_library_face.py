"""The library's face: one import name, layering without cycles, a cheap import, a user's script."""

from __future__ import annotations

import ast
import json
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components

import hexalign

ROOT = Path(__file__).resolve().parents[2]
# folder -> the package it installs as
FOLDERS = {"hexalign": "hexalign", "design": "hexalign.design", "models": "hexalign.models",
           "synthesis": "hexalign.synthesis", "verify": "hexalign.verify"}
# what each layer may import (besides itself): data flows app -> verify -> synthesis -> models
ALLOWED = {"hexalign.models": set(),
           "hexalign.synthesis": {"hexalign.models"},
           "hexalign.verify": {"hexalign.models", "hexalign.synthesis"},
           "hexalign.design": {"hexalign.models", "hexalign.synthesis", "hexalign.verify"}}


def _modules() -> dict[str, Path]:
    out = {}
    for folder, package in FOLDERS.items():
        for path in (ROOT / folder).rglob("*.py"):
            parts = list(path.relative_to(ROOT / folder).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join([package, *parts])] = path
    return out


def _imports(name: str, path: Path, known: set[str]) -> set[str]:
    """Project modules imported anywhere in the file (function-level imports included)."""
    is_package = path.name == "__init__.py"
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = name.split(".") if is_package else name.split(".")[:-1]
                base = base[:len(base) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            candidates = [target] + [f"{target}.{a.name}" for a in node.names]
        elif isinstance(node, ast.Import):
            candidates = [a.name for a in node.names]
        else:
            continue
        for c in candidates:
            while c and c not in known:
                c = c.rpartition(".")[0]
            if c and c != name:
                found.add(c)
    return found


def _graph() -> dict[str, set[str]]:
    mods = _modules()
    return {name: _imports(name, path, set(mods)) for name, path in mods.items()}


def _layer(module: str) -> str:
    parts = module.split(".")
    return ".".join(parts[:2]) if len(parts) > 1 and parts[1] in ("design", "models", "synthesis", "verify") \
        else "hexalign"


def test_only_hexalign_is_installed_and_the_folders_map_into_it():
    import importlib.util

    for top in ("design", "models", "synthesis", "verify"):
        spec = importlib.util.find_spec(f"hexalign.{top}")
        assert spec is not None and Path(spec.origin).parent == ROOT / top
    # run from a folder without the repository on sys.path: the bare names are not importable
    probe = "import importlib.util as u; print([n for n in ('design','models','synthesis','verify') if u.find_spec(n)])"
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, cwd="/", check=True)
    assert out.stdout.strip() == "[]"


def test_layers_import_downwards_only():
    graph = _graph()
    wrong = [(m, d) for m, deps in graph.items() if _layer(m) != "hexalign"
             for d in deps if _layer(d) != _layer(m) and _layer(d) not in ALLOWED[_layer(m)]]
    assert not wrong, wrong
    # and the check sees real edges (a graph without them would pass anything)
    assert "hexalign.models.geometry" in graph["hexalign.models.kinematics"]
    assert "hexalign.synthesis.certificate" in graph["hexalign.verify.loop"] or \
        any(d.startswith("hexalign.synthesis") for d in graph["hexalign.verify.loop"])


def test_no_import_cycles():
    graph = _graph()
    names = sorted(graph)
    index = {n: i for i, n in enumerate(names)}
    rows, cols = zip(*[(index[m], index[d]) for m, deps in graph.items() for d in deps])
    adjacency = csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(len(names), len(names)))
    count, labels = connected_components(adjacency, directed=True, connection="strong")
    cycles = [[names[i] for i in np.flatnonzero(labels == c)] for c in range(count) if np.sum(labels == c) > 1]
    # a package's __init__ may re-export its submodules lazily; that is not a cycle of module code
    cycles = [c for c in cycles if not any(m == "hexalign" for m in c)]
    assert not cycles, cycles


def test_help_imports_no_heavy_stack():
    probe = ("import sys, hexalign.cli as c; c._parser().format_help(); "
             "print([m for m in ('casadi', 'pinocchio', 'cvxpy', 'control', 'scipy', 'matplotlib') if m in sys.modules])")
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_campaign_modules_import_no_lmi_solver():
    """`hexalign simulate` and `campaign` with a cached controller solve no LMI: cvxpy is not imported."""
    probe = ("import sys, hexalign.simulation, hexalign.position, hexalign.controller_cache; "
             "print('cvxpy' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_public_names_resolve_and_unknown_names_fail():
    for name in hexalign.__all__:
        assert getattr(hexalign, name) is not None
    try:
        hexalign.no_such_name  # noqa: B018
    except AttributeError as exc:
        assert "no_such_name" in str(exc)
    else:
        raise AssertionError("hexalign.no_such_name did not raise")


USER_SCRIPT = """
import json, sys
import models.geometry, design, synthesis, verify        # the user's own packages
import hexalign
design_ = hexalign.load_design()
syn = hexalign.synthesize(design_)
cert = hexalign.certify(design_, syn.discrete, along=1, max_drift=False)
import control
print(json.dumps({"own": models.geometry.WorkpieceGeometry, "certified": cert.certified,
                  "continuous": isinstance(syn.controller, control.StateSpace) and syn.controller.dt == 0,
                  "discrete": isinstance(syn.discrete, control.StateSpace) and syn.discrete.dt == 0.001,
                  "gamma": syn.gamma_opt, "files": [design.__file__, synthesis.__file__, verify.__file__]}))
"""


def test_a_user_script_beside_its_own_packages(tmp_path):
    for pkg in ("models", "design", "synthesis", "verify"):
        (tmp_path / pkg).mkdir()
        (tmp_path / pkg / "__init__.py").write_text(f"OWNER = 'user {pkg}'\n")
    (tmp_path / "models" / "geometry.py").write_text("WorkpieceGeometry = 'the user own class'\n")
    (tmp_path / "script.py").write_text(textwrap.dedent(USER_SCRIPT))
    before = {p: p.read_text() for p in tmp_path.rglob("*.py")}
    out = subprocess.run([sys.executable, "script.py"], capture_output=True, text=True, cwd=tmp_path, timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    data = json.loads(out.stdout.strip().splitlines()[-1])
    assert data["own"] == "the user own class" and data["certified"] is True
    assert data["continuous"] and data["discrete"]
    assert all(str(tmp_path) in f for f in data["files"])
    assert {p: p.read_text() for p in tmp_path.rglob("*.py")} == before
