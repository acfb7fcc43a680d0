"""The plant fidelities a run can be simulated on, by name."""

from __future__ import annotations

from typing import Callable

import numpy as np

from .model import LoopModel, RunSpec
from .plants import MultibodyPlant, Plant, RigidDrivePlant
from .reduced_plant import ReducedMultibodyPlant

__all__ = ["PLANTS"]

PLANTS: dict[str, Callable[[LoopModel, list[RunSpec], np.ndarray, np.ndarray], Plant]] = {
    "rigid-drive": RigidDrivePlant, "multibody": ReducedMultibodyPlant, "multibody-pinocchio": MultibodyPlant}
"""``rigid-drive`` (irreversible cylinders, poses by FK); ``multibody`` in pose coordinates
(:mod:`verify.reduced_plant`, compiled); ``multibody-pinocchio``, the Pinocchio assembly it is
tested against (the reference, about 20x slower)."""
