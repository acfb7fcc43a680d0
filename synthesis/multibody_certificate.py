"""Stability certificates of the whole cell's loop on the linearised multibody plant.

The loop (paper Fig. 4) closed around :class:`models.linear_assembly.AssemblyLinearisation` (both
platforms with their legs, servo screws and motor-side servos, the welded workpiece and the bushing;
a minimal state) sampled exactly at the control period (ZOH of the held servo commands):

    x_p+ = A_d x_p + B_d u,   l = C_l x_p,   F_mea = C_F x_p          (the plant, sampled)
    e = [0 (primary: fixed plan); J q_c (secondary)] - l               (leg errors, 12)
    u = C_k x_k + D_k e,  x_k+ = A_k x_k + B_k e                       (twelve per-leg controllers)
    x_a+ = A_a x_a + B_a T^T F_mea   (or through d samples of wrench delay)   (admittance, eq. 15)

as the simulation steps it (:mod:`verify.loop`). F_mea is what the force sensor hands over
(:mod:`models.sensors`): its analog filter's states are appended to the plant before the exact
sampling, its delay is a line of samples; with ``force_source = "legs"`` the reading is the
leg-force observer's estimate, linearised (:func:`models.observer.linearise_observer`), from the
legs' forces, extensions and rates through the same channel. The state is far larger than the
rigid-drive loop's (48 plant + filter + 12 nk controller + 12 admittance + delay-line states) and a common-P LMI of that
size does not fit here (cvxpy's canonicalisation alone passed 4.8 GB), so the certificates are
Lyapunov equations: for each gain set, P solves the Stein equation of ``A / rho`` (squared Smith
doubling), with rho bisected down to the tightest rate whose numpy re-check passes (eigenvalues of
P and of ``A^T P A - rho^2 P`` after a diagonal congruence, against bounds of their rounding:
:func:`synthesis.certificate.scaled_lyapunov_check`). Robust to
drift: every vertex of the M, D, K box certified with its own P (frozen gains); switching between
gain sets (:mod:`synthesis.switching`) over the vertices and a grid inside the box, each gain set
with its own proof: a common quadratic Lyapunov function where the nominal loop's serves them all,
otherwise an average dwell time from the frozen gain sets' Lyapunov functions, against the rate the
drift schedule switches at (docs/readings.md §40).
Coordinates: the nominal loop's diagonal balancing in powers of two, which is exact, so a
certificate in them is one of the loop itself. A refusal is never a false statement of stability;
a refusal of a stable loop (a numerical limit) says so.
"""

from __future__ import annotations

import functools
import itertools
import time
from dataclasses import dataclass, field, replace
from typing import Any, Callable

import numpy as np
import scipy.linalg as sla

from ..models.linear_assembly import AssemblyLinearisation
from ..models.observer import LinearObserver
from ..models.sensors import SensorSpec, filter_bank
from ..models.zoh import zoh
from .admittance import AdmittanceGains
from ..models.gains import drifted_gains
from .certificate import Certificate, scaled_lyapunov_check, spectral_radius, vertex_loops
from .compensation import AdmittanceBlock, ControllerBank, PrimaryCompliance, WrenchDelay
from .switching import SwitchingRate, certify_switching, recheck_switching

__all__ = ["MultibodyLoopParts", "SampledLoopFamily", "MultibodyProofs", "multibody_loop", "drifted_gains",
           "certify_multibody", "prove_multibody", "max_multibody_delay",
           "zoh", "slowest_mode", "mode_text"]


@dataclass(frozen=True)
class MultibodyLoopParts:
    """The loop's pieces at one operating point (SI).

    Attributes
    ----------
    plant : AssemblyLinearisation
    plant_discrete : tuple of ndarray
        (A_d, B_d) of the plant with the force sensor's filter states appended (after the plant's
        48), sampled at ``period``.
    controller : control.StateSpace
        Discrete per-leg controller (dt = period), error in m, command in m.
    gains : AdmittanceGains
    period : float
        s.
    leg_jacobian : ndarray (6, 6)
        dl/dq of the secondary at its pose.
    bushing_map : ndarray (6, 6)
        T: the secondary's pose deviation -> bushing-frame relative pose (F = T^T F_mea).
    delay : int
        Extra samples of wrench delay (beyond the sensor's own).
    sensor : SensorSpec
        The channel that drives the admittance: the bushing's (``observer`` None) or the legs'.
    observer : LinearObserver or None
        The leg-force observer linearised at the pose; None when the bushing sensor drives.
    primary : PrimaryCompliance or None
        Shared impedance: the primary's admittance, its leg Jacobian and bushing map T_1 (the
        primary's pose deviation -> bushing relative pose); None in primary-secondary mode.
    prediction : ndarray (6,) or None
        The wrench prediction's bushing stiffness (bushing frame, SI): the admittance reads
        F_read - K_b (z_k - z_(k-d)), z = T q_c - w; None: none.
    prediction_horizon : int or None
        d of the prediction, samples; None: :attr:`wrench_delay` (the delay is known). Another value
        certifies the loop with a delay the prediction does not know (jitter, a wrong estimate).
    loop_matrix : callable or None
        ``loop_matrix(parts, gains) -> A``: where the loop matrix comes from; the application hands
        the period map's Jacobian (:class:`verify.period.MultibodyLoopMatrix`), so that the loop
        certified is the loop that runs. None: :func:`multibody_loop`, the matrix written out here
        (the oracle the period map's Jacobian is tested against).
    """

    plant: AssemblyLinearisation
    plant_discrete: tuple[np.ndarray, np.ndarray]
    controller: Any
    gains: AdmittanceGains
    period: float
    leg_jacobian: np.ndarray
    bushing_map: np.ndarray
    delay: int = 0
    sensor: SensorSpec = SensorSpec()
    observer: LinearObserver | None = None
    primary: PrimaryCompliance | None = None
    prediction: np.ndarray | None = None
    prediction_horizon: int | None = None
    loop_matrix: Callable[["MultibodyLoopParts", AdmittanceGains | None], np.ndarray] | None = field(
        default=None, compare=False, repr=False)

    def matrix(self, gains: AdmittanceGains | None = None) -> np.ndarray:
        """The autonomous sampled loop's state matrix at ``gains`` (default the parts')."""
        return (self.loop_matrix or multibody_loop)(self, gains)

    plant_name = "multibody"
    """The plant the loop is linearised on (for the certificate's claim)."""

    @property
    def plant_states(self) -> int:
        """The plant's own states (the first of the loop's; a refused mode's eigenvector there is described)."""
        return self.plant.states

    @classmethod
    def sample(cls, plant: AssemblyLinearisation, controller: Any, gains: AdmittanceGains, period: float,
               leg_jacobian: np.ndarray, bushing_map: np.ndarray, delay: int = 0,
               sensor: SensorSpec = SensorSpec(), observer: LinearObserver | None = None,
               primary: PrimaryCompliance | None = None, prediction: np.ndarray | None = None,
               prediction_horizon: int | None = None) -> "MultibodyLoopParts":
        """Parts with the plant and the sensor's analog filter sampled together (ZOH) at ``period``."""
        source = _source(plant, observer is not None)
        af, bf, _ = filter_bank(sensor, source.shape[0])
        n, nf = plant.states, af.shape[0]
        a = np.zeros((n + nf, n + nf))
        a[:n, :n], a[n:, :n], a[n:, n:] = plant.a, bf @ source, af
        b = np.vstack([plant.b, np.zeros((nf, plant.b.shape[1]))])
        return cls(plant, zoh(a, b, period), controller, gains, period, np.asarray(leg_jacobian),
                   np.asarray(bushing_map), delay, sensor, observer, primary,
                   None if prediction is None else np.asarray(prediction, dtype=float), prediction_horizon)

    @property
    def wrench_delay(self) -> int:
        """Samples between the wrench and the admittance: the driving channel's own and the extra."""
        return self.sensor.delay_samples + self.delay

    @property
    def reading(self) -> np.ndarray:
        """The sensor's output at a sample from the sampled plant's state: (6 or 36, 48 + filter states)."""
        source = _source(self.plant, self.observer is not None)
        _, _, cf = filter_bank(self.sensor, source.shape[0])
        return np.hstack([source, np.zeros((source.shape[0], cf.shape[1]))]) if not cf.size else \
            np.hstack([np.zeros((source.shape[0], self.plant.states)), cf])


def _source(plant: AssemblyLinearisation, legs: bool) -> np.ndarray:
    """The signals the sensor channels see (rows over the plant's 48 states): the bushing wrench (6),
    or for the leg-force observer the axial forces, extensions and rates of the 12 legs (36; the
    kinematics through the same filter and delay as the forces, as :mod:`verify.loop` feeds them)."""
    return np.vstack([plant.c_force, plant.c_extension, plant.c_rate]) if legs else plant.c_wrench


def _pad(rows: np.ndarray, width: int) -> np.ndarray:
    """Rows over the plant's 48 states widened with zeros to ``width`` columns."""
    return np.hstack([rows, np.zeros((rows.shape[0], width - rows.shape[1]))])


@dataclass(frozen=True)
class SampledLoopFamily:
    """A sampled loop given by its matrix at each gain set, for :func:`certify_multibody` on another
    plant than the multibody one (the rigid-drive plant wired by the period map).

    Attributes
    ----------
    gains : AdmittanceGains
        The nominal gains (the drift box is around them).
    period : float
        s.
    loop_matrix : callable
        ``loop_matrix(family, gains) -> A``.
    plant_name : str
        The plant the loop is linearised on (for the claim).
    plant_states : int
        The plant's states, first in the loop's state.
    delay : int
        Extra samples of wrench delay (the delay-margin search's).
    prediction_horizon : int or None
        As :class:`MultibodyLoopParts`'.
    """

    gains: AdmittanceGains
    period: float
    loop_matrix: Callable[["SampledLoopFamily", AdmittanceGains | None], np.ndarray] = field(compare=False, repr=False)
    plant_name: str = "rigid-drive"
    plant_states: int = 0
    delay: int = 0
    prediction_horizon: int | None = None

    def matrix(self, gains: AdmittanceGains | None = None) -> np.ndarray:
        """The autonomous sampled loop's state matrix at ``gains`` (default the family's)."""
        return self.loop_matrix(self, gains)


def multibody_loop(parts: MultibodyLoopParts, gains: AdmittanceGains | None = None) -> np.ndarray:
    """State matrix of the autonomous sampled loop.

    State: plant with the sensor filter (48 + filter states), controllers (12 x nk, leg by leg),
    admittance ``[q_c; q_c']`` (12), the sensor's delay line (channels x its delay, newest first),
    the observer's previous leg-rate reading (12, legs source only), the extra wrench delay line
    (6 x delay, newest first), the primary's admittance ``[w; w']`` on the bushing axes (12, shared
    impedance only: driven by the reaction -F, it moves the primary by ``q_c1 = -T_1^-1 w``), the wrench
    prediction's line of commanded bushing deviations z (6 x its horizon, newest first; prediction
    only). ``gains``: the secondary's gains in place of the parts' (the primary's scaled by the same
    factors).
    """
    ad, bd = parts.plant_discrete
    bank = ControllerBank.of(parts.controller, 12)
    ak, bk, ck, dk = bank.matrices
    gains = gains or parts.gains
    adm = AdmittanceBlock.from_gains(gains, parts.period)
    shared = parts.primary
    reading = parts.reading
    channels = reading.shape[0]
    sensor_line, line = WrenchDelay(parts.sensor.delay_samples, channels), WrenchDelay(parts.delay, 6)
    horizon = parts.wrench_delay if parts.prediction_horizon is None else parts.prediction_horizon
    predicted = parts.prediction is not None and horizon > 0
    z_line = WrenchDelay(horizon if predicted else 0, 6)
    npl, nkk = ad.shape[0], ak.shape[0]
    sizes = np.cumsum([0, npl, nkk, 12, sensor_line.states, 12 if parts.observer is not None else 0, line.states,
                       12 if shared is not None else 0, z_line.states])
    ip, ik, ia, isl, ipr, idl, ia1, iz = (slice(int(lo), int(hi)) for lo, hi in zip(sizes[:-1], sizes[1:]))
    size = int(sizes[-1])
    a = np.zeros((size, size))
    c_l = _pad(parts.plant.c_extension, npl)
    # leg errors e = E_a x - C_l x_p: the secondary's commands J q_c (and the primary's J_1 q_c1)
    e_a = np.zeros((12, size))
    e_a[6:, ia.start:ia.start + 6] = parts.leg_jacobian
    if shared is not None:
        e_a[:6, ia1.start:ia1.start + 6] = shared.leg_jacobian @ shared.pose_map
    a[ip, ip] = ad - bd @ dk @ c_l
    a[ip, ik] = bd @ ck
    a[ip] += bd @ dk @ e_a
    a[ik, ip] = -bk @ c_l
    a[ik, ik] = ak
    a[ik] += bk @ e_a
    # the reading the admittance's wrench comes from: now, or through the sensor's delay line
    read = np.zeros((channels, size))
    if sensor_line.samples == 0:
        read[:, ip] = reading
    else:
        a[isl, isl] = sensor_line.shift()
        a[isl.start:isl.start + channels, ip] = reading
        read[:, isl.stop - channels:isl.stop] = np.eye(channels)
    if parts.observer is None:
        wrench = read
    else:
        obs = parts.observer
        a[ipr] = read[24:36]                                       # the previous sample's leg rates
        wrench = obs.force @ read[:12] + obs.extension @ read[12:24] + obs.rate @ read[24:36]
        wrench[:, ipr] += obs.previous_rate
    # the extra delay (the delay-margin search) on the wrench before the prediction and the admittances
    if parts.delay > 0:
        a[idl, idl] = line.shift()
        a[idl.start:idl.start + 6] += wrench
        wrench = np.zeros((6, size))
        wrench[:, idl.stop - 6:idl.stop] = np.eye(6)
    if predicted:
        # z = T q_c (- w): the bushing deviation the compensation commands now; the prediction
        # adds the wrench its change over the delay will make, -K_b (z_k - z_(k-d))
        z = np.zeros((6, size))
        z[:, ia.start:ia.start + 6] = parts.bushing_map
        if shared is not None:
            z[:, ia1.start:ia1.start + 6] = -np.eye(6)
        a[iz, iz] = z_line.shift()
        a[iz.start:iz.start + 6] += z
        oldest = np.zeros((6, size))
        oldest[:, iz.stop - 6:iz.stop] = np.eye(6)
        wrench = wrench - parts.prediction[:, None] * (z - oldest)
    a[ia, ia] = adm.a
    a[ia] += adm.b @ (parts.bushing_map.T @ wrench)                # generalised force on the pose axes
    if shared is not None:
        primary = AdmittanceBlock.from_gains(drifted_gains(parts.gains, gains, shared.gains), parts.period)
        a[ia1, ia1] = primary.a
        a[ia1] -= primary.b @ wrench                               # the reaction, on the bushing axes
    return a


def _balancing(a: np.ndarray) -> np.ndarray:
    """Diagonal scales (n,), powers of two, that balance the nominal loop (LAPACK gebal).

    Scaling by powers of two is exact in floating point, so ``diag(1/s) A diag(s)`` is similar to A
    without rounding and a certificate of it is one of A. (A Schur basis before the balancing, as the
    rigid-drive certificate uses, gave transforms of condition ~1e12 here: the delay line and the
    plant's fast modes make the triangular factor nearly nilpotent.)
    """
    _, (scale, _) = sla.matrix_balance(a, permute=False, separate=True)
    return scale


def _coordinates(a: np.ndarray, radius: float, rounds: int = 1) -> np.ndarray:
    """Diagonal scales (n,), powers of two, of the coordinates the Lyapunov functions are sought in.

    First the balancing of A (:func:`_balancing`); then, since the Stein solution with Q = I in
    those coordinates still spans ten decades when fast and slow states mix (sensor filters,
    forces in N beside extensions in um), each state is rescaled by the square root of that P's
    diagonal (rounded to a power of two, so still exact): the next Stein solution is then
    conditioned to ~1e4 instead of ~1e11. The rescaling is repeated (at most ``rounds`` times, or until
    the diagonal is within a factor of two of one): the observer-driven loop near its delay margin
    (222 states) needs a second round, after which the P of the re-check spans 1e7 instead of 5e8
    (docs/readings.md §36); :func:`certify_multibody` asks for more rounds only when one fails.
    """
    scale = _balancing(a)
    if radius >= 1:
        return scale
    for _ in range(rounds):
        a_t = a * scale[None, :] / scale[:, None]
        p = _stein(a_t / (1 - 0.5 * (1 - radius)), np.eye(a.shape[0]))
        if p is None or not np.all(np.diag(p) > 0):
            return scale
        d = 2.0 ** np.round(0.5 * np.log2(np.diag(p)))
        if np.all(d == 1):
            return scale
        scale = scale / d
    return scale


def _stein(a: np.ndarray, q: np.ndarray, doublings: int = 64) -> np.ndarray | None:
    """P = sum_k (A^T)^k Q A^k (the Stein equation A^T P A - P = -Q) by squared Smith doubling.

    Each doubling squares A and adds the transported partial sum; for a Schur-stable A it
    converges in about log2(log(eps) / log(rho)) steps (about 20 at rho = 0.9999). None when A^k
    does not vanish (not Schur-stable, or not within ``doublings``).
    """
    p, ak = q.copy(), a.copy()
    for _ in range(doublings):
        p = p + ak.T @ p @ ak
        ak = ak @ ak
        if not np.all(np.isfinite(ak)):
            return None
        if np.linalg.norm(ak, "fro") < 1e-18:
            return (p + p.T) / 2
    return None


def _lyapunov(a: np.ndarray, rho: float) -> np.ndarray | None:
    """P with (A/rho)^T P (A/rho) - P = -I, normalised to ||P|| = 1, or None when it does not exist."""
    p = _stein(a / rho, np.eye(a.shape[0]))
    if p is None:
        return None
    eig = np.linalg.eigvalsh(p)
    return p / eig.max() if eig.min() > 0 else None


def slowest_mode(a: np.ndarray) -> tuple[complex, np.ndarray]:
    """The eigenvalue of largest magnitude of a sampled loop and its eigenvector."""
    w, v = np.linalg.eig(a)
    i = int(np.argmax(np.abs(w)))
    return complex(w[i]), v[:, i]


def mode_text(z: complex, period: float) -> str:
    """An eigenvalue of a loop sampled at ``period`` s as frequency (Hz, rad/s) and damping ratio."""
    s = np.log(z) / period if z != 0 else complex(-np.inf)
    wn = abs(s)
    zeta = -s.real / wn if wn > 0 else 1.0
    return (f"eigenvalue {z.real:.6f}{z.imag:+.6f}j (|z| = {abs(z):.6f}): a mode at {wn / (2 * np.pi):.1f} Hz "
            f"({wn:.1f} rad/s), damping ratio {zeta:.4f}")


def _attempt(a: np.ndarray, rho: float) -> tuple[float, np.ndarray, list[float], float] | None:
    """The Lyapunov P of ``A / rho`` when it passes :func:`synthesis.certificate.scaled_lyapunov_check`:
    (rho, P, [worst margin], min eig P with its bound), else None."""
    p = _lyapunov(a, rho)
    if p is None:
        return None
    pmin, worst = scaled_lyapunov_check([a], p, rho)
    return (rho, p, [worst], pmin) if pmin > 0 and worst < 0 else None


def _tightest_rate(a: np.ndarray, radius: float,
                   steps: int = 14) -> tuple[float, np.ndarray, list[float], float] | None:
    """Bisect the smallest rho in (radius, 1) whose Lyapunov P of ``A / rho`` passes the re-check.

    Returns (rho, P, margins, min eig P) of :func:`_attempt`, or None when no rho below 1 passes.
    """
    attempt = functools.partial(_attempt, a)
    best = None
    lo, hi = radius, 1.0
    for rho in (1 - 0.5 * (1 - radius), 1 - 0.05 * (1 - radius), 1 - 0.005 * (1 - radius)):
        best = attempt(rho)
        if best is not None:
            hi = rho
            break
        lo = rho      # a rung that fails: the tightest rate is above it
    if best is None:
        return None
    for _ in range(steps):
        mid = 0.5 * (lo + hi)
        found = attempt(mid)
        if found is not None:
            best, hi = found, mid
        else:
            lo = mid
    return best


def _passes(mats: list[np.ndarray], p: np.ndarray, rho: float) -> bool:
    """Whether P proves decay at ``rho`` for every matrix (:func:`synthesis.certificate.scaled_lyapunov_check`)."""
    pmin, worst = scaled_lyapunov_check(mats, p, rho)
    return bool(pmin > 0 and worst < 0)


def _vertex_proofs(in_t: list[np.ndarray], radii: list[float], steps: int
                   ) -> tuple[list[float], list[int], list[float], list[float], int | None, list[np.ndarray]]:
    """Each gain set's Lyapunov proof in the given coordinates, the slowest first (bisected); another one
    proven at that rate already does not change the certificate's rate (the largest of them), so it is
    bisected only when it fails there. Returns the rates, the gain sets' indices in that order, the
    margins, the min eigenvalues of P, the index of the first gain set with no proof (None: all), and
    the gain sets' P (in the order of ``in_t``; complete only when all are proven)."""
    rates: list[float] = []
    order: list[int] = []
    margins: list[float] = []
    pmins: list[float] = []
    functions: list[np.ndarray] = [np.empty((0, 0))] * len(in_t)
    for i in np.argsort(radii)[::-1]:
        found = _attempt(in_t[i], max(rates)) if rates else None
        found = found or _tightest_rate(in_t[i], radii[i], steps)
        if found is None:
            return rates, order, margins, pmins, int(i), functions
        rho, functions[i], m, pmin = found
        rates.append(rho)
        order.append(int(i))
        margins += m
        pmins.append(pmin)
    return rates, order, margins, pmins, None, functions


@dataclass(frozen=True)
class MultibodyProofs:
    """What a certified :func:`certify_multibody` result rests on, to be re-checked without the searches.

    Attributes
    ----------
    scale : ndarray (n,)
        The coordinates' diagonal scales (powers of two: ``diag(1/s) A diag(s)`` is exact).
    rates : tuple of float
        Per gain set (the vertex factors' order) the decay rate its Lyapunov function proves.
    functions : tuple of ndarray (n, n)
        Per gain set its P, in the scaled coordinates.
    switching : dict or None
        The switching claim (:func:`synthesis.switching.certify_switching`'s dict), when examined.
    switching_functions : tuple of ndarray (n, n)
        What the switching claim rests on: the common P, or each grid gain set's P_i.

    The spectral radii are not evidence: a served certificate computes them from the loop built now.
    """

    scale: np.ndarray
    rates: tuple[float, ...]
    functions: tuple[np.ndarray, ...]
    switching: dict[str, Any] | None = None
    switching_functions: tuple[np.ndarray, ...] = ()


def _powers_of_two(scale: np.ndarray, n: int) -> bool:
    """Whether ``scale`` is n positive finite powers of two (a similarity by it is exact)."""
    scale = np.asarray(scale, dtype=float)
    return bool(scale.shape == (n,) and np.all(np.isfinite(scale)) and np.all(scale > 0)
                and np.all(np.frexp(scale)[0] == 0.5))


def _similar(a: np.ndarray, scale: np.ndarray) -> np.ndarray | None:
    """``diag(1/scale) A diag(scale)`` (n, n) for powers of two ``scale`` (n,), or None when that similarity
    would not be exact: each entry is scaled by one power of two (``ldexp``), which is exact unless the
    result overflows or leaves the normal range (a nonzero entry rounded towards or to zero). A proof in
    coordinates that rounded would be a proof of another matrix."""
    _, exponents = np.frexp(np.asarray(scale, dtype=float))
    scaled = np.ldexp(a, exponents[None, :] - exponents[:, None])
    nonzero = a != 0
    if not (np.all(np.isfinite(scaled)) and np.all(np.abs(scaled[nonzero]) >= np.finfo(float).tiny)):
        return None
    return scaled


def _recheck_vertices(in_t: list[np.ndarray], radii: list[float], proofs: MultibodyProofs
                      ) -> tuple[list[float], list[int], list[float], list[float]] | None:
    """The stored gain sets' proofs re-checked (:func:`synthesis.certificate.scaled_lyapunov_check`, the
    search's own test) in the search's order: (rates, order, margins, min eig P) as :func:`_vertex_proofs`
    gives them, or None when one fails."""
    if not len(proofs.rates) == len(proofs.functions) == len(in_t) == len(radii):
        return None
    rates, order, margins, pmins = [], [], [], []
    for i in np.argsort(radii)[::-1]:
        rho, p = float(proofs.rates[i]), proofs.functions[i]
        if not (radii[i] < rho < 1) or p.shape != in_t[i].shape or not np.all(np.isfinite(p)):
            return None
        pmin, worst = scaled_lyapunov_check([in_t[i]], p, rho)
        if not (pmin > 0 and worst < 0):
            return None
        rates.append(rho)
        order.append(int(i))
        margins.append(worst)
        pmins.append(pmin)
    return rates, order, margins, pmins


def certify_multibody(parts: MultibodyLoopParts | SampledLoopFamily, drift: float = 0.0, kind: str | None = None,
                      describe: Callable[[np.ndarray], str] | None = None, grid: int = 3,
                      steps: int = 14, switching: SwitchingRate | None = None,
                      require_switching: bool = False) -> Certificate:
    """The certificate of :func:`prove_multibody` (searched, not read from evidence)."""
    return prove_multibody(parts, drift, kind, describe, grid, steps, switching, require_switching)[0]


def prove_multibody(parts: MultibodyLoopParts | SampledLoopFamily, drift: float = 0.0, kind: str | None = None,
                    describe: Callable[[np.ndarray], str] | None = None, grid: int = 3,
                    steps: int = 14, switching: SwitchingRate | None = None,
                    require_switching: bool = False, proofs: MultibodyProofs | None = None
                    ) -> tuple[Certificate | None, MultibodyProofs | None]:
    """Certify the sampled multibody loop at the nominal gains (``drift=0``) or at every M, D, K
    drift vertex.

    Each gain set gets its own Lyapunov function (Stein equation of ``A / rho``, rho bisected to
    the tightest rate the numpy re-check passes). With drift and ``grid`` > 1, the spectral radius is
    checked on a ``grid``^3 set of gains over the box and the switching between those gain sets is
    proven (:func:`synthesis.switching.certify_switching`): a common quadratic Lyapunov function, or an
    average dwell time against ``switching``; the claim says which, at what rate.

    Parameters
    ----------
    parts : MultibodyLoopParts
    drift : float
        delta: M, D, K each scaled by a factor in [1 - delta, 1 + delta].
    describe : callable, optional
        ``describe(plant part (48,) of an eigenvector) -> str``: which bodies move in a refused mode.
    grid : int
        Points per parameter of the interior spectral-radius check (robust only; 1 skips it).
    steps : int
        Bisection steps of the decay rate (0: the first rate that passes, for a yes/no answer).
    switching : SwitchingRate, optional
        How the drift switches the gains (the design's schedule); None: arbitrary switching (a jump at
        every sample, across the box). The claim and ``extra["switching"]`` state the switching proof at
        that rate, or why there is none.
    require_switching : bool
        The certificate holds only when the switching is proven (else "not proven"). False: the frozen
        gain sets' proofs decide, and the switching proof is stated beside them.
    proofs : MultibodyProofs, optional
        Stored evidence of a certified result: instead of the searches (coordinates, rate bisections,
        switching), each stored Lyapunov function is re-checked on the loop matrices built now, by the
        same numpy tests the searches pass; the switching claim's mu is re-checked as a bound of every pair
        of its functions (:func:`synthesis.switching.bounded_by`).

    Returns
    -------
    certificate : Certificate or None
        None only with ``proofs`` that do not re-check (the caller searches afresh).
    evidence : MultibodyProofs or None
        What a certified result rests on (None when not certified, or when the switching was examined
        and not proven: a negative result has no evidence to re-check).
    """
    start = time.perf_counter()
    # the spectral radii are computed in either case: what the certificate reports of the loop is the loop's
    # built now, never a stored number (a proof at rate rho only bounds each below rho)
    factors, mats, radii = vertex_loops(parts.matrix, parts.gains, drift)
    kind = kind or ("nominal" if drift == 0 else "robust")
    plant = parts.plant_name
    claim = (f"the nominal sampled loop on the linearised {plant} plant is exponentially stable with the "
             "reported decay rate (Lyapunov function re-checked by numpy)" if drift == 0 else
             f"each of the 8 gain sets with M, D, K scaled by 1 +- {drift:g} is exponentially stable on the "
             f"linearised {plant} plant (its own Lyapunov function, re-checked by numpy)")

    def verdict(ok: bool, reason: str, rho=None, margins=(), pmin=None, status="", checked=0, extra=None,
                text=claim) -> Certificate:
        return Certificate(kind, ok, text, reason, drift, rho, radii, list(margins), pmin, checked, None, status,
                           time.perf_counter() - start, extra or {})

    worst = int(np.argmax(radii))
    if proofs is not None and (radii[worst] >= 1 or not _powers_of_two(proofs.scale, mats[0].shape[0])):
        return None, None
    if radii[worst] >= 1:
        z, vec = slowest_mode(mats[worst])
        where = f"; {describe(vec[:parts.plant_states])}" if describe is not None else ""
        return verdict(False, f"gain set (M, D, K factors) {factors[worst]} is unstable: "
                              f"{mode_text(z, parts.period)}{where}", status="unstable"), None
    # one set of coordinates (the nominal loop's balancing, exact) for every gain set: one round of the
    # Stein rescaling, and only when a gain set fails in them, the rescaling repeated until it settles
    for rounds in (1, 3):
        scale = np.asarray(proofs.scale, dtype=float) if proofs is not None else \
            _coordinates(mats[0], float(radii[0]), rounds)
        in_t = [_similar(a, scale) for a in mats]
        if any(a is None for a in in_t):         # a change of coordinates that would round: no proof of A
            if proofs is not None:
                return None, None
            return verdict(False, "the Lyapunov coordinates' scales would round the loop matrix (a similarity by "
                                  "them must be exact)", status="recheck_failed"), None
        if proofs is not None:
            stored = _recheck_vertices(in_t, radii, proofs)
            if stored is None:
                return None, None
            (rates, order, margins, pmins), failed = stored, None
            functions = list(proofs.functions)
            break
        rates, order, margins, pmins, failed, functions = _vertex_proofs(in_t, radii, steps)
        if failed is None:
            break
    if failed is not None:
        z, _ = slowest_mode(mats[failed])
        return verdict(False, f"gain set {factors[failed]}: no Lyapunov function passes the numpy re-check below "
                              f"rate 1 although the spectral radius is {radii[failed]:.9f} (a numerical limit: "
                              f"{mode_text(z, parts.period)})", status="recheck_failed"), None
    # per gain set (in the order of ``factors``): the rate it is proven at
    vertex_rates = [rates[order.index(i)] for i in range(len(factors))]
    extra: dict[str, Any] = {"states": int(mats[0].shape[0]), "spectral_radius": float(max(radii)),
                             "vertex_rates": vertex_rates, "balancing_range": float(scale.max() / scale.min())}
    text, checked = claim, 0
    if drift > 0 and grid > 1:
        levels = np.linspace(1 - drift, 1 + drift, grid)
        grid_factors = list(itertools.product(levels, repeat=3))
        grid_factors += [] if grid % 2 else [(1.0, 1.0, 1.0)]       # the schedule starts at the nominal gains
        inner = [parts.matrix(parts.gains.scaled(*g)) for g in grid_factors]
        inner_radii = [spectral_radius(a) for a in inner]
        checked = len(inner)
        extra["grid_spectral_radius"] = float(max(inner_radii))
        if max(inner_radii) >= 1:
            if proofs is not None:
                return None, None
            text += f"; a gain set inside the box is unstable (checked at {checked})"
            return verdict(False, f"a gain set inside the drift box is unstable (spectral radius "
                                  f"{max(inner_radii):.9f})", status="unstable", checked=checked, extra=extra,
                           text=text), None
        # the switching proof over every vertex and the grid's interior gain sets, each with its own proof
        # (or one common to all), in the nominal loop's coordinates
        nominal = min(range(checked), key=lambda i: sum(abs(f - 1) for f in grid_factors[i]))
        scaled_inner = [_similar(a, scale) for a in inner]
        if any(a is None for a in scaled_inner):
            if proofs is not None:
                return None, None
            return verdict(False, "the Lyapunov coordinates' scales would round a grid gain set's loop matrix",
                           status="recheck_failed", checked=checked, extra=extra), None
        rate = switching or SwitchingRate(2 * drift)
        if proofs is None:
            switched, switch_functions = certify_switching(scaled_inner, grid_factors, nominal,
                                                           float(max(inner_radii)), rate, _lyapunov, _passes)
        else:
            switch_functions = list(proofs.switching_functions)
            switched = (None if proofs.switching is None else
                        recheck_switching(scaled_inner, grid_factors, rate, proofs.switching, switch_functions,
                                          _passes, inner_radii))
            if switched is None:
                return None, None
        extra["switching"] = switched
        where = (f"the {len(grid_factors)} gain sets of a {grid}-point grid over the box (vertices and nominal included)"
                 if grid % 2 else "the box's 8 vertices and the nominal gains" if grid == 2 else
                 f"the {len(grid_factors)} gain sets of a {grid}-point grid over the box and the nominal gains")
        text += (f"; {switched['text']}; the gain sets switched among: {where} (a jump to a gain set between "
                 "them is not in the proof)")
        if require_switching and not switched["certified"]:
            return verdict(False, switched["text"], max(rates), margins, min(pmins), "switching_not_proven", checked,
                           extra, text), None
        evidence = MultibodyProofs(scale, tuple(vertex_rates), tuple(functions), switched,
                                   tuple(switch_functions)) if switched["certified"] else None
    else:
        evidence = MultibodyProofs(scale, tuple(vertex_rates), tuple(functions))
    return verdict(True, "", max(rates), margins, min(pmins), "lyapunov", checked, extra, text), evidence


def max_multibody_delay(parts: MultibodyLoopParts | SampledLoopFamily, drift: float = 0.0,
                        limit: int = 50, certify: Callable[..., Certificate] | None = None
                        ) -> tuple[int, int, Certificate | None]:
    """Largest extra wrench delay d (<= ``limit``) certified at every delay 0..d, the largest delay
    for which the loop is stable (spectral radius < 1, every delay up to it), and the first failing
    certificate.

    With a wrench prediction and no fixed ``prediction_horizon`` the prediction's horizon follows each
    delay of the search (a delay it knows); with a fixed horizon the extra delay is unknown to it.
    ``certify``: what certifies each delay (default :func:`certify_multibody`; the application passes its
    cached one, :func:`hexalign.certificate_cache.certify_multibody`).
    """
    certify = certify or certify_multibody
    certified, stable, failing = -1, -1, None
    for d in range(limit + 1):
        delayed = replace(parts, delay=d)
        if failing is None:
            cert = certify(delayed, drift, grid=1, steps=0)
            if cert.certified:
                certified = d
            else:
                failing = cert
            if drift == 0:           # its one spectral radius is the nominal loop's: no second eigensolve
                if cert.vertex_spectral_radii[0] < 1:
                    stable = d
                    continue
                break
        if spectral_radius(delayed.matrix()) < 1:
            stable = d
        else:
            break
    return certified, stable, failing
