"""The compiled-code cache: keys from every field, libraries named by what is generated, the suite's
cache folder, and two processes compiling the same code at once."""

from __future__ import annotations

import copy
import dataclasses
import os
import subprocess
import sys
import uuid
from pathlib import Path

import numpy as np
import pytest

from hexalign.design.cell import build_cell
from hexalign.models import batched
from hexalign.models.fingerprint import fingerprint
from hexalign.verify.chain_parameters import parameter_fields
from hexalign.verify.compiled_loop import INPUT_FIELDS, chain_key
from hexalign.verify.model import loop_model

REPO = Path(__file__).resolve().parents[2]


def _other(value):
    """A value of the same shape as ``value`` that differs from it (dataclasses: in their first field)."""
    if isinstance(value, bool):
        return not value
    if isinstance(value, int):
        return value + 1
    if isinstance(value, float):
        return value * 1.5 + 0.25
    if isinstance(value, str):
        return value + "-other"
    if value is None:
        return 1.0
    if isinstance(value, np.ndarray):
        return value + 1.0
    if isinstance(value, tuple):
        return (_other(value[0]), *value[1:]) if value else ("other",)
    if dataclasses.is_dataclass(value):
        first = dataclasses.fields(value)[0].name
        return _with(value, first, _other(getattr(value, first)))
    raise AssertionError(f"no perturbation for {type(value)}")


def _with(obj, name, value):
    """A copy of the frozen dataclass ``obj`` with ``name`` set to ``value`` (no validation: only keys are compared)."""
    out = copy.copy(obj)
    object.__setattr__(out, name, value)
    return out


@pytest.fixture(scope="module")
def model(design, controller):
    return loop_model(build_cell(design), controller)


@pytest.mark.parametrize("fidelity", ["rigid-drive", "multibody"])
def test_every_field_of_the_loop_model_changes_the_chain_key(model, fidelity):
    base = chain_key(model, fidelity)
    names = [f.name for f in dataclasses.fields(model)]
    assert len(names) >= 23                       # the fields of LoopModel today; new ones are covered too
    left_out = [n for n in names if n not in INPUT_FIELDS and chain_key(_with(model, n, _other(getattr(model, n))),
                                                                         fidelity) == base]
    # the chain's parameters (verify.chain_parameters) are left out too, and nothing else
    assert left_out == [n for n in names if n in parameter_fields(fidelity)]
    # the inputs of the chain (the admittance gains) share one build
    assert chain_key(_with(model, "gains", _other(model.gains)), fidelity) == base
    assert chain_key(model, "multibody" if fidelity == "rigid-drive" else "rigid-drive") != base


@pytest.mark.parametrize("fidelity", ["rigid-drive", "multibody"])
def test_the_fields_left_out_of_the_key_do_not_change_the_generated_code(model, fidelity):
    """What :data:`INPUT_FIELDS` and the chain's parameters leave out must not reach the generated C (else
    stale code is reused): the source of the step is the same, the model's own period map asked afresh."""
    from hexalign.verify import compiled_loop  # noqa: PLC0415

    def source(m):
        compiled_loop._MAPS.clear()           # written again from this model, not found by its key
        return batched._source([], (compiled_loop._period_function(m, fidelity),))

    base = source(model)
    assert source(_with(model, "period", model.period * 1.001)) != base      # the check can see a change
    for name in sorted(INPUT_FIELDS) + list(parameter_fields(fidelity)):
        outer, _, inner = name.partition(".")
        if inner:
            part = getattr(model, outer)
            if part is None and outer != "secondary_geometry":
                continue                        # no primary gains here: the shared model's test below
            part = model.geometry if part is None else part       # a secondary geometry of None: the primary's
            changed = _with(model, outer, _with(part, inner, _other(getattr(part, inner))))
        else:
            changed = _with(model, name, _other(getattr(model, name)))
        assert source(changed) == base, name


def test_the_primary_gains_change_the_code_only_by_being_there(model):
    """Shared impedance: the primary's gains are inputs of the chain (its admittance blocks), so two
    shared models with other primary gains share the code, which differs from the primary-secondary one."""
    from hexalign.verify import compiled_loop  # noqa: PLC0415

    def source(m):
        compiled_loop._MAPS.clear()
        return batched._source([], (compiled_loop._period_function(m, "rigid-drive"),))

    shared = _with(model, "primary_gains", model.gains)
    assert source(shared) != source(model)
    assert source(_with(shared, "primary_gains", model.gains.scaled(2.0, 3.0, 0.5))) == source(shared)
    assert chain_key(_with(shared, "primary_gains", model.gains.scaled(2.0, 3.0, 0.5)), "rigid-drive") \
        == chain_key(shared, "rigid-drive") != chain_key(model, "rigid-drive")


def test_nested_fields_are_in_the_key(model):
    """A field deep inside (the secondary's home height, the servo damping, the sensor delay) changes it."""
    base = chain_key(model, "rigid-drive")
    for outer, inner in (("secondary_geometry", "home_height"), ("actuator", "servo_damping"),
                         ("bushing_sensor", "delay_samples"), ("workpiece", "secondary_base")):
        part = getattr(model, outer)
        changed = _with(model, outer, _with(part, inner, _other(getattr(part, inner))))
        assert chain_key(changed, "rigid-drive") != base, (outer, inner)


def test_geometry_cache_key_covers_every_field(geometry):
    base = geometry.cache_key()
    for f in dataclasses.fields(geometry):
        assert _with(geometry, f.name, _other(getattr(geometry, f.name))).cache_key() != base, f.name


def test_fingerprint_tells_apart_what_differs_and_refuses_what_it_cannot_read():
    assert fingerprint(1) != fingerprint(1.0) != fingerprint("1")
    assert fingerprint((1, 2)) != fingerprint(((1, 2),)) != fingerprint([1, 2])
    assert fingerprint(np.zeros(4)) != fingerprint(np.zeros((2, 2))) != fingerprint(np.zeros(4, dtype=np.float32))
    assert fingerprint({"a": 1, "b": 2}) == fingerprint({"b": 2, "a": 1})
    with pytest.raises(TypeError, match="no rule"):
        fingerprint(object())


def test_library_name_follows_the_source_the_compiler_and_its_flags(monkeypatch):
    source = "int hx_probe(void) { return 1; }\n"
    monkeypatch.setenv("CC", "cc")
    monkeypatch.setenv("HEXALIGN_OPT", "-O2")
    base = batched._library_path(source)
    assert batched._library_path(source + " ") != base
    monkeypatch.setenv("CC", "gcc")
    assert batched._library_path(source) != base
    monkeypatch.setenv("CC", "cc")
    monkeypatch.setenv("HEXALIGN_OPT", "-O0")
    assert batched._library_path(source) != base
    monkeypatch.setenv("HEXALIGN_OPT", "-O2")
    assert batched._library_path(source) == base
    monkeypatch.setenv("HEXALIGN_OPT", "-O9")
    with pytest.raises(ValueError, match="HEXALIGN_OPT must be one of"):
        batched._library_path(source)


def test_the_suite_compiles_into_the_repository_cache():
    """tests/conftest.py points the cache at .cache/hexalign in the repository (every xdist worker), or
    at the folder $HEXALIGN_TEST_CACHE_DIR names; never at the user's ~/.cache/hexalign."""
    folder = Path(os.environ.get("HEXALIGN_TEST_CACHE_DIR") or REPO / ".cache" / "hexalign")
    assert os.environ["HEXALIGN_CACHE_DIR"] == str(folder)
    assert batched._cache_dir() == folder / "casadi"
    assert batched._cache_dir() != Path.home() / ".cache" / "hexalign" / "casadi"


_COMPILE = """
import sys, casadi as ca
from hexalign.models.batched import BatchedFunction
x = ca.SX.sym("x", 2)
fn = ca.Function("hx_race", [x], [x * float(sys.argv[1])])
(out,) = BatchedFunction.build([fn], "compiled")
import numpy as np
print(out.backend, out(np.ones((3, 2)))[0][0, 0], out.library_path)
"""


def test_two_processes_compiling_the_same_code_at_once(tmp_path):
    """Both build into one cache folder (temporary name, then rename): both get a working library, one
    file is left, and no temporary file."""
    env = {**os.environ, "HEXALIGN_CACHE_DIR": str(tmp_path)}
    scale = str(1.0 + uuid.uuid4().int % 1000 / 7.0)        # code no cache has seen
    procs = [subprocess.Popen([sys.executable, "-c", _COMPILE, scale], env=env, stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True) for _ in range(2)]
    outputs = [p.communicate(timeout=120) for p in procs]
    assert [p.returncode for p in procs] == [0, 0], [err for _, err in outputs]
    lines = [out.split() for out, _ in outputs]
    assert [w[0] for w in lines] == ["compiled", "compiled"]
    assert [float(w[1]) for w in lines] == [float(scale)] * 2
    assert lines[0][2] == lines[1][2]
    left = sorted(p.name for p in (tmp_path / "casadi").iterdir())
    assert len(left) == 1 and left[0].startswith("hx_") and left[0].endswith(".so")


def _sources_run_by(call) -> set[Path]:
    """The repository's source files whose code runs in ``call()`` (a profile of every Python call)."""
    seen: set[str] = set()

    def watch(frame, event, _arg):
        if event == "call":
            seen.add(frame.f_code.co_filename)

    sys.setprofile(watch)
    try:
        call()
    finally:
        sys.setprofile(None)
    ours = (REPO / d for d in ("models", "verify", "synthesis", "design", "hexalign"))
    roots = [r.resolve() for r in ours]
    return {Path(f).resolve() for f in seen
            if f.endswith(".py") and any(Path(f).resolve().is_relative_to(r) for r in roots)}


def _key_of(monkeypatch, owner, attribute, build):
    """The key ``build()`` hands to ``owner.attribute`` (a cached build), and the builder it hands with it."""
    caught = {}

    def capture(key, builder, *_backend):
        caught.update(key=key, builder=builder)
        raise _Caught

    monkeypatch.setattr(owner, attribute, capture)
    with pytest.raises(_Caught):
        build()
    monkeypatch.undo()
    return caught["key"], caught["builder"]


class _Caught(Exception):
    """Raised by the patched cache to stop a build once its key is known."""


@pytest.mark.parametrize("fidelity, legs", [("rigid-drive", False), ("multibody", False), ("rigid-drive", True)])
def test_the_chains_key_holds_the_source_of_every_module_that_writes_it(model, fidelity, legs, monkeypatch):
    # the chain is found on disk by its key: a module that writes part of the step but is not in the key
    # would let a changed step reuse stale compiled code without a word
    from hexalign.verify import compiled_loop

    key, builder = _key_of(monkeypatch, batched.ChainedFunction, "cached",
                           lambda: compiled_loop._build_chain(model, fidelity, compiled_loop.chain_key(model, fidelity, legs), legs))
    covered = {REPO / "models" / "batched.py"}          # the cache entry's digest adds its own source
    missing = [str(p.relative_to(REPO)) for p in sorted(_sources_run_by(builder) - covered) if p.read_bytes() not in key]
    assert not missing, f"the {fidelity} chain's key lacks the source of {missing}"


def test_the_fk_functions_key_holds_the_source_of_every_module_that_writes_them(geometry, monkeypatch):
    from hexalign.models import kinematics

    key, builder = _key_of(monkeypatch, batched.BatchedFunction, "build_cached",
                           lambda: kinematics._FKFunctions(geometry, "vm"))
    missing = [str(p.relative_to(REPO)) for p in sorted(_sources_run_by(builder)) if p.read_bytes() not in key]
    assert not missing, f"the FK functions' key lacks the source of {missing}"
