"""The switching certificate: the drift schedule's rate, refusal of a resonant fast switching, decay of the
worst switching found at the certified rate, and the proof's Lyapunov functions re-checked by a second route."""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest
import scipy.linalg as sla

from hexalign.certification import MultibodyCell, switching_rate
from hexalign.synthesis.admittance import AdmittanceGains
from hexalign.synthesis.multibody_certificate import (SampledLoopFamily, _coordinates, _lyapunov, _passes,
                                                     certify_multibody)
from hexalign.synthesis.switching import SwitchingRate, certify_switching
from hexalign.verify.disturbance import drift_rate, drift_schedule

PERIOD = 1e-3
OMEGA, ZETA = 2 * np.pi * 10.0, 0.02        # a lightly damped 10 Hz admittance against its environment


def _oscillator(family, gains=None):
    """x'' + D/M x' + K/M x = 0 (one axis), sampled exactly: a mass switched at the right phase pumps
    energy in (parametric resonance), so fast switching between stable gain sets is unstable."""
    g = gains or family.gains
    m, d, k = g.mass[0], g.damping[0], g.stiffness[0]
    return sla.expm(np.array([[0.0, 1.0], [-k / m, -d / m]]) * PERIOD)


@pytest.fixture(scope="module")
def resonant():
    gains = AdmittanceGains(np.ones(6), np.full(6, 2 * ZETA * OMEGA), np.full(6, OMEGA**2))
    return SampledLoopFamily(gains, PERIOD, _oscillator, "test oscillator", 2)


def _box(delta, levels=3):
    """The box's gain sets (M, D, K factors), vertices and nominal included, enumerated here."""
    return list(itertools.product(np.linspace(1 - delta, 1 + delta, levels), repeat=3))


def _worst_switching(mats, dwell, blocks, x0):
    """Greedy adversary: every ``dwell`` samples the gain set whose next ``dwell`` samples grow the state the
    most. Returns ||x|| / ||x0|| after each block."""
    powers = [np.linalg.matrix_power(a, dwell) for a in mats]
    x, growth = np.asarray(x0, dtype=float), [1.0]
    for _ in range(blocks):
        x = max((p @ x for p in powers), key=np.linalg.norm)
        growth.append(float(np.linalg.norm(x) / np.linalg.norm(x0)))
    return np.array(growth)


def test_the_schedules_jumps_keep_the_stated_average_dwell():
    """Every window of every drawn schedule (short runs, so two jumps often sit at a segment edge) has at
    most N0 + k / dwell jumps; and some window needs the N0 = 2 (a bound of 1 + k / dwell would be false)."""
    n, segments = 60, 12
    rate = drift_rate(n, segments, 0.05)
    assert rate.largest_step == pytest.approx(0.1) and rate.dwell == 5 and rate.chatter == 2
    tight = 0.0
    for seed in range(300):
        jumps = np.zeros(n)
        jumps[drift_schedule(n, segments, 0.05, seed).steps] = 1
        counts = np.concatenate([[0], np.cumsum(jumps)])
        for k in range(1, n + 1):
            most = float(np.max(counts[k:] - counts[:-k]))
            assert most <= rate.chatter + k / rate.dwell
            tight = max(tight, most - k / rate.dwell)
    assert tight > 1


def test_fast_resonant_switching_is_refused_and_grows(resonant):
    """At one jump per 25 samples (a quarter of the 10 Hz period) switching among the +-30 % gain sets
    pumps the oscillator up (time domain): no certificate may claim it; the refusal states the dwell
    the proof would need."""
    rate = SwitchingRate(0.6, 25, 2)
    cert = certify_multibody(resonant, 0.3, switching=rate, require_switching=True)
    assert all(r < 1 for r in cert.vertex_spectral_radii)                  # every frozen gain set is stable
    assert not cert.certified and cert.verdict == "not proven" and "switching: not proven" in cert.reason
    # not required: the frozen gain sets decide, and the claim says the switching is not proven
    frozen = certify_multibody(resonant, 0.3, switching=rate)
    assert frozen.certified and "switching: not proven" in frozen.claim and not frozen.extra["switching"]["certified"]
    sw = cert.extra["switching"]
    assert sw["kind"] == "none" and sw["required_dwell_samples"] > 25 and "25" in cert.reason
    mats = [_oscillator(resonant, resonant.gains.scaled(*f)) for f in _box(0.3)]
    growth = _worst_switching(mats, 25, 40, [1.0, 0.0])
    assert growth[-1] > 10                                                  # measured 211x over 1000 samples


def test_slow_switching_is_certified_and_the_worst_switching_found_decays_at_the_stated_rate(resonant):
    """One jump per 2000 samples: certified by an average dwell time, at a rate the greedy worst switching
    (over the box's 27 gain sets, from several initial states) never beats."""
    cert = certify_multibody(resonant, 0.3, switching=SwitchingRate(0.6, 2000, 2), require_switching=True)
    sw = cert.extra["switching"]
    assert cert.certified and sw["kind"] == "average dwell time" and sw["required_dwell_samples"] < 2000
    mats = [_oscillator(resonant, resonant.gains.scaled(*f)) for f in _box(0.3)]
    for x0 in ([1.0, 0.0], [0.0, 1.0], [1.0, -30.0]):
        growth = _worst_switching(mats, 2000, 6, x0)
        assert np.log(growth[-1]) / 12000 <= np.log(sw["decay_rate"])       # measured -2.9e-4 against -1.7e-4


def _recheck(mats, functions, claim):
    """The dwell proof from its own Lyapunov functions by another route: decrease and positivity by Cholesky
    factorisations (not eigenvalues), mu by the eigenvalues of P_i^-1 P_j (not a symmetric pencil)."""
    rho = claim["mode_rate"]
    for a, p in zip(mats, functions):
        d = 1 / np.sqrt(np.diag(p))
        np.linalg.cholesky(p * np.outer(d, d))
        np.linalg.cholesky((rho**2 * p - a.T @ p @ a) * np.outer(d, d))
    mu = max(float(np.max(np.linalg.eigvals(np.linalg.solve(pi, pj)).real))
             for i, pi in enumerate(functions) for j, pj in enumerate(functions) if i != j)
    assert mu <= claim["mu"] * (1 + 1e-6)
    assert np.log(mu) / (-2 * np.log(rho)) <= claim["required_dwell_samples"] * (1 + 1e-6)


@pytest.fixture(scope="module")
def home_loop(design, controller):
    mb = MultibodyCell(design, controller, None)
    parts, _ = mb.parts("heavy", mb.cell.workpiece.home_pose, "home")
    return parts


def test_the_multibody_switching_certificate_covers_the_box_and_holds_in_the_time_domain(design, home_loop):
    """The paper's design, heavy load, at home under its drift schedule: switching certified on every vertex
    and the grid inside the box (enumerated here); its Lyapunov functions re-checked by another route; and
    the 120-state switched loop under the greedy worst switching at the schedule's dwell decays at least
    as fast as stated."""
    rate = switching_rate(design, 0.05)
    assert rate.dwell == 400 and rate.largest_step == pytest.approx(0.1)
    cert = certify_multibody(home_loop, 0.05, steps=0, switching=rate, require_switching=True)
    sw = cert.extra["switching"]
    assert cert.certified and sw["certified"] and sw["kind"] in ("common quadratic", "average dwell time")
    covered = {tuple(np.round(f, 12)) for f in sw["gain_sets"]}
    assert {tuple(np.round(f, 12)) for f in _box(0.05)} <= covered
    mats = [home_loop.matrix(home_loop.gains.scaled(*f)) for f in _box(0.05)]
    # the proof again, by the certificate's own function, in its coordinates: then re-checked here
    radius = max(float(np.max(np.abs(np.linalg.eigvals(a)))) for a in mats)
    scale = _coordinates(mats[13], radius, 3)
    in_t = [a * scale[None, :] / scale[:, None] for a in mats]
    claim, functions = certify_switching(in_t, _box(0.05), 13, radius, rate, _lyapunov, _passes)
    assert claim["certified"] and len(functions) == (1 if claim["kind"] == "common quadratic" else 27)
    if claim["kind"] == "average dwell time":
        _recheck(in_t, functions, claim)
    rng = np.random.default_rng(3)
    eig, vec = np.linalg.eig(mats[13])
    slow = np.real(vec[:, np.argmax(np.abs(eig))])                       # the slowest mode's direction
    for x0 in (slow, rng.normal(size=mats[0].shape[0])):
        growth = _worst_switching(mats, 400, 6, x0)
        assert np.log(growth[-1]) / 2400 <= np.log(sw["decay_rate"])


def test_the_report_states_the_switching_proof_per_load_or_why_not():
    """The report's sentence on switching: each load's kind and rate, or the refusal with its numbers."""
    from hexalign.certification import CertificationResult, LoadVerdict
    from hexalign.report.markdown import _certificate_table
    from hexalign.synthesis.certificate import Certificate

    def robust(switching):
        return Certificate("robust", True, "claim", "", 0.05, 0.986, [0.98], [], None, 27, None, "lyapunov", 0.0,
                           {"switching": switching})

    proven = {"certified": True, "kind": "average dwell time", "decay_rate": 0.994333, "dwell_samples": 400.0,
              "chatter": 2, "largest_step": 0.1, "gain_sets": [[1.0, 1.0, 1.0]] * 27,
              "text": "switching: stable under ..."}
    refused = dict(proven, certified=False, kind="none", decay_rate=None,
                   text="switching: not proven at the schedule's rate (...): an average dwell of 969.7 samples suffices")
    nominal = dataclasses.replace(robust(None), kind="nominal")
    result = CertificationResult(True, 0.986, "", 0.05, 0.7, None, nominal, robust(proven), nominal, (), "multibody",
                                 "multibody", (LoadVerdict("light", 346.8, nominal, robust(proven)),
                                               LoadVerdict("heavy", 1387.1, nominal, robust(refused))))
    text = "\n".join(_certificate_table(result))
    assert "at most 2 + k/400 jumps in any k samples" in text and "each jump up to 0.1" in text
    assert "load light: average dwell time, decay rate 0.994333 per sample" in text
    assert "load heavy: NOT proven (at the schedule's rate" in text and "969.7 samples" in text
