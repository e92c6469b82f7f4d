"""Cross-compile the FMU binaries for Windows and macOS, and inspect binaries.

Three FMI 2.0 platforms are built from the same staged sources
(:func:`ngfmu.fmu.build.stage_sources`):

- ``linux64``: the system C compiler, as :func:`ngfmu.fmu.compiler.compile_shared_library`.
- ``win64``: MinGW-w64 (``x86_64-w64-mingw32-gcc``); libgcc is linked statically, so the
  DLL needs nothing but Windows system DLLs (KERNEL32, msvcrt).
- ``darwin64``: a universal x86_64 + arm64 dylib, both slices compiled with the
  ``zig cc`` clang that the PyPI package ``ziglang`` ships (it brings the macOS libSystem
  stubs, so no SDK is needed) and joined by a small pure-Python fat-binary writer.

Only the ``fmi2*`` functions are exported (``-fvisibility=hidden``; on Windows only the
``__declspec(dllexport)`` functions of ``fmi2Functions.h``). :func:`exported_symbols`,
:func:`imported_libraries` and :func:`macos_min_versions` read ELF, PE and Mach-O
(thin or fat) files in pure Python, so checking a binary needs no platform tools.
"""

from __future__ import annotations

import importlib.util
import shutil
import struct
import subprocess
import sys
import tempfile
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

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

# Mach-O constants (<mach-o/loader.h>, <mach-o/fat.h>, <mach/machine.h>).
_MH_MAGIC_64 = 0xFEEDFACF
_FAT_MAGIC = 0xCAFEBABE
_FAT_MAGIC_64 = 0xCAFEBABF
_CPU_TYPES = {0x01000007: "x86_64", 0x0100000C: "arm64"}
_FAT_ALIGN = 14  # 2**14: the page size of arm64 macOS, and what lipo uses for both
_LC_SYMTAB = 0x2
_LC_LOAD_DYLIB = 0xC
_LC_LAZY_LOAD_DYLIB = 0x20
_LC_DYLD_INFO = 0x22
_LC_DYLD_INFO_ONLY = 0x80000022
_LC_LOAD_WEAK_DYLIB = 0x80000018
_LC_REEXPORT_DYLIB = 0x8000001F
_LC_LOAD_UPWARD_DYLIB = 0x80000023
_LC_DYLD_EXPORTS_TRIE = 0x80000033
_LC_VERSION_MIN_MACOSX = 0x24
_LC_BUILD_VERSION = 0x32
_PLATFORM_MACOS = 1
_DYLIB_COMMANDS = (_LC_LOAD_DYLIB, _LC_LAZY_LOAD_DYLIB, _LC_LOAD_WEAK_DYLIB,
                   _LC_REEXPORT_DYLIB, _LC_LOAD_UPWARD_DYLIB)


class BinaryFormatError(ValueError):
    """A file is not a binary this module can read, or it is malformed."""


# ---- targets -----------------------------------------------------------------------


@dataclass(frozen=True)
class Target:
    """An FMI 2.0 platform: where its binary goes in the FMU and how it is compiled.

    ``toolchain`` returns the command prefix of the compiler, or None when it is not
    installed; ``missing`` then says what to install. ``builder`` compiles with that
    prefix: ``builder(compiler, sources_dir, c_files, output)``.
    """

    platform: str
    """Folder name under ``binaries/`` in the FMU: linux64, win64, darwin64."""
    suffix: str
    """File suffix of the shared library: .so, .dll, .dylib."""
    toolchain: Callable[[], list[str] | None]
    missing: str
    builder: Callable[[list[str], Path, Sequence[str], Path], None]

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
    _run([*compiler, "-std=c99", "-O2", "-shared", "-fvisibility=hidden", *cc.WARNINGS,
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


def _build_darwin64(zig: list[str], sources_dir: Path, c_files: Sequence[str],
                    output: Path) -> None:
    with tempfile.TemporaryDirectory(prefix="ngfmu-darwin64-") as tmp:
        jobs = []
        for arch, minimum in MACOS_MIN_VERSIONS.items():
            thin = Path(tmp) / f"{output.stem}.{arch}{output.suffix}"
            command = [
                *zig, "cc", "-target", f"{_ZIG_ARCH[arch]}-macos.{minimum}",
                "-std=c99", "-O2", "-fPIC", "-shared", "-fvisibility=hidden", *cc.WARNINGS,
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
        write_fat_macho([thin.read_bytes() for _arch, thin, _c, _p in jobs], output)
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
               _build_darwin64),
    )
}
"""Every platform this project builds, by FMI platform name."""


def available_targets() -> dict[str, str | None]:
    """For each platform: None when its toolchain is installed, else what to install."""
    return {name: None if target.toolchain() else target.missing
            for name, target in TARGETS.items()}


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
    compiler = target.toolchain()
    if compiler is None:
        raise cc.BuildError(target.missing)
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


def _kind(data: bytes) -> str:
    if data[:4] == b"\x7fELF":
        return "elf"
    if data[:2] == b"MZ":
        return "pe"
    if len(data) >= 4 and struct.unpack_from(">I", data)[0] in (_FAT_MAGIC, _FAT_MAGIC_64):
        return "fat"
    if len(data) >= 4 and struct.unpack_from("<I", data)[0] == _MH_MAGIC_64:
        return "macho"
    raise BinaryFormatError("not an ELF, PE or 64-bit little-endian Mach-O file")


def _cstring(data: bytes, offset: int) -> str:
    end = data.find(b"\0", offset)
    if offset < 0 or offset >= len(data) or end < 0:
        raise BinaryFormatError(f"string at offset {offset} is out of bounds")
    return data[offset:end].decode("utf-8", "replace")


# ELF64 little endian (the linux64 .so)


def _elf_sections(data: bytes) -> list[tuple[int, int, int, int]]:
    """(type, offset, size, link) of every section of an ELF64 little-endian file."""
    if data[4] != 2 or data[5] != 1:
        raise BinaryFormatError("only ELF64 little-endian files are supported")
    shoff, = struct.unpack_from("<Q", data, 0x28)
    shentsize, shnum = struct.unpack_from("<HH", data, 0x3A)
    sections = []
    for i in range(shnum):
        _name, kind, _flags, _addr, offset, size, link = struct.unpack_from(
            "<IIQQQQI", data, shoff + i * shentsize)
        sections.append((kind, offset, size, link))
    return sections


def _elf_exports(data: bytes) -> set[str]:
    sections = _elf_sections(data)
    names = set()
    for kind, offset, size, link in sections:
        if kind != 11:  # SHT_DYNSYM
            continue
        strtab = sections[link][1]
        for entry in range(offset, offset + size, 24):
            name, info, other, shndx = struct.unpack_from("<IBBH", data, entry)
            binding, visibility = info >> 4, other & 3
            # defined, STB_GLOBAL/STB_WEAK, STV_DEFAULT/STV_PROTECTED
            if name and shndx != 0 and binding in (1, 2) and visibility in (0, 3):
                names.add(_cstring(data, strtab + name))
    return names


def _elf_needed(data: bytes) -> list[str]:
    sections = _elf_sections(data)
    needed = []
    for kind, offset, size, link in sections:
        if kind != 6:  # SHT_DYNAMIC
            continue
        strtab = sections[link][1]
        for entry in range(offset, offset + size, 16):
            tag, value = struct.unpack_from("<qQ", data, entry)
            if tag == 0:
                break
            if tag == 1:  # DT_NEEDED
                needed.append(_cstring(data, strtab + value))
    return needed


# PE32+ / PE32 (the win64 .dll)


def _pe_layout(data: bytes) -> tuple[list[tuple[int, int]], list[tuple[int, int, int]]]:
    """The data directories (rva, size) and sections (rva, span, file offset) of a PE."""
    pe, = struct.unpack_from("<I", data, 0x3C)
    if data[pe:pe + 4] != b"PE\0\0":
        raise BinaryFormatError("MZ file without a PE header")
    n_sections, = struct.unpack_from("<H", data, pe + 6)
    optional_size, = struct.unpack_from("<H", data, pe + 20)
    optional = pe + 24
    magic, = struct.unpack_from("<H", data, optional)
    if magic == 0x20B:  # PE32+
        count_at, first = optional + 108, optional + 112
    elif magic == 0x10B:  # PE32
        count_at, first = optional + 92, optional + 96
    else:
        raise BinaryFormatError(f"unknown PE optional header magic {magic:#x}")
    count, = struct.unpack_from("<I", data, count_at)
    directories = [struct.unpack_from("<II", data, first + 8 * i) for i in range(count)]
    sections = []
    for i in range(n_sections):
        vsize, rva, raw_size, raw_offset = struct.unpack_from(
            "<IIII", data, optional + optional_size + 40 * i + 8)
        sections.append((rva, max(vsize, raw_size), raw_offset))
    return directories, sections


def _pe_offset(sections: list[tuple[int, int, int]], rva: int) -> int:
    for start, span, raw_offset in sections:
        if start <= rva < start + span:
            return rva - start + raw_offset
    raise BinaryFormatError(f"RVA {rva:#x} lies in no section")


def _pe_exports(data: bytes) -> set[str]:
    directories, sections = _pe_layout(data)
    rva, size = directories[0] if directories else (0, 0)
    if not size:
        return set()
    table = _pe_offset(sections, rva)
    n_names, = struct.unpack_from("<I", data, table + 24)
    names_rva, = struct.unpack_from("<I", data, table + 32)
    names_at = _pe_offset(sections, names_rva) if n_names else 0
    return {_cstring(data, _pe_offset(sections, struct.unpack_from("<I", data,
                                                                   names_at + 4 * i)[0]))
            for i in range(n_names)}


def _pe_imports(data: bytes) -> list[str]:
    directories, sections = _pe_layout(data)
    names = []
    # (directory index, descriptor size, offset of the name RVA): imports, delay imports
    for index, entry_size, name_field in ((1, 20, 12), (13, 32, 4)):
        if index >= len(directories) or not directories[index][1]:
            continue
        entry = _pe_offset(sections, directories[index][0])
        while any(data[entry:entry + entry_size]):
            name_rva, = struct.unpack_from("<I", data, entry + name_field)
            names.append(_cstring(data, _pe_offset(sections, name_rva)))
            entry += entry_size
    return names


# Mach-O 64-bit little endian, thin or fat (the darwin64 .dylib)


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


def _uleb128(data: bytes, offset: int) -> tuple[int, int]:
    value = shift = 0
    while True:
        if offset >= len(data):
            raise BinaryFormatError("truncated ULEB128 in the export trie")
        byte = data[offset]
        offset += 1
        value |= (byte & 0x7F) << shift
        shift += 7
        if byte < 0x80:
            return value, offset


def _trie_exports(data: bytes, start: int, size: int) -> set[str]:
    """Symbol names of a dyld export trie (LC_DYLD_INFO export / LC_DYLD_EXPORTS_TRIE)."""
    trie = data[start:start + size]
    names: set[str] = set()
    pending = [(0, b"")]
    visited = set()
    while pending:
        node, prefix = pending.pop()
        if node in visited or node >= len(trie):
            raise BinaryFormatError("malformed export trie")
        visited.add(node)
        terminal_size, offset = _uleb128(trie, node)
        if terminal_size:
            names.add(prefix.decode("utf-8", "replace"))
        offset += terminal_size
        n_children = trie[offset]
        offset += 1
        for _ in range(n_children):
            end = trie.index(b"\0", offset)
            edge = trie[offset:end]
            child, offset = _uleb128(trie, end + 1)
            pending.append((child, prefix + edge))
    return names


def _symtab_exports(data: bytes, symoff: int, nsyms: int, stroff: int) -> set[str]:
    names = set()
    for i in range(nsyms):
        strx, n_type = struct.unpack_from("<IB", data, symoff + 16 * i)
        # not a debug entry, external, not private external, defined in a section
        if n_type & 0xE0 == 0 and n_type & 0x01 and not n_type & 0x10 and n_type & 0x0E == 0x0E:
            names.add(_cstring(data, stroff + strx))
    return names


def _version(encoded: int) -> str:
    major, minor, patch = encoded >> 16, (encoded >> 8) & 0xFF, encoded & 0xFF
    return f"{major}.{minor}.{patch}" if patch else f"{major}.{minor}"


def _thin_slice(data: bytes) -> MachOSlice:
    if len(data) < 32 or struct.unpack_from("<I", data)[0] != _MH_MAGIC_64:
        raise BinaryFormatError("not a 64-bit little-endian Mach-O image")
    _magic, cputype, cpusubtype, _filetype, ncmds = struct.unpack_from("<5I", data)
    offset = 32
    trie: tuple[int, int] | None = None
    symtab: tuple[int, int, int] | None = None
    libraries = []
    build_minos = version_min = None
    for _ in range(ncmds):
        cmd, cmdsize = struct.unpack_from("<II", data, offset)
        if cmd in (_LC_DYLD_INFO, _LC_DYLD_INFO_ONLY):
            export_off, export_size = struct.unpack_from("<II", data, offset + 40)
            if export_size:
                trie = (export_off, export_size)
        elif cmd == _LC_DYLD_EXPORTS_TRIE:
            trie = struct.unpack_from("<II", data, offset + 8)
        elif cmd == _LC_SYMTAB:
            symoff, nsyms, stroff = struct.unpack_from("<III", data, offset + 8)
            symtab = (symoff, nsyms, stroff)
        elif cmd in _DYLIB_COMMANDS:
            name_offset, = struct.unpack_from("<I", data, offset + 8)
            libraries.append(_cstring(data[:offset + cmdsize], offset + name_offset))
        elif cmd == _LC_BUILD_VERSION:
            platform, minos = struct.unpack_from("<II", data, offset + 8)
            if platform == _PLATFORM_MACOS:
                build_minos = _version(minos)
        elif cmd == _LC_VERSION_MIN_MACOSX:
            version_min = _version(struct.unpack_from("<I", data, offset + 8)[0])
        if cmdsize < 8:
            raise BinaryFormatError("malformed load command")
        offset += cmdsize
    if trie is not None:
        exports = _trie_exports(data, *trie)
    elif symtab is not None:
        exports = _symtab_exports(data, *symtab)
    else:
        exports = set()
    return MachOSlice(
        arch=_CPU_TYPES.get(cputype, f"{cputype:#x}"), cputype=cputype, cpusubtype=cpusubtype,
        exports=frozenset(name[1:] if name.startswith("_") else name for name in exports),
        libraries=tuple(libraries), min_macos=build_minos or version_min)


def _macho_images(data: bytes) -> list[bytes]:
    magic, = struct.unpack_from(">I", data)
    if magic not in (_FAT_MAGIC, _FAT_MAGIC_64):
        return [data]
    count, = struct.unpack_from(">I", data, 4)
    images = []
    for i in range(count):
        if magic == _FAT_MAGIC:
            _cpu, _sub, offset, size, _align = struct.unpack_from(">5I", data, 8 + 20 * i)
        else:
            _cpu, _sub, offset, size, _align, _reserved = struct.unpack_from(
                ">IIQQII", data, 8 + 32 * i)
        if offset + size > len(data):
            raise BinaryFormatError("fat slice extends beyond the end of the file")
        images.append(data[offset:offset + size])
    return images


def macho_slices(binary: Path) -> list[MachOSlice]:
    """The architectures of a Mach-O file: one for a thin image, each of a fat one."""
    data = binary.read_bytes()
    if _kind(data) not in ("macho", "fat"):
        raise BinaryFormatError(f"{binary} is not a Mach-O file")
    return [_thin_slice(image) for image in _macho_images(data)]


def macos_min_versions(binary: Path) -> dict[str, str | None]:
    """Minimum macOS version of each architecture of a Mach-O file, e.g. ``{"arm64": "11.0"}``."""
    return {piece.arch: piece.min_macos for piece in macho_slices(binary)}


def write_fat_macho(images: Sequence[bytes], output: Path) -> Path:
    """Join thin 64-bit Mach-O ``images`` into the universal (fat) binary ``output``.

    The layout is the one of ``lipo -create``: a big-endian ``fat_header`` (magic
    0xcafebabe, number of architectures), one ``fat_arch`` {cputype, cpusubtype,
    offset, size, align} per image, then the images, each at a multiple of 2**14.
    """
    header = struct.pack(">II", _FAT_MAGIC, len(images))
    entries = b""
    body = b""
    offset = 8 + 20 * len(images)
    seen = set()
    for image in images:
        if len(image) < 32 or struct.unpack_from("<I", image)[0] != _MH_MAGIC_64:
            raise BinaryFormatError("write_fat_macho takes 64-bit little-endian Mach-O images")
        cputype, cpusubtype = struct.unpack_from("<II", image, 4)
        if cputype in seen:
            raise BinaryFormatError(f"two images of CPU type {cputype:#x}")
        seen.add(cputype)
        start = -(-offset // (1 << _FAT_ALIGN)) * (1 << _FAT_ALIGN)
        body += b"\0" * (start - offset) + image
        entries += struct.pack(">5I", cputype, cpusubtype, start, len(image), _FAT_ALIGN)
        offset = start + len(image)
    output.write_bytes(header + entries + body)
    return output


def exported_symbols(binary: Path) -> set[str]:
    """The names a shared library exports, read without external tools.

    ELF: defined global/weak default-visibility symbols of ``.dynsym``; PE: the names of
    the export directory; Mach-O: the dyld export trie (else the external defined
    symbols of LC_SYMTAB), without the leading underscore; for a fat file the union of
    its slices (see :func:`macho_slices` for each).
    """
    data = binary.read_bytes()
    kind = _kind(data)
    if kind == "elf":
        return _elf_exports(data)
    if kind == "pe":
        return _pe_exports(data)
    return {name for image in _macho_images(data) for name in _thin_slice(image).exports}


def imported_libraries(binary: Path) -> list[str]:
    """The shared libraries a binary loads: ELF DT_NEEDED, PE import and delay-import
    DLL names, Mach-O LC_LOAD_DYLIB (and kin) install names, in file order, no duplicates."""
    data = binary.read_bytes()
    kind = _kind(data)
    if kind == "elf":
        names = _elf_needed(data)
    elif kind == "pe":
        names = _pe_imports(data)
    else:
        names = [name for image in _macho_images(data) for name in _thin_slice(image).libraries]
    return list(dict.fromkeys(names))


def non_system_imports(dll: Path) -> list[str]:
    """The DLLs a Windows binary imports that are not part of Windows (e.g. libgcc_s_seh-1)."""
    return [name for name in imported_libraries(dll)
            if name.lower() not in WINDOWS_SYSTEM_DLLS
            and not name.lower().startswith(("api-ms-win-", "ext-ms-win-"))]

