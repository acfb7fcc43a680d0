"""A set of mixed-sensitivity problems for testing and benchmarking the synthesis routes.

Each entry: a plant G and weights W1, W2, W3 (W3 may be None), chosen to stress the
numerics: an unstable plant, a lightly damped mode, time constants over six
decades, slow, fast and badly scaled plants (natural frequencies 0.1 to 1e3 rad/s,
gains 1e-3 to 1e4), a slow unstable plant, a 2x2 MIMO plant, and the paper's own
problem (given by the caller).
"""

from __future__ import annotations

import control as ct

from .weights import make_weight

__all__ = ["problem_set"]


def _performance_weight(peak: float, bandwidth: float, dc_gain: float) -> ct.TransferFunction:
    """Skogestad's W1 = (s/M + wb) / (s + wb A): |S| <= 1/|W1| with peak M and DC level A."""
    return make_weight([1.0 / peak, bandwidth], [1.0, bandwidth * dc_gain], "W1")


def problem_set(paper: tuple | None = None) -> dict[str, tuple]:
    """Named problems ``(G, W1, W2, W3)``; with ``paper`` (a design's ``(G, W1, W2, W3)``, e.g.
    ``hexalign.design.cell.position_problem(design)``) also that problem with and without W3."""
    problems: dict[str, tuple] = {}
    if paper is not None:
        G, W1, W2, W3 = paper
        problems["paper"] = (G, W1, W2, W3)
        problems["paper_no_W3"] = (G, W1, W2, None)
    problems["first_order"] = (ct.tf([2.0], [1.0, 1.0]), _performance_weight(2.0, 1.0, 1e-3),
                               make_weight([0.1], [1.0], "W2"), None)
    problems["unstable"] = (ct.tf([1.0], [1.0, -2.0]), _performance_weight(2.0, 10.0, 1e-3),
                            make_weight([0.05], [1.0], "W2"), make_weight([0.1, 1e-3], [0.001, 1.0], "W3"))
    problems["lightly_damped"] = (ct.tf([100.0], [1.0, 0.02, 100.0]), _performance_weight(2.0, 1.0, 1e-2),
                                  make_weight([0.1], [1.0], "W2"), None)
    problems["six_decades"] = (ct.tf([1e3], [1.0 / (1e-2 * 1e4), 1.0 / 1e-2 + 1.0 / 1e4, 1.0]),
                               _performance_weight(2.0, 1e2, 1e-4), make_weight([1e-3, 1e-2], [1e-5, 1.0], "W2"),
                               make_weight([1.0 / 1e3, 0.0], [1.0 / 1e5, 1.0], "W3"))
    # slow, fast and badly scaled: lightly damped plants three decades either side of the paper's band
    for name, wn, gain, bandwidth in (("slow_small_gain", 0.3, 1e-3, 0.09), ("slow_large_gain", 0.1, 1e4, 0.03),
                                      ("fast_small_gain", 1e3, 1e-3, 300.0)):
        problems[name] = (ct.tf([gain * wn**2], [1.0, 0.6 * wn, wn**2]), _performance_weight(2.0, bandwidth, 1e-3),
                          make_weight([0.1 / gain], [1.0], "W2"), None)
    problems["unstable_slow"] = (ct.tf([0.02], [1.0, -0.05]), _performance_weight(2.0, 0.2, 1e-3),
                                 make_weight([0.1], [1.0], "W2"), None)
    G2 = ct.tf([[[1.0], [0.5]], [[0.2], [1.0]]], [[[1.0, 1.0], [1.0, 2.0]], [[1.0, 3.0], [1.0, 1.0]]])
    problems["mimo_2x2"] = (G2, _performance_weight(2.0, 0.5, 1e-3), make_weight([0.1], [1.0], "W2"), None)
    return problems
