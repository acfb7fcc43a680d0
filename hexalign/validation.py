"""The one validation pass behind ``hexalign check``: everything any later command needs of a design.

:func:`hexalign.load_design` already refuses what the file alone shows (schema, units, ranges, keys
that depend on each other, reachable targets). What only shows once the design's parts are built is
checked here, with the functions the commands themselves use, so that ``check`` accepting a file
means every later step accepts it:

- the weights of eq. (17): proper, stable, non-zero (:func:`hexalign.design.cell.position_problem`);
- the position controller: synthesised by the LMI route and by Riccati, discretised at the control
  period, its sampled loop stable (:func:`hexalign.position.synthesize`);
- the cylinder's re-identification from its simulated step (:func:`hexalign.pipeline.actuator_identification`).

Each failure is a :class:`~hexalign.design.spec.DesignError` naming the file, the section that decides
it and what the step said.
"""

from __future__ import annotations

from typing import Any

from .design.spec import Design, DesignError
from .models.errors import HexalignError

__all__ = ["validate_design", "validated_synthesis"]


def validate_design(design: Design) -> dict[str, Any]:
    """Run the checks above; return what they found (gamma, the identified cylinder) for the report.

    Raises
    ------
    DesignError
        Naming ``design.source``, the section and what failed.
    """
    return validated_synthesis(design)[0]


def validated_synthesis(design: Design) -> tuple[dict[str, Any], Any]:
    """:func:`validate_design`'s findings and the position controller's synthesis it made
    (:class:`hexalign.position.SynthesisResult`), for a caller that goes on with the controller.

    Raises
    ------
    DesignError
        As :func:`validate_design`.
    """
    from .pipeline import actuator_identification  # noqa: PLC0415
    from .position import synthesize  # noqa: PLC0415

    src = design.source
    try:
        synthesis = synthesize(design)
    except HexalignError as exc:
        raise DesignError(f"{src}: [weights] / [actuator] / [simulation] control_period_s: the position "
                          f"controller cannot be designed from this file: {exc}") from None
    try:
        identification = actuator_identification(design)
    except HexalignError as exc:
        raise DesignError(f"{src}: [actuator] / [disturbances.step] size_mm: the cylinder cannot be "
                          f"re-identified from its simulated step: {exc}") from None
    return {"gamma": float(synthesis.hinf.gamma_opt), "cross_check_gamma": None if synthesis.cross_check is None
            else float(synthesis.cross_check.gamma_opt),
            "identified_cylinder": identification.identified}, synthesis
