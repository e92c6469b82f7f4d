"""Sympy checks of tools/derive_moving.py: the compensator's averaging on a moving base.

Each claim of the module's docstring: the first-order averaged equation in the vertical's
phase is (3.1) times the torque's scale, the second-order terms scale with r s^2 (against
the fixed-base derivation of tools/derive_averaging.py, all four coefficients under
NGFMU_SLOW=1: a minute and a half of sympy), the slow latitude adds no first-order secular
term, the secular part of the exact re-anchoring at order m^2 phi' (against a numerical
averaging of the printed scalar form), and the waves' rectified torque (against a
quadrature over the wave phase).
"""

from __future__ import annotations

import importlib.util
import math
import os
import random
import sys
from pathlib import Path

import numpy as np
import pytest
import sympy as sp

from ngfmu.models.reference import DriftParameters, scalar_rhs

ROOT = Path(__file__).resolve().parent.parent


def _load(name: str):
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, ROOT / "tools" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


dm = _load("derive_moving")


def test_the_first_order_on_the_move_is_31_times_the_scale():
    a1 = dm.moving_first_order()["A1_tau"]
    printed = dm.printed_first_approximation()
    for derived, expected in zip(a1, printed, strict=True):
        assert dm.reduce_nu(derived - dm.S_ * expected) == 0
    # and the transport rate r has left it
    assert all(dm.R_ not in a.free_symbols for a in a1)


@pytest.mark.parametrize(("alone", "sign"), [("m11", -1), ("m21", +1)])
def test_the_second_order_secular_term_scales_with_r_s2(alone, sign):
    """m11 alone: sigma-bar' = -r s^2 m11^2 cos^2 phi / 2 (second-order.md's exact-solution
    check, times r s^2); m21 alone: + r s^2 m21^2 cos^2 phi / 2 at the equator (4.3)."""
    coefficient = {"m11": dm.M11, "m21": dm.M21}[alone]
    zero = {c: 0 for c in (dm.M11, dm.M12, dm.M21, dm.M22) if c is not coefficient}
    fo = dm.moving_first_order()
    f, u1, a1 = (tuple(x.subs(zero) for x in fo[key]) for key in ("F", "u1", "A1_psi"))
    a2 = [dm.reduce_nu(x / dm.R_) for x in dm.moving_second_order_mean(f, u1, a1)]
    assert a2[0] == 0
    expected = sign * dm.R_ * dm.S_**2 * coefficient**2 / 2
    if alone == "m11":
        assert sp.simplify(a2[1] - expected * sp.cos(dm.PHI) ** 2) == 0
    else:
        assert sp.simplify(a2[1].subs(dm.PHI, 0) - expected) == 0
        assert sp.simplify(a2[1].subs(dm.PHI, sp.pi / 5) - expected) != 0  # phi matters


def _fixed_polynomials() -> dict[str, sp.Expr]:
    """derive_averaging's A1, A2 in this module's symbols (s = sin phi, c = cos phi there)."""
    da = _load("derive_averaging")
    p = da.averaged_polynomials()
    out = {}
    for key in ("A1_mu", "A2_mu", "A1_sigma", "A2_sigma"):
        expr = p[key]
        names = {str(x): x for x in expr.free_symbols}
        mapping = {"m11": dm.M11, "m12": dm.M12, "m21": dm.M21, "m22": dm.M22, "mu": dm.MU,
                   "s": sp.sin(dm.PHI), "c": sp.cos(dm.PHI)}
        out[key] = expr.subs({names[k]: v for k, v in mapping.items() if k in names})
    return out


def test_the_scaled_fixed_base_polynomials_are_the_moving_rates():
    """What the C evaluates: (1/r) A(r s m) = s A1(m) + r s^2 A2(m), A = A1 + A2 the
    fixed-base averaged rates (homogeneous of degrees 1 and 2 in the coefficients)."""
    p = _fixed_polynomials()
    scaled = {c: dm.R_ * dm.S_ * c for c in (dm.M11, dm.M12, dm.M21, dm.M22)}
    for name in ("mu", "sigma"):
        a1, a2 = p[f"A1_{name}"], p[f"A2_{name}"]
        assert a1 != 0
        assert a2 != 0
        lhs = ((a1 + a2).subs(scaled, simultaneous=True)) / dm.R_
        assert sp.expand(lhs - dm.S_ * a1 - dm.R_ * dm.S_**2 * a2) == 0


@pytest.mark.skipif(os.environ.get("NGFMU_SLOW") != "1", reason="NGFMU_SLOW=1: 1.5 min of sympy")
def test_the_second_order_on_the_move_is_r_s2_times_the_fixed_one():
    fo = dm.moving_first_order()
    a2 = dm.moving_second_order_mean(fo["F"], fo["u1"], fo["A1_psi"])
    p = _fixed_polynomials()
    for i, name in enumerate(("mu", "sigma")):
        assert sp.simplify(dm.reduce_nu(a2[i] / dm.R_ - dm.R_ * dm.S_**2 * p[f"A2_{name}"])) == 0


def test_the_slow_latitude_adds_no_first_order_secular_term():
    assert dm.phi_term_mean() == (0, 0)
    # while du1/dphi itself is not zero: the periodic correction the C re-anchors for
    u1 = dm.moving_first_order()["u1"]
    assert any(sp.expand(sp.diff(x, dm.PHI)) != 0 for x in u1)


def test_the_periodic_terms_are_the_fixed_ones_for_r_s_m():
    """u1 in psi for (m, r, s) equals u1 for (r s m, 1, 1): the C's U~ at r s m."""
    u1 = dm.moving_first_order()["u1"]
    scaled = {c: dm.R_ * dm.S_ * c for c in (dm.M11, dm.M12, dm.M21, dm.M22)}
    for x in u1:
        unit = x.subs({dm.R_: 1, dm.S_: 1})
        assert sp.expand(unit.subs(scaled, simultaneous=True) - x) == 0
        assert x != 0


def test_the_waves_rectify_as_derived():
    """The torque averaged over a wave tilt eps0 sin(t) against a quadrature, eps0 = 1e-2."""
    rng = random.Random(12)
    k = sp.Matrix(sp.symbols("k1:4", real=True))
    up = sp.Matrix(sp.symbols("u1:4", real=True))
    e = sp.Matrix(sp.symbols("e1:4", real=True))
    formula = sp.lambdify([*k, *up, *e, dm.M11, dm.M12, dm.M21, dm.M22],
                          list(dm.wave_rectified_torque(k, up, e)))
    full = sp.lambdify([*k, *up, *e, dm.EPS, dm.M11, dm.M12, dm.M21, dm.M22],
                       list(dm.torque(k, up * sp.cos(dm.EPS) + e * sp.sin(dm.EPS))))
    for _ in range(3):
        kk = np.array([rng.uniform(-1, 1) for _ in range(3)])
        kk /= np.linalg.norm(kk)
        uu = np.array([rng.uniform(-1, 1) for _ in range(3)])
        uu /= np.linalg.norm(uu)
        ee = np.cross(uu, kk)
        ee /= np.linalg.norm(ee)
        m = (0.012, -0.007, 0.009, 0.011)
        eps0 = 1e-2
        phases = np.arange(64) * 2 * math.pi / 64  # exact for the low harmonics
        avg = np.mean([full(*kk, *uu, *ee, eps0 * math.sin(t), *m) for t in phases], axis=0)
        rectified = (avg - np.array(full(*kk, *uu, *ee, 0.0, *m))) / eps0**2
        expected = np.array(formula(*kk, *uu, *ee, *m), dtype=float)
        assert np.allclose(rectified, expected, rtol=1e-3, atol=1e-9), (rectified, expected)
        # the m12, m22 part is what does not scale with the torque at up
        only_quadratic = np.array(formula(*kk, *uu, *ee, 0.0, m[1], 0.0, m[3]), dtype=float)
        assert np.linalg.norm(only_quadratic) > 1e-4


def _u1_numerical(mu: float, sigma: float, phi: float, m: tuple[float, ...], rs: float,
                  n: int = 64) -> np.ndarray:
    """u1 = r s U1 on a grid of n phases: the zero-mean antiderivative in psi of the
    oscillating part of r s F, F the paper's printed scalar form (2.2)-(2.3) (reference.py),
    by the discrete Fourier transform (exact for its harmonics 1, 2)."""
    p = DriftParameters(*m, latitude=phi)
    psi = np.arange(n) * 2 * math.pi / n
    f = rs * np.array([scalar_rhs(t, mu, sigma, p) for t in psi]).T
    c = np.fft.fft(f, axis=1)
    k = np.fft.fftfreq(n, 1.0 / n)
    c[:, 0] = 0.0
    c[:, 1:] /= 1j * k[1:]
    return np.fft.ifft(c, axis=1).real


def _secular_numerical(mu: float, sigma: float, phi: float, m: tuple[float, ...],
                       rs: float) -> tuple[np.ndarray, np.ndarray]:
    """<(du1/dx)(du1/dphi)> and <(du1/dx) u1> by central differences and the phase mean."""
    h = 1e-5
    u = _u1_numerical(mu, sigma, phi, m, rs)

    def diff(i: int) -> np.ndarray:
        d = np.zeros(3)
        d[i] = h
        plus = _u1_numerical(mu + d[0], sigma + d[1], phi + d[2], m, rs)
        minus = _u1_numerical(mu - d[0], sigma - d[1], phi - d[2], m, rs)
        return (plus - minus) / (2 * h)

    d_mu, d_sigma, d_phi = diff(0), diff(1), diff(2)
    jac = np.stack([d_mu, d_sigma], axis=1)  # [component, variable, phase]
    return (np.einsum("ijn,jn->i", jac, d_phi) / u.shape[1],
            np.einsum("ijn,jn->i", jac, u) / u.shape[1])


def test_the_continuity_secular_terms_against_a_numerical_averaging():
    """Claim 4: the secular part of the exact re-anchoring, derived in sympy, against the
    phase mean of finite differences of u1 computed from the printed scalar form, on
    unequal mixed-sign coefficients, with r s != 1."""
    secular = dm.continuity_secular_terms()
    symbols = [dm.MU, dm.NU, dm.PHI, dm.M11, dm.M12, dm.M21, dm.M22, dm.R_, dm.S_]
    formulas = {key: sp.lambdify(symbols, list(value)) for key, value in secular.items()}
    m = (0.012, -0.007, 0.009, 0.011)
    r, s = 0.93, 1.02
    for mu, sigma, phi in ((0.64, 0.3, 0.7), (-0.31, -1.1, -0.45), (0.05, 2.0, 1.2)):
        numerical = _secular_numerical(mu, sigma, phi, m, r * s)
        for key, expected in zip(("phi", "rs"), numerical, strict=True):
            derived = np.array(formulas[key](mu, math.sqrt(1 - mu * mu), phi, *m, r, s))
            assert np.abs(derived).max() > 1e-6  # of order m^2
            assert np.allclose(derived, expected, rtol=1e-6, atol=1e-13), (key, derived, expected)


def test_the_continuity_secular_term_with_m11_alone():
    """mu-bar' = r^2 s^2 m11^2 mu sin(2 phi) phi'/2, sigma-bar' = 0: the closed form the
    docstring quotes."""
    secular = dm.continuity_secular_terms()["phi"]
    m11_only = {dm.M12: 0, dm.M21: 0, dm.M22: 0}
    mu_rate, sigma_rate = (dm.reduce_nu(x.subs(m11_only)) for x in secular)
    expected = dm.R_**2 * dm.S_**2 * dm.M11**2 * dm.MU * sp.sin(2 * dm.PHI) / 2
    assert sp.simplify(mu_rate - expected) == 0
    assert sigma_rate == 0
