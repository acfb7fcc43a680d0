"""Multibody-route certificates kept between commands, re-checked on reading (docs/readings.md §46).

A multibody certificate (:func:`synthesis.multibody_certificate.certify_multibody`: the whole cell at
each load and pose, and the rigid-drive loop wired by the period map) is mostly searches: the Stein
rescaling of the coordinates, the bisection of each gain set's decay rate, the switching proof's
candidates. Building the loop matrices is a small part of it (§46 has the profile). So the cache
works per solve: each certified call keeps its evidence (the coordinates' power-of-two scales, each
gain set's rate and Lyapunov matrix P, the switching claim and the functions it rests on) under a key
made of the loop it certified and the call's options (:class:`CallOptions`), the sources of the
code that certifies and the numerical libraries' versions.

On reading, the loop matrices are built from the design now and every stored P is re-checked on them
with the search's own numpy tests (:func:`synthesis.certificate.scaled_lyapunov_check`: P > 0 and
the decay inequality at every vertex; the switching's mu recomputed): a file that does not re-check,
cannot be read, or belongs to another key is ignored and overwritten by the fresh certificate. Only
certified results are stored: a refusal has no evidence to re-check, so it is always computed afresh.
Files live in ``$HEXALIGN_CACHE_DIR/certificates`` (default ``~/.cache/hexalign/certificates``),
written under a temporary name and renamed; an empty ``HEXALIGN_CACHE_DIR`` folder bypasses them,
as it does the controller cache.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

from .cache_files import cache_folder, library_versions, prune_oldest, size_limit, write_atomically
from .models.fingerprint import fingerprint
from .synthesis import multibody_certificate as _multibody_module
from .synthesis import switching as _switching_module
from .synthesis import certificate as _certificate_module
from .synthesis.admittance import AdmittanceGains
from .synthesis.certificate import Certificate
from .synthesis.multibody_certificate import MultibodyLoopParts, MultibodyProofs, SampledLoopFamily, prove_multibody
from .synthesis.switching import SwitchingRate

__all__ = ["SCHEMA", "CallOptions", "certify_multibody", "call_key", "load", "store"]

SCHEMA = "hexalign.certificate-cache/2"
LIMIT_VARIABLE, DEFAULT_LIMIT_MIB = "HEXALIGN_CERTIFICATE_CACHE_MIB", 1024
"""The certificates folder is kept under ``$HEXALIGN_CERTIFICATE_CACHE_MIB`` MiB (default 1 GiB: a full
``certify`` of the shipped design stores about 120 MB of Lyapunov matrices), the least recently served
files deleted first."""
_LIBRARIES = ("numpy", "scipy")


@dataclass(frozen=True)
class CallOptions:
    """Everything a multibody certificate call depends on beside its loop matrix (a key field each).

    Attributes
    ----------
    drift : float
        delta of the drift box.
    kind : str or None
    grid : int
    steps : int
    switching : SwitchingRate or None
    require_switching : bool
    gains : AdmittanceGains
        The nominal gains (the box is around them), SI.
    period : float
        s.
    plant_name : str
    plant_states : int
    delay : int
        Extra samples of wrench delay.
    prediction_horizon : int or None
    """

    drift: float
    kind: str | None
    grid: int
    steps: int
    switching: SwitchingRate | None
    require_switching: bool
    gains: AdmittanceGains
    period: float
    plant_name: str
    plant_states: int
    delay: int
    prediction_horizon: int | None


@functools.lru_cache(maxsize=1)
def _sources_digest() -> str:
    """sha256 of the certifying code: the multibody certificate, the switching proofs, the certificate
    helpers (the re-check, the vertices) and this module."""
    h = hashlib.sha256()
    for module in (_multibody_module, _switching_module, _certificate_module):
        path = Path(module.__file__).resolve()
        h.update(path.name.encode())
        h.update(path.read_bytes())
    h.update(Path(__file__).resolve().read_bytes())
    return h.hexdigest()


@functools.lru_cache(maxsize=1)
def _versions() -> tuple[str, ...]:
    return tuple(library_versions(_LIBRARIES))


def call_key(nominal: np.ndarray, options: CallOptions) -> str:
    """The key (64 hex digits) of a certificate call: the nominal loop matrix (dtype, shape, bytes), every
    field of ``options``, the certifying sources and the library versions."""
    return fingerprint(SCHEMA, np.asarray(nominal, dtype=float), options, _sources_digest(), _versions())


def _folder() -> Path:
    return cache_folder("certificates")


def store(key: str, proofs: MultibodyProofs) -> None:
    """Keep ``proofs`` under ``key`` (an .npz: the arrays and a JSON header). A folder that cannot be
    written leaves nothing behind and raises nothing (the cache is an optimisation)."""
    header = {"schema": SCHEMA, "key": key, "rates": [float(r) for r in proofs.rates],
              "switching": proofs.switching}
    arrays = {"scale": np.asarray(proofs.scale, dtype=float),
              "functions": np.array(proofs.functions, dtype=float),
              "switching_functions": np.array(proofs.switching_functions, dtype=float).reshape(
                  (len(proofs.switching_functions), *np.shape(proofs.functions[0]))),
              "header": np.array(json.dumps(header))}
    write_atomically(_folder(), f"{key}.npz", lambda handle: np.savez(handle, **arrays))
    prune_oldest(_folder(), size_limit(LIMIT_VARIABLE, DEFAULT_LIMIT_MIB), "*.npz")


def _touch(key: str) -> None:
    """Mark the file of ``key`` recently served (its modification time now); a file pruned meanwhile by
    another process is not re-created."""
    try:
        os.utime(_folder() / f"{key}.npz")
    except OSError:
        pass


def load(key: str) -> MultibodyProofs | None:
    """The evidence stored under ``key``, as read (not yet re-checked), or None (none, unreadable, another
    schema or key)."""
    path = _folder() / f"{key}.npz"
    try:
        with np.load(path, allow_pickle=False) as data:
            header = json.loads(str(data["header"]))
            if header.get("schema") != SCHEMA or header.get("key") != key:
                return None
            functions = tuple(np.array(p, dtype=float) for p in data["functions"])
            switching = tuple(np.array(p, dtype=float) for p in data["switching_functions"])
            return MultibodyProofs(np.array(data["scale"], dtype=float), tuple(float(r) for r in header["rates"]),
                                   functions, header["switching"], switching)
    except Exception:  # noqa: BLE001  (a damaged file is ignored whatever it raises: zipfile, zlib, json, numpy)
        return None


def certify_multibody(parts: MultibodyLoopParts | SampledLoopFamily, drift: float = 0.0, kind: str | None = None,
                      describe: Callable[[np.ndarray], str] | None = None, grid: int = 3, steps: int = 14,
                      switching: SwitchingRate | None = None, require_switching: bool = False) -> Certificate:
    """:func:`synthesis.multibody_certificate.certify_multibody`, served from the cache when stored evidence
    re-checks on the loop built now (module docstring), else computed and, when certified, stored."""
    options = CallOptions(float(drift), kind, int(grid), int(steps), switching, bool(require_switching), parts.gains,
                          float(parts.period), parts.plant_name, int(parts.plant_states), int(parts.delay),
                          parts.prediction_horizon)
    key = call_key(parts.matrix(), options)
    args: tuple[Any, ...] = (parts, drift, kind, describe, grid, steps, switching, require_switching)
    stored = load(key)
    if stored is not None:
        try:
            served, _ = prove_multibody(*args, proofs=stored)
        except Exception:  # noqa: BLE001  (evidence that cannot even be re-checked: searched afresh)
            served = None
        if served is not None:
            _touch(key)                        # recently served: the last to be pruned
            return served
    cert, proofs = prove_multibody(*args)
    if proofs is not None:
        store(key, proofs)
    return cert

