"""Prints the moving-base averaging of the compensator (sympy); rerun after changing it.

What fmu_src/core/moving_compensation.c implements, and what it neglects. Run
``python tools/derive_moving.py`` to print the results; tests/test_moving_derivation.py
checks every claim below. Nothing is generated from it: the C reuses the fixed-base
polynomials of second_order_terms.c (tools/derive_averaging.py) through the scaling
derived here.

Setting
-------
A vehicle at geodetic latitude phi (slowly varying) and longitude lambda: its vertical in
xi is up = (cos phi cos psi, cos phi sin psi, sin phi), psi = tau + lambda - lambda0 the
phase, turning at dpsi/dtau = 1/r = 1 + lambda'/U. The torque scales with s = (|f|/g_ref)^p.
Slow variables x = (mu, sigma) as in model.md; dx/dtau = s F(x, psi; m, phi), F the
fixed-base right-hand side (2.2)-(2.3) with tau -> psi.

With psi as the fast variable (dtau/dpsi = r): dx/dpsi = r s F(x, psi), one frequency,
small parameter r s m; the Krylov-Bogolyubov construction of second-order.md applies in
psi. Claims (each checked in the tests):

1. First order: <r s F>_psi / r = s <F>: (3.1) times s, independent of r (the transport
   rate does not change the first-order averaged drift per unit of Earth's turn).
2. Second order: the construction is homogeneous of degree 2 in the coefficients, so in
   tau A2 = r s^2 A2_fixed(m): the m^2 secular terms scale with r (3 % for a ship at
   20 kn east at 45 deg). Checked on the fixed-base polynomials (homogeneity) and
   directly by averaging in psi for m11 alone (sigma-bar' = -r s^2 m11^2 cos^2 phi / 2).
3. Periodic terms: u1 = r s U1(x, psi), u2 = (r s)^2 U2(x, psi): the fixed-base terms for
   the coefficients r s m at the phase psi (improved: the printed (3.4) likewise).
   So the C evaluates Omega, W and U~ of second_order_terms.c at r s m and divides the
   rates by r.
4. Slowly varying phi (and r, s): x = xi + u1(xi, psi, phi) differentiates to an extra
   -(du1/dphi) phi' in xi'. It has zero mean over psi (u1 is zero-mean), so it adds no
   secular term at first order: it is a periodic correction of order m phi'/U (about
   3e-4 m for 20 kn north). The C applies it by re-anchoring K at each communication
   point so that the predicted axis there does not jump. Done exactly (K solves
   x(K; new) = x(K_old; old)), the re-anchoring is the rate
       B = -(1 + du/dx)^-1 [(du/dphi) phi' + (du/dr) r' + (du/ds) s']
   whose mean is the second-order secular term of the slow parameters,
       <B> = <(du1/dx)(du1/dphi)> phi' + <(du1/dx) u1> (rs)'/(rs)   (+ O(m^3 phi')),
   r^2 s^2 times polynomials in mu, sin phi, cos phi (continuity_secular_terms; with
   m11 alone: mu-bar' = r^2 s^2 m11^2 mu sin(2 phi) phi'/2); the prediction then obeys
   dx/dtau = s F(x) + O(m^3) whatever phi, r, s do (checked numerically in the tests, and
   on the move against the full model in tests/test_moving_compensator.py). A single
   fixed-point step K + x(K; old) - x(K; new) gives only -(du1/dphi) dphi and leaves out
   <B>: about 2e-6 per radian of the Earth's turn for m ~ 1e-2 at 20 kn north, the 2.4x
   of second's ten-day error on examples/ship.toml before the re-anchoring was solved.
   Likewise the phase: the old parameters are taken at the phase the last prediction had
   (extrapolated at the old rate), the new ones at the measured phase, so that learning
   the vertical (the first step's unknown rates, a turn's tilt) does not move the axis.
   Neglected: the change of r and of the tilt within a step (one step's lag of the
   backward differences, of order m (phase error) per step).
5. Waves: a tilt of the specific force by eps = eps0 sin(omega t) (omega >> U) about a
   horizontal axis e x up averages over the wave to m(up) + (eps0^2/4) d2m/deps2 + O(eps0^4).
   For the terms linear in n (m11, m21) d2m/deps2 = -m_lin(up): the torque shrinks by
   eps0^2/4; the m12, m22 terms rectify into (eps0^2/4) [d2m/deps2] with products
   (e.k)^2, (up.k)^2 (wave_rectified_torque): a secular drift of order m eps0^2 that the
   position-based methods (first, improved, second) neglect. Only numerical, fed the
   measured f, sees it (when the communication step resolves the waves).
"""

from __future__ import annotations

import functools

import sympy as sp

MU, SIGMA, PSI, PHI = sp.symbols("mu sigma psi phi", real=True)
NU = sp.Symbol("nu", positive=True)  # sqrt(1 - mu^2), d nu/d mu = -mu/nu
R_, S_ = sp.symbols("r scale", positive=True)
M11, M12, M21, M22 = sp.symbols("m11 m12 m21 m22", real=True)
E = sp.Symbol("E")  # exp(i psi)
_MAX_HARMONIC = 6


def up_vector(phase: sp.Expr = PSI) -> sp.Matrix:
    """The vehicle's vertical in xi at latitude phi and phase ``phase``."""
    return sp.Matrix([sp.cos(PHI) * sp.cos(phase), sp.cos(PHI) * sp.sin(phase), sp.sin(PHI)])


def torque(k: sp.Matrix, n: sp.Matrix, m: tuple[sp.Expr, ...] = (M11, M12, M21, M22)) -> sp.Matrix:
    """(m11 - 2 m12 c)(n x k) + (m21 - 2 m22 c)(n - c k), c = k.n (model.md, n for up)."""
    c = k.dot(n)
    return (m[0] - 2 * m[1] * c) * n.cross(k) + (m[2] - 2 * m[3] * c) * (n - c * k)


def chart_rates(m: tuple[sp.Expr, ...] = (M11, M12, M21, M22)) -> tuple[sp.Expr, sp.Expr]:
    """F = (mu', sigma') per unit tau at s = 1: mu' = m_z, sigma' = (-m_x sin + m_y cos)/nu."""
    k = sp.Matrix([NU * sp.cos(SIGMA), NU * sp.sin(SIGMA), MU])
    t = torque(k, up_vector(), m)
    return (t[2], (-t[0] * sp.sin(SIGMA) + t[1] * sp.cos(SIGMA)) / NU)


# Laurent polynomials in E = exp(i psi) ------------------------------------------------
# A function of (mu, sigma, psi) is kept as a Laurent polynomial in E whose coefficients
# hold mu, nu, sigma, phi: psi-derivatives and means act on E, d/dmu and d/dsigma on the
# coefficients.

def in_e(expr: sp.Expr) -> sp.Expr:
    """A trigonometric polynomial in psi as a Laurent polynomial in E."""
    e = sp.expand_trig(sp.expand(expr))
    e = e.subs({sp.cos(PSI): (E + 1 / E) / 2, sp.sin(PSI): (E - 1 / E) / (2 * sp.I)})
    return sp.expand(e)


def coefficients(expr: sp.Expr) -> dict[int, sp.Expr]:
    """{n: coefficient of E^n}."""
    poly = sp.Poly(sp.expand(expr * E**_MAX_HARMONIC), E)
    return {n - _MAX_HARMONIC: c for (n,), c in poly.terms() if sp.expand(c) != 0}


def mean(expr: sp.Expr) -> sp.Expr:
    """The average over the phase psi."""
    return sp.expand(coefficients(expr).get(0, 0))


def integral_zero_mean(expr: sp.Expr) -> sp.Expr:
    """The zero-mean antiderivative in psi of the oscillating part."""
    return sp.expand(sum(c * E**n / (sp.I * n) for n, c in coefficients(expr).items() if n != 0))


def d_mu(expr: sp.Expr) -> sp.Expr:
    return sp.diff(expr, MU) + sp.diff(expr, NU) * (-MU / NU)


def reduce_nu(expr: sp.Expr) -> sp.Expr:
    """nu^2 -> 1 - mu^2 (in a polynomial in nu, 1/nu)."""
    e = sp.expand(expr)
    return sp.expand(sp.simplify(e.subs(NU, sp.sqrt(1 - MU**2))))


# claims ---------------------------------------------------------------------------------

@functools.cache
def moving_first_order() -> dict[str, object]:
    """In psi: F_psi = r s F; A1 in psi and tau; zero-mean u1 in psi."""
    f = chart_rates()
    f_psi = tuple(in_e(R_ * S_ * x) for x in f)
    a1_psi = tuple(mean(x) for x in f_psi)
    u1 = tuple(integral_zero_mean(x - a) for x, a in zip(f_psi, a1_psi, strict=True))
    return {"F": f_psi, "A1_psi": a1_psi, "A1_tau": tuple(sp.expand(a / R_) for a in a1_psi),
            "u1": u1}


def moving_second_order_mean(f_psi: tuple[sp.Expr, ...], u1: tuple[sp.Expr, ...],
                             a1: tuple[sp.Expr, ...]) -> tuple[sp.Expr, sp.Expr]:
    """A2 in psi: <(dF/dx) u1 - (du1/dx) A1> (second-order.md with psi for tau)."""
    def jac(g: tuple[sp.Expr, ...], v: tuple[sp.Expr, ...]) -> tuple[sp.Expr, ...]:
        return tuple(sp.expand(d_mu(x) * v[0] + sp.diff(x, SIGMA) * v[1]) for x in g)

    integrand = [p - q for p, q in zip(jac(f_psi, u1), jac(u1, a1), strict=True)]
    return tuple(mean(x) for x in integrand)  # type: ignore[return-value]


def printed_first_approximation() -> tuple[sp.Expr, sp.Expr]:
    """(3.1): mu-bar' and sigma-bar' as printed in model.md (per unit tau, s = 1)."""
    sphi = sp.sin(PHI)
    return ((1 - MU**2) * (M21 * sphi - M22 * (3 * sphi**2 - 1) * MU),
            M11 * sphi - M12 * (3 * sphi**2 - 1) * MU)


def mean_product(a: sp.Expr, b: sp.Expr) -> sp.Expr:
    """<a b> over psi from the Laurent coefficients (sum of a_n b_-n), without expanding a b."""
    ca, cb = coefficients(a), coefficients(b)
    return sp.expand(sum(c * cb[-n] for n, c in ca.items() if -n in cb))


def jacobian_mean(g: tuple[sp.Expr, ...], v: tuple[sp.Expr, ...]) -> tuple[sp.Expr, ...]:
    """<(dg/dx) v> over psi, x = (mu, sigma), for g, v functions of psi - sigma (the mean is
    then independent of sigma, and is taken at sigma = 0)."""
    at0 = {SIGMA: 0}
    w = [sp.expand(x.subs(at0)) for x in v]
    return tuple(sp.expand(mean_product(sp.expand(d_mu(x).subs(at0)), w[0])
                           + mean_product(sp.expand(sp.diff(x, SIGMA).subs(at0)), w[1]))
                 for x in g)


@functools.cache
def continuity_secular_terms() -> dict[str, tuple[sp.Expr, sp.Expr]]:
    """Claim 4: the secular part of the exact re-anchoring per unit tau, (mu', sigma'):
    ``phi`` = <(du1/dx)(du1/dphi)> (times phi' = dphi/dtau) and ``rs`` = <(du1/dx) u1>
    (times (rs)'/(rs)); u1 = r s U1 in the vertical's phase, as in the C. In mu and nu
    (reduce_nu takes nu^2 = 1 - mu^2; the terms are polynomials in mu then)."""
    u1 = moving_first_order()["u1"]
    u_phi = tuple(sp.expand(sp.diff(x, PHI)) for x in u1)
    return {"phi": jacobian_mean(u1, u_phi), "rs": jacobian_mean(u1, u1)}  # type: ignore[dict-item]


def phi_term_mean() -> tuple[sp.Expr, sp.Expr]:
    """<d u1/d phi> over psi (claim 4: zero)."""
    u1 = moving_first_order()["u1"]
    return tuple(mean(sp.diff(x, PHI)) for x in u1)  # type: ignore[return-value]


EPS = sp.Symbol("epsilon", real=True)


def wave_rectified_torque(k: sp.Matrix, up: sp.Matrix, e: sp.Matrix) -> sp.Matrix:
    """The wave-averaged torque minus m(up), per eps0^2 (claim 5): (1/4) d2m/deps2 at 0 for
    n = up cos eps + e sin eps (e a horizontal unit vector, e.up = 0)."""
    n = up * sp.cos(EPS) + e * sp.sin(EPS)
    return sp.diff(torque(k, n), EPS, 2).subs(EPS, 0) / 4


def main() -> None:
    fo = moving_first_order()
    print("A1 per unit tau on the moving base (claim 1):")
    for name, a in zip(("mu", "sigma"), fo["A1_tau"], strict=True):
        print(f"  {name}' =", sp.factor(reduce_nu(a)))
    m11_only = {M12: 0, M21: 0, M22: 0}
    f1 = tuple(x.subs(m11_only) for x in fo["F"])
    u1 = tuple(x.subs(m11_only) for x in fo["u1"])
    a1 = tuple(x.subs(m11_only) for x in fo["A1_psi"])
    a2 = moving_second_order_mean(f1, u1, a1)
    print("A2 per unit tau, m11 alone (claim 2):", [sp.factor(reduce_nu(x / R_)) for x in a2])
    print("<d u1/d phi> (claim 4):", phi_term_mean())
    secular = continuity_secular_terms()
    for key, label in (("phi", "phi'"), ("rs", "(rs)'/(rs)")):
        for name, a in zip(("mu", "sigma"), secular[key], strict=True):
            print(f"  secular {name}' per {label} (claim 4):", sp.factor(reduce_nu(a)))


if __name__ == "__main__":
    main()
