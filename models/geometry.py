"""Stewart-platform and workpiece geometry: attachment points, frames, poses.

Poses are 6-vectors ``(x, y, z, phi, theta, psi)`` in m and rad; the rotation is
ZYX Euler as eq. (1) of the paper, ``R = Rz(psi) @ Ry(theta) @ Rx(phi)``.
Every function here is vectorised over leading batch axes.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from .fingerprint import fingerprint

__all__ = ["TwoPlatforms", 
    "cross",
    "StewartGeometry",
    "WorkpieceGeometry",
    "crossed_layout",
    "rotation_zyx",
    "euler_zyx",
    "euler_rate_matrix", "euler_rate_matrix_dot",
    "pose_to_transform",
    "transform_to_pose",
]


def _frozen(array: Any) -> np.ndarray:
    out = np.array(array, dtype=float)
    out.setflags(write=False)
    return out


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a x b`` over the last axis (3) of broadcastable arrays: ``np.cross``'s arithmetic, without its
    axis handling (which costs ~50 us a call, five calls per step of the rigid-drive loop)."""
    a1, a2, a3 = a[..., 0], a[..., 1], a[..., 2]
    b1, b2, b3 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a2 * b3 - a3 * b2, a3 * b1 - a1 * b3, a1 * b2 - a2 * b1], axis=-1)


def rotation_zyx(angles: np.ndarray) -> np.ndarray:
    """Rotation matrix of eq. (1) from ZYX Euler angles.

    Parameters
    ----------
    angles : ndarray, shape (..., 3)
        ``(phi, theta, psi)`` about x, y, z in rad.

    Returns
    -------
    ndarray, shape (..., 3, 3)
        ``Rz(psi) @ Ry(theta) @ Rx(phi)``.
    """
    angles = np.asarray(angles, dtype=float)
    cf, sf = np.cos(angles[..., 0]), np.sin(angles[..., 0])
    ct, st = np.cos(angles[..., 1]), np.sin(angles[..., 1])
    cp, sp = np.cos(angles[..., 2]), np.sin(angles[..., 2])
    out = np.empty(angles.shape[:-1] + (3, 3))
    out[..., 0, 0] = ct * cp
    out[..., 0, 1] = -cf * sp + sf * st * cp
    out[..., 0, 2] = sf * sp + cf * st * cp
    out[..., 1, 0] = ct * sp
    out[..., 1, 1] = cf * cp + sf * st * sp
    out[..., 1, 2] = -sf * cp + cf * st * sp
    out[..., 2, 0] = -st
    out[..., 2, 1] = sf * ct
    out[..., 2, 2] = cf * ct
    return out


def euler_rate_matrix(angles: np.ndarray) -> np.ndarray:
    """E (..., 3, 3) with ``omega = E @ (phi', theta', psi')`` for R of eq. (1); omega in the fixed frame."""
    angles = np.asarray(angles, dtype=float)
    ct_, st = np.cos(angles[..., 1]), np.sin(angles[..., 1])
    cp, sp = np.cos(angles[..., 2]), np.sin(angles[..., 2])
    out = np.zeros(angles.shape[:-1] + (3, 3))
    out[..., 0, 0], out[..., 0, 1] = ct_ * cp, -sp
    out[..., 1, 0], out[..., 1, 1] = ct_ * sp, cp
    out[..., 2, 0], out[..., 2, 2] = -st, 1.0
    return out


def euler_rate_matrix_dot(angles: np.ndarray, rates: np.ndarray) -> np.ndarray:
    """dE/dt (..., 3, 3) of :func:`euler_rate_matrix` at ``angles`` moving at ``rates`` (rad, rad/s), closed form."""
    angles, rates = np.asarray(angles, dtype=float), np.asarray(rates, dtype=float)
    ct_, st = np.cos(angles[..., 1]), np.sin(angles[..., 1])
    cp, sp = np.cos(angles[..., 2]), np.sin(angles[..., 2])
    dt, dp = rates[..., 1], rates[..., 2]
    out = np.zeros(np.broadcast_shapes(angles.shape, rates.shape)[:-1] + (3, 3))
    out[..., 0, 0], out[..., 0, 1] = -st * cp * dt - ct_ * sp * dp, -cp * dp
    out[..., 1, 0], out[..., 1, 1] = -st * sp * dt + ct_ * cp * dp, -sp * dp
    out[..., 2, 0] = -ct_ * dt
    return out


def euler_zyx(rotation: np.ndarray) -> np.ndarray:
    """ZYX Euler angles ``(phi, theta, psi)`` in rad of a rotation matrix (..., 3, 3).

    The branch is the one with ``|theta| <= pi/2``, which is the one used
    throughout the workbench (the platforms never tilt by 90 degrees).
    """
    rotation = np.asarray(rotation, dtype=float)
    phi = np.arctan2(rotation[..., 2, 1], rotation[..., 2, 2])
    theta = np.arcsin(np.clip(-rotation[..., 2, 0], -1.0, 1.0))
    big_phi = np.arctan2(rotation[..., 1, 0], rotation[..., 0, 0])
    return np.stack([phi, theta, big_phi], axis=-1)


def pose_to_transform(pose: np.ndarray) -> np.ndarray:
    """Homogeneous transform (..., 4, 4) of a pose (..., 6) in m and rad."""
    pose = np.asarray(pose, dtype=float)
    out = np.zeros(pose.shape[:-1] + (4, 4))
    out[..., :3, :3] = rotation_zyx(pose[..., 3:])
    out[..., :3, 3] = pose[..., :3]
    out[..., 3, 3] = 1.0
    return out


def transform_to_pose(transform: np.ndarray) -> np.ndarray:
    """Pose (..., 6) in m and rad of a homogeneous transform (..., 4, 4)."""
    transform = np.asarray(transform, dtype=float)
    return np.concatenate([transform[..., :3, 3], euler_zyx(transform[..., :3, :3])], axis=-1)


def crossed_layout(radius: float, separation: float, first_pair_centre: float) -> np.ndarray:
    """Attachment points of one ring: three pairs, 120 degrees apart.

    Parameters
    ----------
    radius : float
        Circle radius, m.
    separation : float
        Angle between the two points of a pair, rad (alpha or beta).
    first_pair_centre : float
        Polar angle of the first pair's centre, rad.

    Returns
    -------
    ndarray, shape (6, 3)
        Points in the ring's frame, z = 0; points ``2k`` (at the pair centre
        minus half the separation) and ``2k+1`` (plus half) form pair k.
    """
    centres = first_pair_centre + np.arange(3) * 2.0 * np.pi / 3.0
    half = 0.5 * separation
    angles = np.stack([centres - half, centres + half], axis=-1).reshape(6)
    return np.stack([radius * np.cos(angles), radius * np.sin(angles), np.zeros(6)], axis=-1)


@dataclass(frozen=True)
class StewartGeometry:
    """Geometry of one 6-UCU Stewart platform.

    Attributes
    ----------
    moving_points : ndarray, shape (6, 3)
        U-joint centres a_i on the moving platform, in {P}, m.
    fixed_points : ndarray, shape (6, 3)
        U-joint centres b_i on the fixed platform, in {B}, m.
    home_height : float
        Height of {P} over {B} at home, m.
    stroke_min, stroke_max : float
        Allowed cylinder extension window relative to the home leg length, m
        (``stroke_min < 0 < stroke_max``).
    """

    moving_points: np.ndarray
    fixed_points: np.ndarray
    home_height: float
    stroke_min: float
    stroke_max: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "moving_points", _frozen(self.moving_points))
        object.__setattr__(self, "fixed_points", _frozen(self.fixed_points))
        if self.moving_points.shape != (6, 3) or self.fixed_points.shape != (6, 3):
            raise ValueError("moving_points and fixed_points must have shape (6, 3)")

    @classmethod
    def from_layout(cls, moving_radius: float, fixed_radius: float, alpha: float, beta: float,
                    moving_pair_centre: float, home_height: float, stroke_min: float,
                    stroke_max: float) -> "StewartGeometry":
        """Crossed layout (docs/readings.md §2): every moving pair is split between two fixed pairs.

        The moving pairs are centred at ``moving_pair_centre + k*120deg`` with
        separation alpha, the fixed pairs half-way between them (60 degrees
        earlier) with separation beta. Leg ``2k`` (0-based) joins the earlier moving
        point of pair k to the later point of the fixed pair before it; leg ``2k+1``
        the later moving point to the earlier point of the fixed pair after it. For
        alpha = 20 deg, beta = 30 deg and a first centre of 90 deg this is
        a_i at 80, 100, 200, 220, 320, 340 deg and b_i at 45, 135, 165, 255, 285, 15 deg.
        All arguments in m and rad.
        """
        moving = crossed_layout(moving_radius, alpha, moving_pair_centre)
        fixed = crossed_layout(fixed_radius, beta, moving_pair_centre - np.pi / 3.0)
        # crossed pairing: shift the fixed ring by one point so that each moving
        # pair is split between the two fixed pairs beside it
        fixed = np.roll(fixed, -1, axis=0)
        return cls(moving, fixed, home_height, stroke_min, stroke_max)

    @property
    def home_pose(self) -> np.ndarray:
        """Home pose (6,) of {P} in {B}: straight above the base at ``home_height``."""
        return np.array([0.0, 0.0, self.home_height, 0.0, 0.0, 0.0])

    @property
    def home_lengths(self) -> np.ndarray:
        """Leg lengths (6,) at home, m."""
        legs = self.moving_points + self.home_pose[:3] - self.fixed_points
        return np.linalg.norm(legs, axis=-1)

    def cache_key(self) -> bytes:
        """Bytes that identify this geometry, from all its fields (for caches of compiled functions)."""
        return fingerprint(self).encode()          # every field: a new one cannot be left out


@dataclass(frozen=True)
class WorkpieceGeometry:
    """The workpiece box, its attachment frames and the world placement of both bases.

    Attributes
    ----------
    size : ndarray, shape (3,)
        Box edge lengths, m.
    home_centre : ndarray, shape (3,)
        Box centre in {W} at home, m (orientation: aligned with {W}).
    primary_attachment, secondary_attachment : ndarray, shape (3,)
        Origins of the attachment frames in the workpiece frame, m; the frames
        are aligned with the workpiece and coincide with the platforms' {P}.
    primary_base, secondary_base : ndarray, shape (3,)
        Origins of the fixed frames {B} in {W}, m (aligned with {W}).
    """

    size: np.ndarray
    home_centre: np.ndarray
    primary_attachment: np.ndarray
    secondary_attachment: np.ndarray
    primary_base: np.ndarray
    secondary_base: np.ndarray

    def __post_init__(self) -> None:
        for name in ("size", "home_centre", "primary_attachment", "secondary_attachment",
                     "primary_base", "secondary_base"):
            object.__setattr__(self, name, _frozen(getattr(self, name)))

    @property
    def home_pose(self) -> np.ndarray:
        """Workpiece pose (6,) in {W} at home."""
        return np.concatenate([self.home_centre, np.zeros(3)])

    def platform_poses(self, workpiece_pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Poses of the primary's and the secondary's {P} in their own {B}.

        Parameters
        ----------
        workpiece_pose : ndarray, shape (..., 6)
            Workpiece frame in {W}, m and rad.

        Returns
        -------
        primary, secondary : ndarray, shape (..., 6)
            Moving-platform poses that carry the workpiece rigidly at that pose.
        """
        t_wp = pose_to_transform(workpiece_pose)
        out = []
        for attachment, base in ((self.primary_attachment, self.primary_base),
                                 (self.secondary_attachment, self.secondary_base)):
            t_att = np.eye(4)
            t_att[:3, 3] = attachment
            t_base_inv = np.eye(4)
            t_base_inv[:3, 3] = -base
            out.append(transform_to_pose(t_base_inv @ t_wp @ t_att))
        return out[0], out[1]

    @property
    def bushing_attachment(self) -> np.ndarray:
        """X (4, 4): the bushing's attachment frame (where the secondary's {P} sits when the bushing
        is relaxed) in the primary's {P}, m; the workpiece is welded to the primary, so X is fixed."""
        x = np.eye(4)
        x[:3, 3] = self.secondary_attachment - self.primary_attachment
        return x

    def workpiece_pose_from_primary(self, primary_pose: np.ndarray) -> np.ndarray:
        """Workpiece pose (..., 6) in {W} from the primary's {P} pose (..., 6) in its {B}."""
        t_base = np.eye(4)
        t_base[:3, 3] = self.primary_base
        t_att_inv = np.eye(4)
        t_att_inv[:3, 3] = -self.primary_attachment
        return transform_to_pose(t_base @ pose_to_transform(primary_pose) @ t_att_inv)


class TwoPlatforms:
    """What the cell (:class:`hexalign.design.cell.Cell`) and the loop model share about the two
    platforms: each one's geometry (``secondary_geometry`` None: the primary's) and whether both comply
    (``primary_gains`` set: shared impedance). A base of frozen dataclasses that have those fields."""

    geometry: StewartGeometry
    secondary_geometry: StewartGeometry | None
    primary_gains: Any

    def __post_init__(self) -> None:
        if self.secondary_geometry is None:
            object.__setattr__(self, "secondary_geometry", self.geometry)

    @property
    def geometries(self) -> tuple[StewartGeometry, StewartGeometry]:
        """The primary's and the secondary's geometry."""
        return self.geometry, self.secondary_geometry

    @property
    def shared(self) -> bool:
        """Whether both platforms comply (shared impedance)."""
        return self.primary_gains is not None
