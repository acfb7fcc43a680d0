"""What a block of the loop is: named states, input and output ports, and its step written once.

A :class:`Block` is a discrete system over one control period,

    y = output(x, u_ft)          (u_ft: the inputs named in ``feedthrough``)
    x+ = update(x, u, y)         (every input, and the outputs just computed)

written as CasADi expressions (SX, or MX for a block whose step calls other functions). From that one
definition :mod:`verify.wire` builds the period map that the compiled engine runs and that the
certificates linearise: a block's linearisation at an operating point is the Jacobian of the same
expressions (:meth:`Block.linearise`), unless the block is linear and states its matrices itself
(:class:`LinearBlock`).

``output`` may also return private values (names starting with ``_``) that only its own ``update``
reads; ``update`` may return values named in ``post`` (outputs known only after the step, e.g. the
drives held at their stops), which the period map can expose but no other block reads.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Any

import casadi as ca
import numpy as np

__all__ = ["Block", "LinearBlock", "Ports", "Linearisation", "split", "with_parameters"]

_MEMO = 16
"""Operating points whose linearisation a block remembers."""

Ports = tuple[tuple[str, int], ...]
"""(name, size) pairs, in order."""


def split(vector: Any, ports: Ports) -> dict[str, Any]:
    """The pieces of ``vector`` named by ``ports`` (consecutive, in order)."""
    parts, at = {}, 0
    for name, n in ports:
        parts[name] = vector[at:at + n]
        at += n
    return parts


def with_parameters(block: Block, ports: Ports) -> None:
    """Give ``block`` the parameter inputs ``ports`` (read at the sample: feedthrough), beside its class's
    inputs (a block that reads a value of the model as an input instead of a constant in its code)."""
    block.inputs = tuple(block.inputs) + tuple(ports)
    block.feedthrough = frozenset(block.feedthrough) | {n for n, _ in ports}
    block.parameters = frozenset(block.parameters) | {n for n, _ in ports}


def size(ports: Ports) -> int:
    """The total size of ``ports``."""
    return int(sum(n for _, n in ports))


@dataclass(frozen=True)
class Linearisation:
    """A block's Jacobians at an operating point: outputs and next states over states and inputs.

    Attributes
    ----------
    c : dict of str to ndarray
        Output name -> d y / d x (size(y), size(x)).
    d : dict of (str, str) to ndarray
        (output, input) -> d y / d u; feedthrough inputs only.
    a : ndarray (size(x), size(x))
        d x+ / d x.
    b : dict of str to ndarray
        Input name -> d x+ / d u (size(x), size(u)).
    """

    c: dict[str, np.ndarray]
    d: dict[tuple[str, str], np.ndarray]
    a: np.ndarray
    b: dict[str, np.ndarray]


class Block:
    """A discrete block (module docstring). Subclasses set the port tables and write
    :meth:`output` and :meth:`update`; ``symbols`` is ``ca.SX`` unless the step calls functions."""

    name: str = "block"
    states: Ports = ()
    inputs: Ports = ()
    outputs: Ports = ()
    post: Ports = ()
    feedthrough: frozenset[str] = frozenset()
    parameters: frozenset[str] = frozenset()
    """The inputs that are parameters of the model (constant over a run; :func:`verify.period.loop_map`
    wires each to the map's input of the same name, which the compiled engine fills from the model)."""
    symbols: Any = ca.SX

    def output(self, x: dict[str, Any], u: dict[str, Any]) -> dict[str, Any]:
        """The outputs (and private values) from the states and the feedthrough inputs."""
        return {}

    def update(self, x: dict[str, Any], u: dict[str, Any], y: dict[str, Any]) -> dict[str, Any]:
        """The next states (and ``post`` outputs) from the states, all inputs and the outputs."""
        return {}

    @property
    def state_size(self) -> int:
        return size(self.states)

    def check(self) -> None:
        """Refuse a block whose tables disagree (names repeated, feedthrough of an unknown input)."""
        for what, ports in (("state", self.states), ("input", self.inputs), ("output", self.outputs + self.post)):
            names = [n for n, _ in ports]
            if len(set(names)) != len(names):
                raise ValueError(f"block '{self.name}': a {what} name is repeated in {names}")
        unknown = set(self.feedthrough) - {n for n, _ in self.inputs}
        if unknown:
            raise ValueError(f"block '{self.name}': feedthrough of unknown inputs {sorted(unknown)}")

    def step(self, x: dict[str, Any], u: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
        """(outputs, next states) of one period, symbolically (the outputs include ``post``)."""
        y = self.output(x, {k: v for k, v in u.items() if k in self.feedthrough})
        nxt = self.update(x, u, y)
        outs = {n: y[n] for n, _ in self.outputs}
        outs.update({n: nxt[n] for n, _ in self.post})
        return outs, {n: nxt[n] for n, _ in self.states}

    @cached_property
    def _jacobian_function(self) -> ca.Function:
        """(x, u) -> (dy/dx, dy/du, dx+/dx, dx+/du), all outputs and inputs stacked, built once."""
        sym = ca.SX if self.symbols is ca.SX else ca.MX
        x, u = sym.sym("x", self.state_size), sym.sym("u", size(self.inputs))
        outs, nxt = self.step(split(x, self.states), split(u, self.inputs))
        y = ca.vertcat(*[outs[n] for n, _ in self.outputs]) if self.outputs else sym(0, 1)
        xn = ca.vertcat(*[nxt[n] for n, _ in self.states]) if self.states else sym(0, 1)
        return ca.Function(f"jac_{self.name}", [x, u],
                           [ca.jacobian(y, x), ca.jacobian(y, u), ca.jacobian(xn, x), ca.jacobian(xn, u)])

    def linearise(self, x: np.ndarray, u: np.ndarray) -> Linearisation:
        """The Jacobians at the states ``x`` and inputs ``u`` (flat, in the tables' order); the last
        few operating points are remembered (a certificate asks the same blocks at the same point for
        every gain set)."""
        x, u = np.asarray(x, float), np.asarray(u, float)
        key = x.tobytes() + b"|" + u.tobytes()
        memo = self.__dict__.setdefault("_memo", {})
        if key not in memo:
            mats = self._jacobian_function.call([ca.DM(x), ca.DM(u)])
            memo[key] = _tabulate(self, *(np.asarray(ca.DM(m).full()) for m in mats))
            while len(memo) > _MEMO:
                memo.pop(next(iter(memo)))
        return memo[key]

    def evaluate(self, x: np.ndarray, u: np.ndarray) -> dict[str, np.ndarray]:
        """The outputs (by name, numbers) at the states ``x`` and inputs ``u`` (flat); the last few
        operating points are remembered, as :meth:`linearise`'s."""
        x, u = np.asarray(x, float), np.asarray(u, float)
        key = b"e" + x.tobytes() + b"|" + u.tobytes()
        memo = self.__dict__.setdefault("_memo", {})
        if key not in memo:
            values = self._output_function.call([ca.DM(x), ca.DM(u)])
            memo[key] = {n: np.asarray(v.full()).ravel() for (n, _), v in zip(self.outputs, values)}
            while len(memo) > _MEMO:
                memo.pop(next(iter(memo)))
        return memo[key]

    @cached_property
    def _output_function(self) -> ca.Function:
        sym = ca.SX if self.symbols is ca.SX else ca.MX
        x, u = sym.sym("x", self.state_size), sym.sym("u", size(self.inputs))
        outs, _ = self.step(split(x, self.states), split(u, self.inputs))
        return ca.Function(f"out_{self.name}", [x, u], [outs[n] for n, _ in self.outputs])


def _tabulate(block: Block, cx: np.ndarray, cu: np.ndarray, ax: np.ndarray, bu: np.ndarray) -> Linearisation:
    """Stacked Jacobians cut into the per-port pieces of a :class:`Linearisation`."""
    rows = split(np.arange(cx.shape[0]), block.outputs)
    cols = split(np.arange(cu.shape[1]), block.inputs)
    c = {n: cx[r] for n, r in rows.items()}
    d = {(o, i): cu[np.ix_(r, cl)] for o, r in rows.items() for i, cl in cols.items() if i in block.feedthrough}
    b = {i: bu[:, cl] for i, cl in cols.items()}
    return Linearisation(c, d, ax, b)


class LinearBlock(Block):
    """A block that is linear in its states and inputs and states its own matrices (the sampled plant
    of a certificate): ``x+ = A x + sum B_i u_i``, ``y_o = C_o x (+ offset_o)``, no feedthrough.

    Parameters
    ----------
    name : str
    a : ndarray (n, n)
    b : dict of str to ndarray
        Input name -> (n, size).
    c : dict of str to ndarray
        Output name -> (size, n).
    offsets : dict of str to ndarray, optional
        Output name -> the value (size,) at x = 0 (the operating point the matrices are taken at).
    """

    def __init__(self, name: str, a: np.ndarray, b: dict[str, np.ndarray], c: dict[str, np.ndarray],
                 offsets: dict[str, np.ndarray] | None = None) -> None:
        self.name = name
        self._a, self._b, self._c = np.asarray(a, float), {k: np.asarray(v, float) for k, v in b.items()}, \
            {k: np.asarray(v, float) for k, v in c.items()}
        self._offsets = {k: np.asarray(v, float) for k, v in (offsets or {}).items()}
        self.states = (("x", self._a.shape[0]),)
        self.inputs = tuple((k, v.shape[1]) for k, v in self._b.items())
        self.outputs = tuple((k, v.shape[0]) for k, v in self._c.items())

    def output(self, x: dict[str, Any], u: dict[str, Any]) -> dict[str, Any]:
        return {k: ca.mtimes(ca.DM(c), x["x"]) + ca.DM(self._offsets.get(k, np.zeros(c.shape[0])))
                for k, c in self._c.items()}

    def update(self, x: dict[str, Any], u: dict[str, Any], y: dict[str, Any]) -> dict[str, Any]:
        nxt = ca.mtimes(ca.DM(self._a), x["x"])
        for k, b in self._b.items():
            nxt = nxt + ca.mtimes(ca.DM(b), u[k])
        return {"x": nxt}

    def linearise(self, x: np.ndarray, u: np.ndarray) -> Linearisation:
        return Linearisation(dict(self._c), {}, self._a, dict(self._b))

    def evaluate(self, x: np.ndarray, u: np.ndarray) -> dict[str, np.ndarray]:
        x = np.asarray(x, float)
        return {k: c @ x + self._offsets.get(k, np.zeros(c.shape[0])) for k, c in self._c.items()}
