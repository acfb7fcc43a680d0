"""Synthesised position controllers kept between commands, by the problem they solve.

Every command that simulates, certifies, tunes or exports needs the design's discrete position
controller; synthesising it (LMIs with Clarabel) is most of a short command's time. The cache keeps
the delivered discrete controller under a key made of everything the synthesis reads: the cylinder
G(s) and the weights (their state-space matrices), the control period, the route and the method,
the source of the synthesis code and the versions of the numerical libraries. A change to any of
them is another key, so a stored controller is never served for another problem.

What is read back is checked again, as a solver's result is: the sampled loop with the
ZOH-sampled cylinder must be stable (:func:`synthesis.position_loop.sampled_loop` raises
otherwise), and the H-infinity norm of the ZOH-sampled generalized plant closed by it must equal
the norm stored with it to :data:`NORM_RTOL`. A file that fails either, or cannot be read, is
ignored (and replaced by the next synthesis). Files live in ``$HEXALIGN_CACHE_DIR/controllers``
(default ``~/.cache/hexalign/controllers``), written under a temporary name and renamed.
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
from importlib import metadata
from pathlib import Path

import control as ct
import numpy as np

from .models.fingerprint import fingerprint
from .synthesis import hinf as _hinf_module
from .synthesis.hinf import HinfError, closed_loop
from .synthesis.norms import hinf_norm
from .synthesis.plant import mixed_sensitivity_plant
from .synthesis.position_loop import sampled_loop

__all__ = ["NORM_RTOL", "SCHEMA", "cache_key", "load", "store", "sampled_norm"]

SCHEMA = "hexalign.controller-cache/1"
NORM_RTOL = 1e-6
"""Relative agreement asked of the recomputed closed-loop norm with the stored one (the norm's own
bisection gap is far smaller)."""

_LIBRARIES = ("numpy", "scipy", "control", "cvxpy", "clarabel", "slycot")


def _sources_digest() -> str:
    """sha256 of the synthesis code's sources (every module of the synthesis stage and the two
    app modules that build the problem and deliver the controller)."""
    here = Path(__file__).resolve().parent
    files = sorted(Path(_hinf_module.__file__).resolve().parent.glob("*.py"))
    files += [here / "problem.py", here / "position.py", Path(__file__).resolve()]
    h = hashlib.sha256()
    for path in files:
        h.update(path.name.encode())
        h.update(path.read_bytes())
    return h.hexdigest()


def _versions() -> list[str]:
    out = []
    for name in _LIBRARIES:
        try:
            out.append(f"{name}={metadata.version(name)}")
        except metadata.PackageNotFoundError:
            out.append(f"{name}=absent")
    return out


def _matrices(system: ct.LTI | None) -> list[np.ndarray] | None:
    if system is None:
        return None
    s = ct.ss(system)
    return [np.asarray(m, dtype=float) for m in (s.A, s.B, s.C, s.D)] + [np.asarray(float(s.dt or 0.0))]


def cache_key(G: ct.LTI, W1: ct.LTI, W2: ct.LTI | None, W3: ct.LTI | None, period: float, route: str,
              method: str) -> str:
    """The key (64 hex digits) of a synthesis problem: the systems' matrices, the period (s), the
    route, the method, the synthesis sources and the library versions."""
    return fingerprint(SCHEMA, [_matrices(x) for x in (G, W1, W2, W3)], float(period), route, method,
                       _sources_digest(), _versions())


def _folder() -> Path:
    root = os.environ.get("HEXALIGN_CACHE_DIR") or Path.home() / ".cache" / "hexalign"
    return Path(root) / "controllers"


def sampled_norm(G: ct.LTI, W1: ct.LTI, W2: ct.LTI | None, W3: ct.LTI | None, controller: ct.StateSpace) -> float:
    """H-infinity norm of the generalized plant, ZOH-sampled at the controller's period, closed by the
    discrete ``controller`` (inf when that loop is unstable)."""
    plant = ct.c2d(mixed_sensitivity_plant(G, W1, W2, W3), controller.dt, method="zoh")
    return float(hinf_norm(closed_loop(plant, controller)))


def store(key: str, controller: ct.StateSpace, norm: float) -> None:
    """Keep ``controller`` (discrete, python-control) and its :func:`sampled_norm` under ``key``.
    A folder that cannot be written leaves nothing behind and raises nothing (the cache is an
    optimisation)."""
    folder = _folder()
    payload = {"schema": SCHEMA, "key": key, "dt": float(controller.dt), "norm": float(norm),
               **{name: np.asarray(getattr(controller, name), float).tolist() for name in "ABCD"}}
    try:
        folder.mkdir(parents=True, exist_ok=True)
        descriptor, part = tempfile.mkstemp(dir=folder, prefix=f".{key[:16]}.", suffix=".part")
    except OSError:
        return
    try:
        with os.fdopen(descriptor, "w") as handle:
            json.dump(payload, handle)
        os.replace(part, folder / f"{key}.json")
    except OSError:
        Path(part).unlink(missing_ok=True)


def load(key: str, G: ct.LTI, W1: ct.LTI, W2: ct.LTI | None, W3: ct.LTI | None) -> ct.StateSpace | None:
    """The controller stored under ``key``, re-checked (module docstring), or None (none stored, unreadable,
    or failing a check)."""
    path = _folder() / f"{key}.json"
    try:
        payload = json.loads(path.read_text())
        if payload.get("schema") != SCHEMA or payload.get("key") != key:
            return None
        controller = ct.ss(*(np.array(payload[name], dtype=float).reshape(np.shape(payload[name]))
                             for name in "ABCD"), float(payload["dt"]))
        stored = float(payload["norm"])
    except (OSError, ValueError, KeyError, TypeError):
        return None
    try:
        sampled_loop(controller, G, float("nan"))           # raises on an unstable sampled loop
    except HinfError:
        return None
    norm = sampled_norm(G, W1, W2, W3, controller)
    if not (np.isfinite(norm) and np.isfinite(stored) and abs(norm - stored) <= NORM_RTOL * abs(stored)):
        return None
    return controller
