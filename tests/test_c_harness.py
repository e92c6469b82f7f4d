"""The C harnesses tests/c/test_fmi2_ngdrift.c and tests/c/test_fmi2_ngsystem.c, linked
directly with the NGDrift and the NGSystem (coupled) sources.

The NGDrift harness drives the whole FMI 2.0 Co-Simulation API (lifecycle, calling sequence,
argument checks, stepping, status, FMU state, concurrent instances) and checks itself;
it prints one line per check and ends with ``N passed, M failed``. It is built and run

(i)   plain, ``-O2``;
(ii)  under AddressSanitizer + UndefinedBehaviorSanitizer (leak detection on);
(iii) under ThreadSanitizer for its ``threads`` group, where the runtime works.

All builds use the project's strict warning flags (``-Werror``).

The second harness tests/c/test_me_fmi3_ngdrift.c holds both generic layers (FMI 2.0 and
FMI 3.0) and drives Model Exchange and the FMI 3.0 edition; it is built plain and under
ASan + UBSan. tests/c/test_fmi2_ngcompensator.c drives NGCompensator's input derivatives
(numerical on a moving base, FMU state with derivatives pending, two instances, the
refusals of fmi2SetRealInputDerivatives), plain and under ASan + UBSan.
"""

from __future__ import annotations

import os
import platform
import re
import shutil
import subprocess
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import pytest

from ngfmu.fmu.build import FMI3_LAYER_SOURCE, FMU_SRC, stage_sources
from ngfmu.fmu.compiler import (
    SANITIZERS,
    WARNINGS,
    compiler,
    fmi_headers_dir,
    sanitizers_unavailable,
)
from ngfmu.fmu.variables import NGCOMPENSATOR, NGDRIFT, NGSYSTEM

HARNESS = Path(__file__).resolve().parent / "c" / "test_fmi2_ngdrift.c"
ME_FMI3_HARNESS = Path(__file__).resolve().parent / "c" / "test_me_fmi3_ngdrift.c"
SYSTEM_HARNESS = HARNESS.with_name("test_fmi2_ngsystem.c")
COMPENSATOR_HARNESS = HARNESS.with_name("test_fmi2_ngcompensator.c")
BASE_FLAGS = ("-std=c99", "-g", "-pthread")
SUMMARY = re.compile(r"(\d+) passed, (\d+) failed")
RUN_TIMEOUT = 300  # seconds; a hang is a failure, not a stuck test session

SANITIZER_ENV = {
    "ASAN_OPTIONS": "detect_leaks=1:abort_on_error=1",
    "UBSAN_OPTIONS": "print_stacktrace=1:halt_on_error=1",
    "TSAN_OPTIONS": "halt_on_error=1:second_deadlock_stack=1",
}


@dataclass(frozen=True)
class Staged:
    """The NGDrift sources staged flat with the generated variable table."""

    directory: Path
    c_files: tuple[str, ...]


@pytest.fixture(scope="module")
def staged(tmp_path_factory: pytest.TempPathFactory) -> Staged:
    directory = tmp_path_factory.mktemp("ngdrift-sources")
    return Staged(directory, tuple(stage_sources(NGDRIFT, directory)))


@pytest.fixture(scope="module")
def staged_both(tmp_path_factory: pytest.TempPathFactory) -> Staged:
    """The NGDrift sources with both generic layers, FMI 2.0 and FMI 3.0."""
    directory = tmp_path_factory.mktemp("ngdrift-sources-fmi3")
    c_files = stage_sources(NGDRIFT, directory)
    layer = FMU_SRC / FMI3_LAYER_SOURCE
    shutil.copyfile(layer, directory / layer.name)
    return Staged(directory, (*c_files, layer.name))


@pytest.fixture(scope="module")
def system_staged(tmp_path_factory: pytest.TempPathFactory) -> Staged:
    directory = tmp_path_factory.mktemp("ngsystem-sources")
    return Staged(directory, tuple(stage_sources(NGSYSTEM, directory)))


@pytest.fixture(scope="module")
def compensator_staged(tmp_path_factory: pytest.TempPathFactory) -> Staged:
    directory = tmp_path_factory.mktemp("ngcompensator-sources")
    return Staged(directory, tuple(stage_sources(NGCOMPENSATOR, directory)))


def build(staged: Staged, flags: Sequence[str], output: Path, harness: Path = HARNESS) -> Path:
    """Compile the harness with every staged C file; fail the test on any diagnostic."""
    command = [
        compiler(), *BASE_FLAGS, *WARNINGS, *flags,
        "-I", str(staged.directory), "-I", str(fmi_headers_dir()),
        *(str(staged.directory / name) for name in staged.c_files), str(harness),
        "-o", str(output), "-lm",
    ]
    result = subprocess.run(command, capture_output=True, text=True, check=False)
    assert result.returncode == 0, (
        f"compiling the harness failed:\n{' '.join(command)}\n{result.stderr}")
    assert not result.stderr.strip(), f"the compiler said something:\n{result.stderr}"
    return output


def run(command: Sequence[str]) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, **SANITIZER_ENV}
    env.pop("HARNESS_ECHO", None)
    try:
        return subprocess.run(list(command), capture_output=True, text=True, check=False, env=env,
                              timeout=RUN_TIMEOUT)
    except subprocess.TimeoutExpired as error:
        out = error.stdout.decode() if isinstance(error.stdout, bytes) else (error.stdout or "")
        pytest.fail(f"{' '.join(command)} did not finish in {RUN_TIMEOUT} s; output so far:\n{out}")


def assert_all_passed(result: subprocess.CompletedProcess[str], label: str) -> int:
    """Exit code 0 and a final line ``N passed, 0 failed``; returns N."""
    lines = result.stdout.strip().splitlines()
    last = lines[-1] if lines else ""
    summary = SUMMARY.fullmatch(last)
    failures = [line for line in lines if line.startswith("FAIL")]
    ok = (result.returncode == 0 and summary is not None and summary[2] == "0"
          and int(summary[1]) > 0)
    assert ok, (
        f"{label}: exit code {result.returncode}, last line {last!r}\n"
        + ("failed checks:\n" + "\n".join(failures) + "\n" if failures else "")
        + f"--- stdout ---\n{result.stdout}\n--- stderr ---\n{result.stderr}"
    )
    assert summary is not None
    return int(summary[1])


def test_harness_plain(staged: Staged, tmp_path: Path):
    binary = build(staged, ["-O2"], tmp_path / "harness_o2")
    result = run([str(binary)])
    n = assert_all_passed(result, "-O2")
    assert n > 500, result.stdout
    # every group ran and the step-grid comparison reported its finding
    for group in ("instantiate", "sequence", "input", "poles", "stepping", "status", "state",
                  "threads", "noise", "moving"):
        assert f"# {group}\n" in result.stdout, group
    assert "info step grid irregular vs 3600 s: bit-identical" in result.stdout, result.stdout


def test_harness_address_undefined_sanitizers(staged: Staged, tmp_path: Path):
    binary = build(staged, ["-O1", *SANITIZERS], tmp_path / "harness_asan")
    result = run([str(binary)])
    assert_all_passed(result, "AddressSanitizer + UndefinedBehaviorSanitizer")
    assert "Sanitizer" not in result.stderr, result.stderr


@pytest.mark.parametrize("flags", [("-O2",), ("-O1", *SANITIZERS)], ids=["plain", "asan-ubsan"])
def test_system_harness(system_staged: Staged, tmp_path: Path, flags: tuple[str, ...]):
    binary = build(system_staged, flags, tmp_path / "system_harness", SYSTEM_HARNESS)
    result = run([str(binary)])
    n = assert_all_passed(result, " ".join(flags))
    assert n >= 45, result.stdout
    for group in ("parameters", "coupling", "failure", "state", "threads"):
        assert f"# {group}\n" in result.stdout, group
    assert "Sanitizer" not in result.stderr, result.stderr


@pytest.mark.parametrize("flags", [("-O2",), ("-O1", *SANITIZERS)], ids=["plain", "asan-ubsan"])
def test_compensator_harness(compensator_staged: Staged, tmp_path: Path, flags: tuple[str, ...]):
    if "-O1" in flags and (reason := sanitizers_unavailable(tmp_path)) is not None:
        pytest.skip(reason)
    binary = build(compensator_staged, flags, tmp_path / "compensator_harness", COMPENSATOR_HARNESS)
    result = run([str(binary)])
    n = assert_all_passed(result, " ".join(flags))
    assert n >= 60, result.stdout
    assert "Sanitizer" not in result.stderr, result.stderr


def test_harness_rejects_unknown_group(staged: Staged, tmp_path: Path):
    binary = build(staged, ["-O0"], tmp_path / "harness_o0")
    result = run([str(binary), "no-such-group"])
    assert result.returncode == 2, result.stdout + result.stderr
    assert "threads" in result.stderr


def _tsan_unavailable(tmp_path: Path) -> str | None:
    """Why ThreadSanitizer cannot run here, or None when it can."""
    probe = tmp_path / "tsan_probe.c"
    probe.write_text(
        "#include <pthread.h>\n"
        "static void *work(void *arg) { return arg; }\n"
        "int main(void) { pthread_t t; if (pthread_create(&t, 0, work, 0)) return 1;\n"
        "                 return pthread_join(t, 0); }\n")
    binary = tmp_path / "tsan_probe"
    result = subprocess.run([compiler(), "-fsanitize=thread", "-pthread", str(probe), "-o",
                             str(binary)], capture_output=True, text=True, check=False)
    if result.returncode != 0:
        return f"the compiler cannot link -fsanitize=thread: {result.stderr.strip()[-300:]}"
    result = subprocess.run([str(binary)], capture_output=True, text=True, check=False)
    if result.returncode != 0:
        return f"the ThreadSanitizer runtime fails here: {result.stderr.strip()[-300:]}"
    return None


def _without_aslr(command: list[str]) -> list[str] | None:
    setarch = shutil.which("setarch")
    return [setarch, platform.machine(), "-R", *command] if setarch else None


def _run_threads_under_tsan(staged: Staged, tmp_path: Path, harness: Path) -> None:
    reason = _tsan_unavailable(tmp_path)
    if reason is not None:
        pytest.skip(reason)
    binary = build(staged, ["-O1", "-fsanitize=thread"], tmp_path / "harness_tsan", harness)
    command = [str(binary), "threads"]
    result = run(command)
    started = any(line.startswith(("ok", "FAIL")) for line in result.stdout.splitlines())
    if not started and "FATAL: ThreadSanitizer" in result.stderr:
        # typically "unexpected memory mapping" on kernels with high ASLR entropy
        retry = _without_aslr(command)
        if retry is not None:
            result = run(retry)
            started = any(line.startswith(("ok", "FAIL")) for line in result.stdout.splitlines())
        if not started:
            pytest.skip("the ThreadSanitizer runtime does not start: "
                        f"{result.stderr.strip()[-300:]}")
    assert_all_passed(result, "ThreadSanitizer")
    assert "ThreadSanitizer" not in result.stderr, result.stderr


def test_model_exchange_and_fmi3_harness_plain(staged_both: Staged, tmp_path: Path):
    binary = build(staged_both, ["-O2"], tmp_path / "me_fmi3_o2", ME_FMI3_HARNESS)
    result = run([str(binary)])
    n = assert_all_passed(result, "-O2")
    assert n > 50, result.stdout
    for line in ("RK4 on the ME interface agrees with Co-Simulation",
                 "FMI 3.0 Co-Simulation: the FMI 2.0 bits",
                 "FMI 3.0 Model Exchange: the FMI 2.0 bits",
                 "d(der k)/dk . v against central differences"):
        assert f"ok   {line}" in result.stdout, line


def test_model_exchange_and_fmi3_harness_under_sanitizers(staged_both: Staged, tmp_path: Path):
    reason = sanitizers_unavailable(tmp_path)
    if reason is not None:
        pytest.skip(reason)
    binary = build(staged_both, ["-O1", *SANITIZERS], tmp_path / "me_fmi3_asan", ME_FMI3_HARNESS)
    result = run([str(binary)])
    assert_all_passed(result, "AddressSanitizer + UndefinedBehaviorSanitizer")
    assert "Sanitizer" not in result.stderr, result.stderr


def test_harness_thread_sanitizer(staged: Staged, tmp_path: Path):
    _run_threads_under_tsan(staged, tmp_path, HARNESS)


def test_system_harness_thread_sanitizer(system_staged: Staged, tmp_path: Path):
    _run_threads_under_tsan(system_staged, tmp_path, SYSTEM_HARNESS)
