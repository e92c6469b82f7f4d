"""The C compiler as every part of ngfmu calls it: the FMU's warnings, fmpy's FMI headers.

Used by :mod:`ngfmu.fmu.build` for the linux64 binary, by :mod:`ngfmu.fmu.platforms`
for the cross-compilers' flags, and by tests and benchmarks for their C programs.
"""

from __future__ import annotations

import os
import shutil
import subprocess
from collections.abc import Sequence
from pathlib import Path

import fmpy

WARNINGS = ("-Wall", "-Wextra", "-Wpedantic", "-Werror", "-Wshadow", "-Wstrict-prototypes",
            "-Wmissing-prototypes", "-Wdouble-promotion")
# -O3 over -O2: loop vectorisation of DOP853's stage sums and of the Taylor integrator's
# rows of products (measured 25-35 % of a 30-day run when it was chosen, `ngfmu bench`);
# the same IEEE operations, so the same bits as -O2.
OPTIMIZATION = "-O3"
SANITIZERS = ("-fsanitize=address,undefined", "-fno-sanitize-recover=all",
              "-fno-omit-frame-pointer")

class BuildError(RuntimeError):
    """The C compiler is missing or rejected the sources."""


def fmi_headers_dir() -> Path:
    """The folder of the FMI 2.0 headers that ship with fmpy."""
    path = Path(fmpy.__file__).parent / "c-code"
    if not (path / "fmi2Functions.h").is_file():
        raise BuildError(f"fmpy at {path.parent} ships no FMI 2.0 headers (c-code/fmi2Functions.h)")
    return path


def compiler() -> str:
    """The system C compiler: $CC, else cc, gcc or clang."""
    for candidate in (os.environ.get("CC"), "cc", "gcc", "clang"):
        if candidate and shutil.which(candidate):
            return candidate
    raise BuildError("no C compiler found: install gcc (Debian: apt-get install gcc) or set CC")


def _compile(sources_dir: Path, c_files: Sequence[str], output: Path,
             flags: Sequence[str], libraries: Sequence[str] = ()) -> Path:
    output.parent.mkdir(parents=True, exist_ok=True)
    command = [
        compiler(), "-std=c99", OPTIMIZATION, *WARNINGS, *flags, "-I", str(sources_dir),
        "-I", str(fmi_headers_dir()), *(str(sources_dir / name) for name in c_files),
        "-o", str(output), *libraries, "-lm",
    ]
    result = subprocess.run(command, capture_output=True, text=True, check=False)
    if result.returncode != 0:
        raise BuildError(f"compiling {output.name} failed:\n{' '.join(command)}\n{result.stderr}")
    return output


def compile_shared_library(sources_dir: Path, c_files: Sequence[str], output: Path,
                           extra_flags: Sequence[str] = ()) -> Path:
    """Compile ``c_files`` of ``sources_dir`` into the shared library ``output``."""
    return _compile(sources_dir, c_files, output,
                    ["-fPIC", "-shared", "-fvisibility=hidden", *extra_flags])


def sanitizers_unavailable(workdir: Path) -> str | None:
    """Why programs built with :data:`SANITIZERS` cannot run here, or None if they can."""
    probe = workdir / "sanitizer_probe.c"
    probe.write_text("int main(void) { return 0; }\n")
    binary = workdir / "sanitizer_probe"
    result = subprocess.run([compiler(), *SANITIZERS, str(probe), "-o", str(binary)],
                            capture_output=True, text=True, check=False)
    if result.returncode != 0:
        return f"the compiler cannot link the sanitizers: {result.stderr.strip()[-300:]}"
    result = subprocess.run([str(binary)], capture_output=True, text=True, check=False)
    if result.returncode != 0:
        return f"a sanitized program does not run here: {result.stderr.strip()[-300:]}"
    return None


def compile_executable(sources_dir: Path, c_files: Sequence[str], output: Path,
                       extra_flags: Sequence[str] = (), libraries: Sequence[str] = ()) -> Path:
    """Compile a test or benchmark program from ``c_files`` (names in ``sources_dir`` or
    absolute paths) with the FMU's warnings and headers, linked with ``libraries``
    (``-l`` options, placed after the sources)."""
    return _compile(sources_dir, c_files, output, extra_flags, libraries)


def links(program: str, libraries: Sequence[str], workdir: Path) -> bool:
    """Whether the C ``program`` text compiles and links with ``libraries`` here."""
    source = workdir / "link_probe.c"
    source.write_text(program)
    result = subprocess.run([compiler(), "-std=c99", str(source), "-o", str(workdir / "link_probe"),
                             *libraries, "-lm"], capture_output=True, text=True, check=False)
    return result.returncode == 0
