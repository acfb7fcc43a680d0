"""The secondary's reaction after a protective stop's trip: it follows the primary's measured pose
through the workpiece geometry (docs/readings.md §38).

After the trip the secondary no longer reads its planned poses. Its command is the pose at which the
bushing would carry the planned (synchronized) deformation against the workpiece as the primary's
*measured* leg extensions place it: FK of the primary's extensions, the welded workpiece from that
pose, its attachment frame, then the planned relative pose ``-F_sync / K_b`` on top. The admittance's
compensation is dropped (the command itself relieves the part), so a loop that oscillates through its
admittance stops oscillating, and a jammed primary leg that tilts the part takes the secondary with it.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from ..models.geometry import StewartGeometry, WorkpieceGeometry, pose_to_transform, transform_to_pose
from ..models.kinematics import forward_kinematics
from .plants import LoopError

__all__ = ["FollowPrimary"]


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
    """

    def __init__(self, primary: StewartGeometry, workpiece: WorkpieceGeometry, stiffness: np.ndarray,
                 start: np.ndarray) -> None:
        self.primary, self.workpiece, self.stiffness = primary, workpiece, np.asarray(stiffness, dtype=float)
        self.guess = np.array(start, dtype=float)

    def secondary_pose(self, runs: np.ndarray, extension: np.ndarray, f_sync: np.ndarray, t: float,
                       labels: list[str]) -> np.ndarray:
        """Target poses (len(runs), 6), m and rad, of the secondary's {P} for the runs ``runs`` (int
        indices) from their primary's measured extensions ``extension`` (len(runs), 6), m, and the
        planned internal wrench ``f_sync`` (len(runs), 6), N and N m, at time ``t`` s.

        Raises
        ------
        LoopError
            When FK of the measured primary extensions does not converge (naming run and time).
        """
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
