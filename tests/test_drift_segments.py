"""The drift propagator's C programs, built with the FMU's warning flags, plain and under
AddressSanitizer + UndefinedBehaviorSanitizer:

- tests/c/test_drift_segments.c: field segments and the moving-base field;
- tests/c/test_drift_taylor.c: the fixed base's Taylor integrator.
"""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest

from ngfmu.fmu.compiler import SANITIZERS, compile_executable, sanitizers_unavailable
from ngfmu.fmu.variables import TOLERANCE

ROOT = Path(__file__).resolve().parents[1]
CORE = ROOT / "fmu_src" / "core"
PROGRAMS = {"test_drift_segments": 8, "test_drift_taylor": 16}
"""Each program and the number of its checks."""


def _build(tmp_path: Path, program: str, flags: list[str]) -> Path:
    """tests/c/<program>.c linked with the propagator's core sources."""
    sources = [str(ROOT / "tests" / "c" / f"{program}.c"), "drift_propagator.c",
               "drift_taylor.c", "drift_field.c", "dop853.c"]
    return compile_executable(CORE, sources, tmp_path / program, flags)


@pytest.mark.parametrize("program", PROGRAMS)
@pytest.mark.parametrize("sanitized", [False, True], ids=["plain", "asan-ubsan"])
def test_program(tmp_path: Path, program: str, sanitized: bool) -> None:
    if sanitized and (why := sanitizers_unavailable(tmp_path)):
        pytest.skip(why)
    exe = _build(tmp_path, program, [*SANITIZERS, "-g"] if sanitized else [])
    res = subprocess.run([str(exe)], capture_output=True, text=True, check=False, timeout=120)
    failed = [line for line in res.stdout.splitlines() if not line.startswith("PASS")][:-1]
    assert res.returncode == 0, f"{res.stdout}\n{res.stderr}"
    assert not failed, res.stdout
    assert "runtime error" not in res.stderr, res.stderr
    assert "Sanitizer" not in res.stderr, res.stderr
    assert res.stdout.count("PASS") == PROGRAMS[program], res.stdout


def test_default_tolerance_meets_1e5_arcsec_on_the_grid(tmp_path: Path) -> None:
    """NGDrift's default tolerance keeps a grid of coefficients, latitudes and initial axes
    (near both poles too) within 1e-5 arcsec of DOP853 at 1e-15 over 30 days."""
    exe = _build(tmp_path, "test_drift_taylor", [])
    res = subprocess.run([str(exe), "grid", repr(TOLERANCE.start)], capture_output=True,
                         text=True, check=False, timeout=300)
    assert res.returncode == 0, res.stdout + res.stderr
    assert res.stdout.startswith("PASS"), res.stdout
