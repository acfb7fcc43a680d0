"""The multibody plant's step against the continuous equations it integrates (docs/readings.md §35).

Two independent references: the assembly's exact continuous linearisation
(:func:`models.linear_assembly.linearise_assembly`, Pinocchio's constraint-dynamics derivatives,
the one the certificates use) for the modes of the one-period map, and scipy's Radau on the
stepper's own right-hand side (``AssemblyStepper.rate``, the motor sides by G(s) in continuous
time) for the free response.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import linear_sum_assignment

from hexalign.models.dynamics import DualAssembly, StewartDynamics, static_actuator_forces
from hexalign.models.linear_assembly import linearise_assembly
from hexalign.models.pose_dynamics import REFRESH_TOLERANCE, AssemblyStepper

NYQUIST = 500.0  # Hz: the control period's (1 ms)


@pytest.fixture(scope="module")
def stepper(cell):
    return AssemblyStepper(cell.geometry, cell.workpiece, cell.masses, cell.actuator, cell.bushing_stiffness,
                           cell.bushing_damping, cell.period, cell.multibody_substeps)


def _period_jacobian(stepper, load, ff, x0, operator_at=None):
    """d(x, motor)+ / d(x, motor) (48, 48) of one period at rest at x0 (24,): the motor sides on the legs'
    extensions there and the commands holding them; the operator computed at ``operator_at`` (24,;
    default x0)."""
    inf = np.full((1, 1), np.inf)
    ext = np.asarray(stepper.outputs(x0[None], np.zeros((1, 24)), ff[None], np.array([[load]]))[0])[0]
    motor = np.zeros(24)
    motor[0::2] = ext                                   # G(0) = 1: the command a motor side rests at
    at = x0 if operator_at is None else operator_at
    *_, operator = stepper.advance(at[None], np.zeros((1, 24)), np.zeros((1, 12)), np.ones((1, 12)), -inf, inf,
                                   ff[None], np.array([[load]]))
    z = ca.MX.sym("z", 48)
    out = stepper.functions[0](z[:24], z[24:], ca.DM(ext), ca.DM.ones(12), -ca.inf, ca.inf, ff, load, operator[0])
    jac = ca.Function("period_jacobian", [z], [ca.jacobian(ca.vertcat(out[0], out[1]), z)])
    return np.array(jac(np.concatenate([x0, motor])))


def _modes_are_kept(design, cell, stepper, load_name, p1, p2, operator_at=None):
    """The one-period map's equivalent continuous poles (log(lambda) / T, on the branch nearest the
    true pole) at rest at the poses p1, p2 against the continuous linearisation there: every mode below
    the control Nyquist within 0.5 % in frequency and 5 % in damping ratio, none above it less damped
    than 0.8x its true damping ratio (no artificial ringing)."""
    load = design.loads[load_name]
    single = StewartDynamics(cell.geometry, cell.masses)
    asm = DualAssembly(cell.geometry, cell.workpiece, cell.masses, load, cell.bushing_stiffness,
                       cell.bushing_damping)
    true = np.linalg.eigvals(linearise_assembly(asm, single, cell.actuator, p1, p2, load).a)
    ff = static_actuator_forces(single, cell.workpiece, p1, p2, load)
    lam = np.linalg.eigvals(_period_jacobian(stepper, load, ff, np.concatenate([p1, p2, np.zeros(12)]), operator_at))
    period = cell.period
    rows, cols = linear_sum_assignment(np.abs(np.exp(true * period)[:, None] - lam[None, :]))
    s, lam = true[rows], lam[cols]
    base = np.log(lam.astype(complex)) / period
    equivalent = base + 2j * np.pi * np.round((s.imag - base.imag) * period / (2 * np.pi)) / period
    oscillating = s.imag > 1.0
    s, equivalent, lam = s[oscillating], equivalent[oscillating], lam[oscillating]
    frequency, damping = np.abs(s) / (2 * np.pi), -s.real / np.abs(s)
    assert (frequency < NYQUIST).sum() >= 4 and (frequency > NYQUIST).sum() >= 4     # both sides tested
    measurable = np.abs(np.exp(s * period)) > 1e-6     # below that |lambda| is round-off of the map's entries
    got_frequency, got_damping = np.abs(equivalent) / (2 * np.pi), -equivalent.real / np.abs(equivalent)
    below = frequency < NYQUIST
    np.testing.assert_array_less(np.abs(got_frequency[below] / frequency[below] - 1), 0.005)
    np.testing.assert_array_less(np.abs(got_damping[below] / damping[below] - 1), 0.05)
    above = ~below & measurable
    assert np.all(got_damping[above] >= 0.8 * damping[above])
    # the modes too fast to measure decay within the period at least as fast as 0.8x the true rate
    assert np.all(np.abs(lam[~measurable]) <= np.maximum(np.abs(np.exp(0.8 * s[~measurable] * period)), 1e-6))


@pytest.mark.parametrize("load_name", ["light", "medium", "heavy"])
def test_period_map_keeps_every_mode(design, cell, stepper, load_name):
    """At home, every load (:func:`_modes_are_kept`). The trapezoidal substeps this replaced (4 a
    period) fail it: 376 Hz 2.8 % low, the kHz modes' damping ratio down to 0.1x."""
    _modes_are_kept(design, cell, stepper, load_name, *cell.home_poses)


# a pose of the part away from home: 20 mm, -15 mm, 10 mm and 2, -1.5, 3 degrees
_AWAY = np.array([0.02, -0.015, 0.01, np.radians(2.0), np.radians(-1.5), np.radians(3.0)])


def test_period_map_keeps_every_mode_away_from_home(design, cell, stepper):
    """The same bar with the part moved away from home (both platforms tilted and shifted, the legs
    extended, the motor sides resting on them): the step is exact for the linearisation wherever its
    operator was taken, not only at home."""
    p1, p2 = cell.workpiece.platform_poses(cell.workpiece.home_pose + _AWAY)
    _modes_are_kept(design, cell, stepper, "heavy", p1, p2)


def test_an_operator_stale_by_the_refresh_tolerance_keeps_the_bar(design, cell, stepper):
    """The operator is taken again only when a pose coordinate has moved more than
    ``REFRESH_TOLERANCE``: taken that far away (every one of the 12 coordinates off by it, along a
    random sign pattern), the modes at the pose still meet the bar."""
    p1, p2 = cell.workpiece.platform_poses(cell.workpiece.home_pose + _AWAY)
    x0 = np.concatenate([p1, p2, np.zeros(12)])
    signs = np.random.default_rng(7).choice([-1.0, 1.0], 12)
    stale = x0.copy()
    stale[:12] += 0.999 * REFRESH_TOLERANCE * signs
    _modes_are_kept(design, cell, stepper, "heavy", p1, p2, operator_at=stale)


def test_free_response_matches_a_fine_integration(design, cell, stepper):
    """20 ms of free response (heavy load, a 2 mm offset of one motor side and a pose-rate kick,
    commands zero): the plant as run, period by period, against Radau (rtol 1e-7) on the same
    equations, the motor sides by G(s) in continuous time: within 1 % of the response's peak in
    every leg extension at every period."""
    load = design.loads["heavy"]
    p1, p2 = cell.home_poses
    single = StewartDynamics(cell.geometry, cell.masses)
    ff = static_actuator_forces(single, cell.workpiece, p1, p2, load)
    act = cell.actuator
    a_m = np.kron(np.eye(12), np.array([[0.0, 1.0], [-act.a2 / act.a0, -act.a1 / act.a0]]))
    x0 = np.concatenate([p1, p2, np.zeros(12)])
    x0[12:18] = [0.01, -0.005, 0.008, 0.02, -0.01, 0.015]        # m/s, rad/s
    motor0 = np.zeros(24)
    motor0[0] = 2e-3
    periods = 20
    # the plant as the engines run it
    inf = np.full((1, 1), np.inf)
    x, motor, operator, ext = x0[None], motor0[None], None, []
    for _ in range(periods):
        x, motor, _, _, e, *_, operator = stepper.advance(x, motor, np.zeros((1, 12)), np.ones((1, 12)), -inf, inf,
                                                           ff[None], np.array([[load]]), operator)
        ext.append(e[0])
    # the reference: the same right-hand side, finely
    z = ca.SX.sym("z", 48)
    rhs = ca.vertcat(stepper.rate(z[:24], z[24:], ff, load), ca.mtimes(ca.DM(a_m), z[24:]))
    fun, jac = ca.Function("fun", [z], [rhs]), ca.Function("fun_jacobian", [z], [ca.jacobian(rhs, z)])
    outputs = stepper.functions[1]
    sol = solve_ivp(lambda t, y: np.array(fun(y)).ravel(), (0.0, periods * cell.period),
                    np.concatenate([x0, motor0]), method="Radau", rtol=1e-7, atol=1e-11,
                    jac=lambda t, y: np.array(jac(y)), t_eval=cell.period * np.arange(1, periods + 1))
    assert sol.success, sol.message
    reference = np.array([np.array(outputs(y[:24], y[24:], ff, load)[0]).ravel() for y in sol.y.T])
    peak = np.abs(reference).max()
    assert peak > 1e-4                                              # it did move (m)
    assert np.abs(np.array(ext) - reference).max() <= 0.01 * peak
