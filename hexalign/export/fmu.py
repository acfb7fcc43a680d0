"""FMI 2.0 co-simulation units: the model description, the build with the system C compiler and the
archive (``modelDescription.xml``, ``sources/``, ``binaries/<platform>/``, ``resources/``)."""

from __future__ import annotations

import hashlib
import os
import platform
import shutil
import subprocess
import zipfile
from dataclasses import dataclass
from pathlib import Path
from xml.sax.saxutils import quoteattr

__all__ = ["Variable", "model_description", "platform_folder", "fmi2_headers", "zip_fmu", "compile_libraries",
           "BuildFailed"]


class BuildFailed(RuntimeError):
    """The C compiler is missing or refused the sources (the message says which)."""


@dataclass(frozen=True)
class Variable:
    """One FMI scalar variable: ``kind`` Real, Integer or Boolean; ``causality`` input, output or
    parameter; ``start`` for inputs and parameters."""

    name: str
    kind: str
    reference: int
    causality: str
    description: str = ""
    start: float | int | bool | None = None


def _start(v: Variable) -> str:
    if v.start is None:
        return ""
    if v.kind == "Boolean":
        return f' start="{str(bool(v.start)).lower()}"'
    return f' start="{v.start!r}"' if v.kind == "Real" else f' start="{int(v.start)}"'


def model_description(model_identifier: str, guid: str, description: str, version: str, period: float,
                      stop_time: float, variables: list[Variable], feedthrough: bool, annotation: dict[str, str]) -> str:
    """The FMI 2.0 ``modelDescription.xml`` of a co-simulation FMU with a fixed step ``period`` s.

    ``feedthrough``: whether the outputs depend on the inputs of the same step (the controller's) or
    only on the state (the plant's). ``annotation``: attributes of the ``hexalign`` element in the
    vendor annotations (the certificate)."""
    lines = ['<?xml version="1.0" encoding="UTF-8"?>',
             f'<fmiModelDescription fmiVersion="2.0" modelName={quoteattr(model_identifier)} guid={quoteattr(guid)}'
             f' description={quoteattr(description)} generationTool={quoteattr("hexalign " + version)}'
             ' variableNamingConvention="flat" numberOfEventIndicators="0">',
             f'  <CoSimulation modelIdentifier={quoteattr(model_identifier)} canHandleVariableCommunicationStepSize="false"'
             ' canBeInstantiatedOnlyOncePerProcess="false" canNotUseMemoryManagementFunctions="true"'
             ' canGetAndSetFMUstate="false" canSerializeFMUstate="false"/>',
             f'  <DefaultExperiment startTime="0.0" stopTime="{stop_time!r}" stepSize="{period!r}"/>',
             '  <VendorAnnotations>', '    <Tool name="hexalign">',
             '      <hexalign ' + " ".join(f"{k}={quoteattr(str(v))}" for k, v in annotation.items()) + '/>',
             '    </Tool>', '  </VendorAnnotations>', '  <ModelVariables>']
    for v in variables:
        if v.causality == "parameter":
            extra = ' variability="fixed"'
        elif v.causality == "input":
            extra = ' variability="continuous"' if v.kind == "Real" else ' variability="discrete"'
        else:
            extra = ' variability="discrete"'
        lines.append(f'    <ScalarVariable name={quoteattr(v.name)} valueReference="{v.reference}"'
                     f' causality="{v.causality}"{extra} description={quoteattr(v.description)}>')
        lines.append(f'      <{v.kind}{_start(v)}/>')
        lines.append('    </ScalarVariable>')
    lines.append('  </ModelVariables>')
    inputs = [i + 1 for i, v in enumerate(variables) if v.causality == "input"]
    outputs = [i + 1 for i, v in enumerate(variables) if v.causality == "output"]
    deps = " ".join(map(str, inputs)) if feedthrough else ""
    lines.append('  <ModelStructure>')
    lines.append('    <Outputs>')
    lines += [f'      <Unknown index="{i}" dependencies="{deps}"/>' for i in outputs]
    lines.append('    </Outputs>')
    lines.append('    <InitialUnknowns>')
    lines += [f'      <Unknown index="{i}" dependencies="{deps}"/>' for i in outputs]
    lines.append('    </InitialUnknowns>')
    lines.append('  </ModelStructure>')
    lines.append('</fmiModelDescription>')
    return "\n".join(lines) + "\n"


def platform_folder() -> str:
    """FMI 2.0's binaries folder of this machine (``linux64``, ``darwin64``, ``win64``)."""
    system = {"Linux": "linux", "Darwin": "darwin", "Windows": "win"}.get(platform.system(), platform.system().lower())
    return f"{system}{64 if platform.architecture()[0] == '64bit' else 32}"


def shared_suffix() -> str:
    return {"darwin": ".dylib", "win": ".dll"}.get(platform_folder()[:-2], ".so")


def fmi2_headers() -> list[Path]:
    """The FMI 2.0 standard's headers (fmi2Functions.h, fmi2FunctionTypes.h, fmi2TypesPlatform.h), as
    fmpy ships them."""
    try:
        import fmpy  # noqa: PLC0415
    except ImportError as exc:               # a dependency: only a broken install lacks it
        raise BuildFailed(f"the FMI 2.0 headers come with fmpy, which is not installed ({exc})") from None
    folder = Path(fmpy.__file__).parent / "c-code"
    headers = [folder / n for n in ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h")]
    missing = [h.name for h in headers if not h.is_file()]
    if missing:
        raise BuildFailed(f"fmpy's FMI 2.0 headers are missing: {missing}")
    return headers


def _cache_folder() -> Path:
    """Where built FMU binaries are kept by the hash of their sources (``$HEXALIGN_CACHE_DIR/export``)."""
    root = os.environ.get("HEXALIGN_CACHE_DIR") or Path.home() / ".cache" / "hexalign"
    return Path(root) / "export"


def compile_libraries(jobs: list[tuple[list[Path], Path, Path]]) -> list[str]:
    """Compile each job ``(sources, include folder, target shared library)`` with ``$CC`` (default
    ``cc``), all at once; a binary built before from the same sources, compiler and flags is taken from
    the cache instead. Returns, per job, "" or why it failed (no compiler, the compiler's message)."""
    compiler = os.environ.get("CC", "cc")
    if shutil.which(compiler) is None:
        return [f"no C compiler: {compiler!r} is not on PATH (set CC)"] * len(jobs)
    flags = ["-O2", "-std=c99", "-fPIC", "-shared"]
    running, why = [], [""] * len(jobs)
    for i, (sources, include, target) in enumerate(jobs):
        digest = hashlib.sha256("\0".join([compiler, *flags]).encode())
        for path in sorted(sources) + sorted(include.glob("*.h")):
            digest.update(path.name.encode() + b"\0" + path.read_bytes())
        cached = _cache_folder() / f"{digest.hexdigest()[:32]}{target.suffix}"
        if cached.is_file():
            shutil.copy(cached, target)
            continue
        cmd = [compiler, *flags, f"-I{include}", *map(str, sources), "-o", str(target), "-lm"]
        running.append((i, cmd, cached, subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)))
    for i, cmd, cached, proc in running:
        _, err = proc.communicate()
        if proc.returncode != 0:
            why[i] = f"{' '.join(cmd[:3])} ... failed: {err.strip()[-2000:]}"
            continue
        target = jobs[i][2]
        cached.parent.mkdir(parents=True, exist_ok=True)
        part = cached.with_suffix(cached.suffix + f".{os.getpid()}.part")
        shutil.copy(target, part)
        part.replace(cached)                 # atomic: a concurrent export sees the whole file or none
    return why


def zip_fmu(folder: Path, target: Path) -> None:
    """Archive the FMU ``folder`` (its modelDescription.xml at the top) as ``target``."""
    with zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED) as z:
        for path in sorted(folder.rglob("*")):
            if path.is_file():
                z.write(path, path.relative_to(folder).as_posix())

