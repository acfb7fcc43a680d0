"""The plant fidelities, one registry: each one's name, what it is, and what it serves (the loop's time
domain, a certificate, a design's default). The design schema, the CLI's choices, the simulation and the
certification take their lists from here; the plant behind each name is in :mod:`verify.fidelities`
(the numpy loop's plant classes) and :mod:`verify.compiled_loop` (the period map's plant blocks), and
the tests hold those to this list."""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["Fidelity", "FIDELITIES", "SIMULATED", "CERTIFIED", "DESIGN_DEFAULTS"]


@dataclass(frozen=True)
class Fidelity:
    """A plant fidelity.

    Attributes
    ----------
    name : str
    plant : str
        What the plant is, in a phrase.
    simulated : bool
        The loop runs on it in the time domain.
    certified : bool
        A certificate covers it (``hexalign certify --fidelity``).
    design_default : bool
        A design's ``[simulation] fidelity`` may name it.
    """

    name: str
    plant: str
    simulated: bool = True
    certified: bool = False
    design_default: bool = False


FIDELITIES: dict[str, Fidelity] = {f.name: f for f in (
    Fidelity("rigid-drive", "irreversible cylinders (the paper's Sect. 4.2), poses by FK, the workpiece welded to the "
             "primary", certified=True, design_default=True),
    Fidelity("multibody", "both platforms with their legs' bodies, the welded workpiece, the bushing and the servo "
             "screws, in pose coordinates (compiled)", certified=True, design_default=True),
    Fidelity("multibody-pinocchio", "the same assembly as a Pinocchio tree, the reference the pose-coordinate plant "
             "is tested against (about 20x slower)"),
)}

SIMULATED = tuple(n for n, f in FIDELITIES.items() if f.simulated)
"""The fidelities the loop runs on."""
CERTIFIED = tuple(n for n, f in FIDELITIES.items() if f.certified)
"""The fidelities a certificate covers."""
DESIGN_DEFAULTS = tuple(n for n, f in FIDELITIES.items() if f.design_default)
"""The fidelities a design's ``[simulation] fidelity`` may name."""
