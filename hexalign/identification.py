"""``hexalign identify``: the electric cylinder of eq. (16) fitted to a measured command/response log.

The log is CSV, a row per sample, with the columns ``t_s`` (time, s), ``leg`` (1-6), ``command_mm``
(the commanded extension) and ``response_mm`` (the measured extension); other columns are ignored. It
may hold one leg or several (rows of different legs may interleave; each leg's rows are in time
order), one step or several (any piecewise-constant command: each row's command is held until the
next row, as a drive's zero-order hold does), and each leg must start at rest.

The model of each leg is ``G(s) = b0 / (a0 s^2 + a1 s + a2)`` driven by the command's change from its
first row, plus the leg's response offset (a nuisance parameter: where the sensor's zero lies). G
has three free numbers (scaling a0, a1, a2 and b0 together changes nothing), so a0 is kept at the
design's value and a1, a2, b0 are fitted. The response at the samples is the exact zero-order-hold
recursion ``x_(k+1) = Ad x_k + Bd du_k`` with ``[Ad Bd; 0 1] = expm([A B; 0 0] T)`` (a scaled and
squared Taylor series, smooth in the parameters through every damping regime), written in CasADi;
the least-squares problem ``min 0.5 ||y_model - y||^2`` is solved by Levenberg-Marquardt on the
residual and its exact Jacobian, both CasADi functions (as the kinematic calibration's Gauss-Newton,
:mod:`hexalign.models.calibration`), from the design's cylinder.

The report (:class:`IdentifyResult`) gives, pooled over the legs and per leg: the coefficients with
their 95 % confidence intervals from the Jacobian at the optimum (``s^2 (J^T J)^-1``, Student's t),
the NRMSE of the fit per leg (RMS residual over the response's range), the residuals' autocorrelation
(lag 1 and the Ljung-Box test over 20 lags: correlated residuals mean dynamics the model misses, or
coloured noise) and a warning when the legs differ more than their intervals allow (a chi-square test
of the per-leg estimates against their weighted mean, 1 % level). The design written with ``--out``
has the pooled cylinder (or ``--leg N``'s) in its ``[actuator]`` section and is loaded back before it
is written.

A log that cannot identify the cylinder is refused, naming the row and column: a cell that is not a
number (text, NaN, inf), a leg outside 1-6, time that goes back or repeats, irregular sampling, too
few samples for a leg (:data:`MIN_SAMPLES`), a command that never changes (no excitation) or a
response that does not move.
"""

from __future__ import annotations

import csv
import re
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .design.spec import Design, DesignError, load_design
from .models.actuator import IdentificationError
from .models.errors import HexalignError
from .verify.files import JsonResult, atomic_write_text

__all__ = ["COLUMNS", "MIN_SAMPLES", "LegLog", "CylinderFit", "IdentifyResult", "read_step_log", "fit_cylinder",
           "identify", "step_samples"]

COLUMNS = ("t_s", "leg", "command_mm", "response_mm")
MIN_SAMPLES = 50
"""Fewest samples per leg: three parameters and an offset, and enough left over to judge the residuals."""
TIME_TOLERANCE = 1e-3
"""A sample interval may differ from the leg's median by this fraction (the time column's rounding)."""
_PARAMETERS = ("a1", "a2", "b0")
_KEYS = {"a0": "a0", "a1": "a1_per_s", "a2": "a2_per_s2", "b0": "b0_per_s2"}
_LAGS = 20


@dataclass(frozen=True)
class LegLog:
    """One leg's part of a log (SI).

    Attributes
    ----------
    leg : int
        1-6.
    time, command, response : ndarray (N,)
        s, m, m.
    period : float
        The sample interval, s.
    rows : tuple of int
        The file's first and last line of this leg.
    """

    leg: int
    time: np.ndarray
    command: np.ndarray
    response: np.ndarray
    period: float
    rows: tuple[int, int]


def _refuse(path: Path, where: str, why: str) -> IdentificationError:
    return IdentificationError(f"--measurements {path}: {where}: {why}; nothing written")


def read_step_log(path: str | Path) -> list[LegLog]:
    """The legs of a command/response log (module docstring), checked.

    Parameters
    ----------
    path : str or Path
        CSV with the columns :data:`COLUMNS`.

    Returns
    -------
    list of LegLog
        In leg order.

    Raises
    ------
    IdentificationError
        Naming the row (the file's line) and column of what cannot be used.
    """
    path = Path(path)
    try:
        with path.open(newline="", encoding="utf-8-sig") as handle:
            lines_in = handle.read().splitlines(keepends=True)
    except OSError as exc:
        raise IdentificationError(f"--measurements {path}: cannot read it ({exc.strerror or exc})") from None
    except UnicodeDecodeError:
        raise IdentificationError(f"--measurements {path}: not a text (CSV) file") from None
    skipped = 0                      # leading comment lines (a trace's schema line) are not rows
    while skipped < len(lines_in) and lines_in[skipped].startswith("#"):
        skipped += 1
    rows: list[list[float]] = []
    lines: list[int] = []
    try:
        reader = csv.DictReader(lines_in[skipped:])
        header = [c.strip() for c in (reader.fieldnames or [])]
        missing = [c for c in COLUMNS if c not in header]
        if missing:
            raise IdentificationError(f"--measurements {path}: missing column(s) {', '.join(missing)}; the log "
                                      f"needs {', '.join(COLUMNS)}; nothing written")
        for row in reader:
            number = reader.line_num + skipped       # the file's own line
            row = {(k or "").strip(): v for k, v in row.items()}
            values = []
            for column in COLUMNS:
                cell = (row.get(column) or "").strip()
                try:
                    value = float(cell)
                except ValueError:
                    raise _refuse(path, f"row {number}, column {column}", f"{cell!r} is not a number") from None
                if not np.isfinite(value):
                    raise _refuse(path, f"row {number}, column {column}", f"{cell!r} is not a finite number")
                values.append(value)
            if values[1] not in (1, 2, 3, 4, 5, 6):
                raise _refuse(path, f"row {number}, column leg", f"{row.get('leg')!r} is not a leg (1-6)")
            rows.append(values)
            lines.append(number)
    except csv.Error as exc:
        raise IdentificationError(f"--measurements {path}: not a CSV file ({exc})") from None
    if not rows:
        raise IdentificationError(f"--measurements {path}: no rows of data; nothing written")
    data, lines_a = np.array(rows), np.array(lines)
    out = []
    for leg in sorted({int(v) for v in data[:, 1]}):
        mine = data[:, 1] == leg
        t, u, y, at = data[mine, 0], data[mine, 2] * 1e-3, data[mine, 3] * 1e-3, lines_a[mine]
        span = f"leg {leg} (rows {at[0]}-{at[-1]})"
        back = np.flatnonzero(np.diff(t) <= 0)
        if back.size:
            k = back[0] + 1
            raise _refuse(path, f"row {at[k]}, column t_s", f"leg {leg}'s time goes back or repeats ({t[k]:g} s after "
                                                            f"{t[k - 1]:g} s): each leg's rows must be in time order")
        if t.size < MIN_SAMPLES:
            raise _refuse(path, f"{span}, column t_s", f"{t.size} samples; the fit needs at least {MIN_SAMPLES} "
                                                       "per leg")
        dt = np.diff(t)
        period = float(np.median(dt))
        odd = np.flatnonzero(np.abs(dt - period) > TIME_TOLERANCE * period)
        if odd.size:
            k = odd[0] + 1
            raise _refuse(path, f"row {at[k]}, column t_s", f"the sample interval is {dt[k - 1]:.6g} s, leg {leg}'s "
                                                            f"is {period:.6g} s: the fit needs regular sampling "
                                                            "(resample the log, or split it where it jumps)")
        if np.ptp(u) == 0:
            raise _refuse(path, f"{span}, column command_mm", "the command never changes: no excitation, nothing "
                                                              "to identify (record a step)")
        if np.ptp(y) < 1e-3 * np.ptp(u):
            raise _refuse(path, f"{span}, column response_mm", "the response does not move while the command "
                                                               "does: the cylinder did not follow (or the column "
                                                               "holds the wrong signal)")
        out.append(LegLog(leg, t, u, y, period, (int(at[0]), int(at[-1]))))
    return out


def _expm(m: Any, squarings: int, order: int = 12) -> Any:
    """expm of a CasADi matrix by a Taylor series of ``m / 2^squarings`` squared back."""
    import casadi as ca  # noqa: PLC0415

    x = m / 2.0**squarings
    n = m.shape[0]
    term = ca.DM.eye(n)
    total = ca.DM.eye(n)
    for k in range(1, order + 1):
        term = ca.mtimes(term, x) / k
        total = total + term
    for _ in range(squarings):
        total = ca.mtimes(total, total)
    return total


def _discrete(a0: float, a1: Any, a2: Any, b0: Any, period: float, squarings: int) -> tuple[Any, Any]:
    """Ad (2, 2) and Bd (2, 1) of G's physical state [extension, rate] under a zero-order hold."""
    import casadi as ca  # noqa: PLC0415

    m = ca.vertcat(ca.horzcat(0, 1, 0), ca.horzcat(-a2 / a0, -a1 / a0, b0 / a0), ca.horzcat(0, 0, 0)) * period
    e = _expm(m, squarings)
    return e[:2, :2], e[:2, 2]


def _squarings(a0: float, a2: float, a1: float, period: float) -> int:
    """Squarings that bring the scaled matrix's norm below 1/8 for coefficients up to 4x these."""
    norm = 4.0 * max(1.0, a2 / a0 * period, a1 / a0 * period) * max(1.0, period)
    return max(0, int(np.ceil(np.log2(norm * 8.0))))


def step_samples(a0: float, a1: float, a2: float, b0: float, time: np.ndarray, command: np.ndarray) -> np.ndarray:
    """G's response (N,) at the samples ``time`` (N,), s, to the held ``command`` (N,) (its change from
    the first sample), from rest: the recursion the fit uses, in numpy (scipy's expm)."""
    from scipy.linalg import expm  # noqa: PLC0415

    period = float(np.median(np.diff(time)))
    m = np.array([[0.0, 1.0, 0.0], [-a2 / a0, -a1 / a0, b0 / a0], [0.0, 0.0, 0.0]]) * period
    e = expm(m)
    ad, bd = e[:2, :2], e[:2, 2]
    du = np.asarray(command, float) - command[0]
    x = np.zeros(2)
    out = np.empty(du.size)
    for k in range(du.size):
        out[k] = x[0]
        x = ad @ x + bd * du[k]
    return out


@dataclass(frozen=True)
class CylinderFit:
    """One fit of eq. (16) (pooled over legs, or one leg's).

    Attributes
    ----------
    legs : tuple of int
    a0, a1, a2, b0 : float
        a0 the design's (fixed), a1 1/s, a2 and b0 1/s^2.
    interval : dict of str to float
        Half-width of the 95 % confidence interval of a1, a2, b0 (same units).
    std : dict of str to float
        Their standard errors.
    offsets : dict of int to float
        Each leg's response offset, m.
    nrmse : dict of int to float
        Per leg: RMS residual / range of the response (fraction).
    rms_residual : float
        m.
    autocorrelation_lag1 : dict of int to float
        Per leg: the residuals' lag-1 autocorrelation.
    ljung_box_p : dict of int to float
        Per leg: the p-value of the Ljung-Box test over 20 lags (small: correlated residuals).
    samples : int
    iterations : int
    """

    legs: tuple[int, ...]
    a0: float
    a1: float
    a2: float
    b0: float
    interval: dict[str, float]
    std: dict[str, float]
    offsets: dict[int, float]
    nrmse: dict[int, float]
    rms_residual: float
    autocorrelation_lag1: dict[int, float]
    ljung_box_p: dict[int, float]
    samples: int
    iterations: int

    def coefficient(self, name: str) -> float:
        return float(getattr(self, name))

    def to_dict(self) -> dict[str, Any]:
        return {"legs": list(self.legs), "a0": self.a0, "a1_per_s": self.a1, "a2_per_s2": self.a2,
                "b0_per_s2": self.b0,
                "interval95": {_KEYS[k]: v for k, v in self.interval.items()},
                "std": {_KEYS[k]: v for k, v in self.std.items()},
                "offset_mm": {str(k): v * 1e3 for k, v in self.offsets.items()},
                "nrmse_percent": {str(k): v * 100 for k, v in self.nrmse.items()},
                "rms_residual_mm": self.rms_residual * 1e3,
                "residual_autocorrelation_lag1": {str(k): v for k, v in self.autocorrelation_lag1.items()},
                "ljung_box_p": {str(k): v for k, v in self.ljung_box_p.items()},
                "samples": self.samples, "iterations": self.iterations}


def _autocorrelation(r: np.ndarray, lags: int) -> np.ndarray:
    """Normalised autocorrelation (lags,) of r at lags 1..lags."""
    r = r - r.mean()
    den = float(r @ r)
    if den == 0:
        return np.zeros(lags)
    return np.array([float(r[:-k] @ r[k:]) / den for k in range(1, lags + 1)])


def fit_cylinder(logs: list[LegLog], reference: Any, max_iter: int = 200) -> CylinderFit:
    """Fit one cylinder (a1, a2, b0; a0 the reference's) to the legs of ``logs`` together, each leg
    with its own response offset (module docstring).

    Parameters
    ----------
    logs : list of LegLog
    reference : ActuatorSpec-like
        ``a0, a1, a2, b0``: the start (the design's cylinder) and the parameters' scale.
    max_iter : int
        Levenberg-Marquardt iterations.

    Raises
    ------
    IdentificationError
        The least-squares problem did not converge, or its Jacobian is singular (the log cannot tell
        the parameters apart).
    """
    import casadi as ca  # noqa: PLC0415
    from scipy import stats  # noqa: PLC0415

    a0 = float(reference.a0)
    ref = np.array([reference.a1, reference.a2, reference.b0], dtype=float)
    scale = max(float(np.ptp(g.command)) for g in logs)
    theta = ca.MX.sym("theta", 3)
    offsets = ca.MX.sym("offsets", len(logs))
    a1, a2, b0 = theta[0] * ref[0], theta[1] * ref[1], theta[2] * ref[2]
    residuals = []
    x, u, ad_in, bd_in = ca.MX.sym("x", 2), ca.MX.sym("u"), ca.MX.sym("ad", 2, 2), ca.MX.sym("bd", 2)
    step = ca.Function("step", [x, u, ad_in, bd_in], [ca.mtimes(ad_in, x) + bd_in * u])
    for i, g in enumerate(logs):
        n = g.time.size
        ad, bd = _discrete(a0, a1, a2, b0, g.period, _squarings(a0, ref[1], ref[0], g.period))
        run = step.mapaccum("run", n - 1)
        du = (g.command - g.command[0]) / scale
        states = run(ca.DM.zeros(2), ca.DM(du[:-1]).T, ca.repmat(ad, 1, n - 1), ca.repmat(bd, 1, n - 1))
        model = ca.horzcat(ca.DM.zeros(1, 1), states[0, :]).T + offsets[i]
        residuals.append(model - ca.DM(g.response / scale))
    r = ca.vertcat(*residuals)
    z = ca.vertcat(theta, offsets)
    fun = ca.Function("identify_residual", [z], [r, ca.jacobian(r, z)])
    best, r_opt, j_opt, iterations = _levenberg_marquardt(
        lambda v: tuple(np.array(w) for w in fun(v)),
        np.concatenate([np.ones(3), [g.response[0] / scale for g in logs]]), max_iter)
    m, p = j_opt.shape
    dof = m - p
    s2 = float(r_opt @ r_opt) / dof
    try:
        cov = s2 * np.linalg.inv(j_opt.T @ j_opt)
    except np.linalg.LinAlgError:
        raise IdentificationError("the log cannot tell a1, a2 and b0 apart (the fit's Jacobian is singular): record "
                                  "a step with the transient sampled") from None
    std_theta = np.sqrt(np.maximum(np.diag(cov)[:3], 0.0))
    half = stats.t.ppf(0.975, dof) * std_theta * ref
    values = best[:3] * ref
    nrmse, rho1, ljung = {}, {}, {}
    at = 0
    for g in logs:
        res = r_opt[at:at + g.time.size] * scale
        at += g.time.size
        nrmse[g.leg] = float(np.sqrt(np.mean(res**2)) / np.ptp(g.response))
        rho = _autocorrelation(res, min(_LAGS, g.time.size // 4))
        n = g.time.size
        q = n * (n + 2) * float(np.sum(rho**2 / (n - np.arange(1, rho.size + 1))))
        rho1[g.leg], ljung[g.leg] = float(rho[0]), float(stats.chi2.sf(q, rho.size))
    return CylinderFit(tuple(g.leg for g in logs), a0, float(values[0]), float(values[1]), float(values[2]),
                       dict(zip(_PARAMETERS, half.tolist())), dict(zip(_PARAMETERS, (std_theta * ref).tolist())),
                       {g.leg: float(best[3 + i] * scale) for i, g in enumerate(logs)}, nrmse,
                       float(np.sqrt(np.mean(r_opt**2)) * scale), rho1, ljung, m, iterations)


def _levenberg_marquardt(residual: Any, start: np.ndarray, max_iter: int,
                         tol: float = 1e-12) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """Minimise 0.5 ||r(z)||^2 by Levenberg-Marquardt (Gauss-Newton steps, damped while they do not
    reduce the sum): ``residual(z) -> (r (m, 1), J (m, n))``, the exact Jacobian (CasADi's).

    Returns
    -------
    z, r (m,), J (m, n), iterations

    Raises
    ------
    IdentificationError
        No convergence within ``max_iter`` iterations, or a parameter that leaves (0, inf).
    """
    z = np.asarray(start, dtype=float).copy()
    r, j = residual(z)
    r = r.ravel()
    cost = float(r @ r)
    damping = 1e-3
    for iteration in range(1, max_iter + 1):
        jtj, jtr = j.T @ j, j.T @ r
        diag = np.diag(np.diag(jtj)) + 1e-300
        while True:
            step = np.linalg.solve(jtj + damping * diag, -jtr)
            trial = z + step
            if np.all(trial[:3] > 0):
                r_new, j_new = residual(trial)
                r_new = r_new.ravel()
                new = float(r_new @ r_new)
                if np.isfinite(new) and new <= cost:
                    break
            damping *= 10.0
            if damping > 1e12:
                raise IdentificationError("the least-squares fit of eq. (16) found no descent (check the log: does "
                                          "each leg start at rest, is the response the command's leg?)")
        small = np.max(np.abs(step) / np.maximum(np.abs(trial), 1e-12)) < tol or cost - new <= tol * tol * cost
        z, r, j, cost = trial, r_new, j_new, new
        damping = max(damping / 10.0, 1e-12)
        if small:
            return z, r, j, iteration
    raise IdentificationError(f"the least-squares fit of eq. (16) did not converge in {max_iter} iterations; "
                              "check the log (each leg at rest at its start, the transient sampled)")


def _disagreement(per_leg: list[CylinderFit]) -> list[str]:
    """Warnings for each parameter whose per-leg estimates differ more than their standard errors
    allow (chi-square of the estimates about their weighted mean, 1 % level)."""
    from scipy import stats  # noqa: PLC0415

    if len(per_leg) < 2:
        return []
    out = []
    for name in _PARAMETERS:
        est = np.array([f.coefficient(name) for f in per_leg])
        sd = np.array([f.std[name] for f in per_leg])
        w = 1.0 / sd**2
        mean = float(np.sum(w * est) / np.sum(w))
        chi2 = float(np.sum(w * (est - mean) ** 2))
        p = float(stats.chi2.sf(chi2, est.size - 1))
        if p < 0.01:
            worst = int(np.argmax(np.abs(est - mean) / sd))
            out.append(f"the legs' {name} differ more than their intervals allow (chi-square p = {p:.2g}; leg "
                       f"{per_leg[worst].legs[0]} is {est[worst]:.6g} against the weighted mean {mean:.6g}): the "
                       "cylinders are not alike, so the pooled cylinder describes none of them well")
    return out


@dataclass(frozen=True)
class IdentifyResult(JsonResult):
    """What ``hexalign identify`` found and wrote.

    Attributes
    ----------
    measurements : str
    design_cylinder : dict of str to float
        The design's a0, a1, a2, b0 before.
    fit : CylinderFit
        The fit written (pooled over the log's legs, or ``--leg``'s).
    per_leg : tuple of CylinderFit
        Each leg's own fit (when the log has more than one leg).
    warnings : tuple of str
    written : str or None
        The identified design file.
    """

    SCHEMA = "hexalign.identify/1"
    measurements: str
    design_cylinder: dict[str, float]
    fit: CylinderFit
    per_leg: tuple[CylinderFit, ...]
    warnings: tuple[str, ...]
    written: str | None

    def _payload(self) -> dict[str, Any]:
        return {"measurements": self.measurements,
                "design_cylinder": {_KEYS[k]: v for k, v in self.design_cylinder.items()},
                "fit": self.fit.to_dict(), "per_leg": [f.to_dict() for f in self.per_leg],
                "warnings": list(self.warnings), "written": self.written}


def _with_cylinder(text: str, fit: CylinderFit, source: str) -> str:
    """The design file's text with ``[actuator]``'s a0..b0 replaced by the fit's."""
    lines = text.splitlines()
    start = next((i for i, line in enumerate(lines) if re.match(r"^\s*\[actuator\]", line)), None)
    if start is None:
        raise IdentificationError("identify: the design file has no [actuator] section to write the cylinder into")
    end = next((i for i in range(start + 1, len(lines)) if re.match(r"^\s*\[", lines[i])), len(lines))
    values = {"a0": fit.a0, "a1": fit.a1, "a2": fit.a2, "b0": fit.b0}
    done = set()
    for i in range(start + 1, end):
        for name, key in _KEYS.items():
            if re.match(rf"^\s*{key}\s*=", lines[i]):
                note = (f"   # hexalign identify: {source}, 95 % interval +- {fit.interval[name]:.4g}"
                        if name in fit.interval else "   # hexalign identify: kept (G's scale)")
                lines[i] = f"{key} = {values[name]!r}{note}"
                done.add(name)
    if done != set(_KEYS):
        raise IdentificationError(f"identify: the design's [actuator] lacks {sorted(set(_KEYS) - done)}")
    return "\n".join(lines) + "\n"


def identify(design: Design, measurements: str | Path, out: str | Path | None = None,
                    leg: int | None = None) -> IdentifyResult:
    """Identify the cylinder from ``measurements`` (module docstring) and write ``out``: the design
    with the identified cylinder (loaded back first; nothing written on any error).

    Parameters
    ----------
    design : Design
    measurements : str or Path
        The command/response log (CSV).
    out : str or Path, optional
        The identified design file (TOML).
    leg : int, optional
        Fit and write only this leg's cylinder (default: pooled over the log's legs).

    Raises
    ------
    IdentificationError, HexalignError
        A bad log (row and column named), a fit that fails, an unwritable ``out``, a design that
        would not load.
    """
    if out is not None:
        folder = Path(out).parent
        if not folder.is_dir():
            raise HexalignError(f"identify: --out {out}: the folder {folder} does not exist")
        if Path(out).suffix.lower() != ".toml":
            raise HexalignError(f"identify: --out {out}: a design file ends in .toml")
    logs = read_step_log(measurements)
    if leg is not None:
        chosen = [g for g in logs if g.leg == leg]
        if not chosen:
            raise HexalignError(f"identify: --leg {leg}: the log has legs {[g.leg for g in logs]} only")
        logs = chosen
    act = design.actuator
    fit = fit_cylinder(logs, act)
    per_leg = tuple(fit_cylinder([g], act) for g in logs) if len(logs) > 1 else ()
    warnings = _disagreement(list(per_leg))
    for g, p in fit.ljung_box_p.items():
        if p < 0.01:
            warnings.append(f"leg {g}: the residuals are correlated (Ljung-Box p = {p:.2g}, lag-1 "
                            f"{fit.autocorrelation_lag1[g]:+.2f}): dynamics the second-order model misses, or "
                            "coloured noise")
    text = None
    if out is not None:
        text = _with_cylinder(Path(str(design.source)).read_text(), fit, Path(measurements).name)
        with tempfile.TemporaryDirectory() as scratch:          # the design to be written must load
            check = Path(scratch, Path(out).name)
            check.write_text(text)
            try:
                loaded = load_design(check)
            except DesignError as exc:
                shown = str(exc).replace(str(check), str(out))
                raise HexalignError(f"identify: the identified design would not load: {shown}") from None
            back = loaded.actuator
            if not np.allclose([back.a0, back.a1, back.a2, back.b0], [fit.a0, fit.a1, fit.a2, fit.b0], rtol=1e-12):
                raise HexalignError("identify: the identified design does not load back with the fitted cylinder")
        try:
            atomic_write_text(Path(out), text)
        except OSError as exc:
            raise HexalignError(f"identify: --out {out}: cannot write it ({exc.strerror or exc})") from None
    return IdentifyResult(str(measurements), {"a0": act.a0, "a1": act.a1, "a2": act.a2, "b0": act.b0}, fit, per_leg,
                          tuple(warnings), str(out) if text is not None else None)
