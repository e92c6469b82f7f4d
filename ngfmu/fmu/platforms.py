"""Cross-compile the FMU binaries for Windows and macOS, and inspect binaries.

Three FMI 2.0 platforms are built from the same staged sources
(:func:`ngfmu.fmu.build.stage_sources`):

- ``linux64``: the system C compiler, as :func:`ngfmu.fmu.compiler.compile_shared_library`.
- ``win64``: MinGW-w64 (``x86_64-w64-mingw32-gcc``); libgcc is linked statically, so the
  DLL needs nothing but Windows system DLLs (KERNEL32, msvcrt).
- ``darwin64``: a universal x86_64 + arm64 dylib, both slices compiled with the
  ``zig cc`` clang that the PyPI package ``ziglang`` ships (it brings the macOS libSystem
  stubs, so no SDK is needed) and joined by ``llvm-lipo`` (Debian's ``llvm``).

Only the ``fmi2*`` functions are exported (``-fvisibility=hidden``; on Windows only the
``__declspec(dllexport)`` functions of ``fmi2Functions.h``). :func:`exported_symbols`,
:func:`imported_libraries` and :func:`macos_min_versions` read ELF, PE and Mach-O
(thin or fat) files with LIEF, so checking a binary needs no platform tools.
"""

from __future__ import annotations

import glob
import importlib.util
import os
import re
import shutil
import subprocess
import sys
import tempfile
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import lief

from ngfmu.fmu import compiler as cc

FMI2_COMMON_FUNCTIONS: tuple[str, ...] = (
    "fmi2GetTypesPlatform", "fmi2GetVersion", "fmi2SetDebugLogging",
    "fmi2Instantiate", "fmi2FreeInstance",
    "fmi2SetupExperiment", "fmi2EnterInitializationMode", "fmi2ExitInitializationMode",
    "fmi2Terminate", "fmi2Reset",
    "fmi2GetReal", "fmi2GetInteger", "fmi2GetBoolean", "fmi2GetString",
    "fmi2SetReal", "fmi2SetInteger", "fmi2SetBoolean", "fmi2SetString",
    "fmi2GetFMUstate", "fmi2SetFMUstate", "fmi2FreeFMUstate",
    "fmi2SerializedFMUstateSize", "fmi2SerializeFMUstate", "fmi2DeSerializeFMUstate",
    "fmi2GetDirectionalDerivative",
)
"""The 25 functions every FMI 2.0 FMU exports (FMI 2.0.4, section 2.1)."""

FMI2_CS_ONLY_FUNCTIONS: tuple[str, ...] = (
    "fmi2SetRealInputDerivatives", "fmi2GetRealOutputDerivatives",
    "fmi2DoStep", "fmi2CancelStep",
    "fmi2GetStatus", "fmi2GetRealStatus", "fmi2GetIntegerStatus", "fmi2GetBooleanStatus",
    "fmi2GetStringStatus",
)
"""The 9 functions of the Co-Simulation interface (FMI 2.0.4, section 4.2)."""

FMI2_CS_FUNCTIONS: tuple[str, ...] = FMI2_COMMON_FUNCTIONS + FMI2_CS_ONLY_FUNCTIONS
"""All 34 functions a Co-Simulation FMU must export."""

FMI2_ME_ONLY_FUNCTIONS: tuple[str, ...] = (
    "fmi2EnterEventMode", "fmi2NewDiscreteStates", "fmi2EnterContinuousTimeMode",
    "fmi2CompletedIntegratorStep", "fmi2SetTime", "fmi2SetContinuousStates",
    "fmi2GetDerivatives", "fmi2GetEventIndicators", "fmi2GetContinuousStates",
    "fmi2GetNominalsOfContinuousStates",
)
"""The 10 functions of the Model Exchange interface (FMI 2.0.4, section 3.2)."""

FMI2_FUNCTIONS: tuple[str, ...] = FMI2_CS_FUNCTIONS + FMI2_ME_ONLY_FUNCTIONS
"""All 44 functions the binaries export: one binary serves Co-Simulation and Model
Exchange (a Co-Simulation-only model refuses fmi2ModelExchange at fmi2Instantiate)."""

FMI3_FUNCTIONS: tuple[str, ...] = (
    "fmi3GetVersion", "fmi3SetDebugLogging",
    "fmi3InstantiateModelExchange", "fmi3InstantiateCoSimulation",
    "fmi3InstantiateScheduledExecution", "fmi3FreeInstance",
    "fmi3EnterInitializationMode", "fmi3ExitInitializationMode", "fmi3EnterEventMode",
    "fmi3Terminate", "fmi3Reset",
    "fmi3GetFloat32", "fmi3GetFloat64", "fmi3GetInt8", "fmi3GetUInt8", "fmi3GetInt16",
    "fmi3GetUInt16", "fmi3GetInt32", "fmi3GetUInt32", "fmi3GetInt64", "fmi3GetUInt64",
    "fmi3GetBoolean", "fmi3GetString", "fmi3GetBinary", "fmi3GetClock",
    "fmi3SetFloat32", "fmi3SetFloat64", "fmi3SetInt8", "fmi3SetUInt8", "fmi3SetInt16",
    "fmi3SetUInt16", "fmi3SetInt32", "fmi3SetUInt32", "fmi3SetInt64", "fmi3SetUInt64",
    "fmi3SetBoolean", "fmi3SetString", "fmi3SetBinary", "fmi3SetClock",
    "fmi3GetNumberOfVariableDependencies", "fmi3GetVariableDependencies",
    "fmi3GetFMUState", "fmi3SetFMUState", "fmi3FreeFMUState",
    "fmi3SerializedFMUStateSize", "fmi3SerializeFMUState", "fmi3DeserializeFMUState",
    "fmi3GetDirectionalDerivative", "fmi3GetAdjointDerivative",
    "fmi3EnterConfigurationMode", "fmi3ExitConfigurationMode",
    "fmi3GetIntervalDecimal", "fmi3GetIntervalFraction", "fmi3GetShiftDecimal",
    "fmi3GetShiftFraction", "fmi3SetIntervalDecimal", "fmi3SetIntervalFraction",
    "fmi3SetShiftDecimal", "fmi3SetShiftFraction", "fmi3EvaluateDiscreteStates",
    "fmi3UpdateDiscreteStates",
    "fmi3EnterContinuousTimeMode", "fmi3CompletedIntegratorStep", "fmi3SetTime",
    "fmi3SetContinuousStates", "fmi3GetContinuousStateDerivatives", "fmi3GetEventIndicators",
    "fmi3GetContinuousStates", "fmi3GetNominalsOfContinuousStates",
    "fmi3GetNumberOfEventIndicators", "fmi3GetNumberOfContinuousStates",
    "fmi3EnterStepMode", "fmi3GetOutputDerivatives", "fmi3DoStep", "fmi3ActivateModelPartition",
)
"""All functions of FMI 3.0 (fmi3Functions.h), which every FMI 3.0 binary exports."""

MINGW_CC = "x86_64-w64-mingw32-gcc"

WIN64_FLAGS: tuple[str, ...] = (
    "-static", "-static-libgcc",
    "-Wl,--exclude-all-symbols",  # export only the __declspec(dllexport) functions
    "-Wl,--no-insert-timestamp",  # reproducible DLL: no time stamp, and
    "-Wl,--disable-auto-image-base",  # no image base hashed from the output path
    "-s",
)
"""Extra flags of the win64 build (after :data:`ngfmu.fmu.compiler.WARNINGS`)."""

WINDOWS_SYSTEM_DLLS: frozenset[str] = frozenset({
    "kernel32.dll", "msvcrt.dll", "ucrtbase.dll", "ntdll.dll", "user32.dll",
    "advapi32.dll",
})
"""DLLs (lower case) present on every Windows; also any ``api-ms-win-*`` API set."""

MACOS_SYSTEM_LIBRARIES: frozenset[str] = frozenset({"/usr/lib/libSystem.B.dylib"})
"""The only library the dylib may link."""

MACHO_LINKER_SYMBOLS: frozenset[str] = frozenset({"_mh_dylib_header", "__dso_handle"})
"""Symbols zig's Mach-O linker synthesizes and exports in every dylib (Apple's ld64 keeps
them private); names as :func:`exported_symbols` gives them, one underscore stripped."""

MACOS_MIN_VERSIONS: dict[str, str] = {"x86_64": "10.13", "arm64": "11.0"}
"""Minimum macOS of each slice (arm64 Macs start at 11.0)."""

_ZIG_ARCH = {"x86_64": "x86_64", "arm64": "aarch64"}

_FAT_ALIGN = 14  # log2 of the alignment of each slice in the universal dylib

LIPO_MISSING = ("darwin64: llvm-lipo not found; install Debian's llvm "
                "(apt-get install --no-install-recommends llvm) or put llvm-lipo on PATH")


class BinaryFormatError(ValueError):
    """A file is not a binary this module can read, or it is malformed."""


# ---- targets -----------------------------------------------------------------------


@dataclass(frozen=True)
class Target:
    """An FMI 2.0 platform: where its binary goes in the FMU and how it is compiled.

    ``toolchain`` returns the command prefix of the compiler, or None when it is not
    installed; ``missing`` then says what to install. ``tools`` are the other programs
    the build runs: (finder, what to install), the finder returning None when the program
    is missing. ``builder`` compiles with the compiler prefix:
    ``builder(compiler, sources_dir, c_files, output)``.
    """

    platform: str
    """Folder name under ``binaries/`` in the FMU: linux64, win64, darwin64."""
    suffix: str
    """File suffix of the shared library: .so, .dll, .dylib."""
    toolchain: Callable[[], list[str] | None]
    missing: str
    builder: Callable[[list[str], Path, Sequence[str], Path], None]
    tools: tuple[tuple[Callable[[], str | None], str], ...] = ()

    def missing_tools(self) -> str | None:
        """What to install before this platform can be built, or None when nothing."""
        messages = [] if self.toolchain() else [self.missing]
        messages += [missing for find, missing in self.tools if find() is None]
        return "; ".join(messages) or None

    def binary_path(self, identifier: str) -> str:
        """The path of the binary inside the FMU, e.g. ``binaries/win64/NGDrift.dll``."""
        return f"binaries/{self.platform}/{identifier}{self.suffix}"


def _run(command: Sequence[str], what: str) -> None:
    result = subprocess.run(list(command), capture_output=True, text=True, check=False)
    if result.returncode != 0:
        raise cc.BuildError(f"compiling {what} failed:\n{' '.join(command)}\n"
                                f"{result.stdout}{result.stderr}")


def _sources(sources_dir: Path, c_files: Sequence[str]) -> list[str]:
    return [str(sources_dir / name) for name in c_files]


def _includes(sources_dir: Path) -> list[str]:
    return ["-I", str(sources_dir), "-I", str(cc.fmi_headers_dir())]


def _linux_toolchain() -> list[str] | None:
    try:
        return [cc.compiler()]
    except cc.BuildError:
        return None


def _build_linux(_compiler: list[str], sources_dir: Path, c_files: Sequence[str],
                 output: Path) -> None:
    cc.compile_shared_library(sources_dir, c_files, output)


def _mingw_toolchain() -> list[str] | None:
    path = shutil.which(MINGW_CC)
    return [path] if path else None


def _build_win64(compiler: list[str], sources_dir: Path, c_files: Sequence[str],
                 output: Path) -> None:
    _run([*compiler, "-std=c99", cc.OPTIMIZATION, "-shared", "-fvisibility=hidden", *cc.WARNINGS,
          *WIN64_FLAGS, *_includes(sources_dir), *_sources(sources_dir, c_files),
          "-o", str(output), "-lm"], output.name)
    foreign = non_system_imports(output)
    if foreign:
        raise cc.BuildError(f"{output.name} depends on non-system DLLs {foreign}; "
                                "they must be linked statically")


def _zig_toolchain() -> list[str] | None:
    if importlib.util.find_spec("ziglang") is not None:
        return [sys.executable, "-m", "ziglang"]
    path = shutil.which("zig")
    return [path] if path else None


def lipo() -> str | None:
    """The ``llvm-lipo`` executable, or None when it is not installed.

    Debian's ``llvm`` package puts it on PATH only as ``llvm-lipo-<version>`` and as
    ``llvm-lipo`` in ``/usr/lib/llvm-<version>/bin``; the newest version wins.
    """
    found = shutil.which("llvm-lipo")
    if found:
        return found
    patterns = [str(Path(entry) / "llvm-lipo-*")
                for entry in os.environ.get("PATH", "").split(os.pathsep) if entry]
    patterns.append("/usr/lib/llvm-*/bin/llvm-lipo")
    versions = {}
    for pattern in patterns:
        for path in glob.glob(pattern):
            match = re.search(r"llvm-(?:lipo-)?(\d+)(?:/bin/llvm-lipo)?$", path)
            if match and os.access(path, os.X_OK):
                versions.setdefault(int(match.group(1)), path)
    return versions[max(versions)] if versions else None


def write_fat_macho(images: Sequence[Path], output: Path) -> Path:
    """Join the thin Mach-O files ``images`` into the universal (fat) binary ``output``
    with ``llvm-lipo -create``.

    Every slice is aligned to 2**14, the page size of arm64 macOS (llvm-lipo would put an
    x86_64 slice at 2**12): that keeps the layout, and the bytes, of the dylibs this
    project wrote before it used llvm-lipo.
    """
    tool = lipo()
    if tool is None:
        raise cc.BuildError(LIPO_MISSING)
    command = [tool, "-create", *map(str, images), "-output", str(output)]
    for image in images:
        for piece in macho_slices(image):
            command += ["-segalign", piece.arch, f"{1 << _FAT_ALIGN:x}"]
    _run(command, output.name)
    return output


def _build_darwin64(zig: list[str], sources_dir: Path, c_files: Sequence[str],
                    output: Path) -> None:
    with tempfile.TemporaryDirectory(prefix="ngfmu-darwin64-") as tmp:
        jobs = []
        for arch, minimum in MACOS_MIN_VERSIONS.items():
            thin = Path(tmp) / f"{output.stem}.{arch}{output.suffix}"
            command = [
                *zig, "cc", "-target", f"{_ZIG_ARCH[arch]}-macos.{minimum}",
                "-std=c99", cc.OPTIMIZATION, "-fPIC", "-shared", "-fvisibility=hidden",
                *cc.WARNINGS,
                f"-Wl,-install_name,@rpath/{output.name}",
                "-Wl,-S",  # no debug map (it names the source paths): reproducible
                *_includes(sources_dir), *_sources(sources_dir, c_files), "-o", str(thin),
            ]
            process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                       text=True)
            jobs.append((arch, thin, command, process))
        failures = []
        for arch, _thin, command, process in jobs:
            log, _ = process.communicate()
            if process.returncode != 0:
                failures.append(f"{arch}:\n{' '.join(command)}\n{log}")
        if failures:
            raise cc.BuildError(f"compiling {output.name} failed:\n" + "\n".join(failures))
        write_fat_macho([thin for _arch, thin, _c, _p in jobs], output)
    versions = macos_min_versions(output)
    if versions != MACOS_MIN_VERSIONS:
        raise cc.BuildError(f"{output.name} has slices/minimum macOS {versions}, "
                                f"expected {MACOS_MIN_VERSIONS}")
    foreign = sorted(set(imported_libraries(output)) - MACOS_SYSTEM_LIBRARIES)
    if foreign:
        raise cc.BuildError(f"{output.name} links non-system libraries {foreign}")


TARGETS: dict[str, Target] = {
    target.platform: target for target in (
        Target("linux64", ".so", _linux_toolchain,
               "linux64: no C compiler found; install gcc (apt-get install gcc) or set CC",
               _build_linux),
        Target("win64", ".dll", _mingw_toolchain,
               f"win64: {MINGW_CC} not found; install Debian's MinGW-w64 C compiler "
               "(apt-get install --no-install-recommends gcc-mingw-w64-x86-64-win32, "
               "or the full mingw-w64)",
               _build_win64),
        Target("darwin64", ".dylib", _zig_toolchain,
               "darwin64: zig not found; pip install ziglang (into the Python that runs "
               "the build) or put zig on PATH",
               _build_darwin64, ((lipo, LIPO_MISSING),)),
    )
}
"""Every platform this project builds, by FMI platform name."""


def available_targets() -> dict[str, str | None]:
    """For each platform: None when its toolchain is installed, else what to install."""
    return {name: target.missing_tools() for name, target in TARGETS.items()}


def compile_for(target: Target | str, sources_dir: Path, c_files: Sequence[str],
                output: Path) -> Path:
    """Compile the staged ``c_files`` of ``sources_dir`` into ``output`` for ``target``.

    ``target`` is a :class:`Target` or its platform name. The result is checked: all
    :data:`FMI2_FUNCTIONS` exported and no other name (but the
    :data:`MACHO_LINKER_SYMBOLS` of a dylib), only system libraries imported
    (and for darwin64 both slices with their minimum macOS). Raises
    :class:`ngfmu.fmu.build.BuildError` when the toolchain is missing or a check fails.
    """
    if isinstance(target, str):
        if target not in TARGETS:
            raise cc.BuildError(f"unknown platform {target!r}; known: {sorted(TARGETS)}")
        target = TARGETS[target]
    missing = target.missing_tools()
    compiler = target.toolchain()
    if missing or compiler is None:
        raise cc.BuildError(missing or target.missing)
    output.parent.mkdir(parents=True, exist_ok=True)
    target.builder(compiler, sources_dir, c_files, output)
    exported = exported_symbols(output)
    missing = sorted(set(FMI2_FUNCTIONS) - exported)
    tolerated = MACHO_LINKER_SYMBOLS if target.suffix == ".dylib" else frozenset()
    extra = sorted(name for name in exported - tolerated if not name.startswith("fmi2"))
    if missing or extra:
        raise cc.BuildError(f"{output.name}: missing exports {missing}, "
                                f"unexpected exports {extra}")
    return output


# ---- reading binaries --------------------------------------------------------------


def _lief():  # noqa: ANN202 (the module, imported on first use)
    """LIEF, imported when a binary is first read: its import takes half a second, which
    every command that only names the build's paths (the command line, the Monte Carlo
    workers) would otherwise pay."""
    import lief

    return lief


def _quiet() -> lief.logging.Scoped:
    lief = _lief()
    # zig writes an empty LC_FUNCTION_STARTS, which LIEF reports on stderr while parsing
    # ("Can't read value at offset"); a file LIEF cannot read still fails loudly below.
    return lief.logging.level_scope(lief.logging.LEVEL.CRITICAL)


def _parse(binary: Path) -> lief.ELF.Binary | lief.PE.Binary | lief.MachO.FatBinary:
    """The ELF or PE image, or the Mach-O slices (one for a thin file), of ``binary``."""
    lief = _lief()
    path = str(binary)
    with _quiet():
        if lief.is_elf(path):
            parsed = lief.ELF.parse(path)
        elif lief.is_pe(path):
            parsed = lief.PE.parse(path)
        elif lief.is_macho(path):
            parsed = lief.MachO.parse(path)
        else:
            raise BinaryFormatError(f"{binary} is not an ELF, PE or Mach-O file")
    if parsed is None:
        raise BinaryFormatError(f"{binary} is malformed (LIEF cannot parse it)")
    return parsed


@dataclass(frozen=True)
class MachOSlice:
    """What this module reads from one architecture of a Mach-O file."""

    arch: str
    """x86_64 or arm64 (or the hex CPU type of another architecture)."""
    cputype: int
    cpusubtype: int
    exports: frozenset[str]
    """Exported symbol names, without the leading underscore of C names."""
    libraries: tuple[str, ...]
    """Install names of the linked dylibs (LC_LOAD_DYLIB and kin)."""
    min_macos: str | None
    """Minimum macOS: LC_BUILD_VERSION minos, else LC_VERSION_MIN_MACOSX."""


_CPU_TYPES = {0x01000007: "x86_64", 0x0100000C: "arm64"}


def _dylib_commands() -> frozenset[object]:
    """The load commands that name a linked dylib."""
    lc = _lief().MachO.LoadCommand.TYPE
    return frozenset({lc.LOAD_DYLIB, lc.LAZY_LOAD_DYLIB, lc.LOAD_WEAK_DYLIB,
                      lc.REEXPORT_DYLIB, lc.LOAD_UPWARD_DYLIB})


def _version(parts: Sequence[int]) -> str:
    major, minor, patch = parts
    return f"{major}.{minor}.{patch}" if patch else f"{major}.{minor}"


def _slice(image: lief.MachO.Binary) -> MachOSlice:
    lief = _lief()
    build_minos = version_min = None
    for command in image.commands:
        if (isinstance(command, lief.MachO.BuildVersion)
                and command.platform == lief.MachO.BuildVersion.PLATFORMS.MACOS):
            build_minos = _version(command.minos)
        elif (isinstance(command, lief.MachO.VersionMin)
              and command.command == lief.MachO.LoadCommand.TYPE.VERSION_MIN_MACOSX):
            version_min = _version(command.version)
    cputype = int(image.header.cpu_type)
    dylib_commands = _dylib_commands()
    return MachOSlice(
        arch=_CPU_TYPES.get(cputype, f"{cputype:#x}"), cputype=cputype,
        cpusubtype=int(image.header.cpu_subtype),
        exports=frozenset(name[1:] if name.startswith("_") else name
                          for name in (symbol.name for symbol in image.exported_symbols)),
        libraries=tuple(library.name for library in image.libraries
                        if library.command in dylib_commands),
        min_macos=build_minos or version_min)


def macho_slices(binary: Path) -> list[MachOSlice]:
    """The architectures of a Mach-O file: one for a thin image, each of a fat one."""
    lief = _lief()
    parsed = _parse(binary)
    if not isinstance(parsed, lief.MachO.FatBinary):
        raise BinaryFormatError(f"{binary} is not a Mach-O file")
    return [_slice(image) for image in parsed]


def macos_min_versions(binary: Path) -> dict[str, str | None]:
    """Minimum macOS version of each architecture of a Mach-O file, e.g. ``{"arm64": "11.0"}``."""
    return {piece.arch: piece.min_macos for piece in macho_slices(binary)}


def exported_symbols(binary: Path) -> set[str]:
    """The names a shared library exports (read with LIEF).

    ELF: defined global/weak default- or protected-visibility symbols of ``.dynsym``;
    PE: the names of the export directory; Mach-O: the symbols LIEF finds exported (dyld
    export trie and LC_SYMTAB), without the leading underscore; for a fat file the union
    of its slices (see :func:`macho_slices` for each).
    """
    lief = _lief()
    parsed = _parse(binary)
    if isinstance(parsed, lief.ELF.Binary):
        exportable = (lief.ELF.Symbol.BINDING.GLOBAL, lief.ELF.Symbol.BINDING.WEAK)
        visible = (lief.ELF.Symbol.VISIBILITY.DEFAULT, lief.ELF.Symbol.VISIBILITY.PROTECTED)
        return {symbol.name for symbol in parsed.dynamic_symbols
                if symbol.name and symbol.shndx != 0  # SHN_UNDEF: imported
                and symbol.binding in exportable and symbol.visibility in visible}
    if isinstance(parsed, lief.PE.Binary):
        export = parsed.get_export() if parsed.has_exports else None
        # LIEF names an ordinal-only forwarder by its target ("shlwapi.Foo"), marking it
        # extern but not forwarded: that is no name of the export directory
        return {entry.name for entry in export.entries
                if entry.name and (entry.is_forwarded or not entry.is_extern)} if export else set()
    return {name for image in parsed for name in _slice(image).exports}


def imported_libraries(binary: Path) -> list[str]:
    """The shared libraries a binary loads (read with LIEF): ELF DT_NEEDED, PE import and
    delay-import DLL names, Mach-O LC_LOAD_DYLIB (and kin) install names, in file order,
    no duplicates."""
    lief = _lief()
    parsed = _parse(binary)
    if isinstance(parsed, lief.ELF.Binary):
        names = list(parsed.libraries)
    elif isinstance(parsed, lief.PE.Binary):
        names = [entry.name for entry in parsed.imports]
        names += [entry.name for entry in parsed.delay_imports]
    else:
        names = [name for image in parsed for name in _slice(image).libraries]
    return list(dict.fromkeys(names))


def non_system_imports(dll: Path) -> list[str]:
    """The DLLs a Windows binary imports that are not part of Windows (e.g. libgcc_s_seh-1)."""
    return [name for name in imported_libraries(dll)
            if name.lower() not in WINDOWS_SYSTEM_DLLS
            and not name.lower().startswith(("api-ms-win-", "ext-ms-win-"))]
