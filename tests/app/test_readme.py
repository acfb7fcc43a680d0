"""README.md as a newcomer meets it: every command it shows is the CLI's, and runs as written.

The usage block of "The command" must list, for every subcommand, exactly the options its argparse
parser has (both ways: a README option the CLI lacks fails, and so does a CLI option README omits),
with the same choices, defaults, required options outside brackets and flags without values. The
example block runs here line by line; the slow subcommands run elsewhere in the suite, and the map
``RUN_ELSEWHERE`` names where (checked to exist). ``make -n`` expands the two make targets to what
README says they run, and the "From a script" block runs, but for its two slow calls, whose
arguments are bound to the functions' signatures.
"""

from __future__ import annotations

import argparse
import ast
import hashlib
import inspect
import os
import re
import shlex
import subprocess
import sys
import tomllib
from importlib.metadata import version
from pathlib import Path
from typing import Any, Callable

import numpy as np
import pytest

from hexalign.cli import _parser, main

ROOT = Path(__file__).resolve().parents[2]
README = (ROOT / "README.md").read_text(encoding="utf-8")


def _fences(text: str, language: str) -> list[str]:
    """The bodies of the fenced blocks of ``language`` in ``text``, in order.

    Parameters
    ----------
    text : str
        Markdown.
    language : str
        The fence's info string (``sh``, ``python``).

    Returns
    -------
    list of str
    """
    return re.findall(rf"^```{language}\n(.*?)^```$", text, flags=re.M | re.S)


def _command_lines(block: str) -> list[str]:
    """The ``hexalign ...`` commands of an sh block, continuation lines joined, comments removed.

    Parameters
    ----------
    block : str
        The body of an sh block.

    Returns
    -------
    list of str
        One string per command; an indented line continues the command above it.
    """
    commands: list[str] = []
    for raw in block.splitlines():
        line = raw.split("#", 1)[0].rstrip()
        if not line.strip():
            continue
        if raw[:1].isspace():
            assert commands, f"README: a continuation line with no command above it: {raw!r}"
            commands[-1] += " " + line.strip()
        elif line.startswith("hexalign"):
            commands.append(line)
    return commands


def _is_usage(command: str) -> bool:
    """A usage line shows placeholders (``DESIGN``, ``N``), optional parts or alternatives."""
    return bool(re.search(r"[\[|]|\b[A-Z][A-Z0-9]*\b", command))


COMMANDS = [c for block in _fences(README, "sh") for c in _command_lines(block)]
USAGE = [c for c in COMMANDS if _is_usage(c)]
EXAMPLES = list(dict.fromkeys(c for c in COMMANDS if not _is_usage(c)))   # `hexalign --version` is both


def _subparsers() -> dict[str, argparse.ArgumentParser]:
    parser = _parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return dict(sub.choices)


def _options(parser: argparse.ArgumentParser) -> dict[str, argparse.Action]:
    """Every long option of ``parser`` but ``--help``."""
    return {s: a for a in parser._actions if not isinstance(a, argparse._HelpAction)
            for s in a.option_strings if s.startswith("--")}


def _usage_of(name: str) -> str:
    lines = [c for c in USAGE if c.split()[1] == name]
    assert len(lines) == 1, f"README's command block shows {len(lines)} usage lines of `hexalign {name}` (want one)"
    return lines[0]


def _shown_options(usage: str) -> dict[str, tuple[str | None, bool]]:
    """The options a usage line shows: option -> (its value as written or None, shown as required).

    An option is shown as required when it stands outside every bracket; its value is the token that
    follows it, unless that is a bracket, a ``|`` or another option.
    """
    tokens = re.findall(r"\[|\]|[^\s\[\]]+", usage)
    shown: dict[str, tuple[str | None, bool]] = {}
    depth = 0
    for i, tok in enumerate(tokens):
        if tok == "[":
            depth += 1
        elif tok == "]":
            depth -= 1
        elif tok.startswith("--"):
            assert tok not in shown, f"README: `{usage.split()[1]}` shows {tok} twice"
            nxt = tokens[i + 1] if i + 1 < len(tokens) else "]"
            value = None if nxt in ("[", "]", "|") or nxt.startswith("--") else nxt
            shown[tok] = (value, depth == 0)
    assert depth == 0, f"README: unbalanced brackets in {usage!r}"
    return shown


def _problems(name: str, usage: str, parser: argparse.ArgumentParser) -> list[str]:
    """How a README usage line and its argparse parser disagree (empty: they agree)."""
    real = _options(parser)
    shown = _shown_options(usage)
    where = f"README `hexalign {name}`"
    out = [f"{where} shows {o}, which the CLI does not have" for o in shown if o not in real]
    out += [f"{where} omits {o}, which the CLI has" for o in real if o not in shown]
    for option, (value, required) in shown.items():
        action = real.get(option)
        if action is None:
            continue
        if required != bool(action.required):
            out.append(f"{where} shows {option} as {'required' if required else 'optional'}; the CLI has it "
                       f"{'required' if action.required else 'optional'}")
        if action.nargs == 0 and value is not None:
            out.append(f"{where} gives the flag {option} a value ({value})")
        if action.nargs != 0 and value is None:
            out.append(f"{where} shows {option} without the value it takes")
        if value is None:
            continue
        if "|" in value:
            if set(value.split("|")) != set(action.choices or ()):
                out.append(f"{where} {option}: choices {value}, the CLI's {'|'.join(action.choices or ())}")
        elif not re.search(r"[A-Z]", value) and action.default is not None:
            literal = (action.type or str)(value)
            if literal != action.default:
                out.append(f"{where} {option} {value}: the CLI's default is {action.default}")
    positional_design = any(a.dest == "design" and not a.option_strings for a in parser._actions)
    if positional_design != ("[DESIGN]" in usage.split()):
        out.append(f"{where}: [DESIGN] {'missing' if positional_design else 'shown'}, the CLI "
                   f"{'takes' if positional_design else 'does not take'} a positional design")
    return out


def test_every_subcommand_and_top_level_option_has_its_usage_line():
    assert sorted(c.split()[1] for c in USAGE) == sorted(_subparsers())
    top = {c.split()[1] for c in COMMANDS if c.split()[1].startswith("--")}
    assert top == set(_options(_parser())) == {"--version"}


@pytest.mark.parametrize("name", sorted(_subparsers()))
def test_usage_line_matches_the_parser(name):
    assert _problems(name, _usage_of(name), _subparsers()[name]) == []


def test_a_drifted_usage_line_is_caught():
    """The comparison itself: a made-up option, a dropped one, wrong choices and a wrong default."""
    parser = _subparsers()["synthesize"]
    assert _problems("synthesize", "hexalign synthesize [DESIGN] [--method lmi|riccati] [--json]", parser) == []
    drifted = {"hexalign synthesize [DESIGN] [--method lmi|riccati] [--json] [--fast]": "does not have",
               "hexalign synthesize [DESIGN] [--json]": "omits --method",
               "hexalign synthesize [DESIGN] [--method lmi|hinfsyn] [--json]": "choices",
               "hexalign synthesize [DESIGN] --method lmi|riccati [--json]": "as required",
               "hexalign synthesize [--method lmi|riccati] [--json]": "[DESIGN] missing"}
    for usage, needle in drifted.items():
        found = _problems("synthesize", usage, parser)
        assert any(needle in p for p in found), (usage, found)
    tune = _subparsers()["tune"]
    found = _problems("tune", _usage_of("tune").replace("--modulus-margin 0.5", "--modulus-margin 0.4"), tune)
    assert found == ["README `hexalign tune` --modulus-margin 0.4: the CLI's default is 0.5"]


def test_options_in_readme_prose_exist():
    """Every ``--option`` in an inline `hexalign ...` or `--...` span is an option of some command."""
    known = set(_options(_parser())).union(*(_options(p) for p in _subparsers().values()))
    spans = [s for s in re.findall(r"`([^`\n]+)`", README) if s.startswith(("hexalign ", "--"))]
    assert len(spans) >= 3
    unknown = {o for s in spans for o in re.findall(r"--[a-z][a-z0-9-]*", s)} - known
    assert not unknown, f"README names options no command has: {sorted(unknown)}"
    named = {s.split()[1] for s in spans if s.startswith("hexalign ")}
    assert named and named <= set(_subparsers()), f"README names commands hexalign lacks: {named - set(_subparsers())}"


def test_the_benchmarks_readme_lists_exist():
    listed = re.search(r"`\.venv/bin/python benchmarks/<name>\.py` \(([^)]*)\)", README)
    assert listed, "README's Benchmarks line moved: update this test"
    names = [n.strip() for n in listed.group(1).replace("\n", " ").split(",")]
    assert len(names) >= 5 and [n for n in names if not (ROOT / "benchmarks" / f"{n}.py").is_file()] == []


# --- the examples, run as written ------------------------------------------------------------------------------


def _run(command: str, capsys) -> tuple[int, str]:
    """Run a README example through ``hexalign.cli.main``: its exit code and what it printed."""
    argv = shlex.split(command)
    assert argv[0] == "hexalign"
    try:
        code = main(argv[1:])
    except SystemExit as exc:              # --version, --help and usage errors exit from argparse
        code = exc.code
    captured = capsys.readouterr()
    assert code == 0, f"`{command}` exited {code}: {captured.err[-2000:]}"
    return code, captured.out


def _numbers(line: str) -> np.ndarray:
    return np.array([float(v) for v in re.findall(r"[-+]?\d+\.\d+(?:e[-+]?\d+)?", line.split(":", 1)[1])])


def _example(name: str) -> str:
    found = [c for c in EXAMPLES if c.split()[1] == name]
    assert len(found) == 1, f"README shows {len(found)} examples of `hexalign {name}`"
    return found[0]


def _check_version(command: str, out: str, capsys) -> None:
    declared = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["version"]
    assert out == f"hexalign {declared}\n" and version("hexalign") == declared
    script = Path(sys.executable).parent / "hexalign"     # the console script, as a user types it
    proc = subprocess.run([str(script), *shlex.split(command)[1:]], capture_output=True, text=True, timeout=120)
    assert (proc.returncode, proc.stdout, proc.stderr) == (0, out, "")


def _check_check(command: str, out: str, capsys) -> None:
    from hexalign.design.spec import BASELINE

    first = out.splitlines()[0]
    assert "valid design 'ms17_657'" in first
    assert f"sha256 {hashlib.sha256(BASELINE.read_bytes()).hexdigest()[:12]}" in first


def _ik_pose_and_lengths(capsys) -> tuple[np.ndarray, np.ndarray]:
    command = _example("ik")
    _, out = _run(command, capsys)
    line = next(x for x in out.splitlines() if x.startswith("leg lengths (mm):"))
    return np.array([float(v) for v in shlex.split(command)[2:8]]), _numbers(line)


def _check_ik(command: str, out: str, capsys) -> None:
    """Six lengths, each between the home length (337.909 mm) and it plus the 200 mm stroke."""
    lengths = _numbers(next(x for x in out.splitlines() if x.startswith("leg lengths (mm):")))
    assert lengths.shape == (6,) and np.all((lengths > 337.909) & (lengths < 537.909))
    assert "within stroke: yes" in out


def _check_fk(command: str, out: str, capsys) -> None:
    """fk takes what ik printed, to the digit, and gives ik's pose back (to the printed 1e-4 mm)."""
    pose, lengths = _ik_pose_and_lengths(capsys)
    shown = shlex.split(command)[2:8]
    assert shown == [f"{v:.4f}" for v in lengths], "README's fk example is not what its ik example prints"
    line = next(x for x in out.splitlines() if x.startswith("pose "))
    np.testing.assert_allclose(_numbers(line), pose, atol=1e-3)


def _check_synthesize(command: str, out: str, capsys) -> None:
    gammas = dict(re.findall(r"^gamma_opt \((\w+)\): ([\d.]+)", out, flags=re.M))
    assert set(gammas) == {"lmi", "riccati"}, out
    assert abs(float(gammas["lmi"]) / float(gammas["riccati"]) - 1) < 1e-4


def _check_calibrate(command: str, out: str, capsys) -> None:
    argv = shlex.split(command)
    n, plan = int(argv[argv.index("--suggest") + 1]), Path(argv[argv.index("--poses-out") + 1])
    rows = plan.read_text().splitlines()
    assert rows[0] == "x_mm,y_mm,z_mm,phi_deg,theta_deg,psi_deg" and len(rows) == n + 1
    assert f"planned {n} measurement poses" in out


EXAMPLE_CHECKS: dict[str, Callable[[str, str, Any], None]] = {
    "--version": _check_version, "check": _check_check, "ik": _check_ik, "fk": _check_fk,
    "synthesize": _check_synthesize, "calibrate": _check_calibrate}


@pytest.mark.parametrize("command", EXAMPLES)
def test_example_runs_as_written(command, capsys, tmp_path, monkeypatch):
    name = command.split()[1]
    assert name in EXAMPLE_CHECKS, f"README example `{command}`: add its check to EXAMPLE_CHECKS"
    monkeypatch.chdir(tmp_path)            # what an example writes lands in a folder of its own
    _, out = _run(command, capsys)
    EXAMPLE_CHECKS[name](command, out, capsys)


def test_every_example_check_has_its_example():
    assert sorted({c.split()[1] for c in EXAMPLES}) == sorted(EXAMPLE_CHECKS)


# --- the slow subcommands run elsewhere ------------------------------------------------------------------------

# subcommand -> (test file, test function, what it runs): "main" is `main(["<name>", ...]) == 0` in that file
# (the test or its fixture); "argv:A B" a list in the test function holding "A", "B" one after the other (the
# command line of a subprocess); any other string is a function the test function itself calls.
RUN_ELSEWHERE: dict[str, tuple[str, str, str]] = {
    "certify": ("tests/synthesis/test_multibody_certificate.py", "test_cli_certifies_the_multibody_cell_by_default",
                "main"),
    "simulate": ("tests/app/test_result_schemas.py", "test_simulate_and_campaign_json_describe_a_condition_alike",
                 "main"),
    "campaign": ("tests/app/test_result_schemas.py", "test_simulate_and_campaign_json_describe_a_condition_alike",
                 "main"),
    "regress": ("tests/design/test_regress.py", "test_paper_design_matches_its_baseline", "main"),
    "sweep": ("tests/app/test_sweep.py", "local_sweep", "_cli"),
    "identify": ("tests/app/test_identify.py", "test_identify_recovers_a_machine_20_to_50_percent_off_the_design",
                 "main"),
    "replay": ("tests/app/test_replay.py", "test_replay_reproduces_a_trace_the_project_wrote", "main"),
    "reproduce": ("tests/design/test_cli.py", "test_reproduce_writes_report", "main"),
    "export": ("tests/app/test_export.py", "exported", "main"),
    # the command end to end is not run by the suite (only its refusals, tests/design/test_cli.py); its search
    # with the command's defaults is, and so is the whole of it inside reproduce
    "tune": ("tests/synthesis/test_tuning.py", "test_search_reproduces_the_shipped_tuned_design_by_its_properties",
             "tune_gains"),
}
MONTE_CARLO = ("tests/verify/test_montecarlo.py", "test_sigkill_then_resume_equals_uninterrupted",
               "argv:campaign --monte-carlo")


def _runs_cli(tree: ast.Module, name: str) -> bool:
    """Whether the module asserts ``main(["<name>", ...]) == 0`` somewhere."""
    for node in ast.walk(tree):
        if (isinstance(node, ast.Compare) and isinstance(node.left, ast.Call)
                and isinstance(node.left.func, ast.Name) and node.left.func.id == "main"
                and node.left.args and isinstance(node.left.args[0], ast.List) and node.left.args[0].elts
                and isinstance(node.left.args[0].elts[0], ast.Constant) and node.left.args[0].elts[0].value == name
                and isinstance(node.ops[0], ast.Eq) and isinstance(node.comparators[0], ast.Constant)
                and node.comparators[0].value == 0):
            return True
    return False


def test_each_subcommand_is_run_here_or_by_a_named_test():
    assert sorted(set(EXAMPLE_CHECKS) - {"--version"} | set(RUN_ELSEWHERE)) == sorted(_subparsers())
    for name, (path, test, call) in [*RUN_ELSEWHERE.items(), ("campaign --monte-carlo", MONTE_CARLO)]:
        tree = ast.parse((ROOT / path).read_text())
        funcs = {n.name: n for n in tree.body if isinstance(n, ast.FunctionDef)}
        assert test in funcs, f"{name}: {path} has no {test}"
        if call == "main":
            assert _runs_cli(tree, name), f"{name}: {path} never asserts main([{name!r}, ...]) == 0"
        elif call.startswith("argv:"):
            want = call[5:].split()
            lists = [[e.value for e in n.elts if isinstance(e, ast.Constant)]
                     for n in ast.walk(funcs[test]) if isinstance(n, ast.List)]
            assert any(want == x[i:i + len(want)] for x in lists for i in range(len(x))), \
                f"{name}: {path}::{test} runs no command line with {want}"
        else:
            called = {n.func.id if isinstance(n.func, ast.Name) else getattr(n.func, "attr", "")
                      for n in ast.walk(funcs[test]) if isinstance(n, ast.Call)}
            assert call in called, f"{name}: {path}::{test} does not call {call}"


# --- make -------------------------------------------------------------------------------------------------------


def _make_dry(*args: str) -> subprocess.CompletedProcess:
    """``make -n`` in the repository, away from the flags of a ``make test`` that may be running the suite."""
    env = {k: v for k, v in os.environ.items() if k not in ("MAKEFLAGS", "MFLAGS", "MAKELEVEL")}
    return subprocess.run(["make", "-n", "--no-print-directory", *args], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=60)


def test_make_targets_expand_to_what_readme_says():
    said = re.findall(r"`make ([^`]+)` runs\s+`([^`]+)`", README)
    assert {s[0].split()[0] for s in said} >= {"reproduce", "test"}
    shown = {line.split("#")[0].split()[1] for b in _fences(README, "sh") for line in b.splitlines()
             if line.startswith("make ")}
    assert shown <= {s[0].split()[0] for s in said}, "a make command of README's blocks without its `runs` line"
    for target, command in said:
        proc = _make_dry(*target.split())
        assert proc.returncode == 0, proc.stderr
        # the target's own recipe comes last (an out-of-date .venv would put its installation first)
        assert proc.stdout.strip().splitlines()[-1].split() == command.split(), (target, proc.stdout)
        if command.startswith(".venv/bin/hexalign "):
            _parser().parse_args(command.split()[1:])
    assert "-m venv .venv" in _make_dry("-B").stdout      # `make` alone: (re)creates the environment


def test_the_path_readme_gives_holds_the_command():
    """README: `hexalign` lives in .venv/bin/ (type it there, or activate the environment)."""
    assert "`.venv/bin/hexalign`" in README and "`. .venv/bin/activate`" in README
    bin_dir = Path(sys.executable).parent
    assert (bin_dir / "hexalign").is_file() and (bin_dir / "activate").is_file()


# --- From a script ----------------------------------------------------------------------------------------------

SLOW_CALLS = {"tune", "reproduce"}   # run by the tests RUN_ELSEWHERE names (reproduce's runs tune too)


def test_from_a_script_block_runs(tmp_path, monkeypatch):
    """Every statement runs but the slow calls, whose arguments are bound to the functions' signatures."""
    import hexalign

    (block,) = _fences(README.split("## From a script", 1)[1], "python")
    monkeypatch.chdir(tmp_path)
    scope: dict[str, Any] = {}
    bound = set()
    for stmt in ast.parse(block).body:
        call = stmt.value if isinstance(stmt, ast.Expr) else None
        if (isinstance(call, ast.Call) and isinstance(call.func, ast.Attribute)
                and isinstance(call.func.value, ast.Name) and call.func.value.id == "hexalign"
                and call.func.attr in SLOW_CALLS):
            args = [eval(compile(ast.Expression(a), "<README>", "eval"), scope) for a in call.args]
            kwargs = {k.arg: eval(compile(ast.Expression(k.value), "<README>", "eval"), scope) for k in call.keywords}
            inspect.signature(getattr(hexalign, call.func.attr)).bind(*args, **kwargs)
            bound.add(call.func.attr)
            continue
        exec(compile(ast.Module([stmt], []), "<README>", "exec"), scope)
    assert bound == SLOW_CALLS and not list(tmp_path.iterdir())
    design, syn, cert, run, camp = (scope[k] for k in ("design", "syn", "cert", "run", "camp"))
    assert syn.discrete.dt == design.simulation.control_period == 1e-3 and syn.controller.dt == 0
    assert cert.certified and cert.covers.startswith("multibody") and len(cert.loads) >= 1
    assert run.condition.suppression.shape == (6,) and run.records[0].internal_force.shape[1] == 6
    assert camp.accepted and camp.condition(6).final_error.shape == (6,)
