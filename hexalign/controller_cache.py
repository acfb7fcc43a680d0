"""Synthesised position controllers kept between commands, by the problem they solve.

Every command that simulates, certifies, tunes or exports needs the design's discrete position
controller; synthesising it (LMIs with Clarabel) is most of a short command's time. The cache keeps
the delivered discrete controller under a key made of everything the synthesis reads: the cylinder
G(s) and the weights (their transfer functions' coefficients), the control period, the route and the method,
the source of the synthesis code and the versions of the numerical libraries. A change to any of
them is another key, so a stored controller is never served for another problem.

What is read back is checked again, as a solver's result is: the ZOH-sampled generalized plant
closed by it must be stable (spectral radius below 1: the sampled loop of the cylinder and the
controller is stable) and its H-infinity norm must equal the norm stored with it to
:data:`NORM_RTOL`; its period must be the one asked for (the key holds the period, but the file's own
``dt`` is what the re-check samples at, so a file edited to another period could pass its own re-check). A file
that fails any of these, or cannot be read, is ignored (and replaced by the next
synthesis). Files live in ``$HEXALIGN_CACHE_DIR/controllers`` (default
``~/.cache/hexalign/controllers``), written under a temporary name and renamed.

The key and the re-check need no python-control (:func:`lookup`, what ``simulate`` and ``campaign``
call): the key is made of the transfer functions' coefficients, which the design file gives, and the
re-check closes the loop on numpy matrices (:func:`synthesis.sampled_problem.sampled_closed_loop`,
canonical realisations of the same transfer functions; the Hamiltonian norm test of
:mod:`synthesis.norms`), while the norm stored beside the controller is python-control's
(:func:`sampled_norm`, ``augw``, ``c2d`` and ``lft``): each read-back compares two implementations.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Sequence

import numpy as np

from .cache_files import cache_folder, library_versions, write_atomically
from .models import actuator as _actuator_module
from .models.fingerprint import fingerprint
from .problem import position_coefficients
from .synthesis import sampled_problem as _synthesis_module
from .synthesis.sampled_problem import Coefficients, sampled_closed_loop

if TYPE_CHECKING:
    import control as ct

    from .design.spec import Design

__all__ = ["NORM_RTOL", "PERIOD_RTOL", "SCHEMA", "ControllerMatrices", "cache_key", "problem_key", "load", "load_matrices",
           "lookup", "store", "sampled_norm"]

SCHEMA = "hexalign.controller-cache/2"
NORM_RTOL = 1e-6
"""Relative agreement asked of the recomputed closed-loop norm with the stored one (the norm's own
bisection gap is far smaller)."""
PERIOD_RTOL = 1e-12
"""Relative agreement asked of the stored controller's period with the period asked for (a JSON float
round-trips exactly; this is a margin for the division that produced the design's period)."""

_LIBRARIES = ("numpy", "scipy", "control", "cvxpy", "clarabel", "slycot")


def _sources_digest() -> str:
    """sha256 of the synthesis code's sources (every module of the synthesis stage, the two app
    modules that build the problem and deliver the controller, this one, and models/actuator.py, which
    writes G's coefficients)."""
    here = Path(__file__).resolve().parent
    files = sorted(Path(_synthesis_module.__file__).resolve().parent.glob("*.py"))
    files += [here / "problem.py", here / "position.py", Path(__file__).resolve(),
              Path(_actuator_module.__file__).resolve()]
    h = hashlib.sha256()
    for path in files:
        h.update(path.name.encode())
        h.update(path.read_bytes())
    return h.hexdigest()


def _versions() -> list[str]:
    return library_versions(_LIBRARIES)


@dataclass(frozen=True)
class ControllerMatrices:
    """A discrete controller ``u = K e`` as plain matrices (what :func:`lookup` returns without
    python-control; ``control.ss(c.A, c.B, c.C, c.D, c.dt)`` makes it a StateSpace).

    Attributes
    ----------
    A, B, C, D : ndarray (n, n), (n, 1), (1, n), (1, 1)
    dt : float
        The control period, s.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    dt: float


def _coefficients(system: Any) -> list[np.ndarray] | None:
    """[numerator, denominator] of a SISO transfer function given as (numerator, denominator) or as a
    python-control LTI, leading zeros dropped (as ``control.tf`` drops them)."""
    if system is None:
        return None
    if isinstance(system, (tuple, list)):
        num, den = system
    else:
        import control as ct  # noqa: PLC0415  (given an LTI object, python-control is loaded already)

        tf = ct.tf(system)
        num, den = tf.num[0][0], tf.den[0][0]
    return [np.trim_zeros(np.asarray(num, dtype=float), "f"), np.trim_zeros(np.asarray(den, dtype=float), "f")]


def problem_key(G: Any, W1: Any, W2: Any, W3: Any, period: float, route: str, method: str) -> str:
    """The key (64 hex digits) of a synthesis problem: the transfer functions' coefficients (each a
    python-control LTI or a (numerator, denominator) pair; W2, W3 may be None), the period (s), the
    route, the method, the synthesis sources and the library versions."""
    return fingerprint(SCHEMA, [_coefficients(x) for x in (G, W1, W2, W3)], float(period), route, method,
                       _sources_digest(), _versions())


def cache_key(G: ct.LTI, W1: ct.LTI, W2: ct.LTI | None, W3: ct.LTI | None, period: float, route: str,
              method: str) -> str:
    """:func:`problem_key` of python-control transfer functions (``hexalign.problem.position_problem``)."""
    return problem_key(G, W1, W2, W3, period, route, method)


def _folder() -> Path:
    return cache_folder("controllers")


def sampled_norm(G: ct.LTI, W1: ct.LTI, W2: ct.LTI | None, W3: ct.LTI | None, controller: ct.StateSpace) -> float:
    """H-infinity norm of the generalized plant, ZOH-sampled at the controller's period, closed by the
    discrete ``controller`` (inf when that loop is unstable), by python-control (the norm :func:`store`
    keeps; the re-check recomputes it on numpy matrices)."""
    import control as ct  # noqa: PLC0415

    from .synthesis.hinf import closed_loop  # noqa: PLC0415
    from .synthesis.norms import hinf_norm  # noqa: PLC0415
    from .synthesis.plant import mixed_sensitivity_plant  # noqa: PLC0415

    plant = ct.c2d(mixed_sensitivity_plant(G, W1, W2, W3), controller.dt, method="zoh")
    return float(hinf_norm(closed_loop(plant, controller)))


def store(key: str, controller: ct.StateSpace, norm: float) -> None:
    """Keep ``controller`` (discrete, python-control) and its :func:`sampled_norm` under ``key``.
    A folder that cannot be written leaves nothing behind and raises nothing (the cache is an
    optimisation)."""
    payload = {"schema": SCHEMA, "key": key, "dt": float(controller.dt), "norm": float(norm),
               **{name: np.asarray(getattr(controller, name), float).tolist() for name in "ABCD"}}
    write_atomically(_folder(), f"{key}.json", lambda handle: handle.write(json.dumps(payload).encode()))


def load_matrices(key: str, problem: Sequence[Coefficients | None], period: float) -> ControllerMatrices | None:
    """The controller stored under ``key`` for ``problem`` = (G, W1, W2, W3) as (numerator, denominator)
    pairs (W2, W3 may be None) at the control ``period`` (s), re-checked on numpy matrices (module
    docstring), or None (none stored, unreadable, at another period, or failing a check)."""
    path = _folder() / f"{key}.json"
    try:
        payload = json.loads(path.read_text())
        if payload.get("schema") != SCHEMA or payload.get("key") != key:
            return None
        matrices = [np.array(payload[name], dtype=float).reshape(np.shape(payload[name])) for name in "ABCD"]
        controller = ControllerMatrices(*matrices, float(payload["dt"]))
        if not abs(controller.dt - float(period)) <= PERIOD_RTOL * abs(float(period)):
            return None
        stored = float(payload["norm"])
        rho, norm = sampled_closed_loop(problem, matrices, controller.dt)
    except Exception:  # noqa: BLE001  (a damaged file is ignored whatever it raises)
        return None
    if not rho < 1.0:                                       # the sampled loop is unstable
        return None
    if not (np.isfinite(norm) and np.isfinite(stored) and abs(norm - stored) <= NORM_RTOL * abs(stored)):
        return None
    return controller


def lookup(design: Design, method: str = "lmi") -> ControllerMatrices | None:
    """The design's discrete position controller by ``method`` on the design's route, from the cache,
    re-checked (:func:`load_matrices`), or None; python-control is not imported."""
    problem = position_coefficients(design)
    key = problem_key(*problem, design.simulation.control_period, design.position_route, method)
    return load_matrices(key, problem, design.simulation.control_period)


def load(key: str, G: ct.LTI, W1: ct.LTI, W2: ct.LTI | None, W3: ct.LTI | None, period: float) -> ct.StateSpace | None:
    """:func:`load_matrices` of python-control transfer functions at the control ``period`` (s), as a
    python-control StateSpace."""
    import control as ct  # noqa: PLC0415

    found = load_matrices(key, [_coefficients(system) for system in (G, W1, W2, W3)], period)
    return None if found is None else ct.ss(found.A, found.B, found.C, found.D, found.dt)
