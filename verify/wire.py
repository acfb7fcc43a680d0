"""The blocks of the loop composed by port name into one period map (the way ``control.interconnect``
or a Drake ``DiagramBuilder`` connects systems once).

:func:`wire` takes blocks (:mod:`verify.blocks`) and connections ``"block.input" -> "block.output"``
or ``"in.name"`` (an input of the whole map) and gives a :class:`PeriodMap`:

- :meth:`PeriodMap.function`: the map as one CasADi function ``(state, inputs) -> (state+, outputs)``,
  which the compiled engine chains over the periods of every run (:mod:`verify.compiled_loop`);
- :meth:`PeriodMap.linearise`: ``d state+ / d state`` at an operating point, each block's Jacobian
  (of the same expressions) composed through the connections: the loop matrix the certificates take.

The outputs are evaluated in an order that respects each block's feedthrough (an algebraic loop is
refused); the states are laid out block by block, in the order the blocks are given, each block's
states in its own order, so that a layout is stable and readable (:attr:`PeriodMap.layout`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from .blocks.base import Block, size, split

__all__ = ["wire", "PeriodMap", "WiringError"]


class WiringError(ValueError):
    """A connection names an unknown block or port, a size differs, an input is left open, or the
    blocks' feedthrough makes an algebraic loop."""


def _parse(ref: str) -> tuple[str, str]:
    owner, _, port = ref.partition(".")
    if not port:
        raise WiringError(f"a port is named 'block.port' or 'in.name', got {ref!r}")
    return owner, port


@dataclass(frozen=True)
class PeriodMap:
    """The period map of wired blocks (module docstring).

    Attributes
    ----------
    blocks : tuple of Block
    sources : dict of (str, str) to (str, str)
        (block, input) -> (block or ``"in"``, port).
    order : tuple of int
        The order the blocks' outputs are evaluated in.
    layout : dict of str to slice
        ``"block.state"`` -> where it sits in the map's state.
    input_layout : dict of str to slice
        External input name -> where it sits in the map's input vector.
    """

    blocks: tuple[Block, ...]
    sources: dict[tuple[str, str], tuple[str, str]]
    order: tuple[int, ...]
    layout: dict[str, slice]
    input_layout: dict[str, slice]
    _by_name: dict[str, Block] = field(repr=False, default_factory=dict)
    _slices: dict[str, slice] = field(repr=False, default_factory=dict)

    @property
    def state_size(self) -> int:
        return max((s.stop for s in self.layout.values()), default=0)

    @property
    def input_size(self) -> int:
        return max((s.stop for s in self.input_layout.values()), default=0)

    def block(self, name: str) -> Block:
        return self._by_name[name]

    def block_slice(self, name: str) -> slice:
        """Where all of block ``name``'s states sit."""
        if name not in self._slices:
            parts = [s for k, s in self.layout.items() if k.split(".", 1)[0] == name]
            self._slices[name] = slice(parts[0].start, parts[-1].stop) if parts else slice(0, 0)
        return self._slices[name]

    def _evaluate(self, state: Any, inputs: Any) -> tuple[dict[str, dict[str, Any]], Any]:
        """All blocks' outputs (by block, port) and the next state, symbolically."""
        ext = {n: inputs[s] for n, s in self.input_layout.items()}
        xs = {b.name: split(state[self.block_slice(b.name)], b.states) for b in self.blocks}
        outs: dict[str, dict[str, Any]] = {}
        private: dict[str, dict[str, Any]] = {}

        def value(owner: str, port: str) -> Any:
            return ext[port] if owner == "in" else outs[owner][port]

        for i in self.order:
            b = self.blocks[i]
            u = {p: value(*self.sources[(b.name, p)]) for p, _ in b.inputs if p in b.feedthrough}
            y = b.output(xs[b.name], u)
            outs[b.name], private[b.name] = {n: y[n] for n, _ in b.outputs}, y
        nxt = []
        for b in self.blocks:
            u = {p: value(*self.sources[(b.name, p)]) for p, _ in b.inputs}
            new = b.update(xs[b.name], u, private[b.name])
            outs[b.name].update({n: new[n] for n, _ in b.post})
            nxt += [new[n] for n, _ in b.states]
        return outs, (ca.vertcat(*nxt) if nxt else state[0:0])

    def function(self, name: str, exposed: list[str], options: dict | None = None,
                 symbols: Any = ca.SX) -> ca.Function:
        """The map as ``name(state, inputs) -> (state+, outputs)``, the outputs the ``exposed``
        ``"block.port"`` values stacked in that order."""
        state, inputs = symbols.sym("state", self.state_size), symbols.sym("inputs", self.input_size)
        outs, nxt = self._evaluate(state, inputs)
        shown = [outs[o][p] for o, p in map(_parse, exposed)]
        return ca.Function(name, [state, inputs], [nxt, ca.vertcat(*shown)], options or {})

    def output_layout(self, exposed: list[str]) -> dict[str, slice]:
        """Where each exposed ``"block.port"`` sits in the outputs of :meth:`function`."""
        sizes = {(b.name, n): k for b in self.blocks for n, k in b.outputs + b.post}
        out, at = {}, 0
        for ref in exposed:
            k = sizes[_parse(ref)]
            out[ref], at = slice(at, at + k), at + k
        return out

    def pack(self, values: dict[str, np.ndarray], layout: dict[str, slice], total: int) -> np.ndarray:
        """A vector (total,) with ``values`` (name -> array) at their places in ``layout`` (zeros elsewhere)."""
        out = np.zeros(total)
        for k, v in values.items():
            if k not in layout:
                raise WiringError(f"unknown name {k!r}; the map has {sorted(layout)}")
            out[layout[k]] = v
        return out

    def linearise(self, state: np.ndarray, inputs: np.ndarray) -> np.ndarray:
        """``d state+ / d state`` (n, n) at the operating ``state`` (n,) and ``inputs`` (the map's
        inputs held at their values): each block linearised there, composed through the connections
        in the evaluation order (the loop matrix of an autonomous loop)."""
        state, inputs = np.asarray(state, float), np.asarray(inputs, float)
        n = self.state_size
        ext = {k: inputs[s] for k, s in self.input_layout.items()}
        values: dict[str, dict[str, np.ndarray]] = {}
        signal: dict[str, dict[str, np.ndarray]] = {}        # each output as rows over the map's state
        lins, u_ops = {}, {}

        def value(owner: str, port: str) -> np.ndarray:
            return ext[port] if owner == "in" else values[owner][port]

        def rows(owner: str, port: str, k: int) -> np.ndarray:
            return np.zeros((k, n)) if owner == "in" else signal[owner][port]

        # operating values: the outputs in evaluation order, then each block's inputs there
        for i in self.order:
            b = self.blocks[i]
            u_op = np.concatenate([value(*self.sources[(b.name, p)]) if p in b.feedthrough else np.zeros(k)
                                   for p, k in b.inputs]) if b.inputs else np.zeros(0)
            values[b.name] = b.evaluate(state[self.block_slice(b.name)], u_op)
        for b in self.blocks:
            u_ops[b.name] = np.concatenate([value(*self.sources[(b.name, p)]) for p, _ in b.inputs]) \
                if b.inputs else np.zeros(0)
            lins[b.name] = b.linearise(state[self.block_slice(b.name)], u_ops[b.name])
        for i in self.order:
            b = self.blocks[i]
            lin, own = lins[b.name], self.block_slice(b.name)
            signal[b.name] = {}
            for o, k in b.outputs:
                r = np.zeros((k, n))
                r[:, own] = lin.c[o]
                for p, kp in b.inputs:
                    if p in b.feedthrough:
                        r += lin.d[(o, p)] @ rows(*self.sources[(b.name, p)], kp)
                signal[b.name][o] = r
        a = np.zeros((n, n))
        for b in self.blocks:
            lin, own = lins[b.name], self.block_slice(b.name)
            a[own, own] = lin.a
            for p, kp in b.inputs:
                src = self.sources[(b.name, p)]
                if src[0] != "in":
                    a[own] += lin.b[p] @ rows(*src, kp)
        return a


def wire(blocks: list[Block], connections: dict[str, str]) -> PeriodMap:
    """Compose ``blocks`` by ``connections`` (``"block.input": "block.output" or "in.name"``).

    Every input of every block must be connected; an external input ``in.name`` may feed several
    inputs of the same size. The external inputs are laid out in the order of first appearance.

    Raises
    ------
    WiringError
        Unknown names, sizes that differ, inputs left open, or an algebraic loop.
    """
    by_name: dict[str, Block] = {}
    for b in blocks:
        b.check()
        if b.name in by_name or b.name == "in":
            raise WiringError(f"block name {b.name!r} is repeated (or reserved)")
        by_name[b.name] = b
    sources: dict[tuple[str, str], tuple[str, str]] = {}
    externals: dict[str, int] = {}
    for dest, src in connections.items():
        (db, dp), (sb, sp) = _parse(dest), _parse(src)
        if db not in by_name or dp not in dict(by_name[db].inputs):
            raise WiringError(f"connection to {dest!r}: no such block input")
        k = dict(by_name[db].inputs)[dp]
        if sb == "in":
            if externals.setdefault(sp, k) != k:
                raise WiringError(f"external input {sp!r} feeds inputs of sizes {externals[sp]} and {k}")
        else:
            if sb not in by_name or sp not in dict(by_name[sb].outputs):
                what = "a post output (known only after the step)" if sb in by_name and sp in dict(by_name[sb].post) \
                    else "no such block output"
                raise WiringError(f"connection {dest!r} <- {src!r}: {what}")
            if dict(by_name[sb].outputs)[sp] != k:
                raise WiringError(f"connection {dest!r} <- {src!r}: sizes differ ({dest} takes {k}, "
                                  f"{src} gives {dict(by_name[sb].outputs)[sp]})")
        sources[(db, dp)] = (sb, sp)
    missing = [f"{b.name}.{p}" for b in blocks for p, _ in b.inputs if (b.name, p) not in sources]
    if missing:
        raise WiringError(f"inputs left open: {missing}")
    order: list[int] = []
    done: set[str] = set()
    while len(order) < len(blocks):
        ready = [i for i, b in enumerate(blocks) if b.name not in done
                 and all(sources[(b.name, p)][0] in done | {"in"} for p in b.feedthrough)]
        if not ready:
            stuck = [b.name for b in blocks if b.name not in done]
            raise WiringError(f"an algebraic loop through the feedthrough of {stuck}")
        order += ready
        done |= {blocks[i].name for i in ready}
    layout: dict[str, slice] = {}
    at = 0
    for b in blocks:
        for n, k in b.states:
            layout[f"{b.name}.{n}"], at = slice(at, at + k), at + k
    input_layout: dict[str, slice] = {}
    at = 0
    for name, k in externals.items():
        input_layout[name], at = slice(at, at + k), at + k
    return PeriodMap(tuple(blocks), sources, tuple(order), layout, input_layout, by_name)
