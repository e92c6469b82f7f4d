"""Checks of the averaging compensator: sympy derivation (tools/derive_averaging.py) against
model.md / second-order.md, and the numpy implementation (ngfmu.models.compensation) against the
derivation, the full model and the generated C code."""

from __future__ import annotations

import ctypes
import functools
import importlib.util
import math
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import sympy as sp
from scipy.integrate import solve_ivp

from ngfmu.models import compensation as cm

ROOT = Path(__file__).resolve().parents[1]


def _load_derivation():
    name = "derive_averaging"
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, ROOT / "tools" / "derive_averaging.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


da = _load_derivation()
PARS = [da.M11, da.M12, da.M21, da.M22, da.S, da.C]
ARCSEC = math.pi / 180 / 3600


def _pvals(m, phi):
    return [*m, math.sin(phi), math.cos(phi)]


@functools.cache
def _fourier_fn(key: str):
    """Numeric evaluator of a derived Fourier polynomial, key 'group/name/index'."""
    group, name, idx = key.split("/")
    src = {"fo": da.first_order, "so": da.second_order, "cv": da.chart_vector_terms}[group]()
    expr = da.evaluate(src[name][int(idx)])
    return sp.lambdify([*PARS, da.MU, da.NU, da.E, da.G], expr, "numpy")


def fourier_value(key, m, phi, mu, sigma, tau):
    nu = math.sqrt(1 - mu * mu)
    val = _fourier_fn(key)(*_pvals(m, phi), mu, nu, np.exp(1j * (tau - sigma)),
                           np.exp(1j * sigma))
    return complex(val)


# --------------------------------------------------------------------------- scalar (2.3)


def scalar_rhs_printed(m, phi, mu, sigma, tau):
    """(2.2)-(2.3) exactly as printed in model.md, numpy (independent of the derivation)."""
    m11, m12, m21, m22 = m
    nu = np.sqrt(1 - mu * mu)
    th = tau - sigma
    s, c = math.sin(phi), math.cos(phi)
    s2p, c2 = math.sin(2 * phi), c * c
    dmu = (-m11 * nu * c * np.sin(th)
           + m12 * (mu * nu * s2p * np.sin(th) + nu**2 * c2 * np.sin(2 * th))
           + m21 * (nu**2 * s - mu * nu * c * np.cos(th))
           + m22 * (mu * nu**2 * (1 - 3 * s * s) + nu * (2 * mu**2 - 1) * s2p * np.cos(th)
                    + mu * nu**2 * c2 * np.cos(2 * th)))
    dsig = (m11 * (s - (mu / nu) * c * np.cos(th))
            + m12 * (mu * (1 - 3 * s * s) + (2 * mu**2 - 1) * s2p * np.cos(th) / nu
                     + mu * c2 * np.cos(2 * th))
            + m21 * c * np.sin(th) / nu
            - m22 * ((mu / nu) * s2p * np.sin(th) + c2 * np.sin(2 * th)))
    return dmu, dsig


def printed_3_4(m, phi, mub, sigb, tau):
    """(3.4) as printed, numpy."""
    m11, m12, m21, m22 = m
    nub = math.sqrt(1 - mub * mub)
    c = math.cos(phi)
    s2p, c2p = math.sin(2 * phi), c * c
    th = tau - sigb
    c1 = math.cos(sigb) - math.cos(th)
    cc2 = (math.cos(2 * sigb) - math.cos(2 * th)) / 2
    s1 = math.sin(sigb) + math.sin(th)
    ss2 = (math.sin(2 * sigb) + math.sin(2 * th)) / 2
    u = (-m11 * nub * c * c1 + m12 * (mub * nub * s2p * c1 + nub**2 * c2p * cc2)
         - m21 * mub * nub * c * s1
         + m22 * (nub * (2 * mub**2 - 1) * s2p * s1 + mub * nub**2 * c2p * ss2))
    v = (-m11 * (mub / nub) * c * s1 + m12 * ((2 * mub**2 - 1) * s2p * s1 / nub + mub * c2p * ss2)
         + m21 * c * c1 / nub - m22 * ((mub / nub) * s2p * c1 + c2p * cc2))
    return u, v


def _random_point(rng):
    return rng.uniform(-0.1, 0.1, 4), rng.uniform(-1.5, 1.5), rng.uniform(-0.95, 0.95), \
        rng.uniform(-4, 4), rng.uniform(-20, 20)


def test_first_approximation_is_average_of_2_3_symbolic():
    a1 = da.first_order()["A1"]
    pm, ps = da.printed_first_approximation()
    assert da.is_zero(da.to_real(a1[0]) - pm)
    assert da.is_zero(da.to_real(a1[1]) - ps)


def test_first_approximation_is_average_of_2_3_numeric():
    """Independent of the Fourier machinery: trapezoid average over one period (exact for
    trigonometric polynomials) of the printed (2.3) against (3.1)."""
    rng = np.random.default_rng(1)
    for _ in range(20):
        m, phi, mu, sig, _tau = _random_point(rng)
        taus = sig + 2 * np.pi * np.arange(32) / 32
        dmu, dsig = scalar_rhs_printed(m, phi, mu, sig, taus)
        p = cm.CompensatorParameters(*m, latitude=phi)
        f1mu, f2mu, f1s, f2s = cm.first_approximation_coefficients(p)
        assert abs(dmu.mean() - (1 - mu * mu) * (f1mu - f2mu * mu)) < 1e-15
        assert abs(dsig.mean() - (f1s - f2s * mu)) < 1e-14


def test_scalar_form_is_vector_form():
    """(2.1) applied to the vector torque reproduces the printed (2.2)-(2.3)."""
    rng = np.random.default_rng(2)
    for _ in range(20):
        m, phi, mu, sig, tau = _random_point(rng)
        nu = math.sqrt(1 - mu * mu)
        k = np.array([nu * math.cos(sig), nu * math.sin(sig), mu])
        mv = cm.torque(cm.CompensatorParameters(*m, latitude=phi), k, tau)
        dmu, dsig = scalar_rhs_printed(m, phi, mu, sig, tau)
        assert abs(mv[2] - dmu) < 1e-15
        assert abs((-mv[0] * math.sin(sig) + mv[1] * math.cos(sig)) / nu - dsig) < 1e-14


def test_3_4_equals_integrals_3_3_symbolic():
    u1p = da.first_order()["u1_from_zero"]
    pu, pv = da.printed_u1_from_zero()
    assert da.f_is_zero(da.f_sub(u1p[0], da.trig_to_fourier(pu)))
    assert da.f_is_zero(da.f_sub(u1p[1], da.trig_to_fourier(pv)))


def test_3_4_equals_integrals_3_3_numeric():
    """(3.3) by Gauss-Legendre quadrature (slow variables frozen, theta = tau' - sigma-bar)
    against (3.4)."""
    rng = np.random.default_rng(3)
    for _ in range(10):
        m, phi, mu, sig, tau = _random_point(rng)
        p = cm.CompensatorParameters(*m, latitude=phi)
        f1mu, f2mu, f1s, f2s = cm.first_approximation_coefficients(p)
        a_mu, a_sig = (1 - mu * mu) * (f1mu - f2mu * mu), f1s - f2s * mu
        x, wts = np.polynomial.legendre.leggauss(120)
        t = 0.5 * tau * (x + 1)
        dmu, dsig = scalar_rhs_printed(m, phi, mu, sig, t)
        iu = 0.5 * tau * np.sum(wts * (dmu - a_mu))
        iv = 0.5 * tau * np.sum(wts * (dsig - a_sig))
        u, v = printed_3_4(m, phi, mu, sig, tau)
        assert abs(iu - u) < 1e-13
        assert abs(iv - v) < 1e-13


def test_zero_mean_u1_is_3_4_without_sigma_only_terms():
    fo = da.first_order()
    for i in range(2):
        assert da.f_is_zero(da.f_sub(da.f_osc(fo["u1_from_zero"][i]), fo["u1"][i]))
        assert all(n != 0 for n, _k in fo["u1"][i])  # depends on theta only, zero mean
        assert all(k == 0 for _n, k in fo["u1"][i])
        assert da.harmonics(fo["u1"][i]) == {1, 2}


def test_second_order_averaged_equations_match_second_order_md():
    poly = da.averaged_polynomials()  # raises if A2 depends on sigma
    dmu, dsig = da.printed_second_order()
    assert da.is_zero(poly["A1_mu"] + poly["A2_mu"] - dmu)
    assert da.is_zero(poly["A1_sigma"] + poly["A2_sigma"] - dsig)
    # and the numpy Omega, W of ngfmu.models.compensation are the same polynomials
    rng = np.random.default_rng(4)
    fw = sp.lambdify([*PARS, da.MU], poly["W"])
    fo = sp.lambdify([*PARS, da.MU], poly["Omega"])
    for _ in range(20):
        m, phi, mu, _s, _t = _random_point(rng)
        om, w = cm.second_order_rates(cm.CompensatorParameters(*m, latitude=phi), mu)
        assert abs(om - fo(*_pvals(m, phi), mu)) < 1e-16
        assert abs(w - fw(*_pvals(m, phi), mu)) < 1e-16


def test_from_zero_variant_a2_depends_on_sigma():
    so = da.second_order()
    keys = set(so["A2_from_zero"][0]) | set(so["A2_from_zero"][1])
    assert any(k != 0 for _n, k in keys)
    assert all(k == 0 for _n, k in set(so["A2"][0]) | set(so["A2"][1]))


def test_u2_zero_mean_harmonics_1_to_4():
    u2 = da.second_order()["u2"]
    for comp in u2:
        assert da.harmonics(comp) == {1, 2, 3, 4}
        assert all(k == 0 for _n, k in comp)


def test_u2_satisfies_homological_equation_numerically():
    """d u2/d tau = (dF/dxi) u1 - (du1/dxi) A1 - A2 by finite differences of the printed
    (2.3) (central differences in mu, sigma; A1 = 0 part is exact)."""
    rng = np.random.default_rng(5)
    h = 1e-5
    for _ in range(5):
        m, phi, mu, sig, tau = _random_point(rng)
        p = cm.CompensatorParameters(*m, latitude=phi)

        def u1(mu_, sig_, tau_, m=m, phi=phi):
            return np.array([fourier_value(f"fo/u1/{i}", m, phi, mu_, sig_, tau_).real
                             for i in range(2)])

        def f(mu_, sig_, tau_, m=m, phi=phi):
            return np.array(scalar_rhs_printed(m, phi, mu_, sig_, tau_))

        def a1(mu_, p=p):
            f1mu, f2mu, f1s, f2s = cm.first_approximation_coefficients(p)
            return np.array([(1 - mu_**2) * (f1mu - f2mu * mu_), f1s - f2s * mu_])

        uu = u1(mu, sig, tau)
        dfu = ((f(mu + h, sig, tau) - f(mu - h, sig, tau)) * uu[0]
               + (f(mu, sig + h, tau) - f(mu, sig - h, tau)) * uu[1]) / (2 * h)
        a = a1(mu)
        dua = ((u1(mu + h, sig, tau) - u1(mu - h, sig, tau)) * a[0]
               + (u1(mu, sig + h, tau) - u1(mu, sig - h, tau)) * a[1]) / (2 * h)
        om, w = cm.second_order_rates(p, mu)
        a2 = np.array([(1 - mu * mu) * w, om]) - a
        du2 = np.array([(fourier_value(f"so/u2/{i}", m, phi, mu, sig, tau + h)
                         - fourier_value(f"so/u2/{i}", m, phi, mu, sig, tau - h)).real
                        for i in range(2)]) / (2 * h)
        np.testing.assert_allclose(du2, dfu - dua - a2, atol=1e-11)


# --------------------------------------------------------------------------- special cases


def _subs_equator(expr, **coef):
    sub = {da.S: 0, da.C: 1, **{getattr(da, k.upper()): v for k, v in coef.items()}}
    return sp.expand(expr.subs(sub))


@pytest.mark.parametrize("variant", ["A2", "A2_from_zero"])
def test_equator_secular_terms_4_1_and_4_3(variant):
    so, fo = da.second_order(), da.first_order()
    m11, m21 = da.M11, da.M21
    for coef, expected in (({"m12": 0, "m21": 0, "m22": 0}, -m11**2 / 2),
                           ({"m11": 0, "m12": 0, "m22": 0}, m21**2 / 2)):
        a1 = [_subs_equator(da.to_real(x), **coef) for x in fo["A1"]]
        a2 = [_subs_equator(da.to_real(x), **coef) for x in so[variant]]
        assert a1 == [0, 0]
        assert da.is_zero(a2[0])
        assert da.is_zero(a2[1] - expected)


def test_equator_periodic_terms_4_1_and_4_3():
    """The paper's u1 (from zero) at phi = 0, sigma-bar = 0: the periodic parts of (4.1),
    (4.3)."""
    u1p = da.first_order()["u1_from_zero"]
    mu, nu, tau, m11, m21 = da.MU, da.NU, da.TAU, da.M11, da.M21
    sub = {da.THETA: tau, da.SIGMA: 0}
    got = [_subs_equator(da.to_real(x).subs(sub), m12=0, m21=0, m22=0) for x in u1p]
    assert da.is_zero(sp.expand_trig(got[0] - m11 * nu * (sp.cos(tau) - 1)))
    assert da.is_zero(sp.expand_trig(got[1] + mu / nu * m11 * sp.sin(tau)))
    got = [_subs_equator(da.to_real(x).subs(sub), m11=0, m12=0, m22=0) for x in u1p]
    assert da.is_zero(sp.expand_trig(got[0] + mu * m21 * nu * sp.sin(tau)))
    assert da.is_zero(sp.expand_trig(got[1] - m21 * (1 - sp.cos(tau)) / nu))


def test_method2_is_4_2_at_the_equator():
    m11, rho0 = 0.01, math.radians(50)
    mu0, nu0 = math.cos(rho0), math.sin(rho0)
    tau = np.linspace(0, 30, 301)
    pr = cm.improved_first_approximation(cm.CompensatorParameters(m11=m11, rho0=rho0), tau)
    mu = mu0 + m11 * nu0 * (np.cos(tau) - 1)
    sig = -(mu0 / nu0) * m11 * np.sin(tau)
    nu = np.sqrt(1 - mu * mu)
    expected = np.stack([nu * np.cos(sig), nu * np.sin(sig), mu], axis=-1)
    assert np.abs(pr.axis - expected).max() < 1e-15


def _full_model(p, tau, rtol=1e-12):
    k0 = cm._initial_axis(p)
    sol = solve_ivp(lambda t, k: cm.torque(p, k, t), (0, float(tau[-1])), k0, method="DOP853",
                    t_eval=tau, rtol=rtol, atol=1e-14)
    assert sol.success
    return sol.y.T


def _angle(a, b):
    return np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1), np.sum(a * b, axis=-1))


def test_equator_secular_drift_in_the_full_model():
    """Full model, phi = 0, m11 alone: (4.1) follows it, (4.2) misses -m11^2 tau/2."""
    m11, rho0 = 0.02, math.radians(50)
    mu0, nu0 = math.cos(rho0), math.sin(rho0)
    tau = np.linspace(0, 60 * math.pi, 3001)
    k = _full_model(cm.CompensatorParameters(m11=m11, rho0=rho0), tau)
    sig = np.unwrap(np.arctan2(k[:, 1], k[:, 0]))
    s41 = -m11**2 * tau / 2 - (mu0 / nu0) * m11 * np.sin(tau)
    s42 = -(mu0 / nu0) * m11 * np.sin(tau)
    secular = m11**2 * tau[-1] / 2
    assert np.abs(sig - s41).max() < 0.05 * secular
    assert abs(sig[-1] - s42[-1]) > 0.9 * secular


def test_m11_only_exact_second_order_sigma_drift():
    """m11 alone: the axis rotates uniformly about m11 up - xi3 in the Earth frame, the
    sigma drift is 1 - sqrt(1 - 2 m11 s + m11^2) = m11 s - m11^2 c^2/2 + O(m11^3)."""
    poly = da.averaged_polynomials()
    sub = {da.M12: 0, da.M21: 0, da.M22: 0}
    assert sp.expand(poly["A2_sigma"].subs(sub) + da.M11**2 * (1 - da.S**2) / 2) == 0
    assert sp.expand(poly["A1_mu"].subs(sub)) == 0
    assert sp.expand(poly["A2_mu"].subs(sub)) == 0
    exact = sp.series(1 - sp.sqrt(1 - 2 * da.M11 * da.S + da.M11**2), da.M11, 0, 3).removeO()
    assert sp.expand(poly["Omega"].subs(sub) - exact) == 0


def test_m11_only_method3_against_exact_solution():
    """Exact solution k = R3(tau) Rot(n, -|w| tau) k0, w = m11 up_E - xi3."""
    m11, phi, rho0 = 0.02, math.radians(35), math.radians(60)
    p = cm.CompensatorParameters(m11=m11, latitude=phi, rho0=rho0, sigma0=0.3)
    tau = np.linspace(0, 20 * math.pi, 801)
    w = np.array([m11 * math.cos(phi), 0.0, m11 * math.sin(phi) - 1.0])
    om = np.linalg.norm(w)
    n = w / om
    k0 = cm._initial_axis(p)
    ang = om * tau[:, None]
    q = (k0 * np.cos(ang) + np.cross(n, k0) * np.sin(ang)
         + n * (n @ k0) * (1 - np.cos(ang)))
    c, s = np.cos(tau), np.sin(tau)
    exact = np.stack([c * q[:, 0] - s * q[:, 1], s * q[:, 0] + c * q[:, 1], q[:, 2]], axis=-1)
    assert np.abs(exact - _full_model(p, tau)).max() < 1e-9  # the claimed exact solution
    err3 = _angle(cm.second_order_approximation(p, tau).axis, exact).max()
    err2 = _angle(cm.improved_first_approximation(p, tau).axis, exact).max()
    assert err3 < 0.5 * m11**3 * tau[-1]  # ~ m^3 tau (measured 0.17 m^3 tau)
    assert err2 > 20 * err3


# --------------------------------------------------------------------------- method 1


def _num_3_1(p, tau):
    a, b, f1s, f2s = cm.first_approximation_coefficients(p)
    sol = solve_ivp(lambda t, y: [(1 - y[0] ** 2) * (a - b * y[0]), f1s - f2s * y[0]],
                    (0, float(tau[-1])), [math.cos(p.rho0), p.sigma0], method="DOP853",
                    t_eval=tau, rtol=3e-14, atol=1e-16)
    assert sol.success
    return sol.y


def _grid_params():
    out = []
    for phi in (-60, -30, 0, 30, 60):
        for rho in (30, 50, 80):
            for m in (0.01, 0.03):
                for combo in ("all", "m21", "m22"):
                    c = {k: (m if combo in ("all", k) else 0.0)
                         for k in ("m11", "m12", "m21", "m22")}
                    out.append(cm.CompensatorParameters(**c, latitude=math.radians(phi),
                                                        rho0=math.radians(rho), sigma0=0.2))
    return out


def test_method1_closed_form_vs_numerical_3_1():
    tau = np.linspace(0, 2 * math.pi * 30, 601)
    worst = 0.0
    for p in _grid_params():
        fa = cm.first_approximation(p, tau)
        y = _num_3_1(p, tau)
        worst = max(worst, np.abs(fa.mu - y[0]).max(), np.abs(fa.sigma - y[1]).max())
        assert np.abs(fa.mu**2 + fa.nu**2 - 1).max() < 1e-15
    assert worst <= 1e-12


def test_method1_closed_form_random_and_backward():
    rng = np.random.default_rng(6)
    tau = np.linspace(-60, 60, 241)
    for _ in range(40):
        m = rng.uniform(-0.05, 0.05, 4)
        p = cm.CompensatorParameters(*m, latitude=rng.uniform(-1.5, 1.5),
                                     rho0=rng.uniform(0.3, math.pi - 0.3), sigma0=0.1)
        fa = cm.first_approximation(p, tau)
        for sel in (tau >= 0, tau <= 0):
            t = tau[sel]
            order = np.argsort(np.abs(t))
            a, b, f1s, f2s = cm.first_approximation_coefficients(p)
            sol = solve_ivp(lambda _t, y, a=a, b=b, f1s=f1s, f2s=f2s: [
                (1 - y[0] ** 2) * (a - b * y[0]), f1s - f2s * y[0]],
                (0, float(t[order][-1])), [math.cos(p.rho0), 0.1], method="DOP853",
                t_eval=t[order], rtol=3e-14, atol=1e-16)
            assert np.abs(fa.mu[sel][order] - sol.y[0]).max() < 1e-12
            assert np.abs(fa.sigma[sel][order] - sol.y[1]).max() < 1e-12


@pytest.mark.parametrize(("a", "b", "rho0"), [
    (0.02, 0.02 * (1 + 1e-10), 1.0),        # |a| ~ |b|, mu* -> 1
    (0.02, 0.02 * (1 - 1e-10), 2.0),        # |a| ~ |b|, algebraic approach to a pole
    (-0.03, 0.03 * (1 + 1e-9), 0.3),        # mu* -> -1, from near the north pole
    (0.01, -0.01 * (1 - 1e-12), 2.5),
    (0.0, 0.03, 1e-7),                      # a = 0 (explicit), near the pole
    (0.03, 0.0, math.pi - 1e-9),            # b = 0 (explicit), leaves the south pole
    (0.04, 1e-11, 1e-10),
    (-0.025, 0.005, 1e-10),                 # leaves the north pole southwards
    (0.012, 0.03, 1.0),                     # attracting mu*
    (0.012, -0.03, math.acos(0.4) + 1e-6),  # next to the repelling mu* = -0.4
])
def test_method1_closed_form_degenerate_cases(a, b, rho0):
    """The root of tau = int_{z0}^{z} dz/(a - b tanh z) and int mu, checked by
    high-precision quadrature at the returned z (z = atanh mu)."""
    import mpmath as mp

    mp.mp.dps = 40
    taus = np.array([0.0, 0.5, 5.0, 50.0, 500.0])
    mu, nu, integral = cm._closed_form_mu(a, b, rho0, taus)
    big_a, big_b = mp.mpf(a), mp.mpf(b)
    z0 = mp.asinh(mp.cos(mp.mpf(rho0)) / mp.sin(mp.mpf(rho0)))

    def g(z):
        return big_a - big_b * mp.tanh(z)

    for t, m_, n_, i_ in zip(taus, mu, nu, integral, strict=True):
        z = mp.asinh(mp.mpf(m_) / mp.mpf(n_))
        tz = mp.quad(lambda s: 1 / g(s), [z0, z])
        assert abs(float((tz - t) * g(z))) < 1e-13  # error in z
        iz = mp.quad(lambda s: mp.tanh(s) / g(s), [z0, z]) + mp.tanh(z) * (t - tz)
        assert abs(float(iz) - i_) < 1e-11 * max(1.0, t / 50)


def test_method1_at_the_pole_and_at_equilibrium():
    tau = np.linspace(0, 100, 11)
    p = cm.CompensatorParameters(m21=0.01, m22=0.02, latitude=0.5, rho0=0.0)
    fa = cm.first_approximation(p, tau)
    assert np.all(fa.mu == 1.0)
    assert np.all(fa.nu == 0.0)
    # exactly at mu* (regime 3)
    p = cm.CompensatorParameters(m21=0.01, m22=0.03, latitude=math.radians(60))
    ms = cm.mu_star(p)
    assert ms is not None
    p = cm.CompensatorParameters(m21=0.01, m22=0.03, latitude=math.radians(60),
                                 rho0=math.acos(ms))
    assert np.abs(cm.first_approximation(p, tau).mu - ms).max() < 1e-15


def test_regimes_of_3_1():
    phi = math.radians(40)  # s = 0.643, 3 s^2 - 1 = 0.240
    tau = np.array([0.0, 20000.0])
    cases = [  # (m21, m22, rho0, regime, limit of mu)
        (0.01, 0.001, 1.5, 1, 1.0),
        (-0.01, 0.001, 1.5, 2, -1.0),
        (0.002, 0.02, 0.2, 3, None),
        (0.002, -0.02, 0.5, 4, 1.0),
        (0.002, -0.02, 2.5, 4, -1.0),
    ]
    for m21, m22, rho0, reg, lim in cases:
        p = cm.CompensatorParameters(m21=m21, m22=m22, latitude=phi, rho0=rho0)
        assert cm.regime(p) == reg
        mu_end = cm.first_approximation(p, tau).mu[-1]
        ms = cm.mu_star(p)
        if reg in (1, 2):
            assert ms is None
        else:
            assert ms == pytest.approx(m21 * math.sin(phi) / (m22 * (3 * math.sin(phi)**2 - 1)))
        expected = ms if lim is None else lim
        assert cm.limit_mu(p) == pytest.approx(expected)
        assert mu_end == pytest.approx(expected, abs=1e-9)
    assert cm.regime(cm.CompensatorParameters(latitude=phi)) == 0


# --------------------------------------------------------------------------- vector form


@functools.cache
def _earth_fns():
    ef = da.earth_frame()
    return {name: sp.lambdify([*PARS, da.X, da.Y, da.ZR], list(ef[name]), "numpy")
            for name in ef}


def _rot(t):
    c, s = math.cos(t), math.sin(t)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def _poly_u(name, m, phi, big_k, tau):
    kt = _rot(-tau) @ big_k
    return _rot(tau) @ np.array(_earth_fns()[name](*_pvals(m, phi), *kt), dtype=float)


def test_vector_form_is_chart_form_on_the_sphere():
    """U1 = Dk u1, U2 = Dk u2 + D2k[u1,u1]/2 - <D2k[u1,u1]/2>, and the vector averaged field
    is Omega z x K + W K x (z x K)."""
    rng = np.random.default_rng(7)
    for _ in range(15):
        m, phi, mu, sig, tau = _random_point(rng)
        nu = math.sqrt(1 - mu * mu)
        big_k = np.array([nu * math.cos(sig), nu * math.sin(sig), mu])
        for name in ("U1", "U2"):
            chart = np.array([fourier_value(f"cv/{name}/{i}", m, phi, mu, sig, tau)
                              for i in range(3)])
            assert np.abs(chart.imag).max() < 1e-16
            assert np.abs(_poly_u(name, m, phi, big_k, tau) - chart.real).max() < 1e-15
        a = _poly_u("A1", m, phi, big_k, 0.0) + _poly_u("A2", m, phi, big_k, 0.0)
        om, w = cm.second_order_rates(cm.CompensatorParameters(*m, latitude=phi), mu)
        zk = np.cross([0, 0, 1], big_k)
        assert np.abs(a - (om * zk + w * np.cross(big_k, zk))).max() < 1e-16


def test_vector_form_polynomial_and_chart_shift_singular():
    ef = da.earth_frame()
    for name in ("U1", "U2"):
        for comp in ef[name]:
            poly = sp.Poly(comp, da.X, da.Y, da.ZR)  # raises if not a polynomial
            assert poly.total_degree() <= 5
    for key in ("W", "Omega"):
        assert sp.Poly(da.averaged_polynomials()[key], da.MU).degree() == 2
    # the tau-mean of Dk u2 + D2k[u1,u1]/2 (dropped in the vector form) grows like 1/nu
    m, phi, sig = [0.01, 0.01, 0.01, 0.01], 0.5, 0.3
    vals = []
    for nu in (1e-2, 1e-3, 1e-4):
        mu = math.sqrt(1 - nu * nu)
        vals.append(nu * np.linalg.norm([
            fourier_value(f"cv/mean_shift/{i}", m, phi, mu, sig, 0.0) for i in range(3)]))
    assert vals[0] > 1e-8
    assert vals[1] == pytest.approx(vals[0], rel=0.03)  # shift = A/nu + O(1)
    assert vals[2] == pytest.approx(vals[1], rel=0.005)


def test_spectral_numpy_matches_sympy_polynomials():
    rng = np.random.default_rng(8)
    for i in range(30):
        m, phi = rng.uniform(-0.1, 0.1, 4), rng.uniform(-1.5, 1.5)
        big_k = rng.normal(size=3)
        big_k /= np.linalg.norm(big_k)
        if i < 2:
            big_k = np.array([0.0, 0.0, (-1.0) ** i])
        tau = rng.uniform(-30, 30)
        p = cm.CompensatorParameters(*m, latitude=phi)
        u1, u2 = cm.periodic_terms(p, big_k, tau)
        assert np.abs(u1[0] - _poly_u("U1", m, phi, big_k, tau)).max() < 1e-16
        assert np.abs(u2[0] - _poly_u("U2", m, phi, big_k, tau)).max() < 1e-16
        a1, a2 = cm.averaged_field(p, big_k)
        om, w = cm.second_order_rates(p, big_k[2])
        zk = np.cross([0, 0, 1], big_k)
        assert np.abs(a1[0] + a2[0] - om * zk - w * np.cross(big_k, zk)).max() < 1e-16


def test_daily_cone_at_the_poles():
    """At K = +-z, |U1| = cos(phi) sqrt((m11 -+ 2 m12 s)^2 + (m21 -+ 2 m22 s)^2)."""
    rng = np.random.default_rng(9)
    for _ in range(10):
        m, phi = rng.uniform(-0.05, 0.05, 4), rng.uniform(-1.5, 1.5)
        s = math.sin(phi)
        p = cm.CompensatorParameters(*m, latitude=phi)
        taus = rng.uniform(0, 7, 5)
        for sgn in (1.0, -1.0):
            u1, _ = cm.periodic_terms(p, np.tile([0, 0, sgn], (5, 1)), taus)
            cone = math.cos(phi) * math.hypot(m[0] - sgn * 2 * m[1] * s,
                                              m[2] - sgn * 2 * m[3] * s)
            np.testing.assert_allclose(np.linalg.norm(u1, axis=1), cone, rtol=1e-13)


def test_daily_cone_full_model():
    """Axis started on an attracting pole (regime 1): after the averaged axis has settled on
    the pole the full model circles it on the daily cone; method 1 stays on the pole,
    method 3 follows the cone."""
    p = cm.CompensatorParameters(m21=0.02, latitude=math.radians(60), rho0=0.0)
    assert cm.regime(p) == 1
    tau = np.linspace(0, 120 * math.pi, 6001)
    ref = _full_model(p, tau)
    cone = math.cos(p.latitude) * 0.02
    last = tau > tau[-1] - 2 * math.pi
    rho = np.arccos(ref[last, 2])
    assert np.abs(rho / cone - 1).max() < 0.01
    e1 = _angle(cm.first_approximation(p, tau).axis, ref)
    e3 = _angle(cm.second_order_approximation(p, tau).axis, ref)
    assert e1[last].min() > 0.9 * cone
    assert e3.max() < 2e-3 * cone


# --------------------------------------------------------------------------- methods 2, 3


def test_method2_matches_printed_3_4():
    rng = np.random.default_rng(10)
    for _ in range(5):
        m = rng.uniform(-0.05, 0.05, 4)
        p = cm.CompensatorParameters(*m, latitude=rng.uniform(-1.4, 1.4),
                                     rho0=rng.uniform(0.3, 2.8), sigma0=rng.uniform(-3, 3))
        tau = np.linspace(0, 40, 17)
        fa = cm.first_approximation(p, tau)
        pr = cm.improved_first_approximation(p, tau)
        for j, t in enumerate(tau):
            u, v = printed_3_4(m, p.latitude, fa.mu[j], fa.sigma[j], t)
            mu, sig = fa.mu[j] + u, fa.sigma[j] + v
            nu = math.sqrt(1 - mu * mu)
            k = np.array([nu * math.cos(sig), nu * math.sin(sig), mu])
            assert np.abs(pr.axis[j] - k).max() < 1e-14


def test_initial_axis_reproduced():
    p = cm.CompensatorParameters(0.03, -0.02, 0.01, 0.03, latitude=0.4, rho0=0.7, sigma0=1.1)
    k0 = cm._initial_axis(p)
    for method in (1, 2, 3):
        assert np.abs(cm.predict_axis(p, [0.0, 1.0], method)[0] - k0).max() < 1e-15
    pr = cm.second_order_approximation(p, [0.0], include_u2=False)
    err = np.abs(pr.axis[0] - k0).max()
    assert 1e-7 < err < 3 * 0.03**2  # U2 dropped from the output only


def test_method3_accuracy_and_order():
    """phi = 30 deg, rho0 = 50 deg, all four m: method 3 error ~ m^3 tau, method 2 ~ m^2."""
    day = 7.292115e-5 * 86400
    tau = np.linspace(0, 3 * day, 433)
    errs = {}
    for m in (0.01, 0.005):
        p = cm.CompensatorParameters(m, m, m, m, latitude=math.radians(30),
                                     rho0=math.radians(50))
        ref = _full_model(p, tau)
        errs[m] = [_angle(cm.predict_axis(p, tau, k), ref) for k in (1, 2, 3)]
    e1, e2, e3 = errs[0.01]
    assert e3[tau <= day].max() < 3 * ARCSEC
    assert e3.max() < 6 * ARCSEC
    assert e2.max() > 30 * e3.max()
    assert e1.max() > 3 * e2.max()
    assert 5 < e3.max() / errs[0.005][2].max() < 12  # ~ 2^3
    assert 2.5 < e2.max() / errs[0.005][1].max() < 6  # ~ 2^2


# --------------------------------------------------------------------------- generated C


@pytest.fixture(scope="module")
def c_library(tmp_path_factory):
    gcc = shutil.which("gcc")
    if gcc is None:
        pytest.skip("gcc not available")
    d = tmp_path_factory.mktemp("avg2")
    src = d / "avg2.c"
    src.write_text(da.emit_c_second_order())
    lib = d / "libavg2.so"
    cmd = [gcc, "-std=c99", "-Wall", "-Wextra", "-Werror", "-O2", "-fPIC", "-shared",
           str(src), "-o", str(lib), "-lm"]
    res = subprocess.run(cmd, capture_output=True, text=True, check=False)
    assert res.returncode == 0, res.stderr
    return ctypes.CDLL(str(lib))


def test_emitted_c_matches_numpy(c_library):
    d3, d6 = ctypes.c_double * 3, ctypes.c_double * 6
    lib = c_library
    lib.ng_avg2_omega.restype = ctypes.c_double
    lib.ng_avg2_w.restype = ctypes.c_double
    lib.ng_avg2_omega.argtypes = lib.ng_avg2_w.argtypes = [d6, ctypes.c_double]
    lib.ng_avg2_periodic.argtypes = [d6, d3, ctypes.c_double, d3, d3]
    lib.ng_avg2_axis.argtypes = [d6, d3, ctypes.c_double, ctypes.c_int, d3]
    lib.ng_avg2_rate.argtypes = [d6, d3, d3]
    rng = np.random.default_rng(11)
    for i in range(200):
        m, phi = rng.uniform(-0.1, 0.1, 4), rng.uniform(-1.57, 1.57)
        p = cm.CompensatorParameters(*m, latitude=phi)
        pv = d6(*_pvals(m, phi))
        big_k = rng.normal(size=3)
        big_k /= np.linalg.norm(big_k)
        if i < 2:
            big_k = np.array([0.0, 0.0, (-1.0) ** i])
        tau = rng.uniform(-100, 100)
        u1, u2, k, dk = d3(), d3(), d3(), d3()
        lib.ng_avg2_periodic(pv, d3(*big_k), tau, u1, u2)
        n1, n2 = cm.periodic_terms(p, big_k, tau)
        assert np.abs(np.array(u1) - n1[0]).max() <= 1e-14
        assert np.abs(np.array(u2) - n2[0]).max() <= 1e-14
        om, w = cm.second_order_rates(p, big_k[2])
        assert abs(lib.ng_avg2_omega(pv, big_k[2]) - om) <= 1e-14
        assert abs(lib.ng_avg2_w(pv, big_k[2]) - w) <= 1e-14
        lib.ng_avg2_rate(pv, d3(*big_k), dk)
        zk = np.cross([0, 0, 1], big_k)
        assert np.abs(np.array(dk) - om * zk - w * np.cross(big_k, zk)).max() <= 1e-14
        for order in (1, 2):
            lib.ng_avg2_axis(pv, d3(*big_k), tau, order, k)
            expected = big_k + n1[0] + (n2[0] if order == 2 else 0)
            expected /= np.linalg.norm(expected)
            assert np.abs(np.array(k) - expected).max() <= 1e-14


def test_second_order_moves_the_unstable_equilibrium():
    """phi = 0, all four m equal: (3.1) has the unstable mu* = 0, the second-order W has its
    root at mu* = 1.75 m + O(m^2). Started between the two (averaged K3 = mu*/2) the true
    axis goes south like method 3, while method 1 goes north."""
    from scipy.optimize import brentq

    m = 0.01
    p0 = cm.CompensatorParameters(m, m, m, m)
    mus = brentq(lambda x: float(cm.second_order_rates(p0, x)[1]), -0.1, 0.1)
    assert mus / m == pytest.approx(1.75, abs=0.01)
    rho0 = brentq(lambda r: cm.second_order_approximation(
        cm.CompensatorParameters(m, m, m, m, rho0=r), [0.0]).mu_bar[0] - 0.5 * mus,
        math.radians(80), math.radians(100))
    p = cm.CompensatorParameters(m, m, m, m, rho0=rho0)
    tau = np.linspace(0, 2 * math.pi * 30, 3001)
    ref = _full_model(p, tau)
    day_mean = ref[tau >= 2 * math.pi * 29, 2].mean()
    assert day_mean < -0.02
    assert cm.first_approximation(p, tau).mu[-1] > 0.05
    assert cm.second_order_approximation(p, tau).mu_bar[-1] < -0.02


def test_method3_backward_in_time():
    p = cm.CompensatorParameters(0.01, 0.01, 0.01, 0.01, latitude=0.5, rho0=0.9, sigma0=0.4)
    tau = -np.linspace(0, 2 * math.pi * 3, 301)
    k0 = cm._initial_axis(p)
    sol = solve_ivp(lambda t, k: cm.torque(p, k, t), (0, tau[-1]), k0, method="DOP853",
                    t_eval=tau, rtol=1e-12, atol=1e-14)
    err = _angle(cm.second_order_approximation(p, tau).axis, sol.y.T).max()
    assert err < 10 * ARCSEC
    err1 = _angle(cm.first_approximation(p, tau).axis, sol.y.T).max()
    assert err1 > 100 * err
