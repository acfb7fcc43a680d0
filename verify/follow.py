"""The secondary's reaction after a protective stop's trip: it follows the primary's measured pose
through the workpiece geometry (docs/readings.md §38).

After the trip the secondary no longer reads its planned poses. Its command is the pose at which the
bushing would carry the planned (synchronized) deformation against the workpiece as the primary's
*measured* leg extensions place it: FK of the primary's extensions, the welded workpiece from that
pose, its attachment frame, then the planned relative pose ``-F_sync / K_b`` on top. The admittance's
compensation is dropped (the command itself relieves the part), so a loop that oscillates through its
admittance stops oscillating, and a jammed primary leg that tilts the part takes the secondary with it.

The extensions followed are the primary's *expected* ones (its cylinder model G(z) driven by the
controllers' commands, anchored at the trip) plus the measured departure from them, split in two
(:class:`FollowedExtensions`): beyond :data:`FAST_DEPARTURE` the departure passes at once (a jammed leg,
one that stopped); within it, through a first-order low-pass at :data:`FOLLOW_CORNER`. On the multibody
plant, following every micrometre of the primary's legs closes a loop through its compliant screws (the
bushing's force moves the primary's legs, the secondary follows them and changes that force) that rang
at 77 Hz near the trip level; the low-pass opens it where it rang, and at rest the followed extensions
are the measured ones again.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from ..models.geometry import StewartGeometry, WorkpieceGeometry, pose_to_transform, transform_to_pose
from ..models.kinematics import forward_kinematics
from ..synthesis.compensation import CylinderBank
from .plants import LoopError

__all__ = ["FAST_DEPARTURE", "FOLLOW_CORNER", "FollowPrimary", "FollowedExtensions"]

FAST_DEPARTURE = 2e-5
"""m: the part of a primary leg's departure from its cylinder model that the follower smooths. The
multibody plant's healthy legs depart from G(z) by up to 20 um in the design's runs with admittance
(:data:`verify.leg_faults.RESIDUAL_FLOOR`); the rigid-drive plant's legs are G(z) and depart by nothing.
A jammed leg departs by millimetres and is followed at once beyond this."""
FOLLOW_CORNER = 20.0
"""Hz: the corner of the low-pass of the small departures: a quarter of the 77 Hz at which the
follower's loop rang on the multibody plant, and fast enough that the secondary settles with the part
within 0.1 s (docs/readings.md §38)."""


class FollowedExtensions:
    """The primary's extensions the follower takes (module docstring): the cylinder model's prediction
    plus the measured departure from it, the departure's first :data:`FAST_DEPARTURE` low-passed.

    Parameters
    ----------
    cylinder : tuple of ndarray
        The discrete cylinder G(z), (A (2, 2), B (2, 1)) with state [l, l'].
    runs : int
    period : float
        s.
    """

    def __init__(self, cylinder: tuple[np.ndarray, ...], runs: int, period: float) -> None:
        self.bank = CylinderBank.of(cylinder, 6)
        self.state = np.zeros((runs, 6, 2))          # G(z) of the primary's legs: extension m, rate m/s
        self.slow = np.zeros((runs, 6))              # the low-passed part of the departure, m
        self.gain = 1.0 - np.exp(-2.0 * np.pi * FOLLOW_CORNER * period)

    def begin(self, runs: np.ndarray, state: np.ndarray) -> None:
        """Anchor the runs ``runs`` (int indices or (R,) bool) at the trip: the model's ``state``
        (len(runs), 6, 2), extensions m and rates m/s, from the last good readings."""
        self.state[runs] = state
        self.slow[runs] = 0.0

    def followed(self, runs: np.ndarray, measured: np.ndarray) -> np.ndarray:
        """The extensions (len(runs), 6), m, the runs ``runs`` (int indices) follow this sample, from
        their primary's ``measured`` extensions (len(runs), 6), m (moves the low-pass on: once a sample)."""
        expected = self.state[runs, :, 0]
        departure = measured - expected
        small = np.clip(departure, -FAST_DEPARTURE, FAST_DEPARTURE)
        self.slow[runs] += self.gain * (small - self.slow[runs])
        return expected + (departure - small) + self.slow[runs]

    def advance(self, u: np.ndarray) -> None:
        """Move the model on by one period under the commands ``u`` (R, 12 or 6), m (the primary's first)."""
        self.state = self.bank.step(self.state, u[:, :6])


class FollowPrimary:
    """The secondary's target poses (R, 6) from the primary's measured extensions.

    Parameters
    ----------
    primary : StewartGeometry
    workpiece : WorkpieceGeometry
    stiffness : ndarray (6,)
        The bushing's stiffness, N/m and N m/rad (turns F_sync into the planned relative pose).
    start : ndarray (R, 6)
        The primary's start poses, m and rad: the first FK guess.
    cylinder : tuple of ndarray
        The discrete cylinder G(z) (:class:`FollowedExtensions`).
    period : float
        s.
    """

    def __init__(self, primary: StewartGeometry, workpiece: WorkpieceGeometry, stiffness: np.ndarray,
                 start: np.ndarray, cylinder: tuple[np.ndarray, ...], period: float) -> None:
        self.primary, self.workpiece, self.stiffness = primary, workpiece, np.asarray(stiffness, dtype=float)
        self.guess = np.array(start, dtype=float)
        self.extensions = FollowedExtensions(cylinder, len(self.guess), period)

    def secondary_pose(self, runs: np.ndarray, extension: np.ndarray, f_sync: np.ndarray, t: float,
                       labels: list[str]) -> np.ndarray:
        """Target poses (len(runs), 6), m and rad, of the secondary's {P} for the runs ``runs`` (int
        indices) from their primary's measured extensions ``extension`` (len(runs), 6), m (as
        :meth:`FollowedExtensions.followed` takes them: call once a sample per run), and the planned
        internal wrench ``f_sync`` (len(runs), 6), N and N m, at time ``t`` s.

        Raises
        ------
        LoopError
            When FK of the measured primary extensions does not converge (naming run and time).
        """
        extension = self.extensions.followed(runs, extension)
        fk = forward_kinematics(self.primary, self.primary.home_lengths + extension, guess=self.guess[runs])
        if not fk.all_converged:
            i = int(np.flatnonzero(~fk.converged)[0])
            raise LoopError(f"run '{labels[runs[i]]}' at t = {t:.3f} s: FK of the primary's measured legs "
                            f"(the secondary follows them after the protective stop) failed: {fk.reason[i]}")
        self.guess[runs] = fk.pose
        attachment = self.workpiece.platform_poses(self.workpiece.workpiece_pose_from_primary(fk.pose))[1]
        planned = -f_sync / self.stiffness                       # the planned relative pose (attachment frame)
        relative = np.zeros((len(runs), 4, 4))
        relative[:, :3, :3] = Rotation.from_rotvec(planned[:, 3:]).as_matrix()
        relative[:, :3, 3], relative[:, 3, 3] = planned[:, :3], 1.0
        return transform_to_pose(pose_to_transform(attachment) @ relative)
