"""The two connections of the workpiece (paper Sect. 4.1, Table 2): a weld to the primary's
moving platform and a bushing to the secondary's.

The bushing is an explicit spring-damper wrench of the relative pose and twist of its two
frames (not a second rigid constraint, which would make the internal force an artefact of
the constraint solver): ``F = -K delta - D delta_dot - preload`` in the bushing frame, delta the
pose of the platform frame relative to the workpiece's attachment frame (translation,
rotation vector), delta_dot the relative twist, both in the attachment frame.

The grasp map and the split of the two platforms' wrenches on the workpiece into the part that
moves it and the internal part (:func:`split_wrenches`) serve the leg-force observer
(:mod:`models.observer`).
"""

from __future__ import annotations

import numpy as np

__all__ = ["rotation_vector", "bushing_wrench", "transport", "grasp_map", "split_wrenches", "LOAD_SHARES"]

LOAD_SHARES = ("plant", "moore-penrose")


def rotation_vector(rot: np.ndarray) -> np.ndarray:
    """Rotation vectors (..., 3) of rotation matrices (..., 3, 3)."""
    vee = 0.5 * np.stack([rot[..., 2, 1] - rot[..., 1, 2], rot[..., 0, 2] - rot[..., 2, 0],
                          rot[..., 1, 0] - rot[..., 0, 1]], axis=-1)
    sin = np.linalg.norm(vee, axis=-1, keepdims=True)
    cos = 0.5 * (np.trace(rot, axis1=-2, axis2=-1)[..., None] - 1.0)
    angle = np.arctan2(sin, cos)
    factor = np.where(sin > 1e-12, angle / np.where(sin > 1e-12, sin, 1.0), 1.0)
    return vee * factor


def bushing_wrench(relative_pose: np.ndarray, relative_twist: np.ndarray, stiffness: np.ndarray,
                   damping: np.ndarray, preload: np.ndarray | None = None) -> np.ndarray:
    """Bushing wrench (..., 6) on the platform side, N and N m, in the bushing frame.

    Parameters
    ----------
    relative_pose : ndarray (..., 6)
        Translation (m) and rotation vector (rad) of the platform frame in the attachment frame.
    relative_twist : ndarray (..., 6)
        Relative linear (m/s) and angular (rad/s) velocity, attachment-frame axes.
    stiffness, damping : ndarray (6,)
        Table 2 in SI (N/m, N m/rad; N s/m, N m s/rad).
    preload : ndarray (6,), optional
    """
    out = -np.asarray(stiffness) * relative_pose - np.asarray(damping) * relative_twist
    return out if preload is None else out - np.asarray(preload)


def transport(wrench: np.ndarray, arm: np.ndarray) -> np.ndarray:
    """The same wrench (..., 6) about a new point: force unchanged, moment ``m + arm x f``.

    ``arm`` (..., 3), m: from the new point to the old one (same axes as the wrench).
    """
    wrench = np.asarray(wrench, dtype=float)
    return np.concatenate([wrench[..., :3], wrench[..., 3:] + np.cross(arm, wrench[..., :3])], axis=-1)


def grasp_map(centre: np.ndarray, points: np.ndarray) -> np.ndarray:
    """G (6, 6k): wrenches applied at k grasp points (k, 3) -> resultant about ``centre`` (3,).

    All in the same (world) axes, m; block i is ``[[I, 0], [skew(p_i - c), I]]``.
    """
    points = np.atleast_2d(np.asarray(points, dtype=float))
    out = np.zeros((6, 6 * len(points)))
    for i, p in enumerate(points):
        r = p - np.asarray(centre, dtype=float)
        block = out[:, 6 * i:6 * i + 6]
        block[[0, 1, 2, 3, 4, 5], [0, 1, 2, 3, 4, 5]] = 1.0
        block[3:, :3] = [[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]]      # skew(p_i - c)
    return out


def split_wrenches(wrenches: np.ndarray, centre: np.ndarray, points: np.ndarray,
                   share: str = "plant") -> tuple[np.ndarray, np.ndarray]:
    """Split two grasp wrenches on the workpiece into the resultant and the internal part.

    ``w = G# G w + (I - G# G) w``: the second term lies in the null space of the grasp map G
    (it does not move the workpiece). Which generalised inverse G# is the question: it fixes
    how the resultant is shared, and so what is called internal.

    - ``"plant"``: the load distribution the weld-and-bushing plant itself has under
      synchronized motion (no preload): the weld carries everything, ``G# = [G1^-1; 0]``, and
      the internal part at the secondary grasp is the secondary's whole wrench. It is
      squeeze-free by construction for this plant, and it is eq. 18's reading (F_sync = 0).
    - ``"moore-penrose"``: ``G# = G^+``. It splits even a static weight between the grasps and
      calls the rest internal, so a workpiece held at rest by the weld alone shows a large
      "internal" shear couple; it also mixes N and N m in one norm (the split changes with the
      length unit). Kept for comparison, not used by the loop.

    Parameters
    ----------
    wrenches : ndarray (2, 6)
        Force (N) and moment (N m) of each platform on the workpiece at its grasp point, world axes.
    centre : ndarray (3,)
        Workpiece frame origin, m (world).
    points : ndarray (2, 3)
        Grasp points (primary, secondary), m (world).

    Returns
    -------
    resultant : ndarray (6,)
        G w, about ``centre`` (it moves the workpiece: m (a - g) and the moment balance).
    internal : ndarray (2, 6)
        ``(I - G# G) w`` at each grasp point.
    """
    if share not in LOAD_SHARES:
        raise ValueError(f"share must be one of {LOAD_SHARES}, got {share!r}")
    g = grasp_map(centre, points)
    w = np.asarray(wrenches, dtype=float).reshape(12)
    resultant = g @ w
    if share == "plant":
        g_sharp = np.vstack([np.linalg.inv(g[:, :6]), np.zeros((6, 6))])
    else:
        g_sharp = np.linalg.pinv(g)
    internal = w - g_sharp @ resultant
    return resultant, internal.reshape(2, 6)
