"""The exported controller and plant FMUs connected output to input, under fmpy (an FMI master).

The order of one communication step (README "Export"): read the plant's outputs (valid for t_k: they
depend on its state only), set them as the controller's inputs, read the controller's outputs of t_k
(they depend on those inputs), set the commands as the plant's inputs, then step both to t_k+1.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = ["CoSimulation", "cosimulate", "MEASURED", "COMMANDS", "POSES", "INTERNAL_FORCE"]

_SIDES = ("primary", "secondary")
MEASURED = ([f"{s}_leg_length_mm_{i}" for s in _SIDES for i in range(1, 7)]
            + [f"bushing_{a}" for a in ("Fx_N", "Fy_N", "Fz_N", "Mx_Nm", "My_Nm", "Mz_Nm")])
COMMANDS = [f"{s}_leg_command_mm_{i}" for s in _SIDES for i in range(1, 7)]
POSES = [f"{s}_{a}" for s in _SIDES for a in ("x_mm", "y_mm", "z_mm", "phi_deg", "theta_deg", "psi_deg")]
INTERNAL_FORCE = [f"internal_force_{a}" for a in ("Fx_N", "Fy_N", "Fz_N", "Mx_Nm", "My_Nm", "Mz_Nm")]


@dataclass(frozen=True)
class CoSimulation:
    """The signals of a co-simulation at every communication point (file units, as the FMUs name them).

    Attributes
    ----------
    time_s : ndarray (N,)
    measured : ndarray (N, 18)
        The plant's leg lengths (mm) and bushing wrench (N, N m), :data:`MEASURED`.
    commands : ndarray (N, 12)
        The controller's leg commands, mm.
    poses : ndarray (N, 12)
        Both platforms' poses, :data:`POSES`.
    internal_force : ndarray (N, 6)
        The controller's F_in.
    fault_detected, protective_stop : ndarray (N,) of bool
    """

    time_s: np.ndarray
    measured: np.ndarray
    commands: np.ndarray
    poses: np.ndarray
    internal_force: np.ndarray
    fault_detected: np.ndarray
    protective_stop: np.ndarray


def _open(path: Path, name: str, condition: int, seed: int, booleans: dict[str, bool]):
    from fmpy import extract, read_model_description  # noqa: PLC0415
    from fmpy.fmi2 import FMU2Slave  # noqa: PLC0415

    md = read_model_description(str(path))
    folder = extract(str(path))
    slave = FMU2Slave(guid=md.guid, unzipDirectory=folder, modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName=name)
    slave.instantiate()
    refs = {v.name: v.valueReference for v in md.modelVariables}
    slave.setupExperiment(startTime=0.0)
    slave.setInteger([refs["condition"], refs["seed"]], [condition, seed])
    if booleans:
        slave.setBoolean([refs[k] for k in booleans], list(booleans.values()))
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    return slave, refs, folder


def cosimulate(controller_fmu: str | Path, plant_fmu: str | Path, condition: int, seed: int = 0,
               samples: int = 4001, period: float = 1e-3, verify_drift: bool = True,
               admittance: bool = True) -> CoSimulation:
    """Run the two FMUs connected for ``samples`` communication points of ``period`` s (module docstring).

    ``verify_drift``: the controller switches its admittance gains on the seed's drift schedule, as
    ``hexalign simulate`` does; ``admittance``: False for the run without compliance.
    """
    import shutil  # noqa: PLC0415

    c, cr, cdir = _open(Path(controller_fmu), "controller", condition, seed,
                        {"verify_drift": verify_drift, "admittance": admittance})
    p, pr, pdir = _open(Path(plant_fmu), "plant", condition, seed, {})
    try:
        read_p, set_c = [pr[n] for n in MEASURED], [cr[n] for n in MEASURED]
        read_c, set_p = [cr[n] for n in COMMANDS], [pr[n] for n in COMMANDS]
        poses_p, force_c = [pr[n] for n in POSES], [cr[n] for n in INTERNAL_FORCE]
        flags = [cr["fault_detected"], cr["protective_stop"]]
        measured, commands = np.empty((samples, 18)), np.empty((samples, 12))
        poses, force, flag = np.empty((samples, 12)), np.empty((samples, 6)), np.empty((samples, 2), bool)
        for k in range(samples):
            measured[k] = p.getReal(read_p)
            poses[k] = p.getReal(poses_p)
            c.setReal(set_c, list(measured[k]))
            commands[k] = c.getReal(read_c)
            force[k] = c.getReal(force_c)
            flag[k] = c.getBoolean(flags)
            p.setReal(set_p, list(commands[k]))
            c.doStep(k * period, period)
            p.doStep(k * period, period)
    finally:
        for slave in (c, p):
            slave.terminate()
            slave.freeInstance()
        for folder in (cdir, pdir):
            shutil.rmtree(folder, ignore_errors=True)
    return CoSimulation(np.arange(samples) * period, measured, commands, poses, force, flag[:, 0], flag[:, 1])
