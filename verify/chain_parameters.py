"""The model's numbers the compiled chain reads as inputs, not as constants of its generated C.

A chain (:mod:`verify.compiled_loop`) is compiled once per key, and its key is every field of the
:class:`verify.model.LoopModel` it is written from. The fields named here are read by the period map as
inputs of the step instead (:attr:`verify.blocks.Block.parameters`, wired by name by
:func:`verify.period.loop_map`), filled for every period of a run from the run's model
(:func:`parameter_values`), so that models differing only in them share one compiled chain: a force
limit, a sensor's noise, the stroke window, the U-joints' clearance, the bushing of the rigid-drive plant.

By construction: the chain is written from :func:`skeleton`, the model with every parameter's fields
at NaN, and keyed on that skeleton, so its code cannot hold a parameter's value (a value baked in could
only be NaN, and the chain's finiteness check hands such a run back to the reference loop); what
stays in the key is structure (a delay's length, a filter's order, the stroke policy, a user's block)
and what the multibody plant's step is built from (its bushing: the step operator's squarings are chosen
from it).
"""

from __future__ import annotations

import copy
import dataclasses
from typing import Any

import numpy as np

from .blocks.plants import plant_stops
from .leg_faults import residual_threshold

__all__ = ["PARAMETER_FIELDS", "parameter_fields", "parameter_values", "skeleton"]

PARAMETER_FIELDS = {
    "rigid-drive": ("internal_force_limit", "protective_stop_time", "clearance", "bushing_stiffness",
                    "bushing_damping", "geometry.stroke_min", "geometry.stroke_max", "secondary_geometry.stroke_min",
                    "secondary_geometry.stroke_max", "bushing_sensor.noise", "bushing_sensor.second_noise",
                    "leg_sensor.noise", "leg_sensor.second_noise", "primary_gains.mass", "primary_gains.damping",
                    "primary_gains.stiffness"),
    "multibody": ("internal_force_limit", "protective_stop_time", "geometry.stroke_min", "geometry.stroke_max",
                  "secondary_geometry.stroke_min", "secondary_geometry.stroke_max", "bushing_sensor.noise",
                  "bushing_sensor.second_noise", "leg_sensor.noise", "leg_sensor.second_noise", "primary_gains.mass",
                  "primary_gains.damping", "primary_gains.stiffness"),
}
"""Per plant, the :class:`LoopModel` fields (``outer.inner`` inside a field's dataclass) out of the chain's
code: read by the map as inputs (:func:`parameter_values`), or not read by the map at all (the
protective stop's time, the sensors' noise: drawn outside the chain, the residual threshold the noise
sets an input; the primary's admittance gains in shared impedance: their blocks are inputs already,
``primary_coefficients``, and only whether there are any shapes the map)."""


def parameter_fields(fidelity: str) -> tuple[str, ...]:
    """The fields of :data:`PARAMETER_FIELDS` on ``fidelity`` (``rigid-drive`` or ``multibody``)."""
    return PARAMETER_FIELDS[fidelity]


def parameter_values(model: Any, fidelity: str) -> dict[str, np.ndarray]:
    """The chain's parameter inputs of ``model`` on ``fidelity``, by input name (each (size,), SI):
    ``force_limit`` (N; inf: no protective stop), ``length_threshold`` (m, the length monitor's),
    ``stroke`` (the commands' window, m), ``stops`` (the plant's hard stops, m: the window under
    ``end-stop``, else none), ``prediction_stiffness`` (the wrench prediction's, the bushing's), and on
    the rigid-drive plant ``clearance`` (m) and ``bushing`` (stiffness then damping, 12). A map takes those
    its blocks read (:attr:`verify.wire.PeriodMap.input_layout`)."""
    g2 = model.geometries[1]
    limit = np.inf if model.internal_force_limit is None else float(model.internal_force_limit)
    values = {"force_limit": np.array([limit]),
              "length_threshold": np.array([residual_threshold(model.leg_sensor.second_noise, fidelity)]),
              "stroke": np.array([g2.stroke_min, g2.stroke_max], float), "stops": plant_stops(model),
              "prediction_stiffness": np.asarray(model.bushing_stiffness, float)}
    if fidelity == "rigid-drive":
        values["clearance"] = np.array([float(model.clearance)])
        values["bushing"] = np.concatenate([np.asarray(model.bushing_stiffness, float),
                                            np.asarray(model.bushing_damping, float)])
    return values


def _at_nan(value: Any) -> Any:
    """A placeholder of ``value``'s shape: NaN (arrays of NaN; None, no protective stop, NaN too)."""
    if isinstance(value, np.ndarray):
        return np.full(value.shape, np.nan)
    return float("nan")


def _replaced(obj: Any, values: dict[str, Any]) -> Any:
    """A copy of the frozen dataclass ``obj`` with ``values`` (name -> value) set, unvalidated (a NaN stroke
    window is no geometry, only a placeholder the chain's code never reads)."""
    out = copy.copy(obj)
    for name, value in values.items():
        object.__setattr__(out, name, value)
    return out


def skeleton(model: Any, fidelity: str) -> Any:
    """``model`` with every field of :func:`parameter_fields` on ``fidelity`` at NaN (a force limit of None
    too: whether there is a protective stop does not change the code; a secondary geometry or primary
    gains of None stay None): what the chain is keyed on and written from."""
    outer: dict[str, Any] = {}
    inner: dict[str, dict[str, Any]] = {}
    for name in parameter_fields(fidelity):
        head, _, tail = name.partition(".")
        if not tail:
            outer[name] = _at_nan(getattr(model, name))
        elif dataclasses.is_dataclass(getattr(model, head)):      # None (no geometry of its own, no primary gains) stays
            inner.setdefault(head, {})[tail] = _at_nan(getattr(getattr(model, head), tail))
    for head, values in inner.items():
        outer[head] = _replaced(getattr(model, head), values)
    return _replaced(model, outer)
