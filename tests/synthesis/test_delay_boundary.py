"""Certified = the eigenvalue boundary for the rigid-drive delay margin (issue 33, item 3).

The boundary is computed independently of the certificate's delay line: python-control closes the
undelayed loop, cut at the admittance's wrench input, through z^-d (six channels) and the closed
loop's poles say which delays are stable. The certificate must prove every delay up to that
boundary and refuse the next one as not stable.
"""

from __future__ import annotations

import dataclasses

import control as ct
import numpy as np

from hexalign.synthesis.certificate import cell_loop_parts, compensation_loop, max_certified_delay, max_stable_delay


def _python_control_boundary(parts, limit: int) -> int:
    """Largest d (<= limit) with the loop closed through z^-d stable at every delay 0..d (-1: none)."""
    one = compensation_loop(dataclasses.replace(parts, delay=1))    # the line's one sample is its last 6 states
    n = one.shape[0] - 6
    open_loop = ct.ss(one[:n, :n], one[:n, n:], one[n:, :n], np.zeros((6, 6)), parts.period)
    # the cut is the loop: closed directly it is the undelayed loop matrix
    undelayed = compensation_loop(parts)
    assert np.allclose(one[:n, :n] + one[:n, n:] @ one[n:, :n], undelayed, rtol=0,
                       atol=1e-12 * np.abs(undelayed).max())
    stable = -1
    for d in range(limit + 1):
        line = ct.append(*[ct.ss(ct.tf([1.0], [1.0] + [0.0] * d, parts.period)) for _ in range(6)])
        closed = ct.feedback(open_loop, line, sign=1)
        if np.abs(closed.poles()).max() >= 1:
            break
        stable = d
    return stable


def test_the_rigid_drive_delay_margin_is_certified_to_the_boundary(cell, controller):
    parts = cell_loop_parts(cell, controller)
    assert parts.delay == 0                                 # the shipped design's bushing channel is ideal
    boundary = _python_control_boundary(parts, 25)
    assert boundary == 20                                   # the issue's figure (and BENCHMARKS')
    certified, first = max_certified_delay(parts, 0.0, limit=boundary + 1)
    assert certified == boundary == max_stable_delay(parts, 0.0, limit=boundary + 1)
    assert first is not None and first.verdict == "not stable"
