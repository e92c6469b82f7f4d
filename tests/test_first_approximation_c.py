"""The C first approximation, fmu_src/core/first_approximation.c (methods 1 and 2 of the
compensator), against ngfmu.models.compensation, an mpmath evaluation of the elementary solution of
(3.1), scipy's DOP853 on (3.1), the regime table of model.md section 3 and the printed
(3.2) + (3.4); and the same points under AddressSanitizer + UndefinedBehaviorSanitizer.

The C is compiled here with the project's warning flags (-Werror) into a shared library,
together with tests/c/first_approximation_shim.c, which exposes plain-array entry points
(no struct layouts in ctypes) and, built with -DFA_SHIM_MAIN, is the sanitizer driver.

Where compensation.py is wrong, the mpmath solution decides (the C must then match it):
numpy's sigma-bar once the axis reaches the pole cap |atanh mu| = 300, its unconverged Newton
at |f1mu| = |f2mu| for long times, its sigma-bar(0) != sigma0 and its sigma-bar accuracy
for small |f2mu| (see the C's comments).
"""

from __future__ import annotations

import ctypes
import math
import os
import subprocess
from dataclasses import dataclass
from pathlib import Path

import mpmath as mp
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from ngfmu.fmu.compiler import SANITIZERS, compile_executable, sanitizers_unavailable
from ngfmu.models import compensation as cm

ROOT = Path(__file__).resolve().parents[1]
CORE = ROOT / "fmu_src" / "core"
SHIM = ROOT / "tests" / "c" / "first_approximation_shim.c"
SOURCES = (CORE / "first_approximation.c", CORE / "harmonic_first.c", CORE / "harmonic_terms.c",
           CORE / "drift_field.c", SHIM)
WIDTH = 15  # doubles per result, see the shim
TOL_MU = 1e-13
TOL_SIGMA = 1e-13  # times max(1, |sigma-bar|): sigma-bar reaches ~1e4 rad at tau = 1e4
NU_CAP = 1.0 / math.cosh(300.0)  # compensation._Z_MAX: the pole to machine precision


# --------------------------------------------------------------------------- build


def _compile(flags: list[str], output: Path) -> Path:
    return compile_executable(CORE, [str(s) for s in SOURCES], output, flags)


@pytest.fixture(scope="module")
def library(tmp_path_factory: pytest.TempPathFactory) -> ctypes.CDLL:
    path = _compile(["-O2", "-fPIC", "-shared"],
                    tmp_path_factory.mktemp("first-approximation") / "libfa.so")
    lib = ctypes.CDLL(str(path))
    lib.fa_shim_batch.argtypes = [ctypes.c_int, ctypes.POINTER(ctypes.c_double),
                                  ctypes.POINTER(ctypes.c_double)]
    lib.fa_shim_batch.restype = None
    assert lib.fa_shim_width() == WIDTH
    return lib


def evaluate(lib: ctypes.CDLL, points: np.ndarray) -> np.ndarray:
    """Rows m11, m12, m21, m22, latitude, rho0, sigma0, tau -> rows of WIDTH results."""
    pts = np.ascontiguousarray(points, dtype=float).reshape(-1, 8)
    out = np.empty((len(pts), WIDTH))
    lib.fa_shim_batch(len(pts), pts.ctypes.data_as(ctypes.POINTER(ctypes.c_double)),
                      out.ctypes.data_as(ctypes.POINTER(ctypes.c_double)))
    return out


def _row(p: cm.CompensatorParameters, tau: float) -> list[float]:
    return [p.m11, p.m12, p.m21, p.m22, p.latitude, p.rho0, p.sigma0, tau]


# --------------------------------------------------------------------------- the points


@dataclass(frozen=True)
class Case:
    p: cm.CompensatorParameters
    taus: tuple[float, ...]
    label: str


def _boundary(rng: np.random.Generator, same_sign: bool) -> tuple[float, float, float]:
    """latitude, m21, m22 with |f1mu| = |f2mu| exactly (in floating point)."""
    while True:
        lat = rng.uniform(-1.5, 1.5)
        s = math.sin(lat)
        m21 = rng.uniform(-0.05, 0.05)
        m22 = (1.0 if same_sign else -1.0) * m21 * s / (3.0 * s * s - 1.0)
        a, b, _, _ = cm.first_approximation_coefficients(
            cm.CompensatorParameters(m21=m21, m22=m22, latitude=lat))
        if a != 0.0 and a == (b if same_sign else -b):
            return lat, m21, m22


def _cases() -> list[Case]:
    """250 parameter sets x 4 times = 1000 points over all regimes and the edge cases."""
    rng = np.random.default_rng(20240611)
    cases = []
    for i in range(250):
        m = [float(x) for x in rng.uniform(-0.05, 0.05, 4)]
        lat, rho0, sigma0 = rng.uniform(-1.5, 1.5), rng.uniform(0, math.pi), rng.uniform(-3, 3)
        kind = i % 10
        label = "random"
        if kind == 1:
            same = i % 20 < 10
            lat, m[2], m[3] = _boundary(rng, same)
            label = "|f1mu| = |f2mu|, f1mu = f2mu" if same else "|f1mu| = |f2mu|, f1mu = -f2mu"
        elif kind == 2:
            m[2], label = 0.0, "f1mu = 0"
        elif kind == 3:
            m[3], label = 0.0, "f2mu = 0"
        elif kind == 4:
            m[2] = m[3] = 0.0
            label = "f1mu = f2mu = 0"
        elif kind == 5:
            near = 1e-10 * rng.uniform(0.01, 1.0)  # within 1e-10 of a pole
            rho0 = (0.0, math.pi, near, math.pi - near, 1e-140)[(i // 10) % 5]
            label = "pole start"
        elif kind == 6:
            s = math.sin(lat)
            q = 3 * s * s - 1
            if abs(m[2] * s) >= abs(m[3] * q):
                m[2] = 0.7 * m[3] * q / s
            ms = cm.mu_star(cm.CompensatorParameters(*m, latitude=lat))
            assert ms is not None
            rho0 = math.acos(ms)
            label = "mu0 = mu* stable" if m[3] * q > 0 else "mu0 = mu* unstable"
        elif kind == 7:
            s = math.sin(lat)
            rel = float(rng.choice([-1, 1]) * 10 ** rng.uniform(-12, -6))
            m[3] = m[2] * s / (3 * s * s - 1) * (1 + rel)
            label = "|f1mu| ~ |f2mu|"
        elif kind == 8:
            m = [float(x) for x in rng.uniform(-1, 1, 4)]
            label = "large m"
        elif kind == 9 and i % 20 == 9:
            m[3] = float(10 ** rng.uniform(-9, -6) * rng.choice([-1, 1]))
            m[2] = m[3] * float(rng.uniform(-2, 2))
            label = "small f1mu, f2mu"
        taus = (rng.uniform(0, 10), rng.uniform(10, 300), 10 ** rng.uniform(-3, 4),
                (0.0, 1e4, 10 ** rng.uniform(2, 4))[i % 3])
        cases.append(Case(cm.CompensatorParameters(*m, latitude=lat, rho0=rho0, sigma0=sigma0),
                          tuple(float(t) for t in taus), label))
    return cases


CASES = _cases()
POINTS = np.array([_row(c.p, t) for c in CASES for t in c.taus])
LABELS = [c.label for c in CASES for _ in c.taus]


# --------------------------------------------------------------------------- references


def _bisect_newton(f, df, target, lo, hi, increasing: bool):
    for _ in range(60):
        mid = (lo + hi) / 2
        if (f(mid) < target) == increasing:
            lo = mid
        else:
            hi = mid
    x = (lo + hi) / 2
    for _ in range(6):
        x = x - (f(x) - target) / df(x)
    return x


def exact_3_1(p: cm.CompensatorParameters, tau: float) -> tuple[float, float]:
    """(mu-bar, sigma-bar) of (3.1) in 50 digits from its elementary solution:
    tau = (a dz + b ln(h(z)/h(z0)))/(a^2 - b^2), h = a cosh z - b sinh z (z = atanh mu;
    h = b sinh(z* - z)/cosh z* with an equilibrium z*; a = +-b separately), and
    int mu = (a tau - dz)/b (b != 0), ln(cosh z/cosh z0)/a (b = 0)."""
    a, b, f1s, f2s = cm.first_approximation_coefficients(p)
    with mp.workdps(50):
        big_a, big_b, t = mp.mpf(a), mp.mpf(b), mp.mpf(tau)
        r = mp.mpf(p.rho0)
        z0 = mp.asinh(mp.cos(r) / mp.sin(r))

        def g(z):
            return big_a - big_b * mp.tanh(z)

        g0 = g(z0)
        if g0 == 0 or t == 0:
            z = z0
        elif abs(big_a) < abs(big_b):  # in w = ln|z* - z|
            zs = mp.atanh(big_a / big_b)
            d0 = zs - z0
            sd = 1 if d0 > 0 else -1

            def f(w):
                d = sd * mp.exp(w)
                return (big_a * (d0 - d) + big_b * mp.log(mp.sinh(d) / mp.sinh(d0))) / (
                    big_a**2 - big_b**2)

            def df(w):
                d = sd * mp.exp(w)
                return -d * mp.cosh(zs) * mp.cosh(zs - d) / (big_b * mp.sinh(d))

            w0 = mp.log(abs(d0))
            if big_b > 0:  # attracting
                lo = w0 - 1
                while f(lo) < t:
                    lo = w0 - 2 * (w0 - lo)
                w = _bisect_newton(f, df, t, lo, w0, increasing=False)
            else:
                rate = max(abs(big_a - big_b), abs(big_a + big_b), abs(g0))
                w = _bisect_newton(f, df, t, w0, mp.log(abs(d0) + rate * t + 1), increasing=True)
            z = zs - sd * mp.exp(w)
        else:
            def h(z):
                return big_a * mp.cosh(z) - big_b * mp.sinh(z)

            if big_a * big_a != big_b * big_b:
                def f(z):
                    return (big_a * (z - z0) + big_b * mp.log(h(z) / h(z0))) / (
                        big_a**2 - big_b**2)
            elif big_a == big_b:
                def f(z):
                    return ((mp.exp(2 * z) - mp.exp(2 * z0)) / 2 + (z - z0)) / (2 * big_a)
            else:
                def f(z):
                    return ((z - z0) - (mp.exp(-2 * z) - mp.exp(-2 * z0)) / 2) / (2 * big_a)
            d = 1 if g0 > 0 else -1
            far = z0 + d * (max(abs(g0), abs(big_a - big_b), abs(big_a + big_b)) * t + 1)
            z = _bisect_newton(f, lambda x: 1 / g(x), t, min(z0, far), max(z0, far), d > 0)
        if big_b != 0:
            integral = (big_a * t - (z - z0)) / big_b
        elif big_a != 0:
            integral = mp.log(mp.cosh(z) / mp.cosh(z0)) / big_a
        else:
            integral = mp.tanh(z) * t
        sigma = mp.mpf(p.sigma0) + mp.mpf(f1s) * t - mp.mpf(f2s) * integral
        return float(mp.tanh(z)), float(sigma)


def _on_pole(p: cm.CompensatorParameters) -> bool:
    nu0 = math.sin(p.rho0)
    return nu0 == 0.0 or abs(math.cos(p.rho0) / nu0) > math.sinh(300.0)


def _ill_conditioned(label: str) -> bool:
    """Start on the unstable equilibrium: the float start decides the side (mpmath's exact
    start may lie on the other one)."""
    return label == "mu0 = mu* unstable"


def _sigma_tol(sigma: float) -> float:
    return TOL_SIGMA * max(1.0, abs(sigma))


@pytest.fixture(scope="module")
def results(library: ctypes.CDLL) -> np.ndarray:
    return evaluate(library, POINTS)


@pytest.fixture(scope="module")
def numpy_results() -> np.ndarray:
    """mu-bar, nu-bar, sigma-bar of ngfmu.models.compensation.first_approximation."""
    rows = []
    for c in CASES:
        fa = cm.first_approximation(c.p, np.array(c.taus))
        rows.extend(zip(fa.mu, fa.nu, fa.sigma, strict=True))
    return np.array(rows)


@pytest.fixture(scope="module")
def exact_results() -> np.ndarray:
    """mpmath mu-bar, sigma-bar (NaN where not applicable: on the pole, ill-conditioned)."""
    out = np.full((len(POINTS), 2), np.nan)
    params = [case.p for case in CASES for _ in case.taus]
    for i, (p, label) in enumerate(zip(params, LABELS, strict=True)):
        if not _on_pole(p) and not _ill_conditioned(label):
            out[i] = exact_3_1(p, float(POINTS[i, 7]))
    return out


# --------------------------------------------------------------------------- method 1


def test_points_cover_the_regimes_and_edge_cases(results: np.ndarray):
    regimes = results[:, 12].astype(int)
    for r in range(5):
        assert np.sum(regimes == r) >= 20, (r, np.bincount(regimes))
    f1 = POINTS[:, 2] * np.sin(POINTS[:, 4])
    f2 = POINTS[:, 3] * (3 * np.sin(POINTS[:, 4]) ** 2 - 1)
    assert np.sum((f1 == 0) & (f2 != 0)) >= 40
    assert np.sum((f2 == 0) & (f1 != 0)) >= 40
    assert np.sum((f1 == 0) & (f2 == 0)) >= 40
    assert np.sum((np.abs(f1) == np.abs(f2)) & (f1 != 0)) >= 40
    assert np.sum(POINTS[:, 5] == 0) >= 8
    assert np.sum(POINTS[:, 5] == math.pi) >= 8
    assert np.sum(POINTS[:, 7] == 1e4) >= 80
    assert np.sum(POINTS[:, 7] == 0) >= 80
    near = np.minimum(POINTS[:, 5], math.pi - POINTS[:, 5])
    assert np.sum((near > 0) & (near < 1e-10)) >= 20
    assert np.sum(results[:, 1] <= 1.01 * NU_CAP) >= 50  # reached the pole to double precision
    assert LABELS.count("mu0 = mu* stable") >= 20
    assert LABELS.count("mu0 = mu* unstable") >= 20


def test_closed_form_against_numpy_and_mpmath(results: np.ndarray, numpy_results: np.ndarray,
                                              exact_results: np.ndarray):
    """<= 1e-13 in mu-bar and sigma-bar (x max(1, |sigma-bar|)) against compensation.py
    wherever compensation.py agrees with the 50-digit solution; elsewhere against that."""
    c_mu, c_nu, c_sigma = results[:, 0], results[:, 1], results[:, 2]
    n_mu, n_nu, n_sigma = numpy_results.T
    x_mu, x_sigma = exact_results.T
    tol_s = np.array([_sigma_tol(s) for s in n_sigma])
    has_exact = np.isfinite(x_mu)
    numpy_ok = ~has_exact | ((np.abs(n_mu - x_mu) <= TOL_MU) & (np.abs(n_sigma - x_sigma) <= tol_s))
    # the C against the 50-digit solution, everywhere it applies
    err_mu = np.where(has_exact, np.abs(c_mu - x_mu), 0)
    err_sigma = np.where(has_exact, np.abs(c_sigma - x_sigma) / np.maximum(1, np.abs(x_sigma)), 0)
    assert err_mu.max() <= TOL_MU, POINTS[np.argmax(err_mu)]
    assert err_sigma.max() <= TOL_SIGMA, POINTS[np.argmax(err_sigma)]
    # the C against compensation.py where that is right (ill-conditioned and pole cases
    # included: there both compute from the same float start)
    capped_numpy = n_nu <= 1.01 * NU_CAP
    sel = numpy_ok & ~(np.array([_ill_conditioned(lb) for lb in LABELS]) & capped_numpy)
    assert np.sum(sel) >= 850
    d_mu = np.abs(c_mu - n_mu)[sel]
    d_sigma = (np.abs(c_sigma - n_sigma) / np.maximum(1, np.abs(n_sigma)))[sel]
    assert d_mu.max() <= TOL_MU, POINTS[sel][np.argmax(d_mu)]
    assert d_sigma.max() <= TOL_SIGMA, POINTS[sel][np.argmax(d_sigma)]
    # nu-bar: relative where the axis is off the pole cap, else both at (or under) the cap
    off = sel & (n_nu > 1.01 * NU_CAP)
    assert np.max(np.abs(c_nu - n_nu)[off] / n_nu[off]) <= 1e-12
    assert np.all(c_nu[sel & ~off] <= 1.01 * NU_CAP)
    np.testing.assert_array_less(np.abs(c_mu**2 + c_nu**2 - 1), 4e-16)
    # where compensation.py is wrong, it is in the known ways: sigma-bar past the pole cap;
    # no convergence at |f1mu| = |f2mu|; sigma-bar = (a tau - dz)/b with dz from ln|z* - z|
    # (|f1mu| < |f2mu|: tau = 0, small f2mu, z* far out as |f1mu| -> |f2mu|)
    wrong = ~numpy_ok
    assert np.sum(wrong) <= 150
    for i in np.flatnonzero(wrong):
        a, b, _, _ = cm.first_approximation_coefficients(cm.CompensatorParameters(*POINTS[i, :7]))
        known = (n_nu[i] <= 1.01 * NU_CAP or abs(a) <= abs(b)
                 or abs(abs(a) - abs(b)) <= 1e-5 * abs(b))
        assert known, (POINTS[i], LABELS[i], n_mu[i] - x_mu[i], n_sigma[i] - x_sigma[i])


def test_initial_values_are_exact(results: np.ndarray):
    at0 = POINTS[:, 7] == 0
    assert np.array_equal(results[at0, 0], np.cos(POINTS[at0, 5]))
    assert np.array_equal(results[at0, 1], np.sin(POINTS[at0, 5]))
    assert np.array_equal(results[at0, 2], POINTS[at0, 6])


def _integrate_3_1(p: cm.CompensatorParameters, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(3.1) by DOP853 (rtol 1e-13) in z = atanh(mu-bar): z' = f1mu - f2mu tanh z,
    sigma' = f1sigma - f2sigma tanh z. (In mu itself 1 - mu^2 loses its relative accuracy
    near the poles: DOP853 is then off by up to ~1e-4 from rho0 = 1e-6.)"""
    a, b, f1s, f2s = cm.first_approximation_coefficients(p)

    def rhs(_t: float, y: np.ndarray) -> list[float]:
        m = math.tanh(y[0])
        return [a - b * m, f1s - f2s * m]

    z0 = math.asinh(math.cos(p.rho0) / math.sin(p.rho0))
    sol = solve_ivp(rhs, (0.0, float(tau[-1])), [z0, p.sigma0], method="DOP853", t_eval=tau,
                    rtol=1e-13, atol=1e-15)
    assert sol.success
    return np.tanh(sol.y[0]), sol.y[1]


def test_closed_form_against_scipy(library: ctypes.CDLL):
    """<= 1e-12 against DOP853 on (3.1) over 32 days, in all regimes, from near the poles
    and from mu*, and for small f2mu (where compensation.py is off by up to ~1e-10)."""
    rng = np.random.default_rng(7)
    tau = np.linspace(0.0, 200.0, 41)
    tau[1] = 1e-3
    params = []
    for phi in (-60, -20, 0, 35, 70):
        for m21, m22 in ((0.03, 0.01), (-0.03, 0.01), (0.01, 0.04), (0.01, -0.04),
                         (0.0, 0.02), (0.02, 0.0), (1e-9, 1e-8), (0.0, -1e-8)):
            params.append(cm.CompensatorParameters(
                m11=rng.uniform(-0.05, 0.05), m12=rng.uniform(-0.05, 0.05), m21=m21, m22=m22,
                latitude=math.radians(phi), rho0=rng.choice([1e-6, 0.4, 1.5, 2.9, math.pi - 1e-6]),
                sigma0=rng.uniform(-3, 3)))
    for m21, m22 in ((1e-9, 1e-8), (0.0, -1e-8), (1e-7, 4e-7)):
        params.append(cm.CompensatorParameters(m11=0.01, m12=0.05, m21=m21, m22=m22,
                                               latitude=math.radians(60), rho0=1.0))
    p3 = cm.CompensatorParameters(m11=0.02, m12=0.03, m21=0.01, m22=0.03,
                                  latitude=math.radians(60))
    ms = cm.mu_star(p3)
    assert ms is not None
    params.append(cm.CompensatorParameters(m11=0.02, m12=0.03, m21=0.01, m22=0.03,
                                           latitude=math.radians(60), rho0=math.acos(ms)))
    worst = 0.0
    for p in params:
        out = evaluate(library, [_row(p, t) for t in tau])
        mu, sigma = _integrate_3_1(p, tau)
        worst = max(worst, np.abs(out[:, 0] - mu).max(), np.abs(out[:, 2] - sigma).max())
    assert worst <= 1e-12


def test_closed_form_backwards_in_time(library: ctypes.CDLL):
    """tau < 0 (outside the header's contract, supported as in compensation.py)."""
    rng = np.random.default_rng(3)
    tau = -np.array([1e-3, 0.7, 15.0, 120.0])
    for _ in range(20):
        p = cm.CompensatorParameters(*rng.uniform(-0.05, 0.05, 4), latitude=rng.uniform(-1.5, 1.5),
                                     rho0=rng.uniform(0.3, math.pi - 0.3), sigma0=0.1)
        out = evaluate(library, [_row(p, t) for t in tau])
        fa = cm.first_approximation(p, tau)
        assert np.abs(out[:, 0] - fa.mu).max() <= TOL_MU
        assert np.abs(out[:, 2] - fa.sigma).max() <= TOL_SIGMA


def test_method1_axis(results: np.ndarray):
    mu, nu, sigma = results[:, 0], results[:, 1], results[:, 2]
    axis = np.stack([nu * np.cos(sigma), nu * np.sin(sigma), mu], axis=1)
    np.testing.assert_array_equal(results[:, 3:6], axis)
    np.testing.assert_array_equal(results[:, 6], sigma)
    np.testing.assert_array_less(np.abs(np.linalg.norm(axis, axis=1) - 1), 4e-16)


# --------------------------------------------------------------------------- regimes


def test_regime_and_mu_star_match_compensation(results: np.ndarray):
    for row, out in zip(POINTS, results, strict=True):
        p = cm.CompensatorParameters(*row[:7])
        assert out[12] == cm.regime(p)
        ms = cm.mu_star(p)
        assert out[13] == (ms if ms is not None else cm.limit_mu(p))


def test_regime_table_of_model_md(library: ctypes.CDLL):
    """model.md section 3 at phi = 40 deg (3 s^2 - 1 = 0.240), and its boundaries."""
    phi = math.radians(40)
    s = math.sin(phi)
    q = 3 * s * s - 1
    cases = [  # (m21, m22, rho0, regime, mu_star output, mu-bar at tau = 2e4)
        (0.01, 0.001, 1.5, 1, 1.0, 1.0),
        (-0.01, 0.001, 1.5, 2, -1.0, -1.0),
        (0.002, 0.02, 0.2, 3, 0.002 * s / (0.02 * q), None),
        (0.002, -0.02, 0.5, 4, 0.002 * s / (-0.02 * q), 1.0),
        (0.002, -0.02, 2.5, 4, 0.002 * s / (-0.02 * q), -1.0),
        (0.0, 0.0, 1.0, 0, math.cos(1.0), math.cos(1.0)),        # nothing moves rho
        (0.0, 0.0, 0.0, 0, 1.0, 1.0),
        (0.01, 0.0, 0.0, 1, 1.0, 1.0),                           # on the pole: stays
        (-0.01, 0.0, 0.0, 2, 1.0, 1.0),
    ]
    for m21, m22, rho0, reg, mu_star, mu_end in cases:
        p = cm.CompensatorParameters(m11=0.01, m12=0.02, m21=m21, m22=m22, latitude=phi,
                                     rho0=rho0)
        out = evaluate(library, [_row(p, 0.0), _row(p, 2e4)])
        assert out[0, 12] == reg
        assert out[0, 13] == pytest.approx(mu_star, abs=1e-15)
        assert out[1, 0] == pytest.approx(mu_star if mu_end is None else mu_end, abs=1e-15)
    # the boundary |f1mu| = |f2mu| is regime 0; there mu-bar tends to the pole of sign(f1mu)
    # (algebraically, tau ~ exp(2 |z|), where f1mu = f2mu > 0 or f1mu = -f2mu < 0)
    rng = np.random.default_rng(11)
    taus = (10.0, 100.0, 1e3, 1e4, 1e6)
    for same in (True, False):
        for _ in range(3):
            lat, m21, m22 = _boundary(rng, same)
            p = cm.CompensatorParameters(m21=m21, m22=m22, latitude=lat, rho0=1.2)
            out = evaluate(library, [_row(p, t) for t in taus])
            sign = 1.0 if m21 * math.sin(lat) > 0 else -1.0
            assert np.all(out[:, 12] == 0)
            assert np.all(out[:, 13] == sign)
            assert np.all(np.diff(sign * out[:, 0]) >= 0)
            for t, mu in zip(taus, out[:, 0], strict=True):
                assert mu == pytest.approx(exact_3_1(p, t)[0], abs=TOL_MU)


# --------------------------------------------------------------------------- method 2


def _printed_method2(mb: np.ndarray, nb: np.ndarray, sb: np.ndarray, tau: np.ndarray,
                     p: cm.CompensatorParameters) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(3.2) + (3.4) of model.md on given mu-bar, nu-bar, sigma-bar: (axis, sigma, |v|), with
    nu = sqrt(nu-bar^2 - u (2 mu-bar + u)) (= sqrt(1 - mu^2) without cancellation)."""
    s, c = math.sin(p.latitude), math.cos(p.latitude)
    s2p, c2p = 2 * s * c, c * c
    th = tau - sb
    c1 = np.cos(sb) - np.cos(th)
    c2 = (np.cos(2 * sb) - np.cos(2 * th)) / 2
    s1 = np.sin(sb) + np.sin(th)
    s2 = (np.sin(2 * sb) + np.sin(2 * th)) / 2
    u = (-p.m11 * nb * c * c1 + p.m12 * (mb * nb * s2p * c1 + nb**2 * c2p * c2)
         - p.m21 * mb * nb * c * s1
         + p.m22 * (nb * (2 * mb**2 - 1) * s2p * s1 + mb * nb**2 * c2p * s2))
    v = (-p.m11 * mb / nb * c * s1 + p.m12 * ((2 * mb**2 - 1) * s2p * s1 / nb + mb * c2p * s2)
         + p.m21 * c * c1 / nb - p.m22 * (mb / nb * s2p * c1 + c2p * c2))
    mu = np.clip(mb + u, -1, 1)
    nu = np.sqrt(np.maximum(0, nb**2 - u * (2 * mb + u)))
    sigma = sb + v
    return np.stack([nu * np.cos(sigma), nu * np.sin(sigma), mu], axis=-1), sigma, np.abs(v)


def _angle(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    return np.arctan2(np.linalg.norm(np.cross(x, y), axis=-1), np.sum(x * y, axis=-1))


def test_method2_matches_the_printed_formulas(results: np.ndarray, numpy_results: np.ndarray):
    """(3.2) + (3.4) on the C's own mu-bar, nu-bar, sigma-bar (the closed form is checked
    above) to rounding, and compensation.improved_first_approximation end to end where its
    closed form is right and its nu = sqrt((1 - mu)(1 + mu)) is accurate (nu-bar > 1e-3)."""
    sel = (results[:, 1] > 1.01 * NU_CAP) & (results[:, 14] == 0)
    assert np.sum(sel) >= 800
    assert np.all(results[sel, 11] == 0)
    worst_ulps = 0.0
    for i in np.flatnonzero(sel):
        p = cm.CompensatorParameters(*POINTS[i, :7])
        t = POINTS[i, 7:8]
        ref, sigma, v = _printed_method2(results[i:i + 1, 0], results[i:i + 1, 1],
                                         results[i:i + 1, 2], t, p)
        scale = 1e-15 * (1 + abs(results[i, 2]) + v[0])  # a few ulps of sigma
        err = max(float(_angle(ref[0], results[i, 7:10])), abs(results[i, 10] - sigma[0]))
        worst_ulps = max(worst_ulps, err / scale)
        numpy_right = (abs(numpy_results[i, 0] - results[i, 0]) <= TOL_MU and
                       abs(numpy_results[i, 2] - results[i, 2]) <= _sigma_tol(results[i, 2]))
        if numpy_right and results[i, 1] > 1e-3:
            pr = cm.improved_first_approximation(p, t)
            assert float(_angle(pr.axis[0], results[i, 7:10])) <= _sigma_tol(results[i, 2])
    assert worst_ulps <= 10


def test_method2_at_tau0_is_the_initial_axis(library: ctypes.CDLL):
    rng = np.random.default_rng(5)
    rows = []
    for rho0 in (1e-129, 1e-30, 1e-10, 1e-5, 0.3, 1.0, math.pi / 2, 2.5, math.pi - 1e-10, math.pi,
                 *rng.uniform(0, math.pi, 20)):
        for _ in range(5):
            p = cm.CompensatorParameters(*rng.uniform(-1, 1, 4), latitude=rng.uniform(-1.57, 1.57),
                                         rho0=rho0, sigma0=rng.uniform(-10, 10))
            rows.append(_row(p, 0.0))
    rows = np.array(rows)
    out = evaluate(library, rows)
    k0 = np.stack([np.sin(rows[:, 5]) * np.cos(rows[:, 6]), np.sin(rows[:, 5]) * np.sin(rows[:, 6]),
                   np.cos(rows[:, 5])], axis=1)
    assert np.all(out[:, 11] == 0)
    assert np.abs(out[:, 7:10] - k0).max() <= 1e-15
    assert np.abs(out[:, 3:6] - k0).max() <= 1e-15
    assert np.abs(out[:, 10] - rows[:, 6]).max() <= 1e-15
    # on the pole the regular limit: the pole itself, the initial axis to 1e-130
    out = evaluate(library, [_row(cm.CompensatorParameters(0.01, 0.02, 0.03, 0.04, latitude=0.5,
                                                           rho0=rho0, sigma0=0.7), 0.0)
                             for rho0 in (0.0, 1e-140)])
    assert np.all(out[:, 11] == 1)
    assert np.array_equal(out[:, 7:10], [[0, 0, 1], [0, 0, 1]])
    assert np.array_equal(out[:, 10], [0.7, 0.7])


def test_method2_near_the_pole(library: ctypes.CDLL):
    """Flag 1 and the pole (finite, never NaN) where the axis of (3.1) is on the pole; the
    printed axis tends to that limit continuously (distance ~ sqrt(nu-bar)) as nu-bar -> 0."""
    rng = np.random.default_rng(9)
    tau = np.array([0.0, 0.3, 1.0, 7.0, 100.0, 1e4])
    for _ in range(20):
        m = rng.uniform(-0.05, 0.05, 4)
        lat, sigma0 = rng.uniform(-1.5, 1.5), rng.uniform(-3, 3)
        for rho0 in (0.0, 5e-324, 1e-200, 1e-140, -1e-150):
            p = cm.CompensatorParameters(*m, latitude=lat, rho0=rho0, sigma0=sigma0)
            out = evaluate(library, [_row(p, t) for t in tau])
            assert np.all(np.isfinite(out))
            assert np.all(out[:, 11] == 1)
            assert np.all(out[:, 14] == 1)
            np.testing.assert_array_equal(out[:, 7:10], np.tile([0.0, 0.0, 1.0], (len(tau), 1)))
            np.testing.assert_array_equal(out[:, 10], out[:, 2])  # sigma-bar
            if rho0 >= 0:  # compensation.py takes rho0 in [0, pi]
                fa = cm.first_approximation(p, tau)
                assert np.abs(out[:, 2] - fa.sigma).max() <= _sigma_tol(fa.sigma.max())
        # the printed axis approaches the pole as nu-bar -> 0 (distance ~ sqrt(m nu-bar)),
        # so the switch to the limit at nu-bar < 1/cosh(300) is continuous
        msum = float(np.abs(m).sum())
        for rho0 in (1e-10, 1e-20, 1e-40, 1e-80, 1e-129):
            p = cm.CompensatorParameters(*m, latitude=lat, rho0=rho0, sigma0=sigma0)
            out = evaluate(library, [_row(p, t) for t in tau[1:5]])
            assert np.all(out[:, 11] == 0)
            assert np.all(np.isfinite(out))
            nb = out[:, 1]
            d = np.linalg.norm(out[:, 7:10] - [0.0, 0.0, 1.0], axis=1)
            assert np.all(d <= 2 * nb + 4 * np.sqrt(4 * msum * nb)), (rho0, d, nb)
        assert d.max() < 1e-55
    # an axis driven to the south pole (nu-bar at the cap 1e-130) stays regular and unflagged
    p = cm.CompensatorParameters(0.03, 0.02, -0.05, 0.01, latitude=1.0, rho0=2.0, sigma0=0.0)
    out = evaluate(library, [_row(p, t) for t in (2e4, 1e5)])
    assert np.all(out[:, 11] == 0)
    assert np.all(np.isfinite(out))
    assert np.linalg.norm(out[:, 7:10] - [0.0, 0.0, -1.0], axis=1).max() < 1e-60


# --------------------------------------------------------------------------- sanitizers


def test_address_undefined_sanitizers(tmp_path: Path, results: np.ndarray):
    reason = sanitizers_unavailable(tmp_path)
    if reason:
        pytest.skip(reason)
    driver = _compile(["-O1", "-g", *SANITIZERS, "-DFA_SHIM_MAIN"], tmp_path / "fa_driver")
    odd = [[0.01, 0.02, 0.03, 0.04, 0.5, 1.0, 0.0, t] for t in (-50.0, 1e300, 5e-324)]
    odd += [[1.0, -1.0, 1.0, -1.0, math.pi / 2, r, 1e6, 1e4] for r in (-0.5, 4.0, 7.0)]
    odd += [[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1e4], [1, 1, 1, 1, -math.pi / 2, 5e-324, 0, 1e4]]
    odd += [[math.nan, 0.0, 0.01, 0.0, 0.5, 1.0, 0.0, 10.0], [0.01, 0.0, 0.01, 0.02, 0.5, 1.0, 0.0,
                                                              math.nan]]  # no UB, no hang
    points = np.vstack([POINTS, odd])
    path = tmp_path / "points.txt"
    path.write_text("\n".join(" ".join(repr(float(x)) for x in row) for row in points) + "\n")
    env = {**os.environ, "ASAN_OPTIONS": "detect_leaks=1:abort_on_error=1",
           "UBSAN_OPTIONS": "print_stacktrace=1:halt_on_error=1"}
    run = subprocess.run([str(driver), str(path)], capture_output=True, text=True, check=False,
                         env=env, timeout=120)
    assert run.returncode == 0, run.stderr[-3000:]
    assert "Sanitizer" not in run.stderr, run.stderr[-3000:]
    assert "runtime error" not in run.stderr, run.stderr[-3000:]
    out = np.array([[float(x) for x in line.split()] for line in run.stdout.splitlines()])
    assert out.shape == (len(points), WIDTH)
    np.testing.assert_allclose(out[:len(POINTS)], results, rtol=1e-15, atol=1e-300)
    odd_out = out[len(POINTS):]
    finite = np.isfinite(odd_out)
    assert finite[[0, 2, 3, 4, 5, 6, 7]].all()  # tau = 1e300 may overflow sigma-bar only
    assert finite[1, :2].all()
    assert finite[1, 12:].all()
