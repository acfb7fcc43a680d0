"""The blocks of the primary-secondary loop, each written once (CasADi expressions with named ports and
states): :mod:`verify.wire` composes them into the period map that the compiled engine runs and that
the certificates linearise."""

from .admittance import Admittance, admittance_coefficients, coefficients_of_gains
from .base import Block, LinearBlock, Linearisation
from .channel import (BushingDeviation, ChannelMonitorBlock, FaultInjection, ForceChannel, GeneralisedForce,
                      SyncedWrench, WrenchPrediction)
from .control import LegCommands, PositionControllers
from .legs import LegLengthMonitorBlock, LegReadings
from .measured import MeasuredPlantBlock
from .observer import LegForceObserverBlock, LinearObserverBlock
from .plants import MultibodyPlantBlock, RigidDrivePlantBlock, SampledPlantBlock
from .stop import FollowedCommands, FollowPrimary, ProtectiveStop, StopHold

__all__ = ["Admittance", "admittance_coefficients", "coefficients_of_gains", "Block", "LinearBlock",
           "Linearisation", "BushingDeviation", "ChannelMonitorBlock", "FaultInjection", "ForceChannel", "GeneralisedForce", "SyncedWrench",
           "WrenchPrediction", "LegCommands", "LegLengthMonitorBlock", "LegReadings", "PositionControllers", "LegForceObserverBlock", "LinearObserverBlock", "MeasuredPlantBlock", "MultibodyPlantBlock",
           "RigidDrivePlantBlock", "SampledPlantBlock", "FollowedCommands", "FollowPrimary", "ProtectiveStop",
           "StopHold"]
