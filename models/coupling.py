"""The two connections of the workpiece (paper Sect. 4.1, Table 2): a weld to the primary's
moving platform and a bushing to the secondary's.

The bushing is an explicit spring-damper wrench of the relative pose and twist of its two
frames (not a second rigid constraint, which would make the internal force an artefact of
the constraint solver): ``F = -K delta - D delta_dot - preload`` in the bushing frame, delta the
pose of the platform frame relative to the workpiece's attachment frame (translation,
rotation vector), delta_dot the relative twist, both in the attachment frame.
"""

from __future__ import annotations

import numpy as np

__all__ = ["rotation_vector", "bushing_wrench"]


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
