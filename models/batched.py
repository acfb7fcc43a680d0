"""Batched evaluation of CasADi functions over numpy arrays.

A CasADi ``Function`` with dense vector inputs and outputs is evaluated for a
batch of N points. Two back ends give the same numbers:

- ``compiled``: CasADi generates C for the function, a short C loop runs it over
  the batch in place on the numpy buffers, the C compiler (``$CC``, default
  ``cc``) builds a shared library once, cached by the hash of its source in
  ``$HEXALIGN_CACHE_DIR`` (default ``~/.cache/hexalign``); called through ctypes.
- ``vm``: CasADi's own virtual machine through ``Function.map`` (no compiler
  needed, several times slower: numpy <-> DM copies and interpretation).

``auto`` (the default, or ``$HEXALIGN_CASADI_BACKEND``) takes ``compiled`` when a
compiler works and falls back to ``vm`` with a warning.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import subprocess
import tempfile
import warnings
from pathlib import Path

import casadi as ca
import numpy as np

__all__ = ["BatchedFunction", "default_backend"]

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


def _compile(functions: list[ca.Function]) -> ctypes.CDLL:
    with tempfile.TemporaryDirectory() as tmp:
        gen = ca.CodeGenerator("hexalign_gen.c", {"with_header": False, "casadi_int": "long long"})
        for fn in functions:
            gen.add(fn)
        gen.generate(tmp + os.sep)
        source = Path(tmp, "hexalign_gen.c").read_text()
    drivers = [_batch_driver(fn) for fn in functions]
    if any(fn.sz_w() > _STACK_WORK for fn in functions):
        source = "#include <stdlib.h>\n" + source
    source += "\n" + "\n".join(drivers)
    digest = hashlib.sha256(source.encode()).hexdigest()[:24]
    library = _cache_dir() / f"hx_{digest}.so"
    if not library.exists():
        with tempfile.TemporaryDirectory(dir=library.parent) as tmp:
            src = Path(tmp, "gen.c")
            src.write_text(source)
            out = Path(tmp, "gen.so")
            compiler = os.environ.get("CC", "cc")
            proc = subprocess.run([compiler, "-O2", "-fPIC", "-shared", str(src), "-o", str(out)],
                                  capture_output=True, text=True)
            if proc.returncode != 0:
                raise RuntimeError(f"{compiler} failed: {proc.stderr.strip()[:500]}")
            os.replace(out, library)
    return ctypes.CDLL(str(library))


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

    def __init__(self, fn: ca.Function, library: ctypes.CDLL | None) -> None:
        self.fn = fn
        self.backend = "compiled" if library is not None else "vm"
        # sizes asked once: CasADi's accessors cost ~1 us a call, and the loop calls per period
        self._nnz_in = [fn.nnz_in(i) for i in range(fn.n_in())]
        self._nnz_out = [fn.nnz_out(j) for j in range(fn.n_out())]
        self._maps: dict[int, ca.Function] = {}
        self._c = None
        if library is not None:
            self._c = getattr(library, f"{fn.name()}_batch")
            self._c.restype = ctypes.c_int
            self._c.argtypes = [ctypes.c_void_p] * (fn.n_in() + fn.n_out()) + [ctypes.c_longlong]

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
            if n not in self._maps:
                self._maps[n] = fn.map(n, "serial")
            outs = self._maps[n](*(np.asarray(x).T for x in inputs))
            outs = outs if isinstance(outs, (list, tuple)) else [outs]
            return tuple(np.asarray(o).reshape(size, n).T.copy() for size, o in zip(self._nnz_out, outs))
        args = [np.ascontiguousarray(x, dtype=float) for x in inputs]
        for i, (x, size) in enumerate(zip(args, self._nnz_in)):
            if x.shape != (n, size):
                raise ValueError(f"{fn.name()}: input {i} must be ({n}, {size}), got {x.shape}")
        outs = tuple(np.empty((n, size)) for size in self._nnz_out)
        status = self._c(*(a.ctypes.data for a in args), *(o.ctypes.data for o in outs), n)
        if status:
            raise RuntimeError(f"{fn.name()}: compiled evaluation failed")
        return outs
