"""Compile the C sources and package the FMUs.

Each FMU is the generic FMI layer (``fmu_src/fmi``), its model glue
(``fmu_src/models/<Model>``), the math core it uses (``fmu_src/core``) and the
variable table generated from :mod:`ngfmu.fmu.variables`. The FMI headers are the ones
shipped with the installed fmpy package.

Beside the FMUs goes ``ngfmu_batch.so``, the Monte Carlo batch runner
(``fmu_src/batch/ngfmu_batch.c``, see :mod:`ngfmu.run.montecarlo`): built here, once, so
that the machines that run the batches need no C compiler.
"""

from __future__ import annotations

import argparse
import html
import shutil
import sys
import tempfile
import zipfile
from collections.abc import Sequence
from pathlib import Path

from ngfmu.fmu import codegen, platforms
from ngfmu.fmu.compiler import BuildError, compile_shared_library
from ngfmu.fmu.container import build_container
from ngfmu.fmu.variables import MODELS, ModelSpec

REPO_ROOT = Path(__file__).resolve().parents[2]
FMU_SRC = REPO_ROOT / "fmu_src"
DEFAULT_DIST = REPO_ROOT / "dist"
LAYER_SOURCE = "fmi/fmi2_cosim.c"
FMI3_LAYER_SOURCE = "fmi/fmi3.c"
FMI3_SUBDIR = "fmi3"
"""FMI 3.0 editions go to ``dist/fmi3/``; the FMI 2.0 FMUs stay the default in ``dist/``."""
FMI3_PLATFORM = "x86_64-linux"
GENERATED_TABLE = "model_variables.c"
BATCH_RUNNER = "ngfmu_batch.so"
"""The file name of the Monte Carlo batch runner (linux64 shared library) in the dist folder."""
BATCH_SOURCE = FMU_SRC / "batch" / "ngfmu_batch.c"

_ZIP_DATE = (2020, 1, 1, 0, 0, 0)


def _model_dir(spec: ModelSpec) -> Path:
    return FMU_SRC / "models" / spec.identifier


def source_paths(spec: ModelSpec, layer: str = LAYER_SOURCE) -> list[Path]:
    """The C files compiled into ``spec``'s binary, in the repository: the generic FMI
    layer ``layer`` (FMI 2.0 by default, or :data:`FMI3_LAYER_SOURCE`) and the model."""
    return [FMU_SRC / layer] + [FMU_SRC / name for name in spec.sources]


def header_paths(spec: ModelSpec) -> list[Path]:
    """The headers those sources include, in the repository."""
    folders = (FMU_SRC / "fmi", FMU_SRC / "core", _model_dir(spec))
    return sorted(path for folder in folders for path in folder.glob("*.h"))


def _stage_part(part: ModelSpec, system: ModelSpec, folder: Path) -> list[str]:
    """Stage ``part``'s glue in ``folder`` as its own FMU has it (its model.h, a copy of
    fmu_model.h, its variable header with the functions prefixed); return its C files.

    A quoted #include looks first beside the including file, so the glue compiled from
    ``folder`` sees the part's headers and not the system's, and finds the shared core
    headers in the flat sources above."""
    folder.mkdir(parents=True)
    glue = [FMU_SRC / name for name in part.sources if name.startswith("models/")]
    for path in [*glue, *sorted(_model_dir(part).glob("*.h")), FMU_SRC / "fmi" / "fmu_model.h"]:
        shutil.copyfile(path, folder / path.name)
    (folder / "model_variables.h").write_text(codegen.c_header(part, part_of=system))
    return [f"{part.identifier}/{path.name}" for path in glue]


def stage_sources(spec: ModelSpec, destination: Path, layer: str = LAYER_SOURCE) -> list[str]:
    """Copy the sources flat into ``destination`` with the generated table and the generic
    FMI layer ``layer``; a composite FMU's parts go in a folder each (see
    :func:`_stage_part`).

    Returns the names of the C files to compile, as listed in ``SourceFiles``.
    """
    destination.mkdir(parents=True, exist_ok=True)
    c_files = []
    for path in [*source_paths(spec, layer), *header_paths(spec)]:
        target = destination / path.name
        if target.exists():
            raise BuildError(f"two sources of {spec.identifier} are named {path.name}")
        shutil.copyfile(path, target)
        if path.suffix == ".c":
            c_files.append(path.name)
    for part in spec.parts:
        c_files += _stage_part(part, spec, destination / part.identifier)
    (destination / "model_variables.h").write_text(codegen.c_header(spec))
    if spec.parts:
        (destination / "model_parts.h").write_text(codegen.c_parts_header(spec))
    (destination / GENERATED_TABLE).write_text(codegen.c_table(spec))
    return [*c_files, GENERATED_TABLE]


def documentation(spec: ModelSpec) -> str:
    """A short HTML page with the variables of ``spec`` for ``documentation/index.html``."""
    rows = "\n".join(
        f"<tr><td>{html.escape(v.name)}</td><td>{vr}</td><td>{v.causality}</td>"
        f"<td>{html.escape(v.unit or '1')}</td><td>{'' if v.start is None else v.start}</td>"
        f"<td>{html.escape(v.description)}</td></tr>"
        for vr, v in enumerate(spec.variables))
    return (
        f"<!DOCTYPE html>\n<html><head><meta charset='utf-8'><title>{spec.identifier}</title>"
        f"</head><body>\n<h1>{spec.identifier}</h1>\n<p>{html.escape(spec.description)}.</p>\n"
        "<p>Time in the equations is tau = earth_rate * (t - startTime); one sidereal day is "
        "tau = 2 pi. The inertial frame xi has xi3 along the Earth's axis and xi1 in the local "
        "meridian plane at the start time.</p>\n"
        "<table border='1'><tr><th>name</th><th>value reference</th><th>causality</th>"
        f"<th>unit</th><th>start</th><th>description</th></tr>\n{rows}\n</table>\n"
        "</body></html>\n")


def _write_zip_entry(archive: zipfile.ZipFile, name: str, data: bytes) -> None:
    info = zipfile.ZipInfo(name, date_time=_ZIP_DATE)
    info.compress_type = zipfile.ZIP_DEFLATED
    info.external_attr = 0o644 << 16
    archive.writestr(info, data)


def _cross_binaries(spec: ModelSpec, sources: Path, c_files: Sequence[str],
                    work: Path) -> list[tuple[str, Path]]:
    """(archive name, file) of the win64 and darwin64 binaries whose toolchains are here."""
    binaries = []
    for name, missing in platforms.available_targets().items():
        if name == "linux64":
            continue
        if missing:
            print(f"note: {spec.identifier}.fmu without {missing}", file=sys.stderr)
            continue
        target = platforms.TARGETS[name]
        output = work / name / f"{spec.identifier}{target.suffix}"
        binaries.append((target.binary_path(spec.identifier),
                         platforms.compile_for(target, sources, c_files, output)))
    return binaries


def build_fmu(spec: ModelSpec, dist: Path = DEFAULT_DIST, extra_flags: Sequence[str] = (),
              cross: bool = True) -> Path:
    """Build ``dist/<Model>.fmu`` and return its path.

    The FMU holds the linux64 binary, and the win64 and darwin64 binaries when ``cross``
    and their toolchains are installed (a missing one is named on stderr).
    ``extra_flags`` (e.g. sanitizers) apply to the linux64 binary, which then goes alone.
    """
    with tempfile.TemporaryDirectory(prefix=f"ngfmu-{spec.identifier}-") as tmp:
        sources = Path(tmp) / "sources"
        c_files = stage_sources(spec, sources)
        binary = compile_shared_library(sources, c_files, Path(tmp) / f"{spec.identifier}.so",
                                        extra_flags)
        others = _cross_binaries(spec, sources, c_files, Path(tmp)) if cross and not extra_flags \
            else []
        dist.mkdir(parents=True, exist_ok=True)
        fmu = dist / f"{spec.identifier}.fmu"
        partial = fmu.with_suffix(".fmu.part")
        with zipfile.ZipFile(partial, "w") as archive:
            _write_zip_entry(archive, "modelDescription.xml",
                             codegen.model_description(spec, c_files).encode())
            _write_zip_entry(archive, f"binaries/linux64/{spec.identifier}.so", binary.read_bytes())
            for name, path in others:
                _write_zip_entry(archive, name, path.read_bytes())
            for path in sorted(p for p in sources.rglob("*") if p.is_file()):
                _write_zip_entry(archive, f"sources/{path.relative_to(sources).as_posix()}",
                                 path.read_bytes())
            _write_zip_entry(archive, "documentation/index.html", documentation(spec).encode())
        partial.replace(fmu)
    return fmu


def build_fmu_fmi3(spec: ModelSpec, dist: Path = DEFAULT_DIST,
                   extra_flags: Sequence[str] = ()) -> Path:
    """Build the FMI 3.0 edition ``dist/fmi3/<Model>.fmu`` (x86_64-linux) and return its
    path: the same model sources and variable table as the FMI 2.0 FMU, compiled with
    the FMI 3.0 layer. Raises :class:`BuildError` unless the binary exports exactly
    :data:`ngfmu.fmu.platforms.FMI3_FUNCTIONS`."""
    with tempfile.TemporaryDirectory(prefix=f"ngfmu-{spec.identifier}-fmi3-") as tmp:
        sources = Path(tmp) / "sources"
        c_files = stage_sources(spec, sources, FMI3_LAYER_SOURCE)
        binary = compile_shared_library(sources, c_files, Path(tmp) / f"{spec.identifier}.so",
                                        extra_flags)
        exported = platforms.exported_symbols(binary)
        if exported != set(platforms.FMI3_FUNCTIONS):
            raise BuildError(
                f"{binary.name} (FMI 3.0): missing exports "
                f"{sorted(set(platforms.FMI3_FUNCTIONS) - exported)}, unexpected exports "
                f"{sorted(exported - set(platforms.FMI3_FUNCTIONS))}")
        folder = dist / FMI3_SUBDIR
        folder.mkdir(parents=True, exist_ok=True)
        fmu = folder / f"{spec.identifier}.fmu"
        partial = fmu.with_suffix(".fmu.part")
        with zipfile.ZipFile(partial, "w") as archive:
            _write_zip_entry(archive, "modelDescription.xml",
                             codegen.model_description_fmi3(spec).encode())
            _write_zip_entry(archive, f"binaries/{FMI3_PLATFORM}/{spec.identifier}.so",
                             binary.read_bytes())
            _write_zip_entry(archive, "documentation/index.html", documentation(spec).encode())
        partial.replace(fmu)
    return fmu


def build_batch_runner(dist: Path = DEFAULT_DIST) -> Path:
    """Compile the Monte Carlo batch runner into ``dist/ngfmu_batch.so``; its path."""
    dist.mkdir(parents=True, exist_ok=True)
    target = dist / BATCH_RUNNER
    with tempfile.TemporaryDirectory(prefix="ngfmu-batch-") as tmp:
        library = compile_shared_library(BATCH_SOURCE.parent, [BATCH_SOURCE.name],
                                         Path(tmp) / BATCH_RUNNER, ["-ldl"])
        partial = target.with_suffix(".so.part")
        shutil.copyfile(library, partial)
        partial.replace(target)
    return target


def build_all(dist: Path = DEFAULT_DIST, models: Sequence[str] | None = None,
              extra_flags: Sequence[str] = (), cross: bool = True,
              container: bool = False) -> list[Path]:
    """Build the FMUs named in ``models`` into ``dist``, and their FMI 3.0 editions into
    ``dist/fmi3``; by default all of them, the coupled NGSystem.fmu
    (composed natively from the C glue of its parts) among them, and the Monte Carlo batch
    runner ngfmu_batch.so.

    ``container`` also makes the alternative coupled FMU with fmu-manipulation-toolbox's
    fmucontainer, as ``dist/container/NGSystem.fmu`` (it needs NGDrift.fmu and
    NGCompensator.fmu in ``dist``)."""
    names = list(MODELS) if models is None else list(models)
    unknown = [name for name in names if name not in MODELS]
    if unknown:
        raise BuildError(f"unknown model(s) {unknown}; known: {sorted(MODELS)}")
    built = [build_fmu(MODELS[name], dist, extra_flags, cross) for name in names]
    built += [build_fmu_fmi3(MODELS[name], dist, extra_flags) for name in names]
    if models is None and not extra_flags:
        built.append(build_batch_runner(dist))
    if container:
        built.append(build_container(dist, dist / "container" / "NGSystem.fmu"))
    return built


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``build_fmu.py`` and ``ngfmu build``."""
    parser.add_argument("--dist", type=Path, default=DEFAULT_DIST,
                        help="output folder of the .fmu files (default: dist/)")
    parser.add_argument("--model", action="append", choices=sorted(MODELS),
                        help="build only this model (repeatable; default: all)")
    parser.add_argument("--linux-only", action="store_true",
                        help="skip the win64 and darwin64 cross-builds")
    parser.add_argument("--container", action="store_true",
                        help="also make container/NGSystem.fmu with fmucontainer (the "
                        "alternative to the native NGSystem.fmu)")


def run(args: argparse.Namespace) -> int:
    """Build as ``args`` say; print each FMU written."""
    try:
        for fmu in build_all(args.dist, args.model, cross=not args.linux_only,
                             container=args.container):
            print(f"wrote {fmu}")
    except BuildError as error:
        print(f"error: {error}", file=sys.stderr)
        return 1
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``python build_fmu.py``."""
    parser = argparse.ArgumentParser(description="Compile the C sources and package the FMUs.")
    add_arguments(parser)
    return run(parser.parse_args(argv))
