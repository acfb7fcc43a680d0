"""Batched evaluation of CasADi functions over numpy arrays.

A CasADi ``Function`` with dense vector inputs and outputs is evaluated for a
batch of N points. Two back ends give the same numbers:

- ``compiled``: CasADi generates C for the function, a short C loop runs it over
  the batch in place on the numpy buffers, the C compiler (``$CC``, default
  ``cc``) builds a shared library once, cached by the hash of its source, the
  compiler and its flags in
  ``$HEXALIGN_CACHE_DIR`` (default ``~/.cache/hexalign``); called through ctypes.
- ``vm``: CasADi's own virtual machine through ``Function.map`` (no compiler
  needed, several times slower: numpy <-> DM copies and interpretation).

``auto`` (the default, or ``$HEXALIGN_CASADI_BACKEND``) takes ``compiled`` when a
compiler works and falls back to ``vm`` with a warning.

A lookup by key (:meth:`BatchedFunction.build_cached`, :meth:`ChainedFunction.cached`) finds the
library without generating C again; the callers' keys are fingerprints of every field of what the
code is generated from (:mod:`models.fingerprint`) and of the source of the code that generates it.
Libraries and entries are written under a temporary name and renamed: processes that compile the
same code at once each leave a whole file, the last rename wins.
"""

from __future__ import annotations

import ctypes
import hashlib
import json
import os
import subprocess
import tempfile
import warnings
from pathlib import Path
from typing import Callable

import casadi as ca
import numpy as np

__all__ = ["BatchedFunction", "ChainedFunction", "CompilerUnavailable", "default_backend"]

_BACKENDS = ("auto", "compiled", "vm")
_STACK_WORK = 100_000
"""Work vectors (doubles) above this size are allocated on the heap by the batch driver."""


def default_backend() -> str:
    """Back end named by ``$HEXALIGN_CASADI_BACKEND`` (``auto`` when unset)."""
    backend = os.environ.get("HEXALIGN_CASADI_BACKEND", "auto")
    if backend not in _BACKENDS:
        raise ValueError(f"HEXALIGN_CASADI_BACKEND must be one of {_BACKENDS}, got {backend!r}")
    return backend


def _cache_dir() -> Path:
    root = os.environ.get("HEXALIGN_CACHE_DIR") or Path.home() / ".cache" / "hexalign"
    path = Path(root) / "casadi"
    path.mkdir(parents=True, exist_ok=True)
    return path


def _batch_driver(fn: ca.Function) -> str:
    name = fn.name()
    n_in, n_out = fn.n_in(), fn.n_out()
    params = [f"const casadi_real* in{i}" for i in range(n_in)]
    params += [f"casadi_real* out{j}" for j in range(n_out)]
    # a large work vector (a chain of many steps keeps every step's outputs) goes on the heap: the
    # stack of the calling thread has a few MB at most
    on_heap = fn.sz_w() > _STACK_WORK
    lines = [
        f"CASADI_SYMBOL_EXPORT int {name}_batch({', '.join(params)}, long long n) {{",
        f"  const casadi_real* arg[{max(fn.sz_arg(), 1)}];",
        f"  casadi_real* res[{max(fn.sz_res(), 1)}];",
        f"  casadi_int iw[{max(fn.sz_iw(), 1)}];",
        (f"  casadi_real* w = (casadi_real*) malloc(sizeof(casadi_real) * {fn.sz_w()});" if on_heap
         else f"  casadi_real w[{max(fn.sz_w(), 1)}];"),
        "  long long k;",
        *(["  if (!w) return 2;"] if on_heap else []),
        "  for (k = 0; k < n; ++k) {",
    ]
    lines += [f"    arg[{i}] = in{i} + k * {fn.nnz_in(i)};" for i in range(n_in)]
    lines += [f"    res[{j}] = out{j} + k * {fn.nnz_out(j)};" for j in range(n_out)]
    failed = "{ free(w); return 1; }" if on_heap else "return 1;"
    lines += [f"    if ({name}(arg, res, iw, w, 0)) {failed}", "  }", *(["  free(w);"] if on_heap else []),
              "  return 0;", "}", ""]
    return "\n".join(lines)


def _chain_driver(fn: ca.Function) -> str:
    """C of ``<name>_chain``: ``fn(state, input) -> (state', output)`` applied period after period, for
    each of ``runs`` runs (inputs and outputs period-major within a run, runs one after the other)."""
    name, ns, ni, no = fn.name(), fn.nnz_in(0), fn.nnz_in(1), fn.nnz_out(1)
    return "\n".join([
        f"CASADI_SYMBOL_EXPORT int {name}_chain(const casadi_real* state0, const casadi_real* inputs, "
        "casadi_real* outputs, casadi_real* final, long long runs, long long periods) {",
        f"  const casadi_real* arg[{max(fn.sz_arg(), 1)}];",
        f"  casadi_real* res[{max(fn.sz_res(), 1)}];",
        f"  casadi_int iw[{max(fn.sz_iw(), 1)}];",
        f"  casadi_real w[{max(fn.sz_w(), 1)}];",
        f"  casadi_real now[{ns}], next[{ns}];",
        "  long long r, k, i;",
        "  for (r = 0; r < runs; ++r) {",
        f"    for (i = 0; i < {ns}; ++i) now[i] = state0[r * {ns} + i];",
        "    for (k = 0; k < periods; ++k) {",
        f"      arg[0] = now; arg[1] = inputs + (r * periods + k) * {ni};",
        f"      res[0] = next; res[1] = outputs + (r * periods + k) * {no};",
        f"      if ({name}(arg, res, iw, w, 0)) return 1;",
        f"      for (i = 0; i < {ns}; ++i) now[i] = next[i];",
        "    }",
        f"    for (i = 0; i < {ns}; ++i) final[r * {ns} + i] = now[i];",
        "  }",
        "  return 0;",
        "}", ""])


def _source(functions: list[ca.Function], chains: tuple[ca.Function, ...] = ()) -> str:
    """The C of the functions (batched) and the chains."""
    with tempfile.TemporaryDirectory() as tmp:
        gen = ca.CodeGenerator("hexalign_gen.c", {"with_header": False, "casadi_int": "long long"})
        for fn in (*functions, *chains):
            gen.add(fn)
        gen.generate(tmp + os.sep)
        source = Path(tmp, "hexalign_gen.c").read_text()
    drivers = [_batch_driver(fn) for fn in functions] + [_chain_driver(fn) for fn in chains]
    if any(fn.sz_w() > _STACK_WORK for fn in functions):
        source = "#include <stdlib.h>\n" + source
    return source + "\n" + "\n".join(drivers)


_OPTIMISATION = ("-O0", "-O1", "-O2", "-O3", "-Os")


def _optimisation() -> str:
    """The optimisation level: ``$HEXALIGN_OPT`` (one of ``_OPTIMISATION``), default ``-O2``. Results must
    not depend on it beyond round-off: the suite is run at ``-O0`` and ``-O2`` (BENCHMARKS.md)."""
    level = os.environ.get("HEXALIGN_OPT", "-O2")
    if level not in _OPTIMISATION:
        raise ValueError(f"HEXALIGN_OPT must be one of {_OPTIMISATION}, got {level!r}")
    return level


def _flags() -> tuple[str, ...]:
    """The compiler's flags (part of every library's key)."""
    return (_optimisation(), "-fPIC", "-shared")


def _compiler() -> str:
    """The C compiler: ``$CC``, default ``cc``."""
    return os.environ.get("CC", "cc")


def _toolchain() -> bytes:
    """The compiler and its flags, as bytes for the keys."""
    return "\0".join((_compiler(), *_flags())).encode()


def _entry(key: bytes, kind: str) -> Path:
    """Where the cache records which library a key's functions are in (the key, this module's source,
    which writes the drivers, CasADi's version, the compiler and its flags)."""
    digest = hashlib.sha256(key + Path(__file__).read_bytes() + ca.__version__.encode() + b"\0"
                            + _toolchain()).hexdigest()[:24]
    return _cache_dir() / f"{kind}_{digest}.json"


def _read_entry(entry: Path) -> dict | None:
    try:
        return json.loads(entry.read_text())
    except (OSError, ValueError):
        return None


def _write_entry(entry: Path, meta: dict) -> None:
    handle, tmp = tempfile.mkstemp(dir=entry.parent, suffix=".tmp")   # then renamed: never half-written
    with os.fdopen(handle, "w") as out:
        out.write(json.dumps(meta))
    os.replace(tmp, entry)


def _library_path(source: str) -> Path:
    """The library of generated C ``source``: named by the SHA-256 of the source itself, the compiler
    and its flags, so that any change in what is generated or how it is built is a new library."""
    digest = hashlib.sha256(source.encode() + b"\0" + _toolchain()).hexdigest()[:24]
    return _cache_dir() / f"hx_{digest}.so"


class CompilerUnavailable(RuntimeError):
    """No working C compiler: generated C cannot be built here (the callers fall back or say so)."""


def _compile(functions: list[ca.Function], chains: tuple[ca.Function, ...] = (), _retry: bool = True) -> ctypes.CDLL:
    source = _source(functions, chains)
    library = _library_path(source)
    if not library.exists():
        with tempfile.TemporaryDirectory(dir=library.parent) as tmp:
            src = Path(tmp, "gen.c")
            src.write_text(source)
            out = Path(tmp, "gen.so")
            compiler = _compiler()
            try:
                proc = subprocess.run([compiler, *_flags(), str(src), "-o", str(out)],
                                      capture_output=True, text=True)
            except OSError as exc:
                raise CompilerUnavailable(f"{compiler} cannot run: {exc}") from exc
            if proc.returncode != 0:
                raise CompilerUnavailable(f"{compiler} failed: {proc.stderr.strip()[:500]}")
            os.replace(out, library)
    try:
        return ctypes.CDLL(str(library))
    except OSError:                           # a damaged cached library: build it once more
        library.unlink(missing_ok=True)
        if _retry:
            return _compile(functions, chains, _retry=False)
        raise


class BatchedFunction:
    """A CasADi function evaluated over a batch of points.

    Parameters
    ----------
    fn : casadi.Function
        Dense vector inputs and outputs only.
    library : ctypes.CDLL or None
        The compiled library holding ``<name>_batch``, or None for the CasADi VM.

    Notes
    -----
    Call with one array per input, each (N, nnz_in); returns one array per
    output, each (N, nnz_out).
    """

    def __init__(self, fn: ca.Function | None, library: ctypes.CDLL | None,
                 sizes: tuple[str, list[int], list[int]] | None = None) -> None:
        self.fn = fn
        self.backend = "compiled" if library is not None else "vm"
        # sizes asked once: CasADi's accessors cost ~1 us a call, and the loop calls per period
        if fn is not None:
            sizes = (fn.name(), [fn.nnz_in(i) for i in range(fn.n_in())], [fn.nnz_out(j) for j in range(fn.n_out())])
        assert sizes is not None and (fn is not None or library is not None)
        self.name, self._nnz_in, self._nnz_out = sizes
        self.library_path = getattr(library, "_name", None)       # where the compiled code is (None: VM)
        self._maps: dict[int, ca.Function] = {}
        self._c = None
        if library is not None:
            self._c = getattr(library, f"{self.name}_batch")
            self._c.restype = ctypes.c_int
            self._c.argtypes = [ctypes.c_void_p] * (len(self._nnz_in) + len(self._nnz_out)) + [ctypes.c_longlong]

    @classmethod
    def build_cached(cls, key: bytes, builder: Callable[[], list[ca.Function]],
                     backend: str | None = None) -> list["BatchedFunction"]:
        """:meth:`build` of ``builder()``, looked up by ``key`` first (bytes that fix the functions:
        their parameters and the source of the code that writes them). A compiled hit skips building
        the expressions and generating C (tens of ms a process)."""
        backend = backend or default_backend()
        if backend in ("auto", "compiled"):
            entry = _entry(key, "batch")
            meta = _read_entry(entry)
            if meta is not None:
                try:
                    library = ctypes.CDLL(meta["library"])
                    return [cls(None, library, (m["name"], m["inputs"], m["outputs"])) for m in meta["functions"]]
                except (OSError, KeyError, TypeError):
                    pass                                  # a stale entry: build afresh
        functions = builder()
        out = cls.build(functions, backend)
        if out and out[0].backend == "compiled":
            _write_entry(entry, {"library": out[0].library_path,
                                 "functions": [{"name": b.name, "inputs": b._nnz_in, "outputs": b._nnz_out}
                                               for b in out]})
        return out

    @classmethod
    def build(cls, functions: list[ca.Function], backend: str | None = None) -> list["BatchedFunction"]:
        """Batched versions of several functions, compiled into one library where possible."""
        backend = backend or default_backend()
        if backend not in _BACKENDS:
            raise ValueError(f"backend must be one of {_BACKENDS}, got {backend!r}")
        library = None
        if backend in ("auto", "compiled"):
            try:
                library = _compile(functions)
            except (OSError, RuntimeError) as exc:
                if backend == "compiled":
                    raise
                warnings.warn(f"hexalign: compiling CasADi functions failed ({exc}); "
                              "using the slower CasADi VM", RuntimeWarning, stacklevel=2)
        return [cls(fn, library) for fn in functions]

    def __call__(self, *inputs: np.ndarray) -> tuple[np.ndarray, ...]:
        fn = self.fn
        n = inputs[0].shape[0]
        if self._c is None:
            assert fn is not None
            if n not in self._maps:
                self._maps[n] = fn.map(n, "serial")
            outs = self._maps[n](*(np.asarray(x).T for x in inputs))
            outs = outs if isinstance(outs, (list, tuple)) else [outs]
            return tuple(np.asarray(o).reshape(size, n).T.copy() for size, o in zip(self._nnz_out, outs))
        args = [np.ascontiguousarray(x, dtype=float) for x in inputs]
        for i, (x, size) in enumerate(zip(args, self._nnz_in)):
            if x.shape != (n, size):
                raise ValueError(f"{self.name}: input {i} must be ({n}, {size}), got {x.shape}")
        outs = tuple(np.empty((n, size)) for size in self._nnz_out)
        status = self._c(*(a.ctypes.data for a in args), *(o.ctypes.data for o in outs), n)
        if status:
            raise RuntimeError(f"{self.name}: compiled evaluation failed")
        return outs


class ChainedFunction:
    """A CasADi step ``f(state, input) -> (state', output)`` chained over the periods of many runs in
    generated C (one call; the number of periods is an argument, so any run length shares one build).

    Compiled only: a chain is the loop itself, and the CasADi VM would be slower than the numpy
    reference it replaces. Raises RuntimeError (from the compiler) or OSError when no C compiler works.
    """

    def __init__(self, fn: ca.Function | None, library: ctypes.CDLL | None = None,
                 sizes: tuple[str, int, int, int] | None = None) -> None:
        if fn is not None:
            if fn.n_in() != 2 or fn.n_out() != 2 or fn.nnz_in(0) != fn.nnz_out(0):
                raise ValueError(f"{fn.name()}: a chained step maps (state, input) to (state, output)")
            sizes = (fn.name(), fn.nnz_in(0), fn.nnz_in(1), fn.nnz_out(1))
            library = _compile([], (fn,))
        assert library is not None and sizes is not None
        self.name, self.state_size, self.input_size, self.output_size = sizes
        self.library_path = library._name
        self._c = getattr(library, f"{self.name}_chain")
        self._c.restype = ctypes.c_int
        self._c.argtypes = [ctypes.c_void_p] * 4 + [ctypes.c_longlong] * 2

    @classmethod
    def cached(cls, key: bytes, build: "Callable[[], ca.Function]") -> "ChainedFunction":
        """The chain of ``build()``, looked up by ``key`` first (bytes that fix the step: its parameters
        and the source of the code that writes it). A hit skips building the expression graph and
        generating C (~0.1 s a process); a miss builds, compiles and records the key."""
        entry = _entry(key, "chain")
        meta = _read_entry(entry)
        if meta is not None:
            try:
                library = ctypes.CDLL(meta["library"])
                return cls(None, library, (meta["name"], meta["state"], meta["input"], meta["output"]))
            except (OSError, KeyError, TypeError):
                pass                                      # a stale entry: build afresh
        fn = build()
        out = cls(fn)
        _write_entry(entry, {"library": out.library_path, "name": out.name,
                             "state": out.state_size, "input": out.input_size, "output": out.output_size})
        return out

    def __call__(self, state0: np.ndarray, inputs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Outputs (R, N, output size) and final states (R, state size) from the start states (R, state
        size) and the inputs (R, N, input size) of R runs of N periods."""
        state0 = np.ascontiguousarray(state0, dtype=float)
        inputs = np.ascontiguousarray(inputs, dtype=float)
        runs, periods = inputs.shape[:2]
        if state0.shape != (runs, self.state_size) or inputs.shape[2] != self.input_size:
            raise ValueError(f"{self.name}: states ({runs}, {self.state_size}) and inputs (R, N, "
                             f"{self.input_size}) expected, got {state0.shape} and {inputs.shape}")
        outputs = np.empty((runs, periods, self.output_size))
        final = np.empty((runs, self.state_size))
        if self._c(state0.ctypes.data, inputs.ctypes.data, outputs.ctypes.data, final.ctypes.data, runs, periods):
            raise RuntimeError(f"{self.name}: compiled evaluation failed")
        return outputs, final
