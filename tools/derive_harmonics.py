"""Sympy derivation behind harmonic_terms.h/.c (harmonics.md); rerun it to print or check them.

The first approximation with the higher harmonics of harmonics.md.

Run ``python tools/derive_harmonics.py`` to print the results; import it for the
expressions (``tests/test_harmonics.py`` does) or the C99 code (:func:`emit_c_first`,
written to ``fmu_src/core/harmonic_terms.[ch]`` by ``tools/gen_harmonic_terms_c.py``).

The torque (harmonics.md) is dk/dtau = A(c)(up x k) + B(c)(up - c k), c = k.up,
A = sum_j alpha_j U_{j-1}(c), B = sum_j beta_j U_{j-1}(c), alpha_j = (-1)^(j+1) m_1j,
beta_j = (-1)^(j+1) m_2j. With k = (nu cos sigma, nu sin sigma, mu), theta = tau - sigma,
c = mu s + nu C cos theta (s, C = sin, cos of the latitude) and on the unit sphere::

    mu'    = -A(c) C nu sin(theta) + B(c)(s - c mu)
    sigma' = (A(c)(s - c mu) + B(c) C nu sin(theta)) / nu^2

The theta-average at frozen (mu, sigma): the sin(theta) terms are odd in theta and drop
out (the conservative part moves sigma only, the non-conservative part mu only), so with
P_j(mu) = <U_{j-1}(c)(s - c mu)> = (1 - mu^2) Q_j(mu)::

    mu-bar'    = F(mu) = (1 - mu^2) b(mu),  b = sum_j beta_j Q_j   (degree <= N - 1)
    sigma-bar' = G(mu) = sum_j alpha_j Q_j                          (degree <= N - 1)

For N = 2: Q_1 = s, Q_2 = (3 s^2 - 1) mu, i.e. (3.1).
"""

from __future__ import annotations

import functools
import sys

import sympy as sp

MU = sp.Symbol("mu", real=True)
NU = sp.Symbol("nu", positive=True)
S, C = sp.symbols("s c", real=True)  # sin, cos of the latitude
E = sp.Symbol("E")  # exp(i theta)
THETA, SIGMA = sp.symbols("theta sigma", real=True)  # tau - sigma-bar, sigma-bar
N_HARMONICS = 6
M1 = sp.symbols("m11:17", real=True)  # m11 ... m16
M2 = sp.symbols("m21:27", real=True)  # m21 ... m26

COS_THETA = (E + 1 / E) / 2
SIN_THETA = (E - 1 / E) / (2 * sp.I)


def _reduce(expr: sp.Expr) -> sp.Expr:
    """Expand with nu^2 -> 1 - mu^2 and c^2 -> 1 - s^2."""
    out = []
    for term in sp.Add.make_args(sp.expand(expr)):
        pw = term.as_powers_dict()
        p, q = int(pw.get(NU, 0)), int(pw.get(C, 0))
        t = term
        if p >= 2:
            t = t / NU ** (2 * (p // 2)) * (1 - MU**2) ** (p // 2)
        if q >= 2:
            t = t / C ** (2 * (q // 2)) * (1 - S**2) ** (q // 2)
        out.append(t)
    return sp.expand(sp.Add(*out))


def _mean(expr: sp.Expr) -> sp.Expr:
    """theta-average of a Laurent polynomial in E: its E^0 part."""
    expr = sp.expand(expr)
    return sp.Add(*(t for t in sp.Add.make_args(expr) if not t.has(E)))


def cos_gamma() -> sp.Expr:
    """c = k.up = mu s + nu C cos(theta)."""
    return MU * S + NU * C * COS_THETA


def alternating(m: tuple[sp.Symbol, ...]) -> list[sp.Expr]:
    """(-1)^(j+1) m_ij, j = 1 ... N (the convention of harmonics.md)."""
    return [(-1) ** j * m[j] for j in range(len(m))]


def factor_a(c: sp.Expr, m1: tuple[sp.Symbol, ...] = M1) -> sp.Expr:
    """A(c) = sum_j (-1)^(j+1) m_1j U_{j-1}(c)."""
    return sum((a * sp.chebyshevu(j, c) for j, a in enumerate(alternating(m1))), sp.Integer(0))


def factor_b(c: sp.Expr, m2: tuple[sp.Symbol, ...] = M2) -> sp.Expr:
    """B(c) = sum_j (-1)^(j+1) m_2j U_{j-1}(c)."""
    return sum((b * sp.chebyshevu(j, c) for j, b in enumerate(alternating(m2))), sp.Integer(0))


def rates(n: int = N_HARMONICS) -> tuple[sp.Expr, sp.Expr]:
    """(mu', nu^2 sigma') of the unit-sphere torque with n harmonics, in E."""
    c = cos_gamma()
    a, b = factor_a(c, M1[:n]), factor_b(c, M2[:n])
    dmu = -a * C * NU * SIN_THETA + b * (S - c * MU)
    nu2_dsigma = a * (S - c * MU) + b * C * NU * SIN_THETA
    return dmu, nu2_dsigma


@functools.cache
def q_polynomials() -> tuple[sp.Expr, ...]:
    """Q_j(mu; s), j = 1 ... N: P_j = <U_{j-1}(c)(s - c mu)> = (1 - mu^2) Q_j."""
    c = cos_gamma()
    out = []
    for j in range(1, N_HARMONICS + 1):
        p = _reduce(_mean(sp.chebyshevu(j - 1, c) * (S - c * MU)))
        if p.has(NU) or p.has(C):
            raise ValueError(f"P_{j} is not a polynomial in mu, s")
        q, r = sp.div(sp.Poly(p, MU), sp.Poly(1 - MU**2, MU))
        if not r.is_zero:
            raise ValueError(f"P_{j} has no factor 1 - mu^2")
        out.append(sp.expand(q.as_expr()))
    return tuple(out)


@functools.cache
def averaged(n: int = N_HARMONICS) -> tuple[sp.Expr, sp.Expr]:
    """(F, G): mu-bar' = F(mu), sigma-bar' = G(mu) with n harmonics."""
    q = q_polynomials()
    b = sum((beta * q[j] for j, beta in enumerate(alternating(M2[:n]))), sp.Integer(0))
    g = sum((alpha * q[j] for j, alpha in enumerate(alternating(M1[:n]))), sp.Integer(0))
    return sp.expand((1 - MU**2) * b), sp.expand(g)


@functools.cache
def averaged_by_definition(n: int = N_HARMONICS) -> tuple[sp.Expr, sp.Expr]:
    """(F, G) straight from the theta-average of the rates (no Q_j): the check of
    :func:`averaged`."""
    dmu, nu2_dsigma = rates(n)
    f = _reduce(_mean(dmu))
    g_nu2 = _reduce(_mean(nu2_dsigma))
    q, r = sp.div(sp.Poly(g_nu2, MU), sp.Poly(1 - MU**2, MU))
    if not r.is_zero:
        raise ValueError("nu^2 sigma-bar' has no factor 1 - mu^2")
    return f, sp.expand(q.as_expr())


@functools.cache
def chart_fourier(n: int = N_HARMONICS) -> tuple[dict[int, tuple[sp.Expr, sp.Expr]], ...]:
    """The theta-Fourier coefficients of mu' and of nu^2 sigma' (n harmonics):
    rate = <rate> + sum_h (a_h cos(h theta) + b_h sin(h theta)), h = 1 ... n + 1, as
    ({h: (a_h, b_h)} for mu', {h: (a_h, b_h)} for nu^2 sigma'); polynomials in mu, nu, s, c
    (nu^2 = 1 - mu^2 and c^2 = 1 - s^2 reduced)."""
    out = []
    for rate in rates(n):
        rate = sp.expand(rate)
        coeff: dict[int, sp.Expr] = {}
        for term in sp.Add.make_args(rate):
            h = int(term.as_powers_dict().get(E, 0))
            coeff[h] = coeff.get(h, sp.Integer(0)) + term / E**h
        series = {}
        for h in range(1, n + 2):
            plus, minus = coeff.get(h, sp.Integer(0)), coeff.get(-h, sp.Integer(0))
            a, b = _reduce(plus + minus), _reduce(sp.I * (plus - minus))
            if a.has(sp.I) or b.has(sp.I):
                raise ValueError("complex Fourier coefficient")
            if a != 0 or b != 0:
                series[h] = (a, b)
        out.append(series)
    return tuple(out)


def periodic_from_zero(n: int = N_HARMONICS) -> tuple[sp.Expr, sp.Expr]:
    """(u, v) of the improved first approximation with n harmonics, the construction of
    (3.4): integrals from 0 of the oscillating parts at frozen mu-bar, sigma-bar, in
    theta = tau - sigma-bar and sigma-bar (symbols THETA, SIGMA); v = (nu^2 sigma' part)/nu^2."""
    out = []
    for series in chart_fourier(n):
        total = sp.Integer(0)
        for h, (a, b) in series.items():
            total += (a * (sp.sin(h * THETA) + sp.sin(h * SIGMA))
                      + b * (sp.cos(h * SIGMA) - sp.cos(h * THETA))) / h
        out.append(total)
    return out[0], out[1] / NU**2


#: degree in mu of the Fourier coefficients of chart_fourier (nu^(h mod 2) times a polynomial)
PERIODIC_DEGREE = N_HARMONICS + 1
#: the highest h with a non-zero Fourier coefficient (chart_fourier has n + 1 slots)
PERIODIC_HARMONICS = N_HARMONICS


def periodic_polynomials() -> list[tuple[int, int, int, list[sp.Expr]]]:
    """The Fourier coefficients of :func:`chart_fourier` as polynomials in mu: for row (0: mu',
    1: nu^2 sigma'), part (0: a_h, 1: b_h) and h = 1 ... PERIODIC_HARMONICS, the coefficients
    of mu^0 ... mu^PERIODIC_DEGREE of a_h / nu^(h mod 2) (odd h carry the factor nu, even h
    none; a ValueError otherwise)."""
    out = []
    for row, series in enumerate(chart_fourier()):
        if max(series) > PERIODIC_HARMONICS:
            raise ValueError(f"a Fourier coefficient above h = {PERIODIC_HARMONICS}")
        for part in (0, 1):
            for h in range(1, PERIODIC_HARMONICS + 1):
                expr = series.get(h, (sp.Integer(0), sp.Integer(0)))[part]
                expr = sp.expand(expr / NU ** (h % 2))
                if expr.has(NU):
                    raise ValueError(f"row {row}, h = {h}: not nu^(h mod 2) times a polynomial")
                coeffs = sp.Poly(expr, MU).all_coeffs()[::-1] if expr != 0 else [sp.Integer(0)]
                if len(coeffs) > PERIODIC_DEGREE + 1:
                    raise ValueError(f"row {row}, h = {h}: degree above {PERIODIC_DEGREE}")
                coeffs += [sp.Integer(0)] * (PERIODIC_DEGREE + 1 - len(coeffs))
                out.append((row, part, h, coeffs))
    return out


def emit_c_periodic(prefix: str = "ng_harm_") -> str:
    """C99 source of ``void <prefix>periodic_poly(const double m1[6], const double m2[6],
    double s, double c, double p[2][2][NG_HARM_PERIODIC_H][NG_HARM_PERIODIC_DEGREE + 1])``:
    p[row][part][h - 1][d] is the coefficient of mu^d of a_h (part 0) or b_h (part 1) of
    cos(h theta), sin(h theta) in mu' (row 0) and nu^2 sigma' (row 1), per unit tau, divided
    by nu for odd h (:func:`periodic_polynomials`)."""
    names = {**{M1[j]: sp.Symbol(f"m1[{j}]") for j in range(N_HARMONICS)},
             **{M2[j]: sp.Symbol(f"m2[{j}]") for j in range(N_HARMONICS)},
             S: sp.Symbol("s"), C: sp.Symbol("c")}
    exprs, outs = [], []
    for row, part, h, coeffs in periodic_polynomials():
        for d, cf in enumerate(coeffs):
            exprs.append(sp.expand(cf).subs(names, simultaneous=True))
            outs.append(f"p[{row}][{part}][{h - 1}][{d}]")
    return _c_function(f"void {prefix}periodic_poly(const double m1[6], const double m2[6], "
                       "double s, double c, "
                       "double p[2][2][NG_HARM_PERIODIC_H][NG_HARM_PERIODIC_DEGREE + 1])",
                       exprs, outs)


def _c_function(signature: str, exprs: list, outs: list[str]) -> str:
    """A C function of ``signature`` that sets each of ``outs`` to its expression of
    ``exprs``, common subexpressions shared as ``const double t<i>``."""
    from sympy.codegen.rewriting import create_expand_pow_optimization, optimize

    expand_pow = create_expand_pow_optimization(8)
    repl, reduced = sp.cse(exprs, symbols=sp.numbered_symbols("t"))
    lines = ["", signature, "{"]
    for sym, val in repl:
        lines.append(f"    const double {sym} = "
                     f"{sp.ccode(optimize(val, [expand_pow]), standard='C99')};")
    for name, val in zip(outs, reduced, strict=True):
        lines.append(f"    {name} = {sp.ccode(optimize(val, [expand_pow]), standard='C99')};")
    lines += ["}", ""]
    return "\n".join(lines)


def _derive_averaging():
    """tools/derive_averaging.py (the two-harmonic derivation), shared if loaded."""
    import importlib.util
    from pathlib import Path

    name = "derive_averaging"
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, Path(__file__).with_name(f"{name}.py"))
    if spec is None or spec.loader is None:
        raise ImportError("cannot load tools/derive_averaging.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


@functools.cache
def vector_torque(n: int) -> tuple[sp.Expr, sp.Expr, sp.Expr]:
    """The torque A(c)(up x k) + B(c)(up - c k) with n harmonics for k in R^3, as its
    components (w, wb, z) = (m_x + i m_y, m_x - i m_y, m_z): polynomials in derive_averaging's
    w = k1 + i k2, wb = k1 - i k2, z = k3 and T = exp(i tau) (up = (C cos tau, C sin tau, s))."""
    da = _derive_averaging()
    x, y = (da.W_ + da.WB) / 2, (da.W_ - da.WB) / (2 * sp.I)
    k = sp.Matrix([x, y, da.Z])
    up = sp.Matrix([da.C * (da.T + 1 / da.T) / 2, da.C * (da.T - 1 / da.T) / (2 * sp.I), da.S])
    c = k.dot(up)
    a = factor_a(c, M1[:n]).subs({S: da.S, C: da.C})
    b = factor_b(c, M2[:n]).subs({S: da.S, C: da.C})
    m = a * up.cross(k) + b * (up - k * c)
    return (sp.expand(m[0] + sp.I * m[1]), sp.expand(m[0] - sp.I * m[1]), sp.expand(m[2]))


#: degree in k of the torque with six harmonics (B(c) c k: N - 1 + 2)
TORQUE_DEGREE = N_HARMONICS + 1


def monomial_index(a: int, b: int, c: int) -> int:
    """Position of w^a wb^b z^c among the monomials in (w, wb, z) ordered by total degree
    d = a + b + c, then by a, then by b (the layout of harmonic_second.c's hs_index)."""
    d = a + b + c
    return d * (d + 1) * (d + 2) // 6 + a * (d + 1) - a * (a - 1) // 2 + b


def earth_torque(n: int = N_HARMONICS) -> tuple[dict[tuple[int, int, int], sp.Expr], ...]:
    """The torque at tau = 0 (Earth-fixed frame: m(k, tau) = R3(tau) m(R3(-tau) k, 0)), per
    component (w, wb, z): {(a, b, c): coefficient of w^a wb^b z^c}, complex coefficients
    linear in m1j, m2j with powers of s, c (derive_averaging's S, C) as factors."""
    da = _derive_averaging()
    out = []
    for comp in vector_torque(n):
        poly = sp.Poly(sp.expand(comp.subs(da.T, 1)), da.W_, da.WB, da.Z)
        out.append({mon: sp.expand(cf) for mon, cf in poly.terms() if sp.expand(cf) != 0})
    return tuple(out)


def emit_c_torque(prefix: str = "ng_harm_") -> str:
    """C99 source of ``void <prefix>torque(const double m1[6], const double m2[6], double s,
    double c, double re[3][NG_HARM_TORQUE_NCOEF], double im[3][NG_HARM_TORQUE_NCOEF])``: the
    torque with six harmonics at tau = 0 as polynomials in (w, wb, z), components
    (w, wb, z) in rows 0, 1, 2, the coefficient of w^a wb^b z^c at monomial_index(a, b, c)
    (real and imaginary parts; per unit tau). Entries not written are zero: the caller
    clears the arrays."""
    da = _derive_averaging()
    names = {**{M1[j]: sp.Symbol(f"m1[{j}]") for j in range(N_HARMONICS)},
             **{M2[j]: sp.Symbol(f"m2[{j}]") for j in range(N_HARMONICS)},
             da.S: sp.Symbol("s"), da.C: sp.Symbol("c")}
    exprs, outs = [], []
    for row, comp in enumerate(earth_torque()):
        for mon in sorted(comp, key=lambda m: monomial_index(*m)):
            value = sp.expand(comp[mon])  # real symbols: re, im are polynomial
            idx = monomial_index(*mon)
            for part, name in ((sp.re(value), "re"), (sp.im(value), "im")):
                part = sp.expand(part)
                if part != 0:
                    exprs.append(part.subs(names, simultaneous=True))
                    outs.append(f"{name}[{row}][{idx}]")
    return _c_function(f"void {prefix}torque(const double m1[6], const double m2[6], "
                       "double s, double c, double re[3][NG_HARM_TORQUE_NCOEF], "
                       "double im[3][NG_HARM_TORQUE_NCOEF])", exprs, outs)


@functools.cache
def vector_earth_frame(n: int) -> dict[str, tuple[sp.Expr, sp.Expr, sp.Expr]]:
    """U~1, U~2 of the second-order vector averaging (derive_averaging's construction:
    zero-mean, K' = <m> + <Dm U1>, U(K, tau) = R3(tau) U~(R3(-tau) K)) for the torque
    A(c)(up x k) + B(c)(up - c k) with n harmonics; real polynomials in the Earth-frame
    axis (X, Y, Z), reduced on the unit sphere. Cost grows fast with n (n = 3: ~1 min)."""
    da = _derive_averaging()
    torque = tuple(da._vsplit(cp) for cp in vector_torque(n))
    a1 = da._vmean(torque)
    u1 = da._vint(torque)
    u2 = da._vint(da._vsub(da._vapply(torque, u1), da._vapply(u1, a1)))
    out = {}
    for name, field in (("U1", u1), ("U2", u2)):
        comps = []
        for idx, shift in ((0, 1), (1, -1), (2, 0)):
            e = da._vexpr(field[idx])
            e = sp.expand(e.subs({da.W_: da.T * da.W_, da.WB: da.WB / da.T}, simultaneous=True)
                          / da.T**shift)
            if e.has(da.T):
                raise ValueError(f"{name}: not equivariant")
            comps.append(da._sphere_reduce(e))
        uw, uwb, uz = comps
        real = {da.W_: da.X + sp.I * da.Y, da.WB: da.X - sp.I * da.Y, da.Z: da.ZR}
        out[name] = (sp.expand(((uw + uwb) / 2).subs(real, simultaneous=True)),
                     sp.expand(((uw - uwb) / (2 * sp.I)).subs(real, simultaneous=True)),
                     sp.expand(uz.subs(real, simultaneous=True)))
    return out


Monomials = dict[tuple[int, int, int], sp.Expr]


def _tau_harmonic(row: int, mon: tuple[int, int, int]) -> int:
    """The power n of T = exp(i tau) that w^a wb^b z^c carries in component row (0 w, 1 wb,
    2 z) of an equivariant field: n = r - a + b, r = 1, -1, 0."""
    return (1, -1, 0)[row] - mon[0] + mon[1]


def _apply_monomials(f: tuple[Monomials, ...], g: tuple[Monomials, ...]) -> tuple[Monomials, ...]:
    """(D f) g at T = 1, D the Jacobian in (w, wb, z) (derive_averaging._vapply)."""
    out: list[Monomials] = []
    for fi in f:
        acc: dict[tuple[int, int, int], sp.Expr] = {}
        for mon, cf in fi.items():
            for v in range(3):
                if mon[v] == 0:
                    continue
                dm = tuple(e - (i == v) for i, e in enumerate(mon))
                for gm, gc in g[v].items():
                    key = (dm[0] + gm[0], dm[1] + gm[1], dm[2] + gm[2])
                    acc[key] = acc.get(key, sp.Integer(0)) + mon[v] * cf * gc
        out.append({k: v for k, v in ((k, sp.expand(v)) for k, v in acc.items()) if v != 0})
    return tuple(out)


def _on_sphere(f: Monomials) -> dict[tuple[int, int], sp.Expr]:
    """w^a wb^b z^c -> w^(a-b) (1 - z^2)^min(a,b) z^c: {(a - b, power of z): coefficient}
    (w^k read as wb^|k| for k < 0), the layout of harmonic_second.c."""
    out: dict[tuple[int, int], sp.Expr] = {}
    zz = sp.Symbol("zz")
    for (a, b, c), cf in f.items():
        j = min(a, b)
        for (k,), coeff in sp.Poly(sp.expand((1 - zz**2) ** j * zz**c), zz).terms():
            out[(a - b, k)] = out.get((a - b, k), sp.Integer(0)) + coeff * cf
    return {k: v for k, v in ((k, sp.expand(v)) for k, v in out.items()) if v != 0}


@functools.cache
def earth_construction(n: int) -> dict[str, object]:
    """harmonic_second.c's construction in sympy (its exact twin): from earth_torque(n),
    A1 = the n = 0 monomials, U1 = the others / (i n), I = Dm U1 - DU1 A1, A2 = <I>,
    U2 = (I - A2) / (i n), all at T = 1 (the Earth frame, by equivariance). Returns
    ``U`` = U~1 + U~2 and ``A`` = A1 + A2 per component (w, wb, z) as monomials in
    (w, wb, z), and the polynomials ``Omega`` = Im P, ``W`` = Q / (1 - mu^2) in MU, where
    the w-component of A is w P(z) and its z-component Q(z) on the unit sphere."""
    m = earth_torque(n)

    def split(f: tuple[Monomials, ...], mean: bool) -> tuple[Monomials, ...]:
        out = []
        for row, fi in enumerate(f):
            part = {}
            for mon, cf in fi.items():
                h = _tau_harmonic(row, mon)
                if mean and h == 0:
                    part[mon] = cf
                elif not mean and h != 0:
                    part[mon] = sp.expand(cf / (sp.I * h))
            out.append(part)
        return tuple(out)

    a1, u1 = split(m, True), split(m, False)
    dmu = _apply_monomials(m, u1)
    dua = _apply_monomials(u1, a1)
    integrand = tuple({k: v for k, v in ((k, sp.expand(x.get(k, 0) - y.get(k, 0)))
                                         for k in set(x) | set(y)) if v != 0}
                      for x, y in zip(dmu, dua, strict=True))
    a2, u2 = split(integrand, True), split(integrand, False)

    def total(x: tuple[Monomials, ...], y: tuple[Monomials, ...]) -> tuple[Monomials, ...]:
        return tuple({k: sp.expand(xi.get(k, 0) + yi.get(k, 0)) for k in set(xi) | set(yi)}
                     for xi, yi in zip(x, y, strict=True))

    u, a = total(u1, u2), total(a1, a2)
    pw = _on_sphere(a[0])
    qz = _on_sphere(a[2])
    if set(k for k, _p in pw) - {1} or set(k for k, _p in qz) - {0}:
        raise ValueError("averaged field not of the form Omega z x K + W K x (z x K)")
    p_poly = sum((cf * MU**k for (_s, k), cf in pw.items()), sp.Integer(0))
    q_poly = sp.expand(sum((cf * MU**k for (_s, k), cf in qz.items()), sp.Integer(0)))
    omega = sp.expand(sp.im(sp.expand(p_poly)))
    w, rest = sp.div(sp.Poly(sp.re(q_poly), MU), sp.Poly(1 - MU**2, MU))
    return {"U": u, "A": a, "Omega": omega, "W": sp.expand(w.as_expr()),
            "W_remainder": sp.expand(rest.as_expr())}


def emit_c_first(prefix: str = "ng_harm_") -> str:
    """C99 source of ``void <prefix>averaged(const double m1[6], const double m2[6],
    double s, double b[6], double g[6])``: the coefficients of mu^0 ... mu^5 of b(mu) and
    G(mu) (per unit tau; F = (1 - mu^2) b) for the coefficients m1 = m11..m16,
    m2 = m21..m26 and s = sin(latitude)."""
    _f, g = averaged()
    b = sp.expand(sp.cancel(_f / (1 - MU**2)))
    names = {**{M1[j]: sp.Symbol(f"m1[{j}]") for j in range(N_HARMONICS)},
             **{M2[j]: sp.Symbol(f"m2[{j}]") for j in range(N_HARMONICS)}, S: sp.Symbol("s")}
    exprs = []
    outs = []
    for label, poly in (("b", b), ("g", g)):
        coeffs = sp.Poly(poly, MU).all_coeffs()[::-1]
        coeffs += [sp.Integer(0)] * (N_HARMONICS - len(coeffs))
        for d, cf in enumerate(coeffs):
            exprs.append(sp.expand(cf).subs(names, simultaneous=True))
            outs.append(f"{label}[{d}]")
    header = [
        "/* Generated by tools/derive_harmonics.py (emit_c_first); do not edit.",
        " * First approximation with the harmonics of harmonics.md: mu-bar' = (1 - mu^2) b(mu),",
        " * sigma-bar' = G(mu); b[d], g[d] are the coefficients of mu^d (per unit tau).",
        " * m1 = {m11 ... m16}, m2 = {m21 ... m26} (dimensionless), s = sin(latitude). */",
        '#include "harmonic_terms.h"',
    ]
    averaged_c = _c_function(f"void {prefix}averaged(const double m1[6], const double m2[6], "
                             "double s, double b[6], double g[6])", exprs, outs)
    return ("\n".join(header) + "\n" + averaged_c + emit_c_periodic(prefix)
            + emit_c_torque(prefix))


def emit_h_first(prefix: str = "ng_harm_") -> str:
    """The header of :func:`emit_c_first`."""
    return "\n".join([
        "/* Generated by tools/derive_harmonics.py (emit_h_first); do not edit. */",
        "#ifndef NGFMU_HARMONIC_TERMS_H",
        "#define NGFMU_HARMONIC_TERMS_H",
        "",
        "/* mu-bar' = (1 - mu^2) sum_d b[d] mu^d, sigma-bar' = sum_d g[d] mu^d (d = 0 ... 5)",
        " * of the first approximation with six harmonics; m1 = m11..m16, m2 = m21..m26,",
        " * s = sin(latitude). */",
        f"void {prefix}averaged(const double m1[6], const double m2[6], double s, "
        "double b[6], double g[6]);",
        "/* mu' = F + sum_h a_h cos(h theta) + b_h sin(h theta) (row 0), likewise nu^2 sigma'",
        " * (row 1), h = 1 ... NG_HARM_PERIODIC_H: a_h (part 0), b_h (part 1) are",
        " * nu^(h mod 2) sum_d p[row][part][h - 1][d] mu^d (d <= NG_HARM_PERIODIC_DEGREE);",
        " * s, c = sin, cos(latitude). */",
        f"#define NG_HARM_PERIODIC_H {PERIODIC_HARMONICS}",
        f"#define NG_HARM_PERIODIC_DEGREE {PERIODIC_DEGREE}",
        f"void {prefix}periodic_poly(const double m1[6], const double m2[6], double s, double c, "
        "double p[2][2][NG_HARM_PERIODIC_H][NG_HARM_PERIODIC_DEGREE + 1]);",
        "/* The torque A(c)(up x k) + B(c)(up - c k) at tau = 0, up = (c, 0, s): for each",
        " * component (w, wb, z) = (m_x + i m_y, m_x - i m_y, m_z) (row) the coefficients of",
        " * w^a wb^b z^c (w = k1 + i k2, wb = k1 - i k2, z = k3, a + b + c <=",
        " * NG_HARM_TORQUE_DEGREE) at",
        " * (d (d + 1) (d + 2))/6 + a (d + 1) - a (a - 1)/2 + b, d = a + b + c (re, im parts;",
        " * only the non-zero ones are written). s, c = sin, cos(latitude). */",
        f"#define NG_HARM_TORQUE_DEGREE {TORQUE_DEGREE}",
        "#define NG_HARM_TORQUE_NCOEF "
        f"{monomial_index(0, 0, TORQUE_DEGREE + 1)}",
        f"void {prefix}torque(const double m1[6], const double m2[6], double s, double c, "
        "double re[3][NG_HARM_TORQUE_NCOEF], double im[3][NG_HARM_TORQUE_NCOEF]);",
        "",
        "#endif /* NGFMU_HARMONIC_TERMS_H */",
        "",
    ])


def main() -> int:
    for j, q in enumerate(q_polynomials(), start=1):
        print(f"Q_{j} =", sp.factor(q))
    f, g = averaged(2)
    print("F (N = 2) =", sp.factor(f))
    print("G (N = 2) =", sp.collect(g, MU))
    return 0


if __name__ == "__main__":
    sys.exit(main())
