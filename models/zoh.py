"""Exact zero-order-hold sampling of a continuous linear system, in numpy (one matrix exponential).

The same arithmetic as ``scipy.signal.cont2discrete(..., method="zoh")`` (which python-control's
``c2d`` calls): ``expm([[A T, B T], [0, 0]])``, so the sampled matrices are the same to the last bit,
without importing scipy.signal or python-control (1-2 s of a short command's start).
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla

__all__ = ["zoh"]


def zoh(a: np.ndarray, b: np.ndarray, period: float) -> tuple[np.ndarray, np.ndarray]:
    """``x+ = A_d x + B_d u`` of ``x' = A x + B u`` with ``u`` held over ``period`` s.

    Parameters
    ----------
    a : ndarray (n, n), 1/s
    b : ndarray (n, m)
    period : float, s

    Returns
    -------
    A_d : ndarray (n, n)
    B_d : ndarray (n, m)
    """
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    n, m = b.shape
    block = np.zeros((n + m, n + m))
    block[:n, :n], block[:n, n:] = a * period, b * period
    e = sla.expm(block)
    return e[:n, :n], e[:n, n:]
