"""Tests of the C99 DOP853 integrator in fmu_src/core/dop853.c.

(i)   build tests/c/test_dop853.c with the strict warning flags and run it;
(ii)  the same under AddressSanitizer + UndefinedBehaviorSanitizer;
(iii) the committed tableau header equals the output of tools/gen_dop853_tableau.py;
(iv)  the C integrator against scipy.integrate.DOP853 on the same problems.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import DOP853, OdeSolution

ROOT = Path(__file__).resolve().parents[1]
CORE = ROOT / "fmu_src" / "core"
DOP853_C = CORE / "dop853.c"
TABLEAU_H = CORE / "dop853_tableau.h"
TEST_C = ROOT / "tests" / "c" / "test_dop853.c"
GENERATOR = ROOT / "tools" / "gen_dop853_tableau.py"

CFLAGS = ["-std=c99", "-Wall", "-Wextra", "-Wpedantic", "-Werror", "-O2"]
SANFLAGS = ["-fsanitize=address,undefined", "-fno-sanitize-recover=all", "-g"]

# Driver for the scipy comparison: prints the initial step size, every accepted
# step and the counters.  Usage: driver PROBLEM RTOL ATOL T_END
DRIVER_C = r"""
#include "dop853.h"
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static void rhs_vdp(double t, const double *y, double *dydt, const void *ctx)
{
    const double mu = *(const double *)ctx;
    (void)t;
    dydt[0] = y[1];
    dydt[1] = mu * (1.0 - y[0] * y[0]) * y[1] - y[0];
}

static void rhs_logistic(double t, const double *y, double *dydt, const void *ctx)
{
    (void)ctx;
    dydt[0] = y[0] * (1.0 - y[0]) + 0.1 * t;
}

int main(int argc, char **argv)
{
    const double mu = 1.0;
    Dop853 s;
    Dop853Rhs rhs;
    double y0[2], rtol, atol, t_end;
    int n, i;
    long n_prepared = 0;
    Dop853Status st;
    if (argc != 5) {
        return 2;
    }
    if (strcmp(argv[1], "vdp") == 0) {
        rhs = rhs_vdp;
        n = 2;
        y0[0] = 2.0;
        y0[1] = 0.0;
    } else if (strcmp(argv[1], "logistic") == 0) {
        rhs = rhs_logistic;
        n = 1;
        y0[0] = 0.1;
    } else {
        return 2;
    }
    rtol = strtod(argv[2], NULL);
    atol = strtod(argv[3], NULL);
    t_end = strtod(argv[4], NULL);
    st = dop853_init(&s, n, 0.0, y0, rtol, atol, 1e300, rhs, &mu);
    if (st != DOP853_OK) {
        return 3;
    }
    printf("h0 %.17g\n", s.h);
    while (s.t < t_end) {
        st = dop853_step(&s, rhs, &mu);
        if (st != DOP853_OK) {
            fprintf(stderr, "%s\n", dop853_status_message(st));
            return 4;
        }
        if (s.n_steps % 2 == 1) { /* lazy dense output on every other step */
            dop853_prepare_dense(&s, rhs, &mu);
            dop853_prepare_dense(&s, rhs, &mu); /* no-op */
            ++n_prepared;
        }
        printf("step %.17g", s.t);
        for (i = 0; i < n; ++i) {
            printf(" %.17g", s.y[i]);
        }
        printf("\n");
    }
    printf("stats %ld %ld %ld %ld\n", s.n_steps, s.n_rejected, s.n_rhs, n_prepared);
    return 0;
}
"""


def rhs_vdp(t: float, y: np.ndarray) -> np.ndarray:
    mu = 1.0
    return np.array([y[1], mu * (1.0 - y[0] * y[0]) * y[1] - y[0]])


def rhs_logistic(t: float, y: np.ndarray) -> np.ndarray:
    return np.array([y[0] * (1.0 - y[0]) + 0.1 * t])


PROBLEMS = {
    "vdp": (rhs_vdp, np.array([2.0, 0.0])),
    "logistic": (rhs_logistic, np.array([0.1])),
}


def gcc() -> str:
    path = shutil.which("gcc")
    if path is None:
        pytest.skip("gcc not found on PATH")
    return path


def compile_c(out: Path, sources: list[Path], extra: list[str] | None = None) -> Path:
    cmd = [gcc(), *CFLAGS, *(extra or []), f"-I{CORE}", *map(str, sources), "-lm", "-o", str(out)]
    res = subprocess.run(cmd, capture_output=True, text=True, check=False)
    assert res.returncode == 0, f"compilation failed: {' '.join(cmd)}\n{res.stderr}"
    assert res.stderr == "", f"compiler diagnostics:\n{res.stderr}"
    return out


def run(cmd: list[str], env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run(cmd, capture_output=True, text=True, check=False, env=env, timeout=60)


def assert_test_program_ok(res: subprocess.CompletedProcess[str]) -> None:
    failed = [line for line in res.stdout.splitlines() if line.startswith("FAIL")]
    assert res.returncode == 0, (
        f"exit status {res.returncode}\nfailed checks:\n"
        + "\n".join(failed)
        + f"\nstdout tail:\n{res.stdout[-3000:]}\nstderr:\n{res.stderr[-3000:]}"
    )
    assert not failed
    assert "0 failed" in res.stdout.splitlines()[-1]


# ----------------------------------------------------------------- (i), (ii)


def test_c_program(tmp_path: Path) -> None:
    exe = compile_c(tmp_path / "test_dop853", [TEST_C, DOP853_C])
    assert_test_program_ok(run([str(exe)]))


def sanitizer_env() -> dict[str, str]:
    env = dict(os.environ)
    env["ASAN_OPTIONS"] = "detect_leaks=1:abort_on_error=0:exitcode=86"
    env["UBSAN_OPTIONS"] = "print_stacktrace=1:halt_on_error=1"
    return env


def test_c_program_sanitized(tmp_path: Path) -> None:
    compiler = gcc()
    probe_src = tmp_path / "probe.c"
    probe_src.write_text("int main(void) { return 0; }\n")
    probe = tmp_path / "probe"
    res = run([compiler, *SANFLAGS, str(probe_src), "-o", str(probe)])
    if res.returncode != 0:
        pytest.skip(f"sanitizer runtime unavailable (link failed): {res.stderr.strip()[:300]}")
    res = run([str(probe)], env=sanitizer_env())
    if res.returncode != 0:
        pytest.skip(f"sanitizer runtime unusable here: {res.stderr.strip()[:300]}")

    exe = compile_c(tmp_path / "test_dop853_san", [TEST_C, DOP853_C], SANFLAGS)
    res = run([str(exe)], env=sanitizer_env())
    assert "runtime error" not in res.stderr, res.stderr
    assert "Sanitizer" not in res.stderr, res.stderr
    assert_test_program_ok(res)


# ---------------------------------------------------------------------- (iii)


def test_tableau_header_is_up_to_date() -> None:
    res = subprocess.run(
        [sys.executable, str(GENERATOR)], capture_output=True, check=False, timeout=60
    )
    assert res.returncode == 0, res.stderr.decode(errors="replace")
    assert res.stdout == TABLEAU_H.read_bytes(), (
        "fmu_src/core/dop853_tableau.h is stale; regenerate with "
        "`python tools/gen_dop853_tableau.py -o fmu_src/core/dop853_tableau.h`"
    )


# ----------------------------------------------------------------------- (iv)


@dataclass
class CRun:
    h0: float
    t: np.ndarray
    y: np.ndarray  # shape (n_steps, n)
    n_steps: int
    n_rejected: int
    n_rhs: int
    n_prepared: int


@pytest.fixture(scope="module")
def driver(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("dop853_driver")
    src = d / "driver.c"
    src.write_text(DRIVER_C)
    return compile_c(d / "driver", [src, DOP853_C])


def run_c(driver: Path, problem: str, rtol: float, atol: float, t_end: float) -> CRun:
    res = run([str(driver), problem, repr(rtol), repr(atol), repr(t_end)])
    assert res.returncode == 0, res.stderr
    h0 = np.nan
    ts, ys, stats = [], [], None
    for line in res.stdout.splitlines():
        key, *vals = line.split()
        if key == "h0":
            h0 = float(vals[0])
        elif key == "step":
            ts.append(float(vals[0]))
            ys.append([float(v) for v in vals[1:]])
        elif key == "stats":
            stats = [int(v) for v in vals]
    assert stats is not None
    return CRun(h0, np.array(ts), np.array(ys), *stats)


@dataclass
class PyRun:
    h0: float
    t: np.ndarray
    y: np.ndarray
    sol: OdeSolution


def run_scipy(
    problem: str, rtol: float, atol: float, t_end: float, first_step: float | None = None
) -> PyRun:
    fun, y0 = PROBLEMS[problem]
    # t_bound far away: like the C code, scipy then never shortens a step
    solver = DOP853(fun, 0.0, y0, 1e6, rtol=rtol, atol=atol, first_step=first_step)
    h0 = float(solver.h_abs)
    ts, ys, interpolants = [0.0], [], []
    while solver.t < t_end:
        solver.step()
        assert solver.status != "failed"
        ts.append(solver.t)
        ys.append(solver.y.copy())
        interpolants.append(solver.dense_output())
    return PyRun(h0, np.array(ts[1:]), np.array(ys), OdeSolution(ts, interpolants))


def test_initial_step_matches_scipy(driver: Path) -> None:
    # for n = 1 Hairer's HINIT and scipy's select_initial_step coincide
    for rtol, atol in [(1e-6, 1e-9), (1e-10, 1e-12)]:
        c = run_c(driver, "logistic", rtol, atol, 0.0)
        py = run_scipy("logistic", rtol, atol, 0.0)
        assert c.h0 == pytest.approx(py.h0, rel=1e-12)


@pytest.mark.parametrize("problem", ["vdp", "logistic"])
def test_matches_scipy_default_controller(driver: Path, problem: str) -> None:
    """Unmodified scipy DOP853 (step factors 0.2..10 instead of 0.333..6, RMS norm in
    the initial step): nearly the same steps, and both accurate to ~1e-12."""
    rtol = atol = 1e-12
    t_end = 10.0
    c = run_c(driver, problem, rtol, atol, t_end)
    py = run_scipy(problem, rtol, atol, t_end)
    assert abs(c.n_steps - len(py.t)) <= max(3, len(py.t) // 20), (c.n_steps, len(py.t))
    # 1 f(t0), 1 in HINIT, 11 new stages per trial, FSAL per accepted step (12 per step),
    # 3 extra dense stages per step whose dense output was prepared (lazily, once)
    assert c.n_prepared == c.n_steps // 2
    assert c.n_rhs == 2 + 11 * (c.n_steps + c.n_rejected) + c.n_steps + 3 * c.n_prepared
    inside = c.t <= py.t[-1]
    diff = np.abs(c.y[inside] - py.sol(c.t[inside]).T) / (1.0 + np.abs(c.y[inside]))
    assert np.max(diff) < 1e-11


@pytest.mark.parametrize("problem", ["vdp", "logistic"])
def test_matches_scipy_hairer_controller(
    driver: Path, problem: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """scipy DOP853 with Hairer's factor limits and the C initial step: the same step
    sequence.  The step sizes only agree to ~1e-7 relative because the error estimate
    is a cancelling sum whose rounding differs between numpy and C; the solutions
    (compared at the C step times through scipy's dense output) agree to ~1e-14."""
    from scipy.integrate._ivp import rk

    if not all(hasattr(rk, name) for name in ("SAFETY", "MIN_FACTOR", "MAX_FACTOR")):
        pytest.skip("scipy.integrate._ivp.rk no longer exposes its controller constants")
    assert rk.SAFETY == 0.9
    monkeypatch.setattr(rk, "MIN_FACTOR", 0.333)
    monkeypatch.setattr(rk, "MAX_FACTOR", 6.0)
    rtol = atol = 1e-10
    t_end = 10.0
    c = run_c(driver, problem, rtol, atol, t_end)
    py = run_scipy(problem, rtol, atol, t_end, first_step=c.h0)
    assert abs(c.n_steps - len(py.t)) <= 1, (c.n_steps, len(py.t))
    m = min(c.n_steps, len(py.t))
    np.testing.assert_allclose(c.t[:m], py.t[:m], rtol=1e-5, atol=0.0)
    inside = c.t <= py.t[-1]
    diff = np.abs(c.y[inside] - py.sol(c.t[inside]).T) / (1.0 + np.abs(c.y[inside]))
    assert np.max(diff) < 1e-12
