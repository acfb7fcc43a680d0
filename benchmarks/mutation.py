"""Mutation check: plant known bugs one at a time in the key modules and run the tests that must catch each.

Run on demand: ``.venv/bin/python benchmarks/mutation.py [--only NAME[,NAME...]]``. Each mutant
replaces one exact piece of source text (the run refuses to start when a target file has uncommitted
changes, and puts every file back, byte for byte, whatever happens), runs its tests with pytest under
the suite's own options (those of ``make test`` in the Makefile, with ``-x``), and counts as killed
when pytest reports a failure: exit code 1, or 2 (interrupted, as ``-x`` and pytest-xdist may end a
run) with a failed test in its report; a collection or usage error alone is not a kill. The kill rate
of the whole list goes to BENCHMARKS.md.
"""

from __future__ import annotations

import argparse
import re
import shlex
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from record import machine, record

ROOT = Path(__file__).resolve().parent.parent


@dataclass(frozen=True)
class Mutant:
    name: str
    path: str
    old: str
    new: str
    tests: tuple[str, ...]
    why: str


MUTANTS = (
    Mutant("resume-recomputes", "verify/montecarlo.py",
           "todo = [s for s in range(seeds) if not all((s, c) in done for c in conditions)]",
           "todo = list(range(seeds))",
           ("tests/verify/test_montecarlo.py", "-k", "resume_skips"),
           "Monte-Carlo resume recomputes (and rewrites) every finished seed"),
    Mutant("worst-is-best", "verify/campaign.py",
           "sup_worst = None if sup is None else np.min(sup, axis=0)",
           "sup_worst = None if sup is None else np.max(sup, axis=0)",
           ("tests/app/test_result_schemas.py", "-k", "mean_and_worst"),
           "the campaign's worst seed is the best one"),
    Mutant("drift-ignored", "verify/loop.py", "        _follow_drift(model, runs, k, admittance, factors_now, primary)\n", "",
           ("tests/verify/test_loop.py", "tests/verify/test_compiled_loop.py", "-k",
            "drift_schedule_switches or condition_1"),
           "the drift schedule never reaches the numpy loop's admittance"),
    Mutant("observer-no-inertia", "models/observer.py",
           "pose_acc = np.zeros((2, 6)) if self._last_rate is None else (pose_rate - self._last_rate) / self.period",
           "pose_acc = np.zeros((2, 6))",
           ("tests/models/test_observer.py",),
           "the observer drops the platforms' inertial term"),
    Mutant("bushing-damping-sign", "synthesis/compensation.py",
           "f_vel = -t.T @ np.diag(self.damping)", "f_vel = t.T @ np.diag(self.damping)",
           ("tests/synthesis/test_compensation.py", "tests/synthesis/test_admittance_certificate.py", "-k",
            "python_control or feedback or interconnection"),
           "the certificate's loop has the bushing damping with the wrong sign"),
    Mutant("acceptance-inverted", "verify/metrics.py",
           "np.asarray(suppression_rate) >= spec.suppression", "np.asarray(suppression_rate) <= spec.suppression",
           ("tests/app/test_result_schemas.py", "-k", "mean_and_worst"),
           "a suppression cell is judged within spec when it is below it"),
    Mutant("partial-file-left", "verify/files.py", "        Path(tmp).unlink(missing_ok=True)\n", "",
           ("tests/verify/test_montecarlo.py", "-k", "failed_write"),
           "a failed atomic write leaves its temporary file behind"),
    Mutant("rotation-sign", "models/geometry.py",
           "out[..., 0, 1] = -cf * sp + sf * st * cp", "out[..., 0, 1] = cf * sp + sf * st * cp",
           ("tests/models/test_geometry.py",),
           "one entry of the ZYX rotation of eq. (1) has the wrong sign"),
    Mutant("linearisation-half-bushing", "models/linear_assembly.py",
           "dtau_dq = -jrel.T @ np.diag(asm.k_b) @ jrel", "dtau_dq = -0.5 * jrel.T @ np.diag(asm.k_b) @ jrel",
           ("tests/models/test_linear_assembly.py", "-k", "predicts"),
           "the linearised assembly carries half the bushing's stiffness"),
    Mutant("multibody-skips-eigenvalues", "synthesis/multibody_certificate.py",
           "    if radii[worst] >= 1:\n        z, vec = slowest_mode(mats[worst])",
           "    if radii[worst] >= 9:\n        z, vec = slowest_mode(mats[worst])",
           ("tests/synthesis/test_multibody_certificate.py", "-k", "no_certified_point or soft_screws"),
           "the multibody certificate skips its eigenvalue check (the Lyapunov route alone must still refuse)"),
    Mutant("multibody-recheck-blind", "synthesis/multibody_certificate.py",
           "return (rho, p, [worst], pmin) if pmin > 0 and worst < 0 else None",
           "return (rho, p, [worst], pmin)",
           ("tests/synthesis/test_multibody_certificate.py", "-k",
            "no_certified_point or tightest or delay_margin or rate_search"),
           "the multibody certificate accepts a Lyapunov function without re-checking it"),
    Mutant("recheck-ignores-rounding", "synthesis/certificate.py",
           "worst = max(worst, float(eig.max() + err))", "worst = max(worst, float(eig.max()))",
           ("tests/synthesis/test_multibody_certificate.py", "-k", "scaled_recheck or rate_search"),
           "the scale-aware re-check forgets the rounding of the matrix it judges"),
    Mutant("sensor-delay-ignored", "models/sensors.py",
           "deque([rest.copy() for _ in range(spec.delay_samples)])", "deque()",
           ("tests/verify/test_loop.py", "-k", "delay_is_in_the_loop"),
           "the simulation reads a delayed sensor channel without its delay"),
    Mutant("certificate-without-filter", "synthesis/multibody_certificate.py",
           "a[:n, :n], a[n:, :n], a[n:, n:] = plant.a, bf @ source, af",
           "a[:n, :n], a[n:, :n], a[n:, n:] = plant.a, 0.0 * bf @ source, af",
           ("tests/synthesis/test_multibody_certificate.py", "-k", "observer_loop"),
           "the multibody certificate's sensor filter is not fed by the plant"),
    Mutant("observer-forgets-previous-rate", "synthesis/multibody_certificate.py",
           "        wrench[:, ipr] += obs.previous_rate\n", "",
           ("tests/synthesis/test_multibody_certificate.py", "-k", "observer_loop"),
           "the linearised observer loses its backward-difference acceleration"),
    Mutant("linear-observer-blind-to-legs", "models/observer.py",
           "        out.append(np.array(cols).T)", "        out.append(np.array(cols).T * (which != 0))",
           ("tests/models/test_linear_assembly.py", "-k", "observer"),
           "the linearised observer ignores the measured leg extensions"),
    Mutant("fault-monitor-blind", "verify/faults.py",
           "invalid = ~finite | (moving & (self._repeats >= FROZEN_SAMPLES - 1))",
           "invalid = np.zeros_like(finite)",
           ("tests/verify/test_faults.py",),
           "the loop uses a dropped-out or frozen bushing reading as if it were live"),
    Mutant("leg-length-monitor-blind", "verify/leg_faults.py",
           "invalid = judged & (~finite | frozen | departed | self._suspect)",
           "invalid = np.zeros_like(judged)",
           ("tests/verify/test_leg_faults.py",),
           "the legs' controllers read a dropped-out, stuck or drifting length reading as if it were live"),
    Mutant("leg-force-monitor-blind", "verify/leg_faults.py",
           "invalid = ~np.isfinite(reading) | self._frozen.update(reading, moving)",
           "invalid = np.zeros(reading.shape, dtype=bool)",
           ("tests/verify/test_leg_faults.py",),
           "the observer-driven admittance reads a dropped-out or frozen leg force as if it were live"),
    Mutant("threshold-ignores-noise", "verify/leg_faults.py",
           "return RESIDUAL_FLOOR[fidelity] + NOISE_SIGMAS * np.sqrt(2.0) * noise",
           "return RESIDUAL_FLOOR[fidelity]",
           ("tests/verify/test_leg_faults.py",),
           "the length monitor's threshold ignores the readings' noise (false alarms from noise alone)"),
    Mutant("blind-run-goes-on", "verify/loop.py",
           "        blind = np.where(seen, 0, blind + 1)\n", "        blind = np.where(seen, 0, 0 * blind)\n",
           ("tests/verify/test_leg_faults.py", "-k", "blind"),
           "a run whose force reading stays refused holds its compensation for ever, the stop blind to the force"),
    Mutant("noise-not-drawn", "verify/leg_faults.py",
           "        return reading + draws * self.stds", "        return reading + 0.0 * draws * self.stds",
           ("tests/verify/test_leg_faults.py",),
           "the design's sensor noise never reaches the readings"),
    Mutant("trapezoid-is-euler", "models/dynamics.py",
           "motor_next: np.ndarray | None = None,\n                  theta: float = 0.5):",
           "motor_next: np.ndarray | None = None,\n                  theta: float = 1.0):",
           ("tests/models/test_pose_dynamics.py",),
           "the Pinocchio assembly (multibody-pinocchio) steps by implicit Euler again"),
    Mutant("controller-cache-skips-norm-check", "hexalign/controller_cache.py",
           "    if not (np.isfinite(norm) and np.isfinite(stored) and abs(norm - stored) <= NORM_RTOL * abs(stored)):",
           "    if not (np.isfinite(norm) and np.isfinite(stored)):",
           ("tests/app/test_controller_cache.py",),
           "a controller changed on disk is served (the re-check of its norm left out)"),
    Mutant("controller-cache-key-without-weights", "hexalign/controller_cache.py",
           "[_coefficients(x) for x in (G, W1, W2, W3)]", "[_coefficients(x) for x in (G,)]",
           ("tests/app/test_controller_cache.py",),
           "the stored controller is served for a design with other weights"),
    Mutant("numpy-recheck-another-loop", "synthesis/sampled_problem.py",
           "    error = w - yg", "    error = w + yg",
           ("tests/app/test_cached_path.py",),
           "the cached controller's numpy re-check closes another loop than python-control's"),
    Mutant("cached-path-imports-scipy-signal", "models/sensors.py",
           "from .errors import HexalignError\n", "import scipy.signal  # noqa: F401\nfrom .errors import HexalignError\n",
           ("tests/app/test_cached_path.py",),
           "a cached simulate imports scipy.signal again (1.4 s of its start)"),
    Mutant("pose-dynamics-operator-at-home", "models/pose_dynamics.py",
           "        op = ca.if_else(stale, refresh(state, mass), op, True)",
           "        op = ca.if_else(stale, refresh(ca.DM(home), mass), op, True)",
           ("tests/models/test_exponential_plant.py",),
           "the multibody step's operator is always the one of home (right there, wrong away from it)"),
    Mutant("refresh-tolerance-tenfold", "models/pose_dynamics.py",
           "REFRESH_TOLERANCE = 5e-4", "REFRESH_TOLERANCE = 5e-3",
           ("tests/models/test_exponential_plant.py",),
           "the multibody step's operator is taken again only after 5 mm (modes off by several %)"),
    Mutant("filter-skips-substeps", "verify/blocks/plants.py",
           'out["filter"] = self.filter.advance(x["filter"], u["first"], y["_sensed"], inner)',
           'out["filter"] = self.filter.advance(x["filter"], u["first"], y["_sensed"], inner[:1])',
           ("tests/verify/test_filtered_channel.py",),
           "the compiled multibody plant feeds its sensor filter only the period's first inner substep"),
    Mutant("record-ignores-extensions", "verify/compiled_loop.py",
           "    count = int(outside[0].sum() + outside[1].sum())", "    count = int(outside[0].sum())",
           ("tests/verify/test_stroke_policies.py",),
           "the compiled engine counts a recorded overrun of the commands only, not of the measured extensions"),
    Mutant("record-keeps-hard-stops", "verify/blocks/plants.py",
           "    if model.stroke_overrun == END_STOP:\n        return model.geometry.stroke_min, model.geometry.stroke_max\n    return -np.inf, np.inf",
           "    return model.geometry.stroke_min, model.geometry.stroke_max",
           ("tests/verify/test_stroke_policies.py",),
           "the compiled plants hold the stroke window under the record and stop policies too"),
    Mutant("trip-rechecks-every-run", "verify/loop.py",
           'model.stroke_overrun, events, tripped)', 'model.stroke_overrun, events)',
           ("tests/verify/test_stroke_policies.py",),
           "a protective stop's trip counts the other runs' overruns of that sample twice"),
    Mutant("pose-dynamics-short-exponential", "models/pose_dynamics.py",
           "l_b, c_b = h * lin[:, :24] * ca.DM(yy), h * coupling * ca.DM(ym)",
           "l_b, c_b = 0.99 * h * lin[:, :24] * ca.DM(yy), h * coupling * ca.DM(ym)",
           ("tests/models/test_exponential_plant.py",),
           "the multibody plant's exponential step is taken over 0.99 of its substep (every mode shifted)"),
    Mutant("no-hard-stop", "verify/plants.py",
           "            self.xg, self._held = hold_at_stops(self.xg, g.stroke_min, g.stroke_max)",
           "            self._held = hold_at_stops(self.xg, g.stroke_min, g.stroke_max)[1]",
           ("tests/verify/test_endstops.py", "-k", "numpy"),
           "a rigid-drive cylinder passes through its end stop (numpy loop)"),
    Mutant("protective-stop-keeps-adapting", "verify/loop.py",
           "        adapting = valid & ~clock.stopping", "        adapting = valid",
           ("tests/verify/test_protective.py",),
           "after a protective stop the admittance keeps pushing the free legs against the jammed one"),
    Mutant("stop-reaction-off", "verify/loop.py",
           "    if runs.size == 0:\n        return cmd\n", "    return cmd\n",
           ("tests/verify/test_stop_reaction.py", "-k", "relieved or healthy_loop_is_safe"),
           "after a protective stop's trip the secondary keeps its planned path instead of following the primary"),
    Mutant("stop-judges-stale-reading", "verify/loop.py",
           "drive if stop_prediction is None else stop_prediction.correct(k, drive, z_now)", "drive",
           ("tests/verify/test_stop_reaction.py", "-k", "unstable_by_itself"),
           "the protective stop judges the delayed reading, not the one predicted over the channel's delay"),
    Mutant("check-skips-validation", "hexalign/cli.py",
           "    found = validate_design(design)", "    found = {\"gamma\": 0.0, \"cross_check_gamma\": None}",
           ("tests/design/test_check_refuses.py",),
           "hexalign check accepts a design whose controller cannot be designed"),
    Mutant("bilinear-forgets-feedthrough", "synthesis/bilinear.py",
           "root * c @ m, d + c @ m @ b", "root * c @ m, d",
           ("tests/synthesis/test_hinf_discrete.py",),
           "the discrete synthesis maps its controller back without the bilinear feedthrough term"),
    Mutant("chain-ignores-drift", "verify/compiled_loop.py",
           "steps, factors = np.concatenate([[-1], run.drift.steps]), np.vstack([np.ones(3), run.drift.factors])",
           "steps, factors = np.zeros(1, dtype=int), np.ones((1, 3))",
           ("tests/verify/test_compiled_loop.py", "-k", "condition_1"),
           "the compiled loop runs every admittance at its nominal gains, whatever the drift"),
    Mutant("chain-no-hard-stop", "verify/blocks/plants.py",
           "xg_next = ca.vertcat(ca.fmin(ca.fmax(position, low), high), speed)",
           "xg_next = ca.vertcat(position, speed)",
           ("tests/verify/test_endstops.py", "-k", "compiled"),
           "a cylinder of the compiled loop passes through its end stop"),
    Mutant("rigid-observation-twist", "verify/rigid_observation.py",
           "dv = tw2[:3] - v_att - ca.cross(tw1[3:], p2[:3] - attachment)",
           "dv = tw2[:3] - v_att + ca.cross(tw1[3:], p2[:3] - attachment)",
           ("tests/verify/test_rigid_observation.py",),
           "the compiled bushing twist carries the primary's rotation with the wrong sign"),
    Mutant("pose-dynamics-rod-centre", "models/pose_dynamics.py",
           "(masses.rod, b + (length - 0.5 * half) * n)", "(masses.rod, b + (length - 0.4 * half) * n)",
           ("tests/models/test_pose_dynamics.py",),
           "the pose-coordinate multibody plant puts the rod's centre of mass in the wrong place"),
    Mutant("pose-dynamics-no-spin", "models/pose_dynamics.py",
           "omega = ca.cross(n, n_rate) + alpha_rate", "omega = ca.cross(n, n_rate) + 0 * alpha_rate",
           ("tests/models/test_pose_dynamics.py",),
           "the legs' bodies do not spin with their U-joints"),
    Mutant("observer-compiled-no-inertia", "models/observer.py",
           "        acc = has_last * (rate - last[part]) / period", "        acc = 0 * has_last * (rate - last[part]) / period",
           ("tests/models/test_observer.py",),
           "the compiled observer drops the platforms' inertial term"),
    Mutant("calibration-no-offset", "models/calibration.py",
           "- theta[:3]) + theta[6] - reading", "- theta[:3]) + 0 * theta[6] - reading",
           ("tests/app/test_calibrate.py", "-k", "recovers"),
           "the calibration cannot fit the legs' reading offsets"),
    Mutant("norm-trusts-ab13dd", "synthesis/norms.py",
           "        crossings = _crossings(a, b, c, d, gamma)\n",
           "        crossings = np.array([])\n",
           ("tests/synthesis/test_norms.py",),
           "the H-infinity norm takes SLICOT's level without the Hamiltonian test"),
    Mutant("lmi-no-descent", "synthesis/hinf.py",
           "            lo, gamma, name = _descend(fixed, estimate, gamma, name)",
           "            lo = None",
           ("tests/synthesis/test_hinf.py", "tests/synthesis/test_hinf_external.py", "-k",
            "gamma_agrees or singular or descended"),
           "the LMI route stops at the estimate when it lies above the optimum"),
    Mutant("route-ignored", "hexalign/position.py",
           'at_rate = design.position_route == "at-control-rate"', "at_rate = False",
           ("tests/synthesis/test_position_route.py",),
           "the design's synthesis route is ignored (always the continuous one)"),
    Mutant("shared-reaction-sign", "verify/loop.py",
           "primary.step(xa1, -drive)", "primary.step(xa1, drive)",
           ("tests/verify/test_shared_impedance.py", "-k", "stiffness_share"),
           "in shared impedance the primary's admittance is driven by the bushing wrench, not its reaction"),
    Mutant("prediction-ignored", "verify/loop.py",
           "            drive = prediction.correct(k, drive, z_now)\n", "",
           ("tests/verify/test_shared_impedance.py", "-k", "bare_loop_cannot"),
           "the time-domain loop leaves the wrench prediction out"),
    Mutant("prediction-primary-sign", "verify/loop.py",
           'z_now = np.einsum("rij,rj->ri", t2, q_c) - (yield_w',
           'z_now = np.einsum("rij,rj->ri", t2, q_c) + (yield_w',
           ("tests/verify/test_shared_impedance.py", "-k", "linearised"),
           "the time-domain prediction adds the primary's yield to the commanded bushing deviation"),
    Mutant("primary-drift-ignored", "verify/loop.py",
           "                if primary is not None:\n"
           "                    primary.set(r, AdmittanceBlock.from_gains(model.primary_gains.scaled(*f), model.period))\n",
           "",
           ("tests/verify/test_shared_impedance.py", "-k", "drift_schedule"),
           "in shared impedance the primary's admittance ignores the drift schedule"),
    Mutant("certificate-prediction-sign", "synthesis/multibody_certificate.py",
           "wrench = wrench - parts.prediction[:, None] * (z - oldest)",
           "wrench = wrench + parts.prediction[:, None] * (z - oldest)",
           ("tests/verify/test_shared_impedance.py", "-k", "bare_loop_cannot"),
           "the multibody certificate's wrench prediction has the wrong sign"),
    Mutant("secondary-ik-symmetric", "verify/loop.py",
           "l2_cmd = inverse_kinematics(g2, p2_now + q_c) - g2.home_lengths",
           "l2_cmd = inverse_kinematics(g, p2_now + q_c) - g.home_lengths",
           ("tests/verify/test_per_platform_geometry.py", "-k", "bushing_relaxed"),
           "the numpy loop commands a calibrated secondary by the primary's (symmetric) legs"),
    Mutant("chain-secondary-ik-symmetric", "verify/compiled_loop.py",
           "return LoopDefinition(model.geometry, model.secondary_geometry, tuple(model.controller),",
           "return LoopDefinition(model.geometry, model.geometry, tuple(model.controller),",
           ("tests/verify/test_per_platform_geometry.py", "-k", "bushing_relaxed"),
           "the compiled chain commands a calibrated secondary by the primary's legs"),
    Mutant("map-primary-pushed-by-the-wrench", "verify/period.py",
           'lambda: Admittance("primary", -1.0)', 'lambda: Admittance("primary", 1.0)',
           ("tests/verify/test_period_map.py", "-k", "hand_written"),
           "the period map drives the primary's admittance by the wrench instead of its reaction"),
    Mutant("map-prediction-newest-for-oldest", "verify/blocks/channel.py",
           'oldest = x["line"][6 * (self.horizon - 1):]', 'oldest = x["line"][:6]',
           ("tests/verify/test_period_map.py", "-k", "hand_written"),
           "the wrench prediction subtracts the newest commanded deviation instead of the one a horizon ago"),
    Mutant("map-monitor-blind-to-dropout", "verify/blocks/channel.py",
           "finite = ca.mmin(ca.fabs(reading) < np.inf)", "finite = ca.DM.ones(1)",
           ("tests/verify/test_compiled_loop.py", "-k", "faults_the_monitor"),
           "the compiled map's fault monitor takes a NaN reading for a valid one"),
    Mutant("certificate-primary-legs", "synthesis/certificate.py",
           "return loop_parts(cell.secondary_geometry,", "return loop_parts(cell.geometry,",
           ("tests/verify/test_per_platform_geometry.py", "-k", "rigid_drive_certificate"),
           "the rigid-drive certificate takes the primary's leg Jacobian for the secondary"),
    Mutant("certificate-in-given-coordinates", "synthesis/certificate.py",
           "controller=canonical_controller(controller),", "controller=ct.ss(controller),",
           ("tests/synthesis/test_realisation.py", "-k", "another_valid"),
           "the rigid-drive certificate takes the controller in the coordinates it came in"),
    Mutant("delay-line-reversed", "synthesis/compensation.py",
           "return np.kron(np.eye(self.samples, k=-1), np.eye(self.axes))",
           "return np.kron(np.eye(self.samples, k=1), np.eye(self.axes))",
           ("tests/synthesis/test_delay_boundary.py",),
           "the certificate's wrench delay line runs backwards (not the z^-d python-control closes)"),
    Mutant("multibody-secondary-assembly", "models/dynamics.py",
           "_platform_configuration(self.model, ids, platform, np.asarray(pose, dtype=float), q)",
           "_platform_configuration(self.model, ids, self.geometry, np.asarray(pose, dtype=float), q)",
           ("tests/verify/test_per_platform_geometry.py", "-k", "multibody_certificate_uses"),
           "the Pinocchio assembly places the secondary's legs by the primary's geometry"),
    # issue 29: bugs of the newest code that passed the whole suite, and the general defences' own
    Mutant("regress-unsigned", "hexalign/regress.py",
           "or abs(f - b) > tol:", "or abs(abs(f) - abs(b)) > tol:",
           ("tests/design/test_regress.py", "-k", "sign_flip"),
           "regress compares magnitudes: a final error whose sign flips has not moved"),
    Mutant("pid-parameters-unscaled", "synthesis/structured.py",
           'params = {"kp": float(kp), "ki": float(ki * w0), "kd": float(kd / w0), "tau": float(tau / w0)}',
           'params = {"kp": float(kp), "ki": float(ki), "kd": float(kd), "tau": float(tau)}',
           ("tests/synthesis/test_structured.py", "-k", "rebuild or discrete_pid"),
           "hinfstruct reports the PID's parameters without the scaling the delivered controller has"),
    Mutant("order-parameters-unscaled", "synthesis/structured.py",
           'params = {f"theta_{i}": float(v) for i, v in enumerate(realization(best_theta))}',
           'params = {f"theta_{i}": float(v) for i, v in enumerate(best_theta)}',
           ("tests/synthesis/test_structured.py", "-k", "free_second_order"),
           "hinfstruct reports an order-k controller's search coordinates, not its realization"),
    Mutant("suggest-margin-sign", "models/calibration.py",
           "(ext > geometry.stroke_min + margin) & (ext < geometry.stroke_max - margin)",
           "(ext > geometry.stroke_min - margin) & (ext < geometry.stroke_max + margin)",
           ("tests/app/test_calibrate.py", "-k", "suggested_pose"),
           "calibrate --suggest keeps candidate poses up to the margin outside the stroke window"),
    Mutant("stop-time-ignored", "design/cell.py",
           "design.simulation.stop_time, primary_gains(design),", "0.02, primary_gains(design),",
           ("tests/verify/test_protective.py", "tests/design/test_key_liveness.py", "-k", "stop_time or key_is_live"),
           "[simulation] protective_stop_time_s is never read (always 0.02 s)"),
    Mutant("noise-seed-ignored", "hexalign/plan.py",
           "ad.leg_force_noise_fraction, ad.leg_force_noise_seed,", "ad.leg_force_noise_fraction, 29,",
           ("tests/design/test_key_liveness.py", "-k", "key_is_live"),
           "[admittance] leg_force_noise_seed is never read (the shipped value always)"),
    Mutant("certify-best-load", "hexalign/certification.py",
           "worst = refused[0] if refused else max(loads, key=lambda v: v.robust.decay_rate or 0.0)",
           "worst = refused[0] if refused else min(loads, key=lambda v: v.robust.decay_rate or 0.0)",
           ("tests/synthesis/test_multibody_certificate.py", "-k", "cli_certifies"),
           "certify reports the best load's decay rate, not the worst's"),
    Mutant("primary-drift-inverted", "models/gains.py",
           "    return AdmittanceGains(other.mass * ratio(drifted.mass, reference.mass),\n"
           "                           other.damping * ratio(drifted.damping, reference.damping),\n"
           "                           other.stiffness * ratio(drifted.stiffness, reference.stiffness))",
           "    return AdmittanceGains(other.mass * ratio(reference.mass, drifted.mass),\n"
           "                           other.damping * ratio(reference.damping, drifted.damping),\n"
           "                           other.stiffness * ratio(reference.stiffness, drifted.stiffness))",
           ("tests/verify/test_shared_impedance.py", "-k", "drift_vertices"),
           "the multibody certificate drifts the primary's gains the other way at each robust vertex"),
    Mutant("chain-drops-prediction", "verify/compiled_loop.py",
           "np.asarray(model.bushing_stiffness, float) if model.wrench_prediction else None,",
           "None,",
           ("tests/verify/test_engines.py", "-k", "prediction"),
           "the compiled map drops the wrench prediction on a delayed channel"),
    Mutant("chain-drops-faults", "verify/compiled_loop.py",
           "            tabled[faults] = fault_inputs(faults, time)", "            tabled[faults] = fault_inputs((), time)",
           ("tests/verify/test_engines.py", "-k", "dropout or jammed"),
           "the compiled map never injects the channel's faults (the monitor sees a clean reading)"),
    Mutant("suppression-judged-unsigned", "verify/metrics.py",
           "np.asarray(suppression_rate) >= spec.suppression", "np.abs(suppression_rate) >= spec.suppression",
           ("tests/verify/test_acceptance.py",),
           "an admittance that makes the force worse (a negative suppression) passes Table 1"),
    Mutant("sweep-resume-recomputes", "verify/sweep.py",
           "todo = [(vid, v) for vid, v in zip(ids, variants) if vid not in stored]",
           "todo = list(zip(ids, variants))",
           ("tests/app/test_sweep.py", "-k", "sigkill"),
           "a resumed sweep recomputes (and rewrites) every finished variant"),
    Mutant("sweep-vary-unchecked", "design/variants.py",
           "            _read_field(ctx, kp.field, _whole(raw, kp, value))", "            pass",
           ("tests/app/test_sweep.py", "-k", "bad_vary"),
           "a --vary value the schema refuses runs instead of exiting 2 before any work"),
    Mutant("monte-carlo-worst-unsigned", "verify/montecarlo.py",
           "else values[np.argmax(np.abs(values), axis=0), np.arange(values.shape[1])])",
           "else np.abs(values).max(axis=0))",
           ("tests/verify/test_montecarlo.py", "-k", "stored_records"),
           "the Monte-Carlo worst final error loses its sign"),
    Mutant("export-drops-asynchrony", "hexalign/export/csource.py",
           "t->p2_plan[row + i] + t->asynchrony[arow + i]", "t->p2_plan[row + i]",
           ("tests/app/test_export.py", "-k", "connected_fmus or c_library"),
           "the controller FMU leaves the seed's asynchrony out of the secondary's plan"),
    Mutant("export-pose-without-fk", "verify/blocks/measured.py",
           'return {"actual": u["lengths"] - home, "f_mea": u["wrench"], "p2": p2,',
           'return {"actual": u["lengths"] - home, "f_mea": u["wrench"], "p2": x["guess"],',
           ("tests/app/test_export.py", "-k", "connected_fmus"),
           "the exported controller takes the last sample's pose for the secondary's instead of solving its legs"),
    Mutant("export-plant-poses-in-rad", "hexalign/export/csource.py",
           "value[i] = h->shown[18 + j] * ((j % 6) < 3 ? 1e3 : HX_DEG);",
           "value[i] = h->shown[18 + j] * ((j % 6) < 3 ? 1e3 : 1.0);",
           ("tests/app/test_export.py", "-k", "connected_fmus"),
           "the plant FMU shows the platforms' angles in radians under names that say degrees"),
    Mutant("switching-rate-ignored", "synthesis/switching.py",
           "effective = None if rate.dwell is None or rate.dwell <= need else",
           "effective = None if rate.dwell is None else",
           ("tests/synthesis/test_switching.py", "-k", "resonant_switching_is_refused"),
           "the switching certificate claims a dwell-time proof whatever dwell the schedule keeps"),
    Mutant("switching-vertex-dropped", "synthesis/multibody_certificate.py",
           "grid_factors = list(itertools.product(levels, repeat=3))\n",
           "grid_factors = list(itertools.product(levels, repeat=3))[:-1]\n",
           ("tests/synthesis/test_switching.py", "-k", "multibody_switching"),
           "the switching proof leaves the drift box's last vertex out"),
    Mutant("switching-mu-least-eigenvalue", "synthesis/switching.py",
           "(pencil + pencil.transpose(0, 2, 1)) / 2)[:, -1].max()",
           "(pencil + pencil.transpose(0, 2, 1)) / 2)[:, 0].max()",
           ("tests/synthesis/test_switching.py", "-k", "multibody_switching"),
           "mu, the most one gain set's Lyapunov function exceeds another's, is taken from the pencils' "
           "least eigenvalues"),
    Mutant("switching-schedule-no-chatter", "verify/disturbance.py",
           "return SwitchingRate(2 * fraction, float(max(shortest, 1)), 2)",
           "return SwitchingRate(2 * fraction, float(max(shortest, 1)), 1)",
           ("tests/synthesis/test_switching.py", "-k", "average_dwell"),
           "the drift schedule's rate forgets that two jumps can sit one sample apart at a segment edge"),
    Mutant("follower-unsmoothed", "verify/follow.py",
           "small = np.clip(departure, -FAST_DEPARTURE, FAST_DEPARTURE)", "small = 0.0 * departure",
           ("tests/verify/test_stop_reaction.py",),
           "the stop's follower takes every micrometre of the primary's measured legs (rang at 77 Hz on multibody)"),
    Mutant("follower-smooths-a-jam", "verify/follow.py",
           "FAST_DEPARTURE = 2e-5\n", "FAST_DEPARTURE = 1.0\n",
           ("tests/verify/test_stop_reaction.py", "-k", "relieved"),
           "the stop's follower low-passes a jammed leg's departure too (the part's force grows to 2.9x after the trip)"),
    Mutant("observer-block-reads-undelayed-channel", "verify/period.py",
           'c["observer.reading"] = "channel.reading"', 'c["observer.reading"] = "plant.signal"',
           ("tests/verify/test_observer_compiled.py",),
           "the compiled observer reads the legs' signal before the channel's delay"),
    Mutant("observer-block-no-backward-difference", "verify/blocks/observer.py",
           'x["last_rate"], 1 - first)', 'x["last_rate"], 0 * first)',
           ("tests/verify/test_observer_compiled.py",),
           "the compiled observer drops the backward-difference acceleration (the platforms' inertia)"),
    Mutant("observer-block-drops-noise", "verify/blocks/observer.py",
           'reading[:12] * u["noise"] + u["force_noise"]', 'reading[:12] + 0 * u["noise"] + u["force_noise"]',
           ("tests/verify/test_observer_compiled.py",),
           "the compiled observer reads the legs' forces without the run's force noise"),
    Mutant("observer-block-never-refuses", "verify/blocks/observer.py",
           "refused = ca.mmax((1 - finite) + moving * (repeats >= FROZEN_SAMPLES - 1)) > 0",
           "refused = ca.mmax((1 - finite) + 0 * moving * (repeats >= FROZEN_SAMPLES - 1)) > 0",
           ("tests/verify/test_observer_compiled.py", "-k", "refuses"),
           "the compiled observer never flags a frozen force reading (the reference drives from the bushing then)"),
    Mutant("rigid-leg-forces-no-acceleration", "verify/blocks/plants.py",
           'out.update({"before": y["rate"], "load": x["load"]})', 'out.update({"before": x["before"], "load": x["load"]})',
           ("tests/verify/test_observer_compiled.py", "-k", "rigid"),
           "the rigid-drive plant block's true leg forces lose the legs' acceleration"),
    Mutant("chain-noise-drawn-per-leg", "verify/fault_inputs.py",
           "return noise_generator(seed, stream).standard_normal((n, stds.size)) * stds",
           "return noise_generator(seed, stream).standard_normal((stds.size, n)).T * stds",
           ("tests/verify/test_channel_faults_compiled.py", "-k", "noise"),
           "the chain's noise is drawn leg by leg instead of period by period (not the reference's draws)"),
    Mutant("chain-length-stuck-reads-live", "verify/blocks/legs.py",
           "    latched = ca.if_else(stuck == held_id, held, reading)", "    latched = reading",
           ("tests/verify/test_channel_faults_compiled.py", "-k", "ideal"),
           "a stuck length reading of the compiled map reads the live extension"),
    Mutant("chain-blind-run-kept", "verify/compiled_loop.py",
           "    blind_over = blind * model.period > BLIND_LIMIT + 1e-9", "    blind_over = blind < 0",
           ("tests/verify/test_channel_faults_compiled.py", "-k", "blind"),
           "a compiled run blind to its force longer than BLIND_LIMIT never trips (the reference's stop trips)"),
    Mutant("chain-trip-one-sample-late", "verify/compiled_loop.py",
           'seq[i, trips[r][0]:, at["stopping"]] = 1.0', 'seq[i, trips[r][0] + 1:, at["stopping"]] = 1.0',
           ("tests/verify/test_compiled_loop.py", "-k", "protective_stop_runs"),
           "the compiled second pass starts the stop's reaction a sample after the trip"),
    Mutant("chain-follower-law-off", "verify/blocks/stop.py",
           '        advanced = ca.mtimes(ca.DM(self.a), y["_model"]) + ca.mtimes(ca.DM(self.b), u["u"][:6].T)',
           '        advanced = y["_model"]',
           ("tests/verify/test_compiled_loop.py", "-k", "protective_stop_runs"),
           "the compiled follower's G(z) of the primary's legs stays where the trip anchored it (not moved on by the commands)"),
    Mutant("chain-stop-keeps-adapting", "verify/blocks/stop.py",
           '        return {"adapting": u["valid"] * (1 - u["stopping"])}', '        return {"adapting": u["valid"]}',
           ("tests/verify/test_protective.py",),
           "after a compiled protective stop the admittance keeps adapting (pushing the free legs against the jammed one)"),
    Mutant("chain-follower-planned-pose-sign", "verify/blocks/stop.py",
           "    planned = -sync / ca.DM(np.asarray(stiffness, float))", "    planned = sync / ca.DM(np.asarray(stiffness, float))",
           ("tests/verify/test_stop_blocks.py",),
           "the compiled follower puts the planned relative pose -F_sync / K_b on the wrong side of the bushing"),
    Mutant("chain-follower-no-low-pass", "verify/blocks/stop.py",
           "        slow = slow + self.gain * (small - slow)\n", "        slow = small\n",
           ("tests/verify/test_compiled_loop.py", "-k", "faults_the_monitor and multibody"),
           "the compiled follower passes the primary's small departures from G(z) at once (no low-pass)"),
    Mutant("chain-clock-ramp-ignored", "verify/compiled_loop.py",
           "            part[name][:, i] = _along_clock(plan[name][:, r], tau)", "            part[name][:, i] = plan[name][:, r]",
           ("tests/verify/test_compiled_loop.py", "-k", "protective_stop_runs"),
           "the compiled second pass reads the plans at the sample, not at the path clock's time (no ramp)"),
    Mutant("chain-controllers-read-true-legs", "verify/blocks/control.py",
           'return u["cmd"] - u["seen"] if self.reads else', 'return u["cmd"] - u["actual"] - u["leg_step"] if self.reads else',
           ("tests/verify/test_channel_faults_compiled.py", "-k", "noise"),
           "the compiled controllers read the true extensions, not the noisy readings their monitor passes"),
    Mutant("chain-observer-drops-channel-noise", "verify/blocks/observer.py",
           'reading[:12] * u["noise"] + u["force_noise"]', 'reading[:12] * u["noise"] + 0 * u["force_noise"]',
           ("tests/verify/test_channel_faults_compiled.py", "-k", "noise"),
           "the compiled observer reads the legs' forces without the force channel's additive noise"),
    Mutant("chain-length-watched-ignored", "verify/compiled_loop.py",
           'seq[i, :, at["watched"]] = float(watched[r])', 'seq[i, :, at["watched"]] = float(run.admittance)',
           ("tests/verify/test_channel_faults_compiled.py", "-k", "unwatched"),
           "the compiled length monitor judges a physics probe's departure (length_watched not honoured)"),
    Mutant("reference-length-watched-ignored", "verify/loop.py",
           "                               departure_watched(runs))", "                               use_adm)",
           ("tests/verify/test_channel_faults_compiled.py", "-k", "unwatched"),
           "the reference's length monitor judges a physics probe's departure (length_watched not honoured)"),
    Mutant("length-watched-dropped", "verify/leg_faults.py",
           "bool(run.admittance and run.length_watched)", "bool(run.admittance)",
           ("tests/verify/test_channel_faults_compiled.py", "-k", "unwatched"),
           "no engine honours length_watched (a growing mode's legs are handed the model's prediction)"),
    Mutant("unmonitored-stop-premise-dropped", "verify/unmonitored.py",
           "return not (watched and np.any(held > 0.5)) and", "return not (False and np.any(held > 0.5)) and",
           ("tests/verify/test_channel_faults_compiled.py", "-k", "frozen"),
           "a watched run held on a stop keeps the map without the length monitor (its departure after is unjudged)"),
    Mutant("unmonitored-frozen-rule-off-by-one", "verify/unmonitored.py",
           "    run = FROZEN_SAMPLES - 1\n", "    run = FROZEN_SAMPLES\n",
           ("tests/verify/test_channel_faults_compiled.py", "-k", "frozen"),
           "the check after the map without the monitor calls a reading frozen a sample later than the reference"),
    Mutant("unmonitored-ignores-length-faults", "verify/unmonitored.py",
           'isinstance(f, LegChannelFault) and f.channel == "length"', 'isinstance(f, LegChannelFault) and f.channel == "lengths"',
           ("tests/verify/test_channel_faults_compiled.py", "-k", "which_runs or ideal"),
           "a run with a length fault takes the map without the monitor (the fault is never injected)"),
)

def suite_options() -> list[str]:
    """pytest's options of ``make test`` (the Makefile's ``test`` recipe), so that a mutant's tests run
    as the suite runs them."""
    recipe = re.search(r"^test:.*\n\t\$\(BIN\)/python -m pytest (.*)$", (ROOT / "Makefile").read_text(), re.M)
    if recipe is None:
        raise SystemExit("the Makefile has no `test` recipe running `$(BIN)/python -m pytest ...`")
    return shlex.split(recipe.group(1))


def killed(returncode: int, output: str) -> bool:
    """Whether a pytest run caught the mutant: exit code 1 (tests failed), or 2 (interrupted: ``-x``,
    pytest-xdist stopping its workers) when its report counts a failed test."""
    return returncode == 1 or (returncode == 2 and re.search(r"\b\d+ failed\b", output) is not None)


def _clean(path: Path) -> bool:
    return subprocess.run(["git", "diff", "--quiet", "--", str(path)], cwd=ROOT).returncode == 0


def run(mutant: Mutant) -> tuple[bool, float, str]:
    """Plant the mutant, run its tests, restore the file; (killed, seconds, pytest's last line)."""
    path = ROOT / mutant.path
    original = path.read_bytes()
    text = original.decode()
    if text.count(mutant.old) != 1:
        raise SystemExit(f"{mutant.name}: the text to replace occurs {text.count(mutant.old)} times in "
                         f"{mutant.path}; update the mutant to the current source")
    start = time.perf_counter()
    try:
        path.write_text(text.replace(mutant.old, mutant.new))
        proc = subprocess.run([sys.executable, "-m", "pytest", *suite_options(), "-x", "-p", "no:cacheprovider",
                               *mutant.tests], cwd=ROOT, capture_output=True, text=True)
    finally:
        path.write_bytes(original)
    last = (proc.stdout.strip().splitlines() or [""])[-1]
    return killed(proc.returncode, proc.stdout + proc.stderr), time.perf_counter() - start, last


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", default=None, help="run these mutants (names, comma-separated)")
    parser.add_argument("--no-record", action="store_true")
    args = parser.parse_args()
    names = None if args.only is None else args.only.split(",")
    unknown = sorted(set(names or ()) - {m.name for m in MUTANTS})
    if unknown:
        raise SystemExit(f"no mutant named {', '.join(unknown)}")
    chosen = [m for m in MUTANTS if names is None or m.name in names]
    dirty = [m.path for m in chosen if not _clean(ROOT / m.path)]
    if dirty:
        raise SystemExit(f"uncommitted changes in {sorted(set(dirty))}: commit or stash them first")
    rows, killed = [], 0
    for m in chosen:
        dead, seconds, last = run(m)
        killed += dead
        rows.append(f"| {m.name} | `{m.path}` | {m.why} | {'killed' if dead else '**survived**'} | {seconds:.0f} s |")
        print(rows[-1], "--", last, flush=True)
    body = f"""## Mutation check (benchmarks/mutation.py)

`.venv/bin/python benchmarks/mutation.py` — {machine()}. Each mutant is planted alone and its tests run
with the suite's options and `-x` (`pytest {" ".join(suite_options())} -x`); the file is restored
afterwards. Killed: pytest reported a failed test (exit code 1, or 2 with a failure).

| mutant | file | the bug | verdict | time |
|---|---|---|---|---|
""" + "\n".join(rows) + f"""

Kill rate: {killed}/{len(chosen)}.
"""
    print(body)
    if not args.no_record and args.only is None:
        record("mutation", body)


if __name__ == "__main__":
    main()
