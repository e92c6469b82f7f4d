"""The C method 3 of the compensator, fmu_src/core/second_approximation.c with the generated
fmu_src/core/second_order_terms.[ch], against ngfmu.models.compensation.second_order_approximation;
the same points under AddressSanitizer + UndefinedBehaviorSanitizer; the inversion at
tau = 0; memcpy-safety of the state; the generated files are current.

The C is compiled here with the project's warning flags (-Werror) into a shared library with
tests/c/second_approximation_shim.c (plain-array entry points, no struct layouts in ctypes;
built with -DSA_SHIM_MAIN it is the sanitizer driver).

Reference. compensation.py integrates the averaged equation in (mu, nu, psi) with
atol = 1e-16: where the averaged axis leaves a repelling pole from nu ~ 1e-17..1e-8 (latitude
+-90 deg, rho0 within 1e-8 of a pole: U1 ~ m cos(phi) ~ 1e-17 there) nu is integrated with
a large relative error, and the numpy result is off by up to ~1e-3 rad (1e-9 from
rho0 = 1e-8), although the problem is well conditioned relative to nu0. ``reference`` below
uses compensation's own inversion and periodic terms and integrates z = atanh(mu) instead
(nu = 1/cosh z with its relative accuracy, as the C does) at tight tolerances: the C is
checked against it everywhere, and against second_order_approximation itself everywhere
but in those cases (where the two references agree, to ~1e-12).
"""

from __future__ import annotations

import ctypes
import dataclasses
import importlib.util
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from ngfmu.fmu.compiler import SANITIZERS, compile_executable, sanitizers_unavailable
from ngfmu.models import compensation as cm

ROOT = Path(__file__).resolve().parents[1]
CORE = ROOT / "fmu_src" / "core"
SHIM = ROOT / "tests" / "c" / "second_approximation_shim.c"
SOURCES = (CORE / "second_approximation.c", CORE / "second_order_terms.c", CORE / "dop853.c",
           CORE / "harmonic_second.c", CORE / "harmonic_first.c", CORE / "harmonic_terms.c",
           CORE / "drift_field.c", SHIM)
WIDTH = 5  # k[0..2], sigma, status (see the shim)
TOL = 1e-13  # integrator tolerance of the C in the comparisons (numpy's default rtol)
MAX_ANGLE = 1e-10  # rad, great circle
DOP853_OK, DOP853_BAD_ARGUMENT, DOP853_TOO_MANY_STEPS = 0, -1, -5
TAU_30_DAYS = cm.EARTH_RATE * 86400.0 * 30.0  # 189.01
TAUS = np.unique(np.concatenate([[0.0, 1e-9, 1e-3, 0.2625], np.geomspace(0.5, 150.0, 30),
                                 np.linspace(150.0, TAU_30_DAYS, 6)]))

P = ctypes.POINTER(ctypes.c_double)


# --------------------------------------------------------------------------- build


def _compile(flags: list[str], output: Path) -> Path:
    return compile_executable(CORE, [str(s) for s in SOURCES], output, flags)


@pytest.fixture(scope="module")
def library(tmp_path_factory: pytest.TempPathFactory) -> ctypes.CDLL:
    path = _compile(["-O2", "-fPIC", "-shared"],
                    tmp_path_factory.mktemp("second-approximation") / "libsa.so")
    lib = ctypes.CDLL(str(path))
    lib.sa_shim_run.argtypes = [P, ctypes.c_int, P, P]
    lib.sa_shim_init.argtypes = [ctypes.c_void_p, P]
    lib.sa_shim_axis.argtypes = [ctypes.c_void_p, ctypes.c_double, P]
    lib.ng_avg2_u_coefficients.argtypes = [P, P]
    lib.ng_avg2_u_eval.argtypes = [P, P, P]
    lib.ng_avg2_u1_earth.argtypes = [P, P, P]
    lib.ng_avg2_u2_earth.argtypes = [P, P, P]
    assert lib.sa_shim_width() == WIDTH
    return lib


def _ptr(a: np.ndarray) -> ctypes._Pointer:
    return a.ctypes.data_as(P)


def _case(p: cm.CompensatorParameters, tol: float = TOL) -> np.ndarray:
    return np.array([p.m11, p.m12, p.m21, p.m22, p.latitude, p.rho0, p.sigma0, tol])


def run(lib: ctypes.CDLL, p: cm.CompensatorParameters, taus: np.ndarray,
        tol: float = TOL) -> np.ndarray:
    """init + one prediction per tau: rows k[0..2], sigma, status."""
    case = _case(p, tol)
    taus = np.ascontiguousarray(taus, dtype=float)
    out = np.empty((len(taus), WIDTH))
    lib.sa_shim_run(_ptr(case), len(taus), _ptr(taus), _ptr(out))
    return out


def angle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1), np.sum(a * b, axis=-1))


# --------------------------------------------------------------------------- references


def reference(p: cm.CompensatorParameters, taus: np.ndarray) -> np.ndarray:
    """compensation's method 3 with the averaged equation in z = atanh(K3) (module doc)."""
    big_k0 = cm._invert_initial(p, cm._initial_axis(p), True)
    mu0, nu0 = float(big_k0[2]), math.hypot(big_k0[0], big_k0[1])
    if nu0 == 0.0:
        big_k = np.tile([0.0, 0.0, mu0], (len(taus), 1))
    else:
        sig0 = math.atan2(big_k0[1], big_k0[0])

        def rhs(_t: float, y: np.ndarray) -> list[float]:
            om, w = cm.second_order_rates(p, math.tanh(y[0]))
            return [float(w), float(om)]

        sol = solve_ivp(rhs, (0.0, float(taus[-1])), [math.asinh(mu0 / nu0), 0.0],
                        method="DOP853", t_eval=taus, rtol=3e-14, atol=1e-16)
        assert sol.success
        nu, sigma = 1.0 / np.cosh(sol.y[0]), sig0 + sol.y[1]
        big_k = np.stack([nu * np.cos(sigma), nu * np.sin(sigma), np.tanh(sol.y[0])], axis=1)
    u1, u2 = cm.periodic_terms(p, big_k, taus)
    k = big_k + u1 + u2
    return k / np.linalg.norm(k, axis=1, keepdims=True)


def _grid() -> list[cm.CompensatorParameters]:
    """Latitudes to the poles, axes on, within 1e-8 of and away from the poles."""
    rng = np.random.default_rng(20240612)
    cases = []
    for lat_deg in (-90.0, -40.0, 0.0, 25.0, 90.0):
        for rho0 in (0.0, 1e-8, 0.7, 2.4, math.pi - 5e-9, math.pi):
            for m in ((0.1, 0.1, 0.1, 0.1), tuple(rng.uniform(-0.1, 0.1, 4))):
                cases.append(cm.CompensatorParameters(
                    *(float(x) for x in m), latitude=math.radians(lat_deg), rho0=rho0,
                    sigma0=float(rng.uniform(-4.0, 4.0))))
    return cases


GRID = _grid()


@pytest.fixture(scope="module")
def grid_results(library: ctypes.CDLL) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """(C rows, numpy's second_order_approximation axes, reference axes) per grid case."""
    return [(run(library, p, TAUS), cm.second_order_approximation(p, TAUS).axis,
             reference(p, TAUS)) for p in GRID]


# --------------------------------------------------------------------------- (a) generated


def test_generated_files_are_current():
    name = "gen_second_order_c"
    spec = importlib.util.spec_from_file_location(name, ROOT / "tools" / f"{name}.py")
    assert spec is not None
    assert spec.loader is not None
    gen = importlib.util.module_from_spec(spec)
    sys.modules.setdefault(name, gen)
    spec.loader.exec_module(gen)
    rendered = gen.render()
    assert set(rendered) == {CORE / "second_order_terms.h", CORE / "second_order_terms.c"}
    for path, text in rendered.items():
        assert path.read_text() == text, (
            f"{path.name} is stale; regenerate with `python tools/gen_second_order_c.py`")


def test_coefficient_form_equals_u1_plus_u2(library: ctypes.CDLL):
    """ng_avg2_u_eval(ng_avg2_u_coefficients(p)) = ng_avg2_u1_earth + ng_avg2_u2_earth to
    rounding, for |m| <= 0.1 and |m| <= 1."""
    rng = np.random.default_rng(4)
    coef = np.empty(124)
    worst = {0.1: 0.0, 1.0: 0.0}
    for i in range(400):
        lat = rng.uniform(-math.pi / 2, math.pi / 2)
        m_max = 0.1 if i % 2 else 1.0
        p = np.array([*rng.uniform(-m_max, m_max, 4), math.sin(lat), math.cos(lat)])
        library.ng_avg2_u_coefficients(_ptr(p), _ptr(coef))
        kt = rng.normal(size=3) if i > 3 else np.array([0.0, 0.0, (-1.0) ** i])
        kt /= np.linalg.norm(kt)
        u, u1, u2 = np.empty(3), np.empty(3), np.empty(3)
        library.ng_avg2_u_eval(_ptr(coef), _ptr(kt), _ptr(u))
        library.ng_avg2_u1_earth(_ptr(p), _ptr(kt), _ptr(u1))
        library.ng_avg2_u2_earth(_ptr(p), _ptr(kt), _ptr(u2))
        worst[m_max] = max(worst[m_max], float(np.abs(u - u1 - u2).max()))
    assert worst[0.1] <= 1e-16
    assert worst[1.0] <= 1e-14


# --------------------------------------------------------------------------- (b) accuracy


def test_against_numpy_on_the_grid(grid_results):
    worst_ref, worst_np, worst_np_ref = 0.0, 0.0, 0.0
    for p, (rows, axis_np, axis_ref) in zip(GRID, grid_results, strict=True):
        assert np.all(rows[:, 4] == DOP853_OK), p
        k = rows[:, :3]
        worst_ref = max(worst_ref, float(angle(k, axis_ref).max()))
        worst_np = max(worst_np, float(angle(k, axis_np).max()))
        worst_np_ref = max(worst_np_ref, float(angle(axis_np, axis_ref).max()))
    assert worst_ref <= MAX_ANGLE
    assert worst_np <= MAX_ANGLE
    assert worst_np_ref <= MAX_ANGLE  # the two references agree, poles included


def test_outputs_are_unit_and_sigma_continuous(grid_results):
    for (rows, _np, _ref) in grid_results:
        k, sigma = rows[:, :3], rows[:, 3]
        assert np.abs(np.linalg.norm(k, axis=1) - 1.0).max() <= 4e-16
        off_pole = np.hypot(k[:, 0], k[:, 1]) > 1e-12
        wrapped = np.angle(np.exp(1j * (sigma - np.arctan2(k[:, 1], k[:, 0]))))
        assert np.all(np.abs(wrapped[off_pole]) <= 1e-12)
        assert np.abs(np.diff(sigma)).max() < math.pi


def test_tolerance_controls_the_error(library: ctypes.CDLL):
    """Finer tolerance, closer to the reference; every tolerance the FMU accepts works."""
    errors = {}
    for tol in (1e-3, 1e-8, 1e-15):
        worst = 0.0
        for p in GRID[::5]:
            rows = run(library, p, TAUS, tol)
            assert np.all(rows[:, 4] == DOP853_OK)
            worst = max(worst, float(angle(rows[:, :3], reference(p, TAUS)).max()))
        errors[tol] = worst
    assert errors[1e-15] <= 1e-11
    assert errors[1e-15] <= errors[1e-8] <= errors[1e-3] <= 1e-2


def test_finite_for_large_m_at_all_latitudes_and_poles(library: ctypes.CDLL):
    """|m| <= 1, latitude in [-pi/2, pi/2], rho0 in [0, pi] (the inversion need not converge
    for |m| ~ 1: the prediction is then not k0 at tau = 0, but finite)."""
    rng = np.random.default_rng(8)
    for i in range(40):
        m = rng.uniform(-1.0, 1.0, 4)
        if i % 4 == 0:
            m = np.sign(m)
        lat = (-math.pi / 2, math.pi / 2, rng.uniform(-1.5, 1.5))[i % 3]
        rho0 = (0.0, math.pi, 1e-300, rng.uniform(0.0, math.pi))[i % 4]
        p = cm.CompensatorParameters(*m, latitude=lat, rho0=rho0, sigma0=rng.uniform(-9, 9))
        rows = run(library, p, TAUS, 1e-10)
        assert np.all(rows[:, 4] == DOP853_OK), p
        assert np.all(np.isfinite(rows)), p
        assert np.abs(np.linalg.norm(rows[:, :3], axis=1) - 1.0).max() <= 1e-15


# --------------------------------------------------------------------------- (d) tau = 0


def test_tau0_is_the_initial_axis(library: ctypes.CDLL):
    rng = np.random.default_rng(12)
    worst = 0.0
    for i in range(200):
        rho0 = (0.0, math.pi, 1e-8, math.pi - 1e-8, 1e-200, rng.uniform(0.0, math.pi))[i % 6]
        lat = (-math.pi / 2, math.pi / 2, rng.uniform(-math.pi / 2, math.pi / 2))[i % 3]
        p = cm.CompensatorParameters(*rng.uniform(-0.1, 0.1, 4), latitude=lat, rho0=rho0,
                                     sigma0=rng.uniform(-10.0, 10.0))
        rows = run(library, p, np.array([0.0, 0.0]))
        assert np.all(rows[:, 4] == DOP853_OK)
        k0 = cm._initial_axis(p)
        worst = max(worst, float(angle(rows[:, :3], k0[None, :]).max()))
        nu0 = math.hypot(k0[0], k0[1])
        if nu0 > 1e-12:  # sigma0 itself (not sigma0 + 2 pi n), to ~ the angle / nu0
            assert abs(rows[0, 3] - p.sigma0) <= 1e-12 + 1e-15 / nu0
    assert worst <= 1e-13


# --------------------------------------------------------------------------- (e) memcpy


def test_state_is_memcpy_safe(library: ctypes.CDLL):
    """A copy of the state, made mid-run at another address, continues with identical bits."""
    size = library.sa_shim_state_size()
    for p in GRID[::7]:
        case = _case(p)
        a = ctypes.create_string_buffer(size)
        assert library.sa_shim_init(a, _ptr(case)) == DOP853_OK
        row = np.empty(WIDTH)
        copies = []
        out_a = []
        for i, tau in enumerate(TAUS):
            if i in (0, 5, 20):
                b = ctypes.create_string_buffer(size + 8)  # a different (mis)alignment, too
                ctypes.memmove(ctypes.byref(b, 8), a, size)
                copies.append((i, b))
            library.sa_shim_axis(a, float(tau), _ptr(row))
            out_a.append(row.copy())
        out_a = np.array(out_a)
        for start, b in copies:
            out_b = []
            for tau in TAUS[start:]:
                library.sa_shim_axis(ctypes.byref(b, 8), float(tau), _ptr(row))
                out_b.append(row.copy())
            assert np.array_equal(np.array(out_b), out_a[start:])  # bit for bit
            assert b.raw[8:8 + size] == a.raw[:size]


# --------------------------------------------------------------------------- contract


def test_contract_violations_fail_cleanly(library: ctypes.CDLL):
    size = library.sa_shim_state_size()
    p = cm.CompensatorParameters(0.02, 0.01, -0.03, 0.01, latitude=0.6, rho0=1.0)
    state = ctypes.create_string_buffer(size)
    row = np.empty(WIDTH)
    assert library.sa_shim_init(state, _ptr(_case(p))) == DOP853_OK
    assert library.sa_shim_axis(state, -1e-9, _ptr(row)) == DOP853_BAD_ARGUMENT
    assert library.sa_shim_axis(state, math.nan, _ptr(row)) == DOP853_BAD_ARGUMENT
    assert library.sa_shim_axis(state, math.inf, _ptr(row)) == DOP853_BAD_ARGUMENT
    assert library.sa_shim_axis(state, 5.0, _ptr(row)) == DOP853_OK
    good = row.copy()
    assert library.sa_shim_axis(state, 4.0, _ptr(row)) == DOP853_BAD_ARGUMENT  # backwards
    assert library.sa_shim_axis(state, 5.0, _ptr(row)) == DOP853_OK  # the same tau again
    assert np.array_equal(row, good)
    assert library.sa_shim_axis(state, 1e300, _ptr(row)) == DOP853_TOO_MANY_STEPS  # at once
    for bad in (dict(m11=math.nan), dict(latitude=math.inf), dict(rho0=math.nan)):
        q = dataclasses.replace(p, **bad)
        assert library.sa_shim_init(state, _ptr(_case(q))) == DOP853_BAD_ARGUMENT
        assert library.sa_shim_axis(state, 1.0, _ptr(row)) == DOP853_BAD_ARGUMENT
    for tol in (0.0, -1e-12, math.nan):
        assert library.sa_shim_init(state, _ptr(_case(p, tol))) == DOP853_BAD_ARGUMENT
        assert library.sa_shim_axis(state, 1.0, _ptr(row)) == DOP853_BAD_ARGUMENT


# --------------------------------------------------------------------------- (c) sanitizers


def test_address_undefined_sanitizers(tmp_path: Path, library: ctypes.CDLL, grid_results):
    reason = sanitizers_unavailable(tmp_path)
    if reason:
        pytest.skip(reason)
    driver = _compile(["-O1", "-g", *SANITIZERS, "-DSA_SHIM_MAIN"], tmp_path / "sa_driver")
    records = [(_case(p), TAUS) for p in GRID]
    odd_taus = np.array([0.0, 1.0, 0.5, math.nan, 2.0, 1e300, 3.0])  # back, NaN, far: errors
    for m, lat, rho0, tol in ((1.0, math.pi / 2, 0.0, 1e-15), (-1.0, -math.pi / 2, math.pi, 1e-3),
                              (1.0, 0.3, 1.0, 1e-12), (0.0, 0.0, 0.0, 1e-12),
                              (math.nan, 0.0, 1.0, 1e-12), (0.01, 0.0, 1.0, -1.0)):
        p = cm.CompensatorParameters(m, -m, m, m, latitude=lat, rho0=rho0, sigma0=0.5)
        records.append((_case(p, tol), odd_taus))
    path = tmp_path / "cases.txt"
    path.write_text("".join(
        f"{len(taus)} " + " ".join(repr(float(x)) for x in [*case, *taus]) + "\n"
        for case, taus in records))
    env = {**os.environ, "ASAN_OPTIONS": "detect_leaks=1:abort_on_error=1",
           "UBSAN_OPTIONS": "print_stacktrace=1:halt_on_error=1"}
    result = subprocess.run([str(driver), str(path)], capture_output=True, text=True,
                            check=False, env=env, timeout=120)
    assert result.returncode == 0, result.stderr[-3000:]
    assert "Sanitizer" not in result.stderr, result.stderr[-3000:]
    assert "runtime error" not in result.stderr, result.stderr[-3000:]
    out = np.array([[float(x) for x in line.split()] for line in result.stdout.splitlines()])
    expected = np.vstack([rows for rows, _np, _ref in grid_results]
                         + [run(library, cm.CompensatorParameters(*case[:7]), taus, case[7])
                            for case, taus in records[len(GRID):]])
    assert out.shape == expected.shape
    np.testing.assert_array_equal(out, expected)  # the same bits at -O1 with sanitizers
    odd = out[len(GRID) * len(TAUS):].reshape(-1, len(odd_taus), WIDTH)
    assert np.all(odd[:4][:, [0, 1, 4], 4] == DOP853_OK)
    assert np.all(odd[:4][:, [2, 3], 4] == DOP853_BAD_ARGUMENT)  # backwards, NaN
    assert np.all(odd[:3][:, [5, 6], 4] == [DOP853_TOO_MANY_STEPS, DOP853_OK])  # work bound
    # m = 0: K0 is on the pole and stays (no integrator, no work bound): 3 < 1e300 is backwards
    assert np.all(odd[3, [5, 6], 4] == [DOP853_OK, DOP853_BAD_ARGUMENT])
    assert np.all(odd[4:, :, 4] == DOP853_BAD_ARGUMENT)
    assert np.all(np.isfinite(odd[:4][:, [0, 1, 4]]))
