"""``hexalign check`` refuses every broken design that a later command would refuse or mis-handle.

Each case is one change to the paper's design that ``check`` used to accept while ``synthesize``,
``certify``, ``simulate``, ``campaign`` or ``reproduce`` then refused it, crashed on it, or silently
produced nonsense (a review of the loader against the commands found them). Now ``check`` exits 2
naming the file and the key, with no traceback and nothing written.
"""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

from hexalign.cli import main
from hexalign.design.spec import BASELINE
from hexalign.verify.files import to_json

BASE_TEXT = BASELINE.read_text()


def _set(text: str, section: str, key: str, value: str) -> str:
    """``text`` with ``key = value`` in ``[section]`` (replaced, or added as the section's first key)."""
    lines = text.split("\n")
    start = next(i for i, line in enumerate(lines) if line.split("#")[0].strip() == f"[{section}]")
    end = next((j for j in range(start + 1, len(lines)) if lines[j].lstrip().startswith("[")), len(lines))
    for k in range(start + 1, end):
        if re.match(rf"\s*{re.escape(key)}\s*=", lines[k]):
            lines[k] = f"{key} = {value}"
            return "\n".join(lines)
    lines.insert(start + 1, f"{key} = {value}")
    return "\n".join(lines)


def _drop(text: str, section: str) -> str:
    lines = text.split("\n")
    start = next(i for i, line in enumerate(lines) if line.split("#")[0].strip() == f"[{section}]")
    end = next((j for j in range(start + 1, len(lines)) if lines[j].lstrip().startswith("[")), len(lines))
    return "\n".join(lines[:start] + lines[end:])


CASES = {
    "improper W1": ([("weights.W1", "numerator_coeffs", "[1.0, 0.0, 0.0]")], "improper"),
    "W1 improper by a leading zero": ([("weights.W1", "numerator_coeffs", "[1.0, 0.0]"),
                                       ("weights.W1", "denominator_coeffs", "[0.0, 1.0]")], "improper"),
    "W2 identically zero": ([("weights.W2", "numerator_coeffs", "[0.0, 0.0]")], "zero"),
    "W1 unstable": ([("weights.W1", "denominator_coeffs", "[20.0, -1.0]")], "unstable"),
    "W2 poles on the imaginary axis": ([("weights.W2", "denominator_coeffs", "[1.0, 0.0, 1.0]")], "imaginary axis"),
    "no W2 and no W3": (["-weights.W2", "-weights.W3"], "Nyquist"),
    "W1 gain 1e12": ([("weights.W1", "numerator_coeffs", "[1.0e12]")], "position controller cannot be designed"),
    "control period 0.3 s": ([("simulation", "control_period_s", "0.3")], "position controller cannot be designed"),
    "cylinder barely damped": ([("actuator", "a1_per_s", "1e-3")], "position controller cannot be designed"),
    "cylinder static gain 8e-7": ([("actuator", "b0_per_s2", "1.0")], "static gain b0/a2"),
    "identification noise 10x the step": ([("actuator", "identification_noise_fraction", "10.0")],
                                          "identification_noise_fraction"),
    "knot interval 1 ns": ([("disturbances.asynchrony", "knot_interval_s", "1e-9")], "knot_interval_s"),
    "drift of 150 %": ([("disturbances.drift", "fraction", "1.5")], "fraction"),
    "drift of 100 %": ([("disturbances.drift", "fraction", "1.0")], "fraction"),
    "1e8 drift segments": ([("disturbances.drift", "segments", "100000000")], "segments"),
    "1 m of U-joint clearance": ([("disturbances.clearance", "radial_clearance_mm", "1000.0")], "radial_clearance_mm"),
    "step after the run": ([("disturbances.step", "time_s", "100.0")], "time_s"),
    "step of 0 mm": ([("disturbances.step", "size_mm", "0.0")], "size_mm"),
    "100 s of sensor delay": ([("sensors.bushing", "delay_samples", "100000")], "delay_samples"),
    "a corner without a filter": ([("sensors.bushing", "filter_corner_Hz", "250.0")], "filter_corner_Hz"),
    "suppression spec of 150 %": ([("acceptance", "suppression_percent", "150.0")], "suppression_percent"),
    "a desired wrench": ([("admittance", "desired_force_N", "[1.0e4, 0.0, 0.0]")], "desired_force_N"),
    "a bushing preload": ([("bushing", "preload_force_N", "[1.0e4, 0.0, 0.0]")], "preload_force_N"),
    "a run of 1e5 s": ([("simulation", "duration_s", "1.0e5")], "samples"),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_check_refuses(tmp_path, capsys, case):
    changes, fragment = CASES[case]
    text = BASE_TEXT
    for change in changes:
        text = _drop(text, change[1:]) if isinstance(change, str) else _set(text, *change)
    path = tmp_path / "broken.toml"
    path.write_text(text)
    assert main(["check", str(path), "--json"]) == 2
    out, err = capsys.readouterr()
    assert out == "" and str(path) in err and fragment in err and "Traceback" not in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["broken.toml"]


def test_a_fault_after_the_run_and_a_reference_above_100_are_refused(tmp_path, capsys):
    path = tmp_path / "broken.toml"
    path.write_text(BASE_TEXT + '\n[[faults]]\nkind = "force_sensor_dropout"\nstart_s = 100.0\nduration_s = 0.1\n')
    assert main(["check", str(path)]) == 2
    assert "[faults#1] start_s" in capsys.readouterr().err
    path.write_text(BASE_TEXT.replace("suppression_percent = [92.3065,", "suppression_percent = [192.3065,"))
    assert main(["check", str(path)]) == 2
    assert "[reference]" in capsys.readouterr().err


def test_json_has_no_nan_or_infinity():
    text = to_json({"suppression": np.array([0.5, np.nan]), "recovery_s": float("inf"), "n": np.int64(3)})
    assert json.loads(text) == {"suppression": [0.5, None], "recovery_s": None, "n": 3}
    assert "NaN" not in text and "Infinity" not in text
