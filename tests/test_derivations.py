"""Symbolic (sympy) checks of the model equations of model.md sections 1-2.

The printed scalar formulas (2.2)-(2.3) are transcribed here independently of
``ngfmu.models.reference`` and shown to follow from the vector form dk/dtau = m; the
reference implementation is then checked against these sympy expressions.
"""

from __future__ import annotations

import functools
import random

import numpy as np
import pytest
import sympy as sp

from ngfmu.models import reference as ref

MU, SIGMA, TAU, PHI = sp.symbols("mu sigma tau phi", real=True)
M11, M12, M21, M22 = sp.symbols("m11 m12 m21 m22", real=True)
COEFFS = {"m11": M11, "m12": M12, "m21": M21, "m22": M22}
NU = sp.sqrt(1 - MU**2)
THETA = TAU - SIGMA

K = sp.Matrix([NU * sp.cos(SIGMA), NU * sp.sin(SIGMA), MU])
UP = sp.Matrix([sp.cos(PHI) * sp.cos(TAU), sp.cos(PHI) * sp.sin(TAU), sp.sin(PHI)])
G = -UP
COS_GAMMA = K.dot(UP)


def vector_torque(k: sp.Matrix) -> sp.Matrix:
    """Vector form of model.md section 2, written with k x g (g = -up)."""
    c = k.dot(UP)
    return (M11 - 2 * M12 * c) * k.cross(G) + (M21 - 2 * M22 * c) * (UP - k * c)


M_VEC = vector_torque(K)

# (2.3) exactly as printed in model.md (coefficient of m_ij removed).
PRINTED_MU = {
    "m11": -NU * sp.cos(PHI) * sp.sin(THETA),
    "m12": MU * NU * sp.sin(2 * PHI) * sp.sin(THETA) + NU**2 * sp.cos(PHI) ** 2 * sp.sin(2 * THETA),
    "m21": NU**2 * sp.sin(PHI) - MU * NU * sp.cos(PHI) * sp.cos(THETA),
    "m22": MU * NU**2 * (1 - 3 * sp.sin(PHI) ** 2)
    + NU * (2 * MU**2 - 1) * sp.sin(2 * PHI) * sp.cos(THETA)
    + MU * NU**2 * sp.cos(PHI) ** 2 * sp.cos(2 * THETA),
}
PRINTED_SIGMA = {
    "m11": sp.sin(PHI) - (MU / NU) * sp.cos(PHI) * sp.cos(THETA),
    "m12": MU * (1 - 3 * sp.sin(PHI) ** 2)
    + (2 * MU**2 - 1) * sp.sin(2 * PHI) * sp.cos(THETA) / NU
    + MU * sp.cos(PHI) ** 2 * sp.cos(2 * THETA),
    "m21": sp.cos(PHI) * sp.sin(THETA) / NU,
    "m22": -((MU / NU) * sp.sin(2 * PHI) * sp.sin(THETA) + sp.cos(PHI) ** 2 * sp.sin(2 * THETA)),
}
PRINTED = {"mu": PRINTED_MU, "sigma": PRINTED_SIGMA}


@functools.cache
def derived_rates() -> dict[str, dict[str, sp.Expr]]:
    """mu' = m.xi3 and sigma' = (-m1 sin sigma + m2 cos sigma)/nu from the vector torque,
    split into the coefficients of m11..m22."""
    mu_rate = sp.expand(M_VEC[2])
    sigma_rate = sp.expand((-M_VEC[0] * sp.sin(SIGMA) + M_VEC[1] * sp.cos(SIGMA)) / NU)
    out: dict[str, dict[str, sp.Expr]] = {"mu": {}, "sigma": {}}
    for name, sym in COEFFS.items():
        out["mu"][name] = mu_rate.coeff(sym)
        out["sigma"][name] = sigma_rate.coeff(sym)
    # nothing is left over once the four coefficients are taken out
    assert sp.expand(mu_rate - sum(out["mu"][n] * s for n, s in COEFFS.items())) == 0
    assert sp.expand(sigma_rate - sum(out["sigma"][n] * s for n, s in COEFFS.items())) == 0
    return out


def is_zero(expr: sp.Expr) -> bool:
    return sp.simplify(sp.expand_trig(sp.expand(expr))) == 0


def test_vector_form_follows_from_1_1_and_1_2():
    """m = (m11 sin g - m12 sin 2g) e1 + (m21 sin g - m22 sin 2g) e2 with (1.1) equals the
    vector form; sin gamma e2 = up - k cos gamma and |k x g| = sin gamma."""
    sin_g = sp.Symbol("sin_gamma", positive=True)
    e1 = K.cross(G) / sin_g
    e2 = K.cross(e1)
    sin_2g = 2 * sin_g * COS_GAMMA
    m_paper = (M11 * sin_g - M12 * sin_2g) * e1 + (M21 * sin_g - M22 * sin_2g) * e2
    assert all(is_zero(x) for x in m_paper - M_VEC)
    assert all(is_zero(x) for x in sin_g * e2 - (UP - K * COS_GAMMA))
    assert is_zero(K.cross(G).dot(K.cross(G)) - (1 - COS_GAMMA**2))
    assert all(is_zero(x) for x in K.cross(G) - UP.cross(K))


def test_cos_gamma_as_printed():
    """cos gamma = k.up = mu sin phi + nu cos phi cos(tau - sigma) (model.md section 1)."""
    assert is_zero(COS_GAMMA - (MU * sp.sin(PHI) + NU * sp.cos(PHI) * sp.cos(THETA)))


def test_torque_orthogonal_to_k():
    assert is_zero(M_VEC.dot(K))


def test_kinematics_2_1():
    """For k = (nu cos s, nu sin s, mu): k3' = mu' and (-k1' sin s + k2' cos s)/nu = s'."""
    mu_f = sp.Function("mu", real=True)(TAU)
    sig_f = sp.Function("sigma", real=True)(TAU)
    nu_f = sp.sqrt(1 - mu_f**2)
    k_t = sp.Matrix([nu_f * sp.cos(sig_f), nu_f * sp.sin(sig_f), mu_f])
    dk = k_t.diff(TAU)
    assert sp.simplify(dk[2] - mu_f.diff(TAU)) == 0
    sig_rate = (-dk[0] * sp.sin(sig_f) + dk[1] * sp.cos(sig_f)) / nu_f
    assert sp.simplify(sig_rate - sig_f.diff(TAU)) == 0


@pytest.mark.parametrize("coefficient", ["m11", "m12", "m21", "m22"])
@pytest.mark.parametrize("variable", ["mu", "sigma"])
def test_scalar_form_coefficients_symbolic(variable, coefficient):
    """Each printed M_ij / Sigma_ij equals the m_ij coefficient derived from the vector form."""
    derived = derived_rates()[variable][coefficient]
    assert is_zero(derived - PRINTED[variable][coefficient])


def _random_points(n: int, seed: int) -> list[dict[sp.Symbol, sp.Rational]]:
    rng = random.Random(seed)
    pts = []
    for _ in range(n):
        pts.append(
            {
                MU: sp.Rational(rng.randint(-980, 980), 1000),
                SIGMA: sp.Rational(rng.randint(-7000, 7000), 1000),
                TAU: sp.Rational(rng.randint(-20000, 20000), 1000),
                PHI: sp.Rational(rng.randint(-1570, 1570), 1000),
            }
        )
    return pts


@pytest.mark.parametrize("coefficient", ["m11", "m12", "m21", "m22"])
@pytest.mark.parametrize("variable", ["mu", "sigma"])
def test_scalar_form_coefficients_high_precision(variable, coefficient):
    """Independent of simplify(): agreement to 1e-30 at random rational points."""
    diff = derived_rates()[variable][coefficient] - PRINTED[variable][coefficient]
    for pt in _random_points(25, seed=sum(map(ord, variable + coefficient))):
        assert abs(diff.evalf(50, subs=pt)) < 1e-30


def _params(**kw: float) -> ref.DriftParameters:
    return ref.DriftParameters(**kw)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_reference_torque_matches_sympy(seed):
    rng = np.random.default_rng(seed)
    m = rng.uniform(-0.2, 0.2, 4)
    phi, mu, sig, tau = rng.uniform(-1.5, 1.5), rng.uniform(-1, 1), *rng.uniform(-7, 7, 2)
    p = _params(m11=m[0], m12=m[1], m21=m[2], m22=m[3], latitude=phi)
    subs = {M11: m[0], M12: m[1], M21: m[2], M22: m[3], PHI: phi, MU: mu, SIGMA: sig, TAU: tau}
    expected = np.array([float(x.evalf(30, subs=subs)) for x in M_VEC])
    k = np.array([float(x.evalf(30, subs=subs)) for x in K])
    np.testing.assert_allclose(ref.torque_vector(k, tau, p), expected, rtol=0, atol=1e-15)
    np.testing.assert_allclose(ref.up_vector(tau, phi), [float(x.subs(subs)) for x in UP])


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_reference_scalar_rhs_matches_printed(seed):
    rng = np.random.default_rng(seed)
    m = rng.uniform(-0.2, 0.2, 4)
    phi, mu, sig, tau = rng.uniform(-1.5, 1.5), rng.uniform(-0.95, 0.95), *rng.uniform(-7, 7, 2)
    p = _params(m11=m[0], m12=m[1], m21=m[2], m22=m[3], latitude=phi)
    subs = {PHI: phi, MU: mu, SIGMA: sig, TAU: tau}
    expected = [
        float(sum(m[i] * PRINTED[v][n] for i, n in enumerate(COEFFS)).evalf(30, subs=subs))
        for v in ("mu", "sigma")
    ]
    np.testing.assert_allclose(ref.scalar_rhs(tau, mu, sig, p), expected, rtol=1e-13, atol=1e-16)


# ---------------------------------------------------------------------------
# exact solution, only m11 != 0
# ---------------------------------------------------------------------------

OMEGA = sp.Symbol("omega", positive=True)
K0 = sp.Matrix(sp.symbols("a b c", real=True))
W = sp.Matrix([M11 * sp.cos(PHI), 0, M11 * sp.sin(PHI) - 1])  # m11 up_E - xi3
W2 = sp.expand(W.dot(W))


def exact_solution(omega: sp.Expr, w: sp.Matrix = W, spin: int = 1) -> sp.Matrix:
    """k(tau) = R3(tau) Rot(w/|w|, spin |w| tau) k0 (Rodrigues, right-handed), |w| = omega.

    The defaults (w = m11 up_E - xi3, spin = +1) are the claimed exact solution.
    """
    n = w / omega
    ang = spin * omega * TAU
    q = K0 * sp.cos(ang) + n.cross(K0) * sp.sin(ang) + n * n.dot(K0) * (1 - sp.cos(ang))
    r3 = sp.Matrix([[sp.cos(TAU), -sp.sin(TAU), 0], [sp.sin(TAU), sp.cos(TAU), 0], [0, 0, 1]])
    return r3 * q


def test_exact_m11_solution_satisfies_ode():
    """dk/dtau = m11 up x k and k(0) = k0, symbolically for any m11, phi, k0."""
    k = exact_solution(OMEGA)
    residual = k.diff(TAU) - M11 * UP.cross(k)
    for comp in residual:
        # clear the 1/omega^2 of n n^T, then use omega^2 = |w|^2 on the polynomial part
        e = sp.expand(comp * OMEGA**2)
        e = sp.expand(e.subs(OMEGA**3, OMEGA * W2)).subs(OMEGA**2, W2)
        assert sp.simplify(sp.expand(e)) == 0
    assert all(sp.simplify(x) == 0 for x in k.subs(TAU, 0) - K0)


@pytest.mark.parametrize(
    ("w", "spin"),
    [
        pytest.param(W, -1, id="rotation-reversed"),
        pytest.param(sp.Matrix([M11 * sp.cos(PHI), 0, M11 * sp.sin(PHI) + 1]), 1, id="w=m11*up+e3"),
        pytest.param(sp.Matrix([-M11 * sp.cos(PHI), 0, -M11 * sp.sin(PHI) - 1]), 1, id="w=-w"),
    ],
)
def test_exact_m11_wrong_conventions_fail_ode(w, spin):
    """The ODE check discriminates: the other sign conventions do not solve the ODE."""
    subs = {M11: sp.Rational(1, 10), PHI: sp.Rational(1, 2), TAU: sp.Rational(3, 2)}
    subs |= {K0[0]: sp.Rational(3, 5), K0[1]: 0, K0[2]: sp.Rational(4, 5)}
    subs[OMEGA] = sp.sqrt(sp.expand(w.dot(w)).subs(subs))
    k = exact_solution(OMEGA, w, spin)
    residual = k.diff(TAU) - M11 * UP.cross(k)
    assert max(abs(x.evalf(30, subs=subs)) for x in residual) > 1e-3


@pytest.mark.parametrize(
    ("m11", "lat_deg", "rho_deg", "sigma0"),
    [(0.01, 30.0, 50.0, 0.0), (0.3, -60.0, 10.0, 1.0), (0.05, 90.0, 180.0, 0.0)],
)
def test_reference_exact_matches_sympy(m11, lat_deg, rho_deg, sigma0):
    p = _params(m11=m11, latitude=np.deg2rad(lat_deg), rho0=np.deg2rad(rho_deg), sigma0=sigma0)
    k0 = p.initial_axis()
    omega = sp.sqrt(W2.subs({M11: m11, PHI: p.latitude}))
    k_sym = exact_solution(omega).subs({M11: m11, PHI: p.latitude})
    k_sym = k_sym.subs(dict(zip(K0, k0.tolist(), strict=True)))
    fn = sp.lambdify(TAU, k_sym, "numpy")
    t = np.array([0.0, 3.0e4, 8.6e5, 2.6e6])
    tau = t * p.earth_rate
    expected = np.array([np.asarray(fn(x), dtype=float).ravel() for x in tau])
    np.testing.assert_allclose(ref.exact_m11_only(p, t), expected, rtol=0, atol=1e-13)
