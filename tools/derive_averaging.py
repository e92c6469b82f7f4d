"""Sympy derivation of the C in second_order_terms.h/.c; after editing it run gen_second_order_c.py.

The averaging (Krylov-Bogolyubov) compensator of the NG drift model. Run
``python tools/derive_averaging.py`` to print the results; import it for the expressions
(the tests in ``tests/test_averaging.py`` do) or for the C99 code
(:func:`emit_c_second_order`, which tools/gen_second_order_c.py wraps into
fmu_src/core/second_order_terms.h/.c).

Scalar (chart) form, model.md (2.2)-(2.3)
------------------------------------------
x = (mu, sigma), x' = F(x, tau); F depends on tau only through theta = tau - sigma
(period 2 pi). The near-identity change x = xi + u1(xi, tau) + u2(xi, tau) with
xi' = A1(xi) + A2(xi) + O(m^3) requires (slow variables frozen)::

    A1 + d_tau u1 = F
    A2 + (d u1/d xi) A1 + d_tau u2 = (dF/d xi) u1

so A1 = <F>, u1 = int (F - <F>) dtau, A2 = <(dF/dxi) u1 - (du1/dxi) A1>,
u2 = int [(dF/dxi) u1 - (du1/dxi) A1 - A2] dtau.  Two choices of the integration
constants are derived: *zero-mean* (the tau-independent parts of u1, u2 are zero;
then u1, u2 depend on (mu, theta) only) and the paper's *from-zero* integrals (3.3)
(u1(xi, 0) = 0; the constants then depend on sigma).

Representation: every function is a Fourier polynomial in E = exp(i theta) and
G = exp(i sigma) (a dict {(n, k): coefficient}); the coefficients are polynomials in
mu, nu, 1/nu (nu = sqrt(1 - mu^2) kept as a symbol with d nu/d mu = -mu/nu),
s = sin(phi), c = cos(phi) and m11..m22. At fixed xi = (mu, sigma) the tau-average
is the E^0 part, d/dsigma E^n G^k = i (k - n) E^n G^k and
int_0^tau E^n G^k = (E^n G^k - G^(k-n)) / (i n).

Vector (pole-regular) form
--------------------------
The same averaging applied to dk/dtau = m(k, tau), k in R^3 (m is a polynomial in k
and in cos tau, sin tau): k = K + U1(K, tau) + U2(K, tau), zero-mean U1, U2,
K' = <m>(K) + <Dm U1>(K). Everything is a polynomial in K (no 1/nu can appear).
With k(mu, sigma) = (nu cos sigma, nu sin sigma, mu) and Dk, D2k its derivatives,
on the unit sphere (identities checked in the tests)::

    U1  = Dk u1
    U2  = Dk u2 + D2k[u1, u1]/2 - < D2k[u1, u1]/2 >
    <m> + <Dm U1> = Dk (A1 + A2) = Omega(K3) z x K + W(K3) K x (z x K)

with Omega = sigma-bar' and W = mu-bar'/nu^2 of the zero-mean chart averaging. The
chart variable xi and the vector variable K differ by the O(m^2) tau-independent
shift < D2k[u1, u1]/2 >, which is singular like 1/nu at the poles (that is why the
chart form of the second-order scheme fails there); the averaged equations are the
same to O(m^2) (the shift changes them at O(m^3) only). The prediction is
k = (K + U1 + U2)/|K + U1 + U2|, K on the unit sphere.

By rotational equivariance about z, U(K, tau) = R(tau) U~(R(-tau) K) with U~ a
tau-independent polynomial of the Earth-fixed axis K~ = R(-tau) K; the C code
evaluates U~ (reduced on the sphere, i.e. with K~1^2 + K~2^2 = 1 - K~3^2).
"""

from __future__ import annotations

import functools
import sys
from collections import defaultdict
from collections.abc import Iterable

import sympy as sp

I = sp.I  # noqa: E741

MU = sp.Symbol("mu", real=True)
NU = sp.Symbol("nu", positive=True)
S, C = sp.symbols("s c", real=True)  # sin(phi), cos(phi)
M11, M12, M21, M22 = sp.symbols("m11 m12 m21 m22", real=True)
MS = (M11, M12, M21, M22)
THETA, SIGMA, TAU = sp.symbols("theta sigma tau", real=True)
E, G, T = sp.symbols("E G T")  # exp(i theta), exp(i sigma), exp(i tau)
W_, WB, Z = sp.symbols("w wb z")  # w = K1 + i K2, wb = K1 - i K2, z = K3
X, Y = sp.symbols("X Y", real=True)  # Earth-frame K~1, K~2 (K~3 = Z)
ZR = sp.Symbol("Z", real=True)

Fourier = dict[tuple[int, int], sp.Expr]
VFourier = dict[int, sp.Expr]  # power of T -> coefficient (polynomial in w, wb, z)


# ---------------------------------------------------------------------------
# canonical forms and zero tests
# ---------------------------------------------------------------------------


def _reduce_square(expr: sp.Expr, root: sp.Symbol, radicand: sp.Expr) -> sp.Expr:
    """Replace root^(2j+r) by radicand^j root^r (j >= 1, r in {0, 1}) in an expanded sum."""
    out = []
    for term in sp.Add.make_args(sp.expand(expr)):
        p = int(term.as_powers_dict().get(root, 0))
        if p >= 2:
            out.append(term / root ** (2 * (p // 2)) * radicand ** (p // 2))
        else:
            out.append(term)
    return sp.expand(sp.Add(*out))


def canon(expr: sp.Expr) -> sp.Expr:
    """Expanded form with nu^2 -> 1 - mu^2 and c^2 -> 1 - s^2 (negative nu powers kept)."""
    expr = _reduce_square(expr, NU, 1 - MU**2)
    return _reduce_square(expr, C, 1 - S**2)


def is_zero(expr: sp.Expr) -> bool:
    """Exact zero test for expressions polynomial in mu, nu, 1/nu, s, c (nu^2 = 1 - mu^2,
    c^2 = 1 - s^2) and the other symbols: clear 1/nu, reduce, expand."""
    expr = sp.expand(expr)
    if expr == 0:
        return True
    num, _den = sp.fraction(sp.together(expr))
    return canon(num) == 0


def nu_poly(expr: sp.Expr) -> sp.Expr:
    """Rewrite an expression that reduces to a polynomial in mu (no odd nu, no 1/nu left
    after nu^2 = 1 - mu^2) as such; raise ValueError if it does not."""
    num, den = sp.fraction(sp.together(sp.expand(expr)))
    num, den = canon(num), canon(den)
    if den.has(NU):  # odd power of nu in the denominator: multiply through by nu
        num, den = canon(num * NU), canon(den * NU)
    if num.has(NU) or den.has(NU):
        raise ValueError("odd power of nu left")
    q, r = sp.div(num, den, MU)
    if sp.expand(r) != 0:
        raise ValueError("not a polynomial in mu")
    return sp.expand(q)


# ---------------------------------------------------------------------------
# Fourier polynomials in E = exp(i theta), G = exp(i sigma)
# ---------------------------------------------------------------------------


def split(expr: sp.Expr) -> Fourier:
    """Laurent polynomial in E, G -> {(n, k): coefficient}."""
    out: dict[tuple[int, int], sp.Expr] = defaultdict(lambda: sp.Integer(0))
    for term in sp.Add.make_args(sp.expand(expr)):
        pw = term.as_powers_dict()
        n, k = int(pw.get(E, 0)), int(pw.get(G, 0))
        out[(n, k)] += term / (E**n * G**k)
    return clean(out)


def clean(f: Fourier) -> Fourier:
    out = {}
    for key, val in f.items():
        v = canon(val)
        if v != 0:
            out[key] = v
    return out


def f_add(*fs: Fourier) -> Fourier:
    out: dict[tuple[int, int], sp.Expr] = defaultdict(lambda: sp.Integer(0))
    for f in fs:
        for key, val in f.items():
            out[key] += val
    return clean(out)


def f_scale(f: Fourier, a: sp.Expr) -> Fourier:
    return clean({key: a * val for key, val in f.items()})


def f_mul(f: Fourier, g: Fourier) -> Fourier:
    out: dict[tuple[int, int], sp.Expr] = defaultdict(lambda: sp.Integer(0))
    for (n1, k1), a in f.items():
        for (n2, k2), b in g.items():
            out[(n1 + n2, k1 + k2)] += a * b
    return clean(out)


def d_mu_coeff(expr: sp.Expr) -> sp.Expr:
    """Total derivative in mu with nu = sqrt(1 - mu^2)."""
    return sp.diff(expr, MU) - MU / NU * sp.diff(expr, NU)


def f_dmu(f: Fourier) -> Fourier:
    return clean({key: d_mu_coeff(val) for key, val in f.items()})


def f_dsigma(f: Fourier) -> Fourier:
    """d/dsigma at fixed tau (theta = tau - sigma)."""
    return clean({(n, k): I * (k - n) * val for (n, k), val in f.items()})


def f_mean(f: Fourier) -> Fourier:
    """tau-average at fixed (mu, sigma)."""
    return {key: val for key, val in f.items() if key[0] == 0}


def f_osc(f: Fourier) -> Fourier:
    return {key: val for key, val in f.items() if key[0] != 0}


def f_int_zero_mean(f: Fourier) -> Fourier:
    """Zero-mean antiderivative in tau of the oscillating part."""
    return clean({(n, k): val / (I * n) for (n, k), val in f.items() if n != 0})


def f_int_from_zero(f: Fourier) -> Fourier:
    """int_0^tau of f (which must have no tau-independent part)."""
    if f_mean(f):
        raise ValueError("secular term")
    out: dict[tuple[int, int], sp.Expr] = defaultdict(lambda: sp.Integer(0))
    for (n, k), val in f.items():
        out[(n, k)] += val / (I * n)
        out[(0, k - n)] -= val / (I * n)
    return clean(out)


def to_real(f: Fourier) -> sp.Expr:
    """Real trigonometric form, in theta and sigma."""
    out = sp.Integer(0)
    for (n, k), val in f.items():
        out += val * (sp.cos(n * THETA + k * SIGMA) + I * sp.sin(n * THETA + k * SIGMA))
    out = sp.expand(out)
    re_, im_ = out.as_real_imag()
    if sp.simplify(sp.expand(im_)) != 0:
        raise ValueError("not real")
    return sp.expand(re_)


def harmonics(f: Fourier) -> set[int]:
    return {abs(n) for (n, _k) in f}


def evaluate(f: Fourier) -> sp.Expr:
    """The Laurent polynomial as an expression in E and G."""
    return sum((val * E**n * G**k for (n, k), val in f.items()), sp.Integer(0))


# ---------------------------------------------------------------------------
# scalar form (2.2)-(2.3)
# ---------------------------------------------------------------------------

COS1 = (E + 1 / E) / 2
SIN1 = (E - 1 / E) / (2 * I)
COS2 = (E**2 + E**-2) / 2
SIN2 = (E**2 - E**-2) / (2 * I)
SIN2PHI = 2 * S * C


def scalar_terms() -> dict[str, dict[str, sp.Expr]]:
    """M_ij, Sigma_ij of (2.3) as printed in model.md, in E = exp(i theta)."""
    mu, nu = MU, NU
    m = {
        "11": -M11 * nu * C * SIN1,
        "12": M12 * (mu * nu * SIN2PHI * SIN1 + nu**2 * C**2 * SIN2),
        "21": M21 * (nu**2 * S - mu * nu * C * COS1),
        "22": M22 * (mu * nu**2 * (1 - 3 * S**2) + nu * (2 * mu**2 - 1) * SIN2PHI * COS1
                     + mu * nu**2 * C**2 * COS2),
    }
    sg = {
        "11": M11 * (S - (mu / nu) * C * COS1),
        "12": M12 * (mu * (1 - 3 * S**2) + (2 * mu**2 - 1) * SIN2PHI * COS1 / nu
                     + mu * C**2 * COS2),
        "21": M21 * C * SIN1 / nu,
        "22": -M22 * ((mu / nu) * SIN2PHI * SIN1 + C**2 * SIN2),
    }
    return {"mu": m, "sigma": sg}


@functools.cache
def scalar_rhs() -> tuple[Fourier, Fourier]:
    """F = (mu', sigma') of (2.2)-(2.3) as Fourier polynomials."""
    t = scalar_terms()
    return split(sum(t["mu"].values())), split(sum(t["sigma"].values()))


Pair = tuple[Fourier, Fourier]


def jac_apply(f: Pair, u: Pair) -> Pair:
    """(dF/dxi) u for F = (F_mu, F_sigma), u = (u_mu, u_sigma)."""
    return tuple(  # type: ignore[return-value]
        f_add(f_mul(f_dmu(fi), u[0]), f_mul(f_dsigma(fi), u[1])) for fi in f)


@functools.cache
def first_order() -> dict[str, Pair]:
    """A1, u1 (zero-mean) and u1 (from zero, the paper's (3.3))."""
    f = scalar_rhs()
    a1 = tuple(f_mean(fi) for fi in f)
    u1z = tuple(f_int_zero_mean(fi) for fi in f)
    u1p = tuple(f_int_from_zero(f_osc(fi)) for fi in f)
    return {"F": f, "A1": a1, "u1": u1z, "u1_from_zero": u1p}


def _second(u1: Pair, a1: Pair, f: Pair) -> tuple[Pair, Pair]:
    """A2 and the integrand (dF/dxi) u1 - (du1/dxi) A1 of the second-order step."""
    dfu = jac_apply(f, u1)
    dua = jac_apply(u1, a1)
    integrand = tuple(f_add(x, f_scale(y, -1)) for x, y in zip(dfu, dua, strict=True))
    a2 = tuple(f_mean(x) for x in integrand)
    return a2, integrand  # type: ignore[return-value]


@functools.cache
def second_order() -> dict[str, Pair]:
    """A2 and u2 (zero-mean variant); A2 of the from-zero variant."""
    fo = first_order()
    a2, integrand = _second(fo["u1"], fo["A1"], fo["F"])
    u2 = tuple(f_int_zero_mean(x) for x in integrand)
    a2p, _ = _second(fo["u1_from_zero"], fo["A1"], fo["F"])
    return {"A2": a2, "u2": u2, "A2_from_zero": a2p}  # type: ignore[dict-item]


@functools.cache
def averaged_polynomials() -> dict[str, sp.Expr]:
    """mu-bar', sigma-bar' (zero-mean, A1 + A2) as polynomials in mu, and
    W = mu-bar'/nu^2, Omega = sigma-bar'."""
    fo, so = first_order(), second_order()
    out = {}
    for i, name in enumerate(("mu", "sigma")):
        a1 = fo["A1"][i]
        a2 = so["A2"][i]
        if set(a1) - {(0, 0)} or set(a2) - {(0, 0)}:
            raise ValueError("averaged equations depend on sigma")
        out[f"A1_{name}"] = nu_poly(a1.get((0, 0), 0))
        out[f"A2_{name}"] = nu_poly(a2.get((0, 0), 0))
    out["W"] = nu_poly((out["A1_mu"] + out["A2_mu"]) / (1 - MU**2))
    out["Omega"] = sp.expand(out["A1_sigma"] + out["A2_sigma"])
    return out


# claims to check --------------------------------------------------------------

def printed_first_approximation() -> tuple[sp.Expr, sp.Expr]:
    """(3.1): mu-bar' and sigma-bar' as printed in model.md."""
    f1mu, f2mu = M21 * S, M22 * (3 * S**2 - 1)
    f1s, f2s = M11 * S, M12 * (3 * S**2 - 1)
    return (1 - MU**2) * (f1mu - f2mu * MU), f1s - f2s * MU


def printed_second_order() -> tuple[sp.Expr, sp.Expr]:
    """second-order.md: mu-bar', sigma-bar' (A1 + A2, zero-mean variables)."""
    s, c2, mu = S, 1 - S**2, MU
    nu2 = 1 - mu**2
    dmu = nu2 * (M21 * s - M22 * (3 * s**2 - 1) * mu) + nu2 * c2 * (
        -M11 * M21 + 2 * mu * s * (3 * M11 * M22 + M12 * M21)
        - sp.Rational(3, 4) * M12 * M22 * (17 * mu**2 * s**2 - mu**2 + c2))
    dsig = M11 * s - M12 * (3 * s**2 - 1) * mu + c2 * (
        (M21**2 - M11**2) / 2 + 2 * mu * s * (3 * M11 * M12 - M21 * M22)
        + M22**2 * (1 + 3 * s**2) / 2
        + M12**2 * (3 * mu**2 - 1 + 9 * s**2 - 51 * mu**2 * s**2) / 4)
    return sp.expand(dmu), sp.expand(dsig)


def printed_u1_from_zero() -> tuple[sp.Expr, sp.Expr]:
    """(3.4) as printed in model.md, in theta = tau - sigma-bar and sigma-bar."""
    sb, th, mu, nu = SIGMA, THETA, MU, NU
    c1 = sp.cos(sb) - sp.cos(th)
    c2 = (sp.cos(2 * sb) - sp.cos(2 * th)) / 2
    s1 = sp.sin(sb) + sp.sin(th)
    s2 = (sp.sin(2 * sb) + sp.sin(2 * th)) / 2
    sin2phi, cos2phi = 2 * S * C, C**2
    u = (-M11 * nu * C * c1
         + M12 * (mu * nu * sin2phi * c1 + nu**2 * cos2phi * c2)
         - M21 * mu * nu * C * s1
         + M22 * (nu * (2 * mu**2 - 1) * sin2phi * s1 + mu * nu**2 * cos2phi * s2))
    v = (-M11 * (mu / nu) * C * s1
         + M12 * ((2 * mu**2 - 1) * sin2phi * s1 / nu + mu * cos2phi * s2)
         + M21 * C * c1 / nu
         - M22 * ((mu / nu) * sin2phi * c1 + cos2phi * c2))
    return u, v


def trig_to_fourier(expr: sp.Expr) -> Fourier:
    """A trigonometric polynomial in theta, sigma -> Fourier polynomial in E, G."""
    e = sp.expand(sp.expand_trig(expr.rewrite(sp.exp)))
    e = e.subs({sp.exp(I * THETA): E, sp.exp(I * SIGMA): G})
    e = sp.expand(e.subs({sp.exp(-I * THETA): 1 / E, sp.exp(-I * SIGMA): 1 / G}))
    e = sp.expand(sp.powsimp(e))
    return split(_exp_to_eg(e))


def _exp_to_eg(e: sp.Expr) -> sp.Expr:
    """exp(i (a theta + b sigma)) -> E^a G^b."""
    def rep(x: sp.Expr) -> sp.Expr:
        arg = sp.expand(x.args[0] / I)
        a = arg.coeff(THETA)
        b = arg.coeff(SIGMA)
        if sp.expand(arg - a * THETA - b * SIGMA) != 0:
            raise ValueError(f"unexpected exponent {arg}")
        return E**a * G**b
    return e.replace(lambda x: isinstance(x, sp.exp), rep)


def f_is_zero(f: Fourier) -> bool:
    return all(is_zero(v) for v in f.values())


def f_sub(f: Fourier, g: Fourier) -> Fourier:
    return f_add(f, f_scale(g, -1))


# ---------------------------------------------------------------------------
# vector form: polynomials in w = K1 + i K2, wb = K1 - i K2, z = K3 and T = exp(i tau)
# ---------------------------------------------------------------------------

VVec = tuple[VFourier, VFourier, VFourier]  # components (w, wb, z)


def _vsplit(expr: sp.Expr) -> VFourier:
    out: dict[int, sp.Expr] = defaultdict(lambda: sp.Integer(0))
    for term in sp.Add.make_args(sp.expand(expr)):
        n = int(term.as_powers_dict().get(T, 0))
        out[n] += term / T**n
    return _vclean(out)


def _vclean(f: dict[int, sp.Expr]) -> VFourier:
    out = {}
    for key, val in f.items():
        v = sp.expand(val)
        if v != 0:
            out[key] = v
    return out


def _vadd(*fs: VFourier) -> VFourier:
    out: dict[int, sp.Expr] = defaultdict(lambda: sp.Integer(0))
    for f in fs:
        for key, val in f.items():
            out[key] += val
    return _vclean(out)


def _vmul(f: VFourier, g: VFourier) -> VFourier:
    out: dict[int, sp.Expr] = defaultdict(lambda: sp.Integer(0))
    for n1, a in f.items():
        for n2, b in g.items():
            out[n1 + n2] += a * b
    return _vclean(out)


def _vdiff(f: VFourier, var: sp.Symbol) -> VFourier:
    return _vclean({n: sp.diff(v, var) for n, v in f.items()})


def _vapply(m: VVec, u: VVec) -> VVec:
    """(D m) u with D the Jacobian in (w, wb, z) (equal to the Cartesian one)."""
    out = []
    for mi in m:
        terms = [_vmul(_vdiff(mi, var), uj) for var, uj in zip((W_, WB, Z), u, strict=True)]
        out.append(_vadd(*terms))
    return tuple(out)  # type: ignore[return-value]


def _vmean(u: VVec) -> VVec:
    return tuple({0: c[0]} if 0 in c else {} for c in u)  # type: ignore[return-value]


def _vint(u: VVec) -> VVec:
    """Zero-mean antiderivative in tau (tau-independent part dropped)."""
    return tuple(_vclean({n: v / (I * n) for n, v in c.items() if n != 0})
                 for c in u)  # type: ignore[return-value]


def _vsub(a: VVec, b: VVec) -> VVec:
    return tuple(_vadd(x, {n: -v for n, v in y.items()})
                 for x, y in zip(a, b, strict=True))  # type: ignore[return-value]


@functools.cache
def vector_torque() -> VVec:
    """m(k, tau) of model.md section 2 for k in R^3, components (w, wb, z)."""
    x, y = (W_ + WB) / 2, (W_ - WB) / (2 * I)
    k = sp.Matrix([x, y, Z])
    up = sp.Matrix([C * (T + 1 / T) / 2, C * (T - 1 / T) / (2 * I), S])
    c = k.dot(up)
    m = (M11 - 2 * M12 * c) * up.cross(k) + (M21 - 2 * M22 * c) * (up - k * c)
    comps = (m[0] + I * m[1], m[0] - I * m[1], m[2])
    return tuple(_vsplit(cp) for cp in comps)  # type: ignore[return-value]


@functools.cache
def vector_averaging() -> dict[str, VVec]:
    """A1, U1, A2, U2 of the averaging of dk/dtau = m(k, tau) in R^3 (zero-mean)."""
    m = vector_torque()
    a1 = _vmean(m)
    u1 = _vint(m)
    integrand = _vsub(_vapply(m, u1), _vapply(u1, a1))
    a2 = _vmean(integrand)
    u2 = _vint(integrand)
    return {"m": m, "A1": a1, "U1": u1, "A2": a2, "U2": u2}


def _vexpr(f: VFourier) -> sp.Expr:
    return sum((v * T**n for n, v in f.items()), sp.Integer(0))


def _sphere_reduce(expr: sp.Expr) -> sp.Expr:
    """Reduce a polynomial in w~, wb~, z with w~ wb~ = 1 - z^2 (unit sphere)."""
    expr = sp.expand(expr)
    out = sp.Integer(0)
    for term in sp.Add.make_args(expr):
        pw = term.as_powers_dict()
        a, b = int(pw.get(W_, 0)), int(pw.get(WB, 0))
        j = min(a, b)
        out += term / (W_**j * WB**j) * (1 - Z**2) ** j
    return sp.expand(out)


@functools.cache
def earth_frame() -> dict[str, tuple[sp.Expr, sp.Expr, sp.Expr]]:
    """U~1, U~2 (Earth-fixed frame, tau-free) as real polynomials in (X, Y, Z) =
    K~ = R(-tau) K, reduced on the unit sphere; U(K, tau) = R(tau) U~(R(-tau) K).
    Also A~1 + A~2 (the averaged field in R^3) for the check against Omega, W."""
    va = vector_averaging()
    out = {}
    for name in ("U1", "U2", "A1", "A2"):
        comps = []
        for idx, shift in ((0, 1), (1, -1), (2, 0)):
            e = _vexpr(va[name][idx])
            # w = T w~, wb = wb~/T; the component itself is rotated back by T^-shift
            e = sp.expand(e.subs({W_: T * W_, WB: WB / T}, simultaneous=True) / T**shift)
            if e.has(T):
                raise ValueError(f"{name}: not equivariant")
            comps.append(_sphere_reduce(e))
        uw, uwb, uz = comps
        real = {W_: X + I * Y, WB: X - I * Y, Z: ZR}
        ux = sp.expand(((uw + uwb) / 2).subs(real, simultaneous=True))
        uy = sp.expand(((uw - uwb) / (2 * I)).subs(real, simultaneous=True))
        uzr = sp.expand(uz.subs(real, simultaneous=True))
        for comp in (ux, uy, uzr):
            if comp.has(I):
                raise ValueError(f"{name}: complex coefficients")
        out[name] = (ux, uy, uzr)
    return out


# ---------------------------------------------------------------------------
# chart -> vector identities (for the tests): Dk u and D2k[u, u] in (E, G) form
# ---------------------------------------------------------------------------

def _k_chart() -> tuple[Fourier, Fourier, Fourier]:
    """k(mu, sigma) = (nu cos sigma, nu sin sigma, mu), in G = exp(i sigma)."""
    return (split(NU * (G + 1 / G) / 2), split(NU * (G - 1 / G) / (2 * I)), split(MU))


def chart_dk(u: Pair) -> tuple[Fourier, Fourier, Fourier]:
    """Dk u = k_mu u_mu + k_sigma u_sigma."""
    return tuple(  # type: ignore[return-value]
        f_add(f_mul(f_dmu(k), u[0]), f_mul(f_dsigma_explicit(k), u[1])) for k in _k_chart())


def f_dsigma_explicit(f: Fourier) -> Fourier:
    """d/dsigma of a function of sigma alone (no theta)."""
    return clean({(n, k): I * k * val for (n, k), val in f.items()})


def chart_d2k(u: Pair) -> tuple[Fourier, Fourier, Fourier]:
    """D2k[u, u] = k_mumu u_mu^2 + 2 k_musigma u_mu u_sigma + k_sigsig u_sigma^2."""
    out = []
    for k in _k_chart():
        kmm = f_dmu(f_dmu(k))
        kms = f_dmu(f_dsigma_explicit(k))
        kss = f_dsigma_explicit(f_dsigma_explicit(k))
        out.append(f_add(f_mul(kmm, f_mul(u[0], u[0])),
                         f_scale(f_mul(kms, f_mul(u[0], u[1])), 2),
                         f_mul(kss, f_mul(u[1], u[1]))))
    return tuple(out)  # type: ignore[return-value]


@functools.cache
def chart_vector_terms() -> dict[str, tuple[Fourier, Fourier, Fourier]]:
    """Dk u1, Dk u2 + D2k[u1,u1]/2 (its oscillating part and its tau-mean)."""
    fo, so = first_order(), second_order()
    u1 = fo["u1"]
    half_d2 = tuple(f_scale(x, sp.Rational(1, 2)) for x in chart_d2k(u1))
    p2 = tuple(f_add(a, b) for a, b in zip(chart_dk(so["u2"]), half_d2, strict=True))
    return {
        "U1": chart_dk(u1),
        "P2": p2,  # type: ignore[dict-item]
        "U2": tuple(f_osc(x) for x in p2),  # type: ignore[dict-item]
        "mean_shift": tuple(f_mean(x) for x in p2),  # type: ignore[dict-item]
    }


# ---------------------------------------------------------------------------
# C99 code
# ---------------------------------------------------------------------------

C_PARAMS = ("m11", "m12", "m21", "m22", "sphi", "cphi")


def _c_block(exprs: Iterable[sp.Expr], outs: Iterable[str], indent: str = "    ") -> str:
    from sympy.codegen.rewriting import create_expand_pow_optimization, optimize

    expand_pow = create_expand_pow_optimization(8)
    exprs = list(exprs)
    repl, reduced = sp.cse(exprs, symbols=sp.numbered_symbols("t"), optimizations="basic")
    lines = []
    for sym, val in repl:
        lines.append(f"{indent}const double {sym} = "
                     f"{sp.ccode(optimize(val, [expand_pow]), standard='C99')};")
    for name, val in zip(outs, reduced, strict=True):
        lines.append(f"{indent}{name} = {sp.ccode(optimize(val, [expand_pow]), standard='C99')};")
    return "\n".join(lines)


def _c_subs() -> dict[sp.Symbol, sp.Symbol]:
    return {M11: sp.Symbol("m11"), M12: sp.Symbol("m12"), M21: sp.Symbol("m21"),
            M22: sp.Symbol("m22"), S: sp.Symbol("sphi"), C: sp.Symbol("cphi"),
            X: sp.Symbol("X"), Y: sp.Symbol("Y"), ZR: sp.Symbol("Z"), MU: sp.Symbol("K3")}


def _c_unpack(exprs: Iterable[sp.Expr]) -> str:
    """Declarations of the parameters used by ``exprs`` (unused ones are not declared,
    so that -Wall -Wextra -Werror passes)."""
    used = set().union(*(sp.sympify(e).free_symbols for e in exprs))
    lines = []
    for i, name in enumerate(C_PARAMS):
        if sp.Symbol(name) in used:
            lines.append(f"    const double {name} = p[{i}];")
    if not lines:
        lines.append("    (void)p;")
    return "\n".join(lines)


def emit_c_second_order(prefix: str = "ng_avg2_") -> str:
    """C99 source (only math.h) for the pole-regular second-order scheme.

    Functions (p = {m11, m12, m21, m22, sin(phi), cos(phi)}, all dimensionless):

    * ``double <prefix>omega(const double p[6], double K3)``: Omega(K3), rad per unit tau;
    * ``double <prefix>w(const double p[6], double K3)``: W(K3), per unit tau;
    * ``void <prefix>rate(p, const double K[3], double dK[3])``:
      K' = Omega z x K + W K x (z x K);
    * ``void <prefix>u1_earth(p, const double Kt[3], double U[3])`` and ``..u2_earth``:
      U~1, U~2 at the Earth-frame axis Kt = R3(-tau) K (|Kt| = 1; the polynomials are
      reduced with Kt1^2 + Kt2^2 = 1 - Kt3^2);
    * ``void <prefix>periodic(p, const double K[3], double tau, double U1[3], double U2[3])``:
      U1(K, tau), U2(K, tau) in the inertial frame;
    * ``void <prefix>axis(p, const double K[3], double tau, int order, double k[3])``:
      k = (K + U1 [+ U2 if order >= 2]) / |.|.

    Generated with sympy's cse and ccode (C99); integer powers are expanded to products.
    """
    sub = _c_subs()
    poly = averaged_polynomials()
    ef = earth_frame()
    p = prefix
    omega = poly["Omega"].subs(sub)
    w = poly["W"].subs(sub)
    src = [
        "/* Generated by tools/derive_averaging.py (emit_c_second_order); do not edit.",
        " * Second-order averaging (zero-mean) of dk/dtau = m(k, tau), pole-regular vector form:",
        " *   K' = Omega(K3) z x K + W(K3) K x (z x K),",
        " *   k  = (K + U1(K, tau) + U2(K, tau)) / |K + U1 + U2|,",
        " *   U(K, tau) = R3(tau) U~(R3(-tau) K).",
        " * p[6] = {m11, m12, m21, m22, sin(latitude), cos(latitude)} (dimensionless). */",
        "#include <math.h>",
        "",
        f"double {p}omega(const double p[6], double K3);",
        f"double {p}w(const double p[6], double K3);",
        f"void {p}rate(const double p[6], const double K[3], double dK[3]);",
        f"void {p}u1_earth(const double p[6], const double Kt[3], double U[3]);",
        f"void {p}u2_earth(const double p[6], const double Kt[3], double U[3]);",
        f"void {p}periodic(const double p[6], const double K[3], double tau, "
        "double U1[3], double U2[3]);",
        f"void {p}axis(const double p[6], const double K[3], double tau, int order, "
        "double k[3]);",
        "",
    ]
    for name, expr in (("omega", omega), ("w", w)):
        src += [
            f"double {p}{name}(const double p[6], double K3)",
            "{",
            _c_unpack([expr]),
            "    double r;",
            _c_block([expr], ["r"]),
            "    return r;",
            "}",
            "",
        ]
    src += [
        f"void {p}rate(const double p[6], const double K[3], double dK[3])",
        "{",
        f"    const double om = {p}omega(p, K[2]), ww = {p}w(p, K[2]);",
        "    /* z x K = (-K2, K1, 0); K x (z x K) = z |K|^2 - K K3 */",
        "    const double kk = K[0] * K[0] + K[1] * K[1] + K[2] * K[2];",
        "    dK[0] = -om * K[1] - ww * K[0] * K[2];",
        "    dK[1] = om * K[0] - ww * K[1] * K[2];",
        "    dK[2] = ww * (kk - K[2] * K[2]);",
        "}",
        "",
    ]
    for name in ("U1", "U2"):
        exprs = [e.subs(sub) for e in ef[name]]
        src += [
            f"void {p}{name.lower()}_earth(const double p[6], const double Kt[3], double U[3])",
            "{",
            _c_unpack(exprs),
            "    const double X = Kt[0], Y = Kt[1], Z = Kt[2];",
            _c_block(exprs, ["U[0]", "U[1]", "U[2]"]),
            "}",
            "",
        ]
    src += [
        f"void {p}periodic(const double p[6], const double K[3], double tau, "
        "double U1[3], double U2[3])",
        "{",
        "    const double ct = cos(tau), st = sin(tau);",
        "    double Kt[3], a[3], b[3];",
        "    Kt[0] = ct * K[0] + st * K[1];",
        "    Kt[1] = -st * K[0] + ct * K[1];",
        "    Kt[2] = K[2];",
        f"    {p}u1_earth(p, Kt, a);",
        f"    {p}u2_earth(p, Kt, b);",
        "    U1[0] = ct * a[0] - st * a[1];",
        "    U1[1] = st * a[0] + ct * a[1];",
        "    U1[2] = a[2];",
        "    U2[0] = ct * b[0] - st * b[1];",
        "    U2[1] = st * b[0] + ct * b[1];",
        "    U2[2] = b[2];",
        "}",
        "",
        f"void {p}axis(const double p[6], const double K[3], double tau, int order, "
        "double k[3])",
        "{",
        "    double U1[3], U2[3], n;",
        "    int i;",
        f"    {p}periodic(p, K, tau, U1, U2);",
        "    for (i = 0; i < 3; ++i) {",
        "        k[i] = K[i] + U1[i] + (order >= 2 ? U2[i] : 0.0);",
        "    }",
        "    n = sqrt(k[0] * k[0] + k[1] * k[1] + k[2] * k[2]);",
        "    for (i = 0; i < 3; ++i) {",
        "        k[i] /= n;",
        "    }",
        "}",
        "",
    ]
    return "\n".join(src)


# ---------------------------------------------------------------------------
# script
# ---------------------------------------------------------------------------

def _print_pair(label: str, pair: Pair) -> None:
    for name, f in zip(("mu", "sigma"), pair, strict=True):
        print(f"  {label}[{name}] (harmonics {sorted(harmonics(f))}):")
        print("    ", sp.factor_terms(sp.collect(to_real(f), [M11, M12, M21, M22])))


def main() -> int:
    fo = first_order()
    print("A1 = <F>:")
    for name, f in zip(("mu", "sigma"), fo["A1"], strict=True):
        print(f"  {name}:", sp.factor(to_real(f)))
    pm, ps = printed_first_approximation()
    print("  equals (3.1):", is_zero(to_real(fo["A1"][0]) - pm) and
          is_zero(to_real(fo["A1"][1]) - ps))
    _print_pair("u1 zero-mean", fo["u1"])
    pu, pv = printed_u1_from_zero()
    ok = (f_is_zero(f_sub(fo["u1_from_zero"][0], trig_to_fourier(pu)))
          and f_is_zero(f_sub(fo["u1_from_zero"][1], trig_to_fourier(pv))))
    print("  from-zero u1 equals (3.4):", ok)
    poly = averaged_polynomials()
    print("A2 (zero-mean):")
    print("  mu':   ", sp.factor(poly["A2_mu"]))
    print("  sigma':", sp.collect(poly["A2_sigma"], [M11, M12, M21, M22]))
    dmu, dsig = printed_second_order()
    dm = sp.expand(poly["A1_mu"] + poly["A2_mu"] - dmu)
    ds = sp.expand(poly["A1_sigma"] + poly["A2_sigma"] - dsig)
    print("  second-order.md mu' discrepancy:   ", sp.factor(canon(dm)))
    print("  second-order.md sigma' discrepancy:", sp.factor(canon(ds)))
    print("W =", sp.collect(poly["W"], MU))
    print("Omega =", sp.collect(poly["Omega"], MU))
    so = second_order()
    for i, name in enumerate(("mu", "sigma")):
        ks = sorted({abs(k) for _n, k in so["A2_from_zero"][i]})
        print(f"A2 from-zero variant [{name}]: harmonics of sigma-bar {ks} (zero-mean: [0])")
    print("u2 zero-mean harmonics of theta:", [sorted(harmonics(x)) for x in so["u2"]])
    ef = earth_frame()
    for name in ("U1", "U2"):
        degs = [sp.Poly(e, X, Y, ZR).total_degree() for e in ef[name]]
        terms = [len(sp.Add.make_args(e)) for e in ef[name]]
        print(f"{name}~(K~): polynomial, total degrees {degs}, terms {terms}")
    cv = chart_vector_terms()
    print("tau-mean of Dk u2 + D2k[u1,u1]/2 (chart minus vector averaged variable), "
          "powers of nu in its coefficients:",
          sorted({int(t.as_powers_dict().get(NU, 0)) for f in cv["mean_shift"]
                  for v in f.values() for t in sp.Add.make_args(v)}))
    print(f"C source: {len(emit_c_second_order().splitlines())} lines")
    return 0


if __name__ == "__main__":
    sys.exit(main())
