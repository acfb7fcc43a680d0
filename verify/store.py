"""The Monte-Carlo store's identity: which design and options its records belong to.

A store (a folder of records, :mod:`verify.montecarlo`) holds ``manifest.json``, written under a
temporary name and renamed before the first record: the design's name and SHA-256 (of its file's
bytes), and the fingerprints (:func:`models.fingerprint.fingerprint`) of everything else that
changes a record: the loop model (every field: geometry, the controller's matrices, the cylinder,
the admittance gains, the bushing, sensors, faults, ...), the campaign plan (timing, disturbances,
the conditions' loads and targets) and the options of the run (the plant fidelity, the record
schema). Their hash is the store's key; every record carries it.

A run whose key differs from the store's is refused (:class:`StoreMismatch`), so are records
without a manifest (a store of an older hexalign, or a folder of copied records): the numbers in a
store are those of one design. ``overwrite`` clears the store's own files and starts again.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

from ..models.errors import HexalignError
from ..models.fingerprint import fingerprint
from .files import atomic_write_text, to_json

__all__ = ["StoreError", "StoreMismatch", "StoreKey", "StoreKind", "MONTE_CARLO", "store_key", "open_store",
           "check_records", "record_path", "MANIFEST", "RECORD_GLOB"]

MANIFEST = "manifest.json"
RECORD_GLOB = "seed*_c*.json"
MANIFEST_SCHEMA = "hexalign.montecarlo-store/1"
RECORD_SCHEMA = "hexalign.montecarlo-record/1"
_WAY_OUT = "give another --out folder, or --overwrite to clear its records and start again"


class StoreError(HexalignError):
    """A store that cannot be used as it is (unreadable manifest, records of unknown origin)."""


class StoreMismatch(StoreError):
    """A store whose records belong to another design or other options than the run's."""


@dataclass(frozen=True)
class StoreKind:
    """What kind of records a store holds: its name in messages, its records' file pattern, its
    manifest's schema, and what the key's ``model`` and ``plan`` fingerprints stand for."""

    name: str
    record_glob: str
    manifest_schema: str
    model_label: str
    plan_label: str


MONTE_CARLO = StoreKind("Monte-Carlo", RECORD_GLOB, MANIFEST_SCHEMA, "the loop model (controller, plant, gains)",
                        "the campaign plan (timing, disturbances, conditions)")
"""The Monte-Carlo campaign's store (:mod:`verify.montecarlo`)."""


@dataclass(frozen=True)
class StoreKey:
    """What a store's records belong to.

    Attributes
    ----------
    key : str
        SHA-256 (hex) of all the parts below: the key every record carries.
    design_name, design_sha256, design_source : str or None
        The design (its ``[meta] name``, the SHA-256 of its file, the file); None when the caller gave none.
    model, plan : str
        Fingerprints of the loop model and of the campaign plan.
    options : dict
        The run's options that change a record (``fidelity``, ``record_schema``).
    """

    key: str
    design_name: str | None
    design_sha256: str | None
    model: str
    plan: str
    options: dict[str, Any]
    design_source: str | None = None
    kind: StoreKind = MONTE_CARLO

    def manifest(self) -> dict[str, Any]:
        """The manifest's content (JSON-ready)."""
        return {"schema": self.kind.manifest_schema, "key": self.key,
                "design": {"name": self.design_name, "sha256": self.design_sha256, "source": self.design_source},
                "model_sha256": self.model, "plan_sha256": self.plan, "options": self.options}

    def describe(self) -> str:
        """``design 'name' (sha256 0123456789ab)`` for messages."""
        if self.design_name is None and self.design_sha256 is None:
            return "an unnamed design (no design file given)"
        where = f", {self.design_source}" if self.design_source else ""
        return f"design '{self.design_name}' (sha256 {(self.design_sha256 or '?')[:12]}{where})"


def store_key(model: Any, plan: Any, fidelity: str, design: Any = None) -> StoreKey:
    """The key of records made from ``model`` (a ``LoopModel``) and ``plan`` (a ``CampaignPlan``) on
    ``fidelity``; ``design`` (a ``Design``, optional) names them and adds its file's SHA-256."""
    options = {"fidelity": fidelity, "record_schema": RECORD_SCHEMA}
    name = None if design is None else design.name
    sha = None if design is None else design.sha256
    parts = {"design_sha256": sha, "model": fingerprint(model), "plan": fingerprint(plan), "options": options}
    source = None if design is None else str(design.source)
    return StoreKey(fingerprint(parts), name, sha, parts["model"], parts["plan"], options, source)


def record_path(store: Path, seed: int, condition: int) -> Path:
    """The file of the record of ``seed`` and ``condition`` in ``store``."""
    return store / f"seed{seed:06d}_c{condition:02d}.json"


def _owned(store: Path, kind: StoreKind) -> list[Path]:
    """The files of ``store`` that the store writes: its manifest, its records and their temporary files."""
    patterns = (MANIFEST, kind.record_glob, f".{MANIFEST}.*.tmp", f".{kind.record_glob}.*.tmp")
    return sorted({p for pattern in patterns for p in store.glob(pattern) if p.is_file()})


def _read_manifest(path: Path, kind: StoreKind) -> dict[str, Any]:
    try:
        data = json.loads(path.read_text())
        if not isinstance(data, dict) or "key" not in data:
            raise ValueError("no key")
    except (OSError, ValueError) as exc:
        raise StoreError(f"{path}: not a readable {kind.name} store manifest ({exc}); {_WAY_OUT}") from None
    return data


def _mismatch(store: Path, stored: dict[str, Any], current: StoreKey) -> str:
    design = stored.get("design") or {}
    theirs = StoreKey(stored["key"], design.get("name"), design.get("sha256"), stored.get("model_sha256", ""),
                      stored.get("plan_sha256", ""), stored.get("options") or {}, design.get("source"), current.kind)
    if (theirs.design_name, theirs.design_sha256) != (current.design_name, current.design_sha256):
        what = f"not to this run's {current.describe()}"
    else:
        differ = [label for label, a, b in ((current.kind.model_label, theirs.model, current.model),
                                            (current.kind.plan_label, theirs.plan, current.plan),
                                            ("the options", theirs.options, current.options)) if a != b]
        what = f"made with other settings than this run's ({', '.join(differ) or 'the key'} differ)"
    return (f"--out {store}: its {current.kind.name} records belong to {theirs.describe()}, {what}; "
            f"these records are not this run's results: {_WAY_OUT}")


def open_store(store: str | Path, key: StoreKey, overwrite: bool = False) -> Path:
    """Make ``store`` ready for records of ``key`` and return its path.

    A new (or empty) folder gets the manifest; a store with the same key is resumed; with
    ``overwrite`` the store's own files (manifest, records, their temporary files; nothing else) are
    removed first.

    Raises
    ------
    StoreMismatch
        The store's manifest names another design or other options (both named in the message).
    StoreError
        Records without a manifest, or a manifest that cannot be read.
    """
    store = Path(store)
    store.mkdir(parents=True, exist_ok=True)
    if overwrite:
        for path in _owned(store, key.kind):
            path.unlink(missing_ok=True)
    manifest = store / MANIFEST
    records = sorted(store.glob(key.kind.record_glob))
    if manifest.exists():
        stored = _read_manifest(manifest, key.kind)
        if stored["key"] != key.key:
            raise StoreMismatch(_mismatch(store, stored, key))
        return store
    if records:
        raise StoreError(f"--out {store}: {len(records)} {key.kind.name} records but no {MANIFEST} (a store written "
                         "by an older hexalign, or a partial copy): which design made them is unknown, so they "
                         f"cannot be resumed as this run's {key.describe()}; {_WAY_OUT}")
    atomic_write_text(manifest, to_json(key.manifest()))
    return store


def check_records(store: Path, records: list[dict[str, Any]], key: StoreKey,
                  name: Callable[[dict[str, Any]], str] | None = None) -> None:
    """Refuse a store whose manifest matches but some of whose records carry another key; ``name`` gives a
    record's file name (default: a Monte-Carlo record's, :func:`record_path`).

    Raises
    ------
    StoreMismatch
        Naming the first foreign record.
    """
    for rec in records:
        if rec.get("key") != key.key:
            file = name(rec) if name else record_path(store, rec["seed"], rec["condition"]).name
            raise StoreMismatch(f"--out {store}: record {file} carries another key than the store's manifest "
                                f"(copied in from another store?): these records are not all this run's "
                                f"{key.describe()}; {_WAY_OUT}")
