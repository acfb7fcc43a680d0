"""Figures of the report (matplotlib, Agg): loop shapes, leg tracking (Fig. 7), workpiece pose and
internal force over time (Fig. 8), the leg-force observer against the bushing, the stability map, the
suppression per cell, and the 10 mm step response. Each function returns PNG bytes."""

from __future__ import annotations

import io
from typing import Any

import matplotlib
import matplotlib.ticker  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

__all__ = ["loop_shapes", "leg_tracking", "workpiece_and_forces", "observer_vs_bushing", "stability_map_figure",
           "suppression_per_cell", "step_response_figure", "cell_3d"]


def _png(fig) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    plt.close(fig)
    return buf.getvalue()


def loop_shapes(freq: dict[str, np.ndarray], gamma: float) -> bytes:
    """|S|, |T|, |KS| against their bounds gamma/|W| over frequency."""
    fig, ax = plt.subplots(figsize=(7.5, 4.2))
    w = freq["omega"]
    for key, bound, colour, label in (("S", "bound_S", "C0", "S"), ("KS", "bound_KS", "C1", "KS"),
                                      ("T", "bound_T", "C2", "T")):
        ax.loglog(w, freq[key], color=colour, label=f"|{label}|")
        if bound in freq:
            ax.loglog(w, freq[bound], color=colour, ls="--", label=f"γ/|W| for {label}")
    ax.set_xlabel("frequency (rad/s)")
    ax.set_ylabel("magnitude")
    ax.set_title(f"Mixed-sensitivity loop shapes (γ = {gamma:.4f})")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8, ncol=2)
    return _png(fig)


def leg_tracking(time: np.ndarray, errors: dict[str, np.ndarray], spec_mm: float) -> bytes:
    """Fig. 7a-d: leg tracking errors (mm) of both platforms, with and without the leg step."""
    fig, axes = plt.subplots(2, 2, figsize=(10, 6), sharex=True, layout="constrained")
    panels = (("primary", "no step", 0, 0), ("primary", "step", 0, 1),
              ("secondary", "no step", 1, 0), ("secondary", "step", 1, 1))
    for platform, case, i, j in panels:
        ax = axes[i, j]
        err = errors[case][:, :6] if platform == "primary" else errors[case][:, 6:]
        ax.plot(time, err * 1e3, lw=0.8)
        ax.axhline(spec_mm, color="k", ls=":", lw=0.8)
        ax.axhline(-spec_mm, color="k", ls=":", lw=0.8)
        ax.set_title(f"({'abcd'[2 * i + j]}) {platform} legs, {case}", fontsize=9)
        ax.set_ylabel("leg error (mm)")
        ax.set_ylim(-max(1.0, 3 * spec_mm), max(1.0, 3 * spec_mm))
        ax.grid(alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel("time (s)")
    fig.suptitle("Leg tracking errors (Fig. 7), ±spec dotted", fontsize=10)
    return _png(fig)


_ATTITUDE = ("φ", "θ", "ψ")       # the ZYX Euler angles of the pose


def _pose_error(ax: Any, t: np.ndarray, with_: Any, without: Any, rows: slice, scale: Any,
                names: tuple[str, ...]) -> None:
    """Actual − planned pose components over time: with admittance bold, without faint."""
    for k, name in enumerate(names):
        col = rows.start + k
        ax.plot(t, scale(without.workpiece_pose[:, col] - without.workpiece_target[:, col]), lw=0.6, alpha=0.5,
                color=f"C{k}")
        ax.plot(t, scale(with_.workpiece_pose[:, col] - with_.workpiece_target[:, col]), lw=1.0, color=f"C{k}",
                label=name)


def _wrench(ax: Any, t: np.ndarray, record: Any, first: int, names: tuple[str, ...], lw: float = 1.0) -> None:
    for k, name in enumerate(names):
        ax.plot(t, record.internal_force[:, first + k], lw=lw, color=f"C{k}", label=name)


def workpiece_and_forces(record_with: Any, record_without: Any) -> bytes:
    """Fig. 8: the workpiece's pose error (actual − planned) and the internal force and moment, with
    admittance and, in panels of their own (they are orders of magnitude larger), without it."""
    t = record_with.time
    fig, axes = plt.subplots(3, 2, figsize=(10, 8.4), sharex=True, layout="constrained")
    _pose_error(axes[0, 0], t, record_with, record_without, slice(0, 3), lambda v: v * 1e3, ("x", "y", "z"))
    _pose_error(axes[0, 1], t, record_with, record_without, slice(3, 6), np.rad2deg, _ATTITUDE)
    _wrench(axes[1, 0], t, record_with, 0, ("Fx", "Fy", "Fz"))
    _wrench(axes[1, 1], t, record_with, 3, ("Mx", "My", "Mz"))
    _wrench(axes[2, 0], t, record_without, 0, ("Fx", "Fy", "Fz"), lw=0.8)
    _wrench(axes[2, 1], t, record_without, 3, ("Mx", "My", "Mz"), lw=0.8)
    titles = ("(a) position error, actual − planned (mm): with admittance bold, without faint",
              "(b) attitude error, actual − planned (deg): with admittance bold, without faint",
              "(c) internal force with admittance (N)", "(d) internal moment with admittance (N m)",
              "(e) internal force without admittance (N)", "(f) internal moment without admittance (N m)")
    for ax, title in zip(axes.ravel(), titles):
        ax.set_title(title, fontsize=8.5)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7.5, loc="best")
        ax.yaxis.set_major_locator(matplotlib.ticker.MaxNLocator(6))
    for ax in axes[2]:
        ax.set_xlabel("time (s)")
    return _png(fig)


def observer_vs_bushing(record: Any) -> bytes:
    """The internal force and moment of a legs-driven run: bushing reading and the observer's estimate."""
    t = record.time
    fig, axes = plt.subplots(2, 3, figsize=(11, 5.5), sharex=True)
    names = ("Fx (N)", "Fy (N)", "Fz (N)", "Mx (N m)", "My (N m)", "Mz (N m)")
    for k, ax in enumerate(axes.ravel()):
        ax.plot(t, record.internal_force[:, k], lw=1.6, color="C0", label="bushing")
        ax.plot(t, record.internal_force_estimate[:, k], lw=0.4, color="C1", alpha=0.8, label="observer (legs)")
        ax.set_title(names[k], fontsize=9)
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=8)
    for ax in axes[1]:
        ax.set_xlabel("time (s)")
    fig.suptitle("Internal force F_in: bushing reading and the leg-force observer (which drives the admittance)",
                 fontsize=10)
    return _png(fig)


def stability_map_figure(points: list[dict[str, Any]]) -> bytes:
    """The multibody certificate over servo-screw stiffness and load: the largest spectral radius of the
    sampled loop met along the motions, certified points filled."""
    fig, ax = plt.subplots(figsize=(7.5, 4.0), layout="constrained")
    loads = sorted({p["load"] for p in points}, key=lambda name: min(q["mass_kg"] for q in points if q["load"] == name))
    for k, load in enumerate(loads):
        mine = sorted((p for p in points if p["load"] == load), key=lambda p: p["servo_stiffness_N_per_mm"])
        x = [p["servo_stiffness_N_per_mm"] for p in mine]
        y = [p["spectral_radius"] for p in mine]
        ax.semilogx(x, y, color=f"C{k}", lw=1.0, label=f"{load} ({mine[0]['mass_kg']:g} kg)")
        for p in mine:
            ax.plot(p["servo_stiffness_N_per_mm"], p["spectral_radius"], "o", color=f"C{k}",
                    mfc=f"C{k}" if p["certified"] else "white")
    ax.axhline(1.0, color="k", ls=":", lw=0.8)
    ax.margins(x=0.06, y=0.12)           # the end points inside the axes, not on their frame
    ax.set_xlabel("servo-screw stiffness (N/mm)")
    ax.set_ylabel("largest spectral radius along the motions")
    ax.set_title("Stability map of the multibody certificate (filled: certified; dotted: |z| = 1)", fontsize=9)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    return _png(fig)


def suppression_per_cell(conditions: list[dict[str, Any]], spec_percent: float) -> bytes:
    """Table 7 as a picture: per condition and component the mean suppression over the seeds (bar) and
    the worst seed (marker), against the spec."""
    fig, ax = plt.subplots(figsize=(10, 4.0))
    axes_names = ("Fx", "Fy", "Fz", "Mx", "My", "Mz")
    width = 0.8 / len(axes_names)
    for j, name in enumerate(axes_names):
        x = np.arange(len(conditions)) + (j - 2.5) * width
        mean = [c["suppression_percent"][name] for c in conditions]
        worst = [c["suppression_percent_worst"][name] for c in conditions]
        ax.bar(x, mean, width, color=f"C{j}", label=name)
        ax.plot(x, worst, "v", color="k", ms=3)
    ax.axhline(spec_percent, color="k", ls=":", lw=0.8)
    ax.set_xticks(np.arange(len(conditions)), [str(c["id"]) for c in conditions])
    low = min(min(c["suppression_percent_worst"].values()) for c in conditions)
    ax.set_ylim(min(low, spec_percent) - 3, 100)
    ax.set_xlabel("condition")
    ax.set_ylabel("suppression (%)")
    ax.set_title("Internal force-moment suppression per cell: mean over seeds (bars), worst seed (▼), spec dotted",
                 fontsize=9)
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    ax.grid(axis="y", alpha=0.3)
    return _png(fig)


def step_response_figure(time: np.ndarray, responses: dict[str, np.ndarray], size_mm: float, spec_mm: float) -> bytes:
    """The sampled position loop's response (mm) to an output step of ``size_mm`` on one leg, per
    controller, with the leg-length spec band."""
    fig, (ax, zoom) = plt.subplots(1, 2, figsize=(10, 3.8))
    for label, y in responses.items():
        ax.plot(time * 1e3, y * 1e3, label=label)
        zoom.plot(time * 1e3, y * 1e3, label=label)
    for a in (ax, zoom):
        a.axhline(spec_mm, color="k", ls=":", lw=0.8)
        a.axhline(-spec_mm, color="k", ls=":", lw=0.8)
        a.set_xlabel("time after the step (ms)")
        a.grid(alpha=0.3)
    ax.set_ylabel("leg error (mm)")
    ax.set_title(f"{size_mm:g} mm output step on one leg (sampled loop)", fontsize=9)
    zoom.set_ylim(-5 * spec_mm, 5 * spec_mm)
    zoom.set_title(f"zoom on the ±{spec_mm:g} mm spec", fontsize=9)
    ax.legend(fontsize=8)
    return _png(fig)


def cell_3d(geometry: Any, workpiece: Any, poses: dict[str, np.ndarray]) -> bytes:
    """The cell in 3-D in {W} (mm): both platforms (fixed and moving hexagons, the six legs) and the
    workpiece box, at each workpiece pose of ``poses`` (label -> pose (6,), m and rad; the first solid,
    the others faint). ``geometry``: both platforms' StewartGeometry, or the pair (primary, secondary)."""
    from ..models.geometry import pose_to_transform  # noqa: PLC0415

    fig = plt.figure(figsize=(9, 6))
    ax = fig.add_subplot(projection="3d")
    corners = np.array([[i, j, k] for i in (-0.5, 0.5) for j in (-0.5, 0.5) for k in (-0.5, 0.5)]) * workpiece.size
    edges = [(a, b) for a in range(8) for b in range(a + 1, 8) if bin(a ^ b).count("1") == 1]
    for n, (label, pose) in enumerate(poses.items()):
        alpha, colour = (1.0, "C3") if n == 0 else (0.35, f"C{n % 9 + 4}")
        t_wp = pose_to_transform(pose)
        box = corners @ t_wp[:3, :3].T + t_wp[:3, 3]
        for a, b in edges:
            ax.plot(*(box[[a, b]] * 1e3).T, color=colour, alpha=alpha, lw=1.2, label=label if (a, b) == edges[0] else None)
        pair = tuple(geometry) if isinstance(geometry, (tuple, list)) else (geometry, geometry)
        for own, base, platform_pose in zip(pair, (workpiece.primary_base, workpiece.secondary_base),
                                            workpiece.platform_poses(pose)):
            t_p = pose_to_transform(platform_pose)
            fixed = own.fixed_points + base
            moving = own.moving_points @ t_p[:3, :3].T + t_p[:3, 3] + base
            for ring, shade in ((fixed, "0.4"), (moving, colour)):
                closed = np.vstack([ring, ring[:1]]) * 1e3
                ax.plot(*closed.T, color=shade, alpha=alpha, lw=1.0)
            for leg in range(6):
                ax.plot(*(np.vstack([fixed[leg], moving[leg]]) * 1e3).T, color="C0", alpha=alpha, lw=0.8)
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    ax.set_zlabel("z (mm)")
    ax.set_title("The cell in {W}: both platforms and the workpiece at home (solid) and at each target", fontsize=9)
    ax.legend(fontsize=8, loc="upper left")
    try:
        ax.set_box_aspect(np.ptp(np.array(ax.get_w_lims()).reshape(3, 2), axis=1))
    except (AttributeError, ValueError):
        pass
    return _png(fig)
