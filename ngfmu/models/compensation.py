"""Analytic drift compensation of the non-contact gyroscope: the three prediction methods.

Given the drift coefficients and the initial axis, each method predicts the rotor axis
k(tau) in the inertial frame xi at arbitrary times:

* method 1, the first approximation (3.1) of model.md section 3, in closed form
  (:func:`first_approximation`);
* method 2, the paper's improved first approximation (3.1) + (3.2) + (3.4), exactly as
  printed (:func:`improved_first_approximation`);
* method 3, the second-order (Krylov-Bogolyubov) averaging of second-order.md, zero-mean
  variant, in the pole-regular vector form (:func:`second_order_approximation`).

The formulas are derived and checked with sympy in ``tools/derive_averaging.py`` and
``tests/test_averaging.py``; ``tools/accuracy_table.py`` measures the errors against the
full model. Method 3's periodic terms are evaluated here independently of the sympy
polynomials: by exact FFT quadrature of the averaging integrals at fixed K (m is a
trigonometric polynomial of degree 2 in tau); the C code generated from the sympy
polynomials (``emit_c_second_order``) is tested against this implementation.

Conventions and units
---------------------
* tau = U t is dimensionless time (rad of Earth rotation), U the Earth rate in rad/s
  (:data:`EARTH_RATE`), t in s; one sidereal day is Delta tau = 2 pi.
* Angles (latitude phi, polar distance rho, azimuth sigma) are in rad; mu = cos rho,
  nu = sin rho; k = (nu cos sigma, nu sin sigma, mu) (dimensionless unit vector).
* The drift coefficients m11, m12 (conservative) and m21, m22 (non-conservative) are
  dimensionless (torque / (I Omega U)); rates such as mu', sigma', Omega, W are per unit
  tau (multiply by U for per second).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np
import numpy.typing as npt
from scipy.integrate import solve_ivp

from ngfmu.models import harmonics

__all__ = [
    "EARTH_RATE",
    "CompensatorParameters",
    "FirstApproximation",
    "Prediction",
    "averaged_field",
    "first_approximation",
    "first_approximation_coefficients",
    "improved_first_approximation",
    "limit_mu",
    "mu_star",
    "periodic_terms",
    "predict_axis",
    "regime",
    "second_order_approximation",
    "second_order_rates",
    "tau_from_time",
    "torque",
    "torque_jacobian_apply",
]

#: Default Earth rotation rate U, rad/s (model.md section 1 convention).
EARTH_RATE = 7.292115e-5

_FloatArray = npt.NDArray[np.float64]

#: |atanh(mu)| is limited to this value (nu = 1/cosh z >= 1e-130: the pole to machine
#: precision) so that no exponential overflows.
_Z_MAX = 300.0

#: number of samples per period of the spectral (FFT) averaging; exact for the harmonics
#: <= 4 that occur at second order (aliasing-free for harmonics < _N_SPECTRAL / 2).
_N_SPECTRAL = 16
_N_SPECTRAL_HARMONICS = 32


class ParametersLike(Protocol):
    """Anything with the drift coefficients, the latitude and the initial axis angles."""

    @property
    def m11(self) -> float: ...
    @property
    def m12(self) -> float: ...
    @property
    def m21(self) -> float: ...
    @property
    def m22(self) -> float: ...
    @property
    def latitude(self) -> float: ...
    @property
    def rho0(self) -> float: ...
    @property
    def sigma0(self) -> float: ...


@dataclass(frozen=True)
class CompensatorParameters:
    """Inputs of the compensator (``ngfmu.models.reference.DriftParameters`` works as well).

    Attributes:
        m11: axial mass unbalance coefficient (dimensionless).
        m12: rotor ellipticity coefficient (dimensionless).
        m21: first non-conservative coefficient (dimensionless).
        m22: second non-conservative coefficient (dimensionless).
        latitude: latitude phi of the base, rad.
        rho0: initial polar distance of the axis from xi3, rad, in [0, pi].
        sigma0: initial azimuth of the axis from xi1, rad.
    """

    m11: float = 0.0
    m12: float = 0.0
    m21: float = 0.0
    m22: float = 0.0
    latitude: float = 0.0
    rho0: float = 0.0
    sigma0: float = 0.0


@dataclass(frozen=True)
class FirstApproximation:
    """Solution of (3.1) at the requested times.

    Attributes:
        tau: dimensionless times, shape (n,).
        mu: mu-bar = cos rho-bar, shape (n,).
        nu: nu-bar = sin rho-bar >= 0 (computed without cancellation near the poles).
        sigma: sigma-bar, rad (continuous, not wrapped).
        integral_mu: int_0^tau mu-bar dtau (dimensionless).
    """

    tau: _FloatArray
    mu: _FloatArray
    nu: _FloatArray
    sigma: _FloatArray
    integral_mu: _FloatArray

    @property
    def axis(self) -> _FloatArray:
        """Unit axis (nu cos sigma, nu sin sigma, mu), shape (n, 3)."""
        return _axis(self.mu, self.nu, self.sigma)


@dataclass(frozen=True)
class Prediction:
    """Predicted axis of a compensation method.

    Attributes:
        tau: dimensionless times, shape (n,).
        axis: predicted unit axis k-hat in xi, shape (n, 3).
        mu_bar: averaged mu (cos of the averaged polar distance), shape (n,).
        nu_bar: averaged nu (sin of the averaged polar distance), shape (n,).
        sigma_bar: averaged azimuth, rad (continuous), shape (n,).
    """

    tau: _FloatArray
    axis: _FloatArray
    mu_bar: _FloatArray
    nu_bar: _FloatArray
    sigma_bar: _FloatArray


def tau_from_time(t: npt.ArrayLike, earth_rate: float = EARTH_RATE) -> _FloatArray:
    """tau = U t (dimensionless) for t in s and U = ``earth_rate`` in rad/s."""
    return earth_rate * np.asarray(t, dtype=float)


def _axis(mu: _FloatArray, nu: _FloatArray, sigma: _FloatArray) -> _FloatArray:
    return np.stack([nu * np.cos(sigma), nu * np.sin(sigma), mu], axis=-1)


def _initial_axis(p: ParametersLike) -> _FloatArray:
    s = math.sin(p.rho0)
    return np.array([s * math.cos(p.sigma0), s * math.sin(p.sigma0), math.cos(p.rho0)])


# ---------------------------------------------------------------------------
# method 1: first approximation (3.1) in closed form
# ---------------------------------------------------------------------------


def first_approximation_coefficients(p: ParametersLike) -> tuple[float, float, float, float]:
    """(f1mu, f2mu, f1sigma, f2sigma) of (3.1), per unit tau (dimensionless)."""
    s = math.sin(p.latitude)
    q = 3.0 * s * s - 1.0
    return p.m21 * s, p.m22 * q, p.m11 * s, p.m12 * q


def regime(p: ParametersLike) -> int:
    """Qualitative regime of (3.1) (model.md section 3 table).

    Returns:
        1: the axis tends to the north celestial pole (|f1mu| > |f2mu|, f1mu > 0);
        2: to the south pole (|f1mu| > |f2mu|, f1mu < 0);
        3: to the direction mu* = f1mu/f2mu (|f1mu| < |f2mu|, f2mu > 0);
        4: away from the unstable mu*, to the north pole if mu0 > mu*, to the south pole
           if mu0 < mu* (|f1mu| < |f2mu|, f2mu < 0);
        0: boundary |f1mu| = |f2mu| (including f1mu = f2mu = 0), not covered by the table.

    With higher harmonics (m13 ... m26, harmonics.md): :func:`ngfmu.models.harmonics.regime`.
    """
    if harmonics.has_harmonics(p):
        return harmonics.regime(p)
    f1, f2, _, _ = first_approximation_coefficients(p)
    if abs(f1) > abs(f2):
        return 1 if f1 > 0 else 2
    if abs(f1) < abs(f2):
        return 3 if f2 > 0 else 4
    return 0


def mu_star(p: ParametersLike) -> float | None:
    """Interior equilibrium mu* = f1mu/f2mu of (3.1) (|mu*| < 1), or None if there is none.

    With higher harmonics: the interior equilibrium of the regime (3, 4 or 5), else None."""
    if harmonics.has_harmonics(p):
        return harmonics.mu_star(p) if harmonics.regime(p) in (3, 4, 5) else None
    f1, f2, _, _ = first_approximation_coefficients(p)
    if abs(f1) < abs(f2):
        return f1 / f2
    return None


def limit_mu(p: ParametersLike) -> float:
    """lim mu-bar(tau) for tau -> infinity of (3.1) (cos of the limiting polar distance)."""
    if harmonics.has_harmonics(p):
        return harmonics.limit_mu(p)
    a, b, _, _ = first_approximation_coefficients(p)
    mu0 = math.cos(p.rho0)
    if math.sin(p.rho0) == 0.0 or a - b * mu0 == 0.0:
        return mu0
    ms = mu_star(p)
    if ms is not None and b > 0:
        return ms
    if ms is not None:
        return 1.0 if mu0 > ms else -1.0
    return 1.0 if a > 0 else -1.0


def _log1p_ratio(x: _FloatArray) -> _FloatArray:
    """log1p(x)/x with the limit 1 at x = 0."""
    out = np.ones_like(x)
    nz = x != 0
    out[nz] = np.log1p(x[nz]) / x[nz]
    return out


def _closed_form_mu(a: float, b: float, rho0: float, tau: _FloatArray,
                    ) -> tuple[_FloatArray, _FloatArray, _FloatArray]:
    """Solve mu' = (1 - mu^2)(a - b mu), mu(0) = cos rho0 at the times tau.

    With z = atanh(mu) (mu = tanh z, nu = 1/cosh z, regular up to the poles z = +-inf)
    the equation is z' = g(z) = a - b tanh z, and int dz/g(z) = tau is elementary:

    * |a| < |b|: z* = atanh(a/b) is an equilibrium; with d = z* - z,
      a cosh z - b sinh z = b sinh(d)/cosh z* and
      tau = dz/(a + b) - b E/((b - a)(b + a))       (z0 < z*)
      tau = dz/(a - b) - b E/((b - a)(b + a))       (z0 > z*),
      E = ln((1 - exp(-2|d|))/(1 - exp(-2|d0|))) (via log1p), dz = z - z0 (both terms
      have the same sign: no cancellation); z* = ln((b + a)/(b - a))/2 (accurate as
      |a/b| -> 1); solved by safeguarded Newton in dw = ln(|d|/|d0|) (near an attracting
      z*, |d| ~ exp(-lambda tau): the relation is nearly linear in dw), and
      dz = -sign(d0) |d0| expm1(dw) keeps its relative accuracy for small tau;
    * |a| >= |b|: with p = a - b, q = a + b (same sign),
      tau = dz/q + (b/(pq)) ln((p e^{2z} + q)/(p e^{2z0} + q))  (used if |p| <= |q|)
      tau = dz/p + (b/(pq)) ln((p + q e^{-2z})/(p + q e^{-2z0}))  (otherwise),
      written with log1p(x)/x so that p -> 0 (or q -> 0; |a| = |b| is the algebraic
      approach to a pole) is regular; safeguarded Newton in dz.

    int_0^tau mu dtau follows from mu = (a - z')/b: (a tau - dz)/b when |b| >= |a|/2;
    otherwise from int tanh z dz/g = (b dz + a Lambda)/(a^2 - b^2),
    Lambda = ln((a cosh z - b sinh z)/(a cosh z0 - b sinh z0)) via log1p.
    Negative times use mu(-t; a, b) = mu(t; -a, -b). |z| is capped at 300
    (nu = 1/cosh(300), about 1e-130: the pole to double precision); an axis that reaches
    the cap stays on the pole (int mu then grows as +-tau), one that starts beyond it is
    treated as on the pole. At tau = 0 the initial values are returned exactly.

    Returns:
        (mu, nu, int_0^tau mu) at tau.
    """
    tau = np.asarray(tau, dtype=float)
    if np.any(tau < 0):
        neg = tau < 0
        mu, nu, integral = (np.empty_like(tau) for _ in range(3))
        mu[~neg], nu[~neg], integral[~neg] = _closed_form_mu(a, b, rho0, tau[~neg])
        mu[neg], nu[neg], integral[neg] = _closed_form_mu(-a, -b, rho0, -tau[neg])
        integral[neg] *= -1.0
        return mu, nu, integral
    mu0, nu0 = math.cos(rho0), math.sin(rho0)
    if nu0 < 0.0:
        raise ValueError("rho0 must lie in [0, pi]")
    if nu0 == 0.0 or abs(mu0 / nu0) > math.sinh(_Z_MAX):
        sgn = 1.0 if mu0 > 0 else -1.0
        return np.full_like(tau, sgn), np.full_like(tau, nu0), sgn * tau
    z0 = math.asinh(mu0 / nu0)
    if a - b * math.tanh(z0) == 0.0 or (a == 0.0 and b == 0.0):
        return np.full_like(tau, mu0), np.full_like(tau, nu0), mu0 * tau
    if abs(a) < abs(b):
        dz, t_eff = _solve_interior(a, b, z0, tau)
        integral = (a * t_eff - dz) / b
    else:
        dz, t_eff = _solve_exterior(a, b, z0, tau)
        if abs(b) >= 0.5 * abs(a):
            integral = (a * t_eff - dz) / b
        else:
            integral = _integral_exterior(a, b, z0, dz)
    z = z0 + dz
    zero = tau == 0
    # past the pole cap (|z| = _Z_MAX) the axis is on the pole: mu = +-1 to double precision
    integral = integral + np.sign(z) * (tau - t_eff)
    integral[zero] = 0.0
    mu, nu = np.tanh(z), 1.0 / np.cosh(z)
    mu[zero], nu[zero] = mu0, nu0
    return mu, nu, integral


def _at_cap(z: _FloatArray) -> _FloatArray:
    return np.abs(z) >= _Z_MAX * (1.0 - 1e-12)


def _solve_interior(a: float, b: float, z0: float, tau: _FloatArray,
                    ) -> tuple[_FloatArray, _FloatArray]:
    """(dz, tau_eff): dz = z(tau) - z0, tau >= 0, for |a| < |b| (equilibrium z*), see
    _closed_form_mu; tau_eff = tau except at the pole cap (the time the cap is reached)."""
    zs = 0.5 * math.log((b + a) / (b - a))  # atanh(a/b), accurate for |a/b| -> 1
    d0 = zs - z0
    if d0 == 0.0:
        return np.zeros_like(tau), tau
    sd = 1.0 if d0 > 0 else -1.0
    ad0 = abs(d0)
    den = (b - a) * (b + a)
    lin = 1.0 / (a + b) if sd > 0 else 1.0 / (a - b)
    one_m_x0 = -math.expm1(-2.0 * ad0)  # 1 - exp(-2|d0|)
    log_e0 = math.log(one_m_x0)
    x0 = math.exp(-2.0 * ad0)
    cosh_zs = abs(b) / math.sqrt(den)

    def parts(dw: _FloatArray) -> tuple[_FloatArray, _FloatArray]:
        """|d| and dz for |d| = |d0| exp(dw) (dz with full relative accuracy)."""
        return ad0 * np.exp(dw), -sd * ad0 * np.expm1(dw)

    def phi(dw: _FloatArray) -> tuple[_FloatArray, _FloatArray]:
        ad, dz = parts(dw)
        # E = ln((1 - e^{-2|d|})/(1 - e^{-2|d0|})): log1p form unless |d| -> 0
        with np.errstate(over="ignore"):
            arg = -x0 * np.expm1(-2.0 * ad0 * np.expm1(dw)) / one_m_x0
        far = arg > -0.5
        e = np.where(far, np.log1p(np.where(far, arg, 0.0)),
                     np.log(-np.expm1(-2.0 * np.where(far, 1.0, ad))) - log_e0)
        val = lin * dz - b * e / den
        # dtau/d(dw) = -d/g(z),  g(z) = b sinh(d)/(cosh z* cosh z)
        small = ad < 1e-4
        ratio = np.where(small, 1.0 - ad * ad / 6.0,
                         ad / np.sinh(np.where(small, 1.0, np.minimum(ad, 700.0))))
        der = -ratio * cosh_zs * np.cosh(np.clip(z0 + dz, -700.0, 700.0)) / b
        return val, der

    if b > 0:  # attracting: |d| decreases; |dtau/dw| between kmin and kmax
        kmin = (ad0 / math.sinh(ad0) if ad0 > 1e-8 else 1.0) * cosh_zs / b
        kmax = cosh_zs * max(math.cosh(z0), cosh_zs) / b
        lo = np.maximum(-tau / kmin, -700.0 - math.log(ad0))
        hi = np.maximum(-tau / kmax, lo)
    else:  # repelling: motion to -sd * inf, |dz| between |g0| tau and |g_lim| tau
        g0 = a - b * math.tanh(z0)
        glim = (a - b) if sd < 0 else (a + b)
        room = max(_Z_MAX + sd * z0, 0.0)
        lo = np.log1p(np.minimum(abs(g0) * tau, room) / ad0)
        hi = np.log1p(np.minimum(abs(glim) * tau, room) / ad0)
    dw = _newton(phi, tau, lo, hi)
    dz = parts(dw)[1]
    cap = _at_cap(z0 + dz)
    t_eff = np.where(cap, phi(dw)[0], tau) if np.any(cap) else tau
    return dz, np.minimum(t_eff, tau)


def _g_of_z(p: float, q: float, z: _FloatArray) -> _FloatArray:
    """g(z) = a - b tanh z = (p e^z + q e^-z)/(e^z + e^-z) without overflow."""
    e2 = np.exp(-2.0 * np.abs(z))
    return np.where(z >= 0, (p + q * e2) / (1.0 + e2), (p * e2 + q) / (e2 + 1.0))


def _log_abs(x: float) -> float:
    return math.log(abs(x)) if x != 0.0 else -math.inf


def _solve_exterior(a: float, b: float, z0: float, tau: _FloatArray,
                    ) -> tuple[_FloatArray, _FloatArray]:
    """(dz, tau_eff) as _solve_interior, for |a| >= |b|, a != 0 (no interior equilibrium)."""
    p, q = a - b, a + b
    direction = 1.0 if a > 0 else -1.0
    use_p = abs(p) <= abs(q)
    lp, lq = _log_abs(p), _log_abs(q)
    if use_p:  # ln((p e^{2z} + q)/(p e^{2z0} + q)) = log1p(p r), r = e^{2z0} expm1(2dz)/den
        ez0, den = math.exp(2.0 * z0), p * math.exp(2.0 * z0) + q
        small, big = p, q
        l0 = np.logaddexp(lp + 2.0 * z0, lq)
    else:  # ln((p + q e^{-2z})/(p + q e^{-2z0})) = log1p(q r), r = e^{-2z0} expm1(-2dz)/den
        ez0, den = math.exp(-2.0 * z0), p + q * math.exp(-2.0 * z0)
        small, big = q, p
        l0 = np.logaddexp(lp, lq - 2.0 * z0)
    sgn2 = 2.0 if use_p else -2.0

    def phi(dz: _FloatArray) -> tuple[_FloatArray, _FloatArray]:
        with np.errstate(over="ignore", invalid="ignore"):
            r = ez0 * np.expm1(sgn2 * dz) / den
            x = small * r
            near = np.abs(x) <= 0.5
            z = z0 + dz
            if use_p:
                lr = np.logaddexp(lp + 2.0 * z, lq) - l0
            else:
                lr = np.logaddexp(lp, lq - 2.0 * z) - l0
            # (log-ratio)/small, regular as small -> 0
            ratio = np.where(near, r * _log1p_ratio(np.where(near, x, 0.0)),
                             lr / (small if small != 0.0 else 1.0))
        return dz / big + (b / big) * ratio, 1.0 / _g_of_z(p, q, z)

    g0 = a - b * math.tanh(z0)
    glim = p if direction > 0 else q
    room = max(_Z_MAX - direction * z0, 0.0)
    r1 = np.minimum(abs(g0) * tau, room)
    r2 = np.minimum(abs(glim) * tau, room)
    dz = _newton(phi, tau, direction * np.minimum(r1, r2), direction * np.maximum(r1, r2))
    cap = _at_cap(z0 + dz)
    t_eff = np.where(cap, phi(dz)[0], tau) if np.any(cap) else tau
    return dz, np.minimum(t_eff, tau)


def _integral_exterior(a: float, b: float, z0: float, dz: _FloatArray) -> _FloatArray:
    """int_0^tau mu = (b dz + a Lambda)/(a^2 - b^2) for |b| < |a|/2 (well conditioned),
    Lambda = ln((p e^z + q e^-z)/(p e^z0 + q e^-z0)) (p, q same sign)."""
    p, q = a - b, a + b
    if z0 >= 0:
        s0 = math.exp(-2.0 * z0)
        x = (p * np.expm1(dz) + q * s0 * np.expm1(-dz)) / (p + q * s0)
    else:
        y0 = math.exp(2.0 * z0)
        x = (p * y0 * np.expm1(dz) + q * np.expm1(-dz)) / (p * y0 + q)
    lp, lq = _log_abs(p), _log_abs(q)
    z = z0 + dz
    lam_far = np.logaddexp(lp + z, lq - z) - np.logaddexp(lp + z0, lq - z0)
    near = np.abs(x) <= 0.5
    lam = np.where(near, np.log1p(np.where(near, x, 0.0)), lam_far)
    return (b * dz + a * lam) / (p * q)


def _newton(phi: Callable[[_FloatArray], tuple[_FloatArray, _FloatArray]],
            target: _FloatArray, lo: _FloatArray, hi: _FloatArray,
            max_iter: int = 200) -> _FloatArray:
    """Solve phi(x) = target for x in [lo, hi] (phi monotone there) by Newton's method
    safeguarded by bisection, vectorised; ``phi`` returns (value, derivative)."""
    lo, hi = (np.array(np.minimum(lo, hi), dtype=float),
              np.array(np.maximum(lo, hi), dtype=float))
    increasing = phi(hi)[0] >= phi(lo)[0]
    x = 0.5 * (lo + hi)
    active = np.ones(x.shape, dtype=bool)
    tiny = 4.0 * np.finfo(float).eps
    prev = np.full(x.shape, np.inf)
    for _ in range(max_iter):
        val, der = phi(x)
        res = val - target
        above = np.where(increasing, res > 0, res < 0)
        hi = np.where(active & above, x, hi)
        lo = np.where(active & ~above, x, lo)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            xn = x - res / der
        bad = ~np.isfinite(xn) | (xn < lo) | (xn > hi)
        xn = np.where(bad, 0.5 * (lo + hi), xn)
        step = np.abs(xn - x)
        tol = tiny * np.abs(xn) + 1e-300  # relative: dz, dw may be tiny
        # converged, or at the rounding-noise floor (steps no longer shrinking)
        noise = (step <= 1e-10 * np.abs(xn)) & (step >= 0.5 * prev)
        done = (step <= tol) | noise | (res == 0) | (hi - lo <= tol)
        prev = np.where(bad, np.inf, step)
        x = np.where(active, xn, x)
        active &= ~done
        if not np.any(active):
            break
    return x


def first_approximation(p: ParametersLike, tau: npt.ArrayLike) -> FirstApproximation:
    """Closed-form solution of the first approximation (3.1) (method 1).

    mu-bar' = (1 - mu-bar^2)(f1mu - f2mu mu-bar), mu-bar(0) = cos rho0;
    sigma-bar = sigma0 + f1sigma tau - f2sigma int_0^tau mu-bar dtau.

    Args:
        p: coefficients (dimensionless), latitude, rho0, sigma0 (rad).
        tau: dimensionless times (any shape; flattened).

    With higher harmonics (harmonics.md): mu-bar' = F(mu-bar), sigma-bar' = G(mu-bar) of
    :func:`ngfmu.models.harmonics.first_approximation` (tau >= 0; int mu-bar is NaN).

    Returns:
        mu-bar, nu-bar, sigma-bar (rad), int mu-bar and the axis at ``tau``.
    """
    tau_arr = np.atleast_1d(np.asarray(tau, dtype=float)).ravel()
    if harmonics.has_harmonics(p):
        t, mu_h, nu_h, sigma_h = harmonics.first_approximation(p, tau_arr)
        return FirstApproximation(t, mu_h, nu_h, sigma_h, np.full_like(t, np.nan))
    a, b, f1s, f2s = first_approximation_coefficients(p)
    mu, nu, integral = _closed_form_mu(a, b, p.rho0, tau_arr)
    sigma = p.sigma0 + f1s * tau_arr - f2s * integral
    return FirstApproximation(tau_arr, mu, nu, sigma, integral)


# ---------------------------------------------------------------------------
# method 2: improved first approximation (3.1) + (3.2) + (3.4)
# ---------------------------------------------------------------------------


def improved_first_approximation(p: ParametersLike, tau: npt.ArrayLike) -> Prediction:
    """The paper's analytic compensation algorithm (method 2), as printed in model.md section 4.

    mu = mu-bar + u11 + u12 + u21 + u22, sigma = sigma-bar + v11 + v12 + v21 + v22, with
    the periodic terms (3.4) (integrals from 0 of the oscillating parts, slow variables
    frozen) evaluated on the closed-form (3.1). The v terms contain 1/nu-bar: the method is
    singular at the poles. mu is clipped to [-1, 1] for the axis.
    """
    fa = first_approximation(p, tau)
    mb, nb, sb, t = fa.mu, fa.nu, fa.sigma, fa.tau
    if harmonics.has_harmonics(p):  # the same construction, the terms by quadrature
        u, v = harmonics.improved_terms(p, mb, nb, sb, t)
        return _improved_axis(t, mb, nb, sb, u, v)
    s, c = math.sin(p.latitude), math.cos(p.latitude)
    s2p, c2p = 2.0 * s * c, c * c
    th = t - sb
    c1 = np.cos(sb) - np.cos(th)
    c2 = (np.cos(2 * sb) - np.cos(2 * th)) / 2
    s1 = np.sin(sb) + np.sin(th)
    s2 = (np.sin(2 * sb) + np.sin(2 * th)) / 2
    u = (-p.m11 * nb * c * c1
         + p.m12 * (mb * nb * s2p * c1 + nb * nb * c2p * c2)
         - p.m21 * mb * nb * c * s1
         + p.m22 * (nb * (2 * mb * mb - 1) * s2p * s1 + mb * nb * nb * c2p * s2))
    with np.errstate(divide="ignore", invalid="ignore"):  # nan on the pole (nu-bar = 0)
        inv_nu = 1.0 / nb
        v = (-p.m11 * mb * inv_nu * c * s1
             + p.m12 * ((2 * mb * mb - 1) * s2p * s1 * inv_nu + mb * c2p * s2)
             + p.m21 * c * c1 * inv_nu
             - p.m22 * (mb * inv_nu * s2p * c1 + c2p * c2))
    return _improved_axis(t, mb, nb, sb, u, v)


def _improved_axis(t: _FloatArray, mb: _FloatArray, nb: _FloatArray, sb: _FloatArray,
                   u: _FloatArray, v: _FloatArray) -> Prediction:
    mu = np.clip(mb + u, -1.0, 1.0)
    sigma = sb + v
    nu = np.sqrt(np.maximum(0.0, (1.0 - mu) * (1.0 + mu)))
    nu[~np.isfinite(sigma)] = np.nan
    with np.errstate(invalid="ignore"):
        axis = _axis(mu, nu, sigma)
    return Prediction(t, axis, mb, nb, sb)


# ---------------------------------------------------------------------------
# method 3: second-order averaging, pole-regular vector form
# ---------------------------------------------------------------------------


def _param_tuple(p: ParametersLike) -> tuple[float, float, float, float, float, float]:
    return (float(p.m11), float(p.m12), float(p.m21), float(p.m22),
            math.sin(p.latitude), math.cos(p.latitude))


def second_order_rates(p: ParametersLike, k3: npt.ArrayLike) -> tuple[_FloatArray, _FloatArray]:
    """Omega(K3) and W(K3) of the second-order averaged equations (second-order.md).

    mu-bar' = (1 - mu^2) W(mu), sigma-bar' = Omega(mu) (zero-mean variant, to O(m^2)):

        W = m21 s - m22 (3 s^2 - 1) mu
            + c^2 [-m11 m21 + 2 mu s (3 m11 m22 + m12 m21)
                   - (3/4) m12 m22 (17 mu^2 s^2 - mu^2 + c^2)]
        Omega = m11 s - m12 (3 s^2 - 1) mu
            + c^2 [(m21^2 - m11^2)/2 + 2 mu s (3 m11 m12 - m21 m22)
                   + m22^2 (1 + 3 s^2)/2 + m12^2 (3 mu^2 - 1 + 9 s^2 - 51 mu^2 s^2)/4]

    s = sin(phi), c = cos(phi). Both per unit tau (Omega in rad per unit tau).
    With higher harmonics: from the spectral A1 + A2 at K = (nu, 0, mu) (Omega = A_y/nu,
    W = A_z/nu^2) on 16 Chebyshev nodes of mu, interpolated (exact: polynomials of degree
    < 16).
    """
    if harmonics.has_harmonics(p):
        return _harmonic_rates(p, k3)
    m11, m12, m21, m22, s, c = _param_tuple(p)
    mu = np.asarray(k3, dtype=float)
    c2 = c * c
    w = (m21 * s - m22 * (3 * s * s - 1) * mu
         + c2 * (-m11 * m21 + 2 * mu * s * (3 * m11 * m22 + m12 * m21)
                 - 0.75 * m12 * m22 * (17 * mu * mu * s * s - mu * mu + c2)))
    omega = (m11 * s - m12 * (3 * s * s - 1) * mu
             + c2 * ((m21 * m21 - m11 * m11) / 2 + 2 * mu * s * (3 * m11 * m12 - m21 * m22)
                     + m22 * m22 * (1 + 3 * s * s) / 2
                     + m12 * m12 * (3 * mu * mu - 1 + 9 * s * s - 51 * mu * mu * s * s) / 4))
    return omega, w


def _harmonic_rates(p: ParametersLike, k3: npt.ArrayLike) -> tuple[_FloatArray, _FloatArray]:
    omega, w = _harmonic_rate_polynomials(p)
    mu = np.asarray(k3, dtype=float)
    return omega(mu), w(mu)


def _harmonic_rate_polynomials(p: ParametersLike) -> tuple[np.polynomial.Chebyshev,
                                                           np.polynomial.Chebyshev]:
    n = 16
    nodes = np.cos(np.pi * (np.arange(n) + 0.5) / n)
    nu = np.sqrt(1 - nodes * nodes)
    a1, a2 = averaged_field(p, np.column_stack([nu, np.zeros(n), nodes]))
    total = a1 + a2
    omega = np.polynomial.Chebyshev.fit(nodes, total[:, 1] / nu, n - 1, domain=[-1, 1])
    w = np.polynomial.Chebyshev.fit(nodes, total[:, 2] / (nu * nu), n - 1, domain=[-1, 1])
    return omega, w


def torque(p: ParametersLike, k: npt.ArrayLike, tau: npt.ArrayLike) -> _FloatArray:
    """m(k, tau) = (m11 - 2 m12 c)(up x k) + (m21 - 2 m22 c)(up - k c), c = k.up
    (model.md section 2; dimensionless, dk/dtau = m). Broadcasts k (..., 3) with tau (...).
    With higher harmonics the factors are A(c), B(c) of harmonics.md."""
    m11, m12, m21, m22, s, c = _param_tuple(p)
    k = np.asarray(k, dtype=float)
    tau = np.asarray(tau, dtype=float)
    up = np.stack(np.broadcast_arrays(c * np.cos(tau), c * np.sin(tau), s + 0 * tau), axis=-1)
    cg = np.sum(k * up, axis=-1)[..., None]
    if harmonics.has_harmonics(p):
        a, b, _, _ = harmonics.factors(*harmonics.coefficients(p), cg)
        return a * np.cross(up, k) + b * (up - k * cg)
    return (m11 - 2 * m12 * cg) * np.cross(up, k) + (m21 - 2 * m22 * cg) * (up - k * cg)


def torque_jacobian_apply(p: ParametersLike, k: npt.ArrayLike, tau: npt.ArrayLike,
                          v: npt.ArrayLike) -> _FloatArray:
    """(D_k m)(k, tau) v, the Jacobian of :func:`torque` in k (k in R^3) applied to v."""
    m11, m12, m21, m22, s, c = _param_tuple(p)
    k = np.asarray(k, dtype=float)
    v = np.asarray(v, dtype=float)
    tau = np.asarray(tau, dtype=float)
    up = np.stack(np.broadcast_arrays(c * np.cos(tau), c * np.sin(tau), s + 0 * tau), axis=-1)
    cg = np.sum(k * up, axis=-1)[..., None]
    uv = np.sum(up * v, axis=-1)[..., None]
    if harmonics.has_harmonics(p):
        a, b, da, db = harmonics.factors(*harmonics.coefficients(p), cg)
        return (da * uv * np.cross(up, k) + a * np.cross(up, v)
                + db * uv * (up - k * cg) + b * (-v * cg - k * uv))
    return (-2 * m12 * uv * np.cross(up, k) + (m11 - 2 * m12 * cg) * np.cross(up, v)
            - 2 * m22 * uv * (up - k * cg) + (m21 - 2 * m22 * cg) * (-v * cg - k * uv))


def _spectral(p: ParametersLike, k: _FloatArray) -> dict[str, np.ndarray]:
    """Averaging of dk/dtau = m(k, tau) at fixed K by exact FFT quadrature over one period.

    m is a trigonometric polynomial of degree 2 in tau (quadratic in up), so sampling N = 16
    points per period gives its Fourier coefficients exactly (to rounding); the second-order
    integrand has degree 4. Returns, for points K of shape (n, 3): the Fourier coefficients
    ``c1`` of m and ``c2`` of the second-order integrand Dm U1 - DU1 A1 (shape (n, N, 3),
    numpy FFT order, normalised by N) and the averages A1, A2 (shape (n, 3)).
    """
    # with harmonics up to 6 the second-order integrand has degree 12 in tau
    n_s = _N_SPECTRAL_HARMONICS if harmonics.has_harmonics(p) else _N_SPECTRAL
    s = 2.0 * np.pi * np.arange(n_s) / n_s
    kk = np.repeat(k[:, None, :], n_s, axis=1)
    ss = np.broadcast_to(s, kk.shape[:2])
    freq = np.fft.fftfreq(n_s, 1.0 / n_s)
    inv = np.zeros(n_s, dtype=complex)
    inv[freq != 0] = 1.0 / (1j * freq[freq != 0])
    inv[np.abs(freq) == n_s // 2] = 0.0
    c1 = np.fft.fft(torque(p, kk, ss), axis=1) / n_s
    a1 = c1[:, 0, :].real
    u1_s = np.fft.ifft(c1 * inv[None, :, None], axis=1).real * n_s
    a1_s = np.repeat(a1[:, None, :], n_s, axis=1)
    du1a1 = np.fft.ifft(np.fft.fft(torque_jacobian_apply(p, kk, ss, a1_s), axis=1)
                        * inv[None, :, None], axis=1).real
    integrand = torque_jacobian_apply(p, kk, ss, u1_s) - du1a1
    c2 = np.fft.fft(integrand, axis=1) / n_s
    return {"c1": c1, "c2": c2, "A1": a1, "A2": c2[:, 0, :].real, "inv": inv, "freq": freq}


def _eval_antiderivative(coef: np.ndarray, inv: np.ndarray, freq: np.ndarray,
                         tau: _FloatArray) -> _FloatArray:
    """sum_h coef_h e^{i h tau}/(i h) (zero-mean antiderivative) at tau (n,)."""
    ph = np.exp(1j * freq[None, :] * tau[:, None]) * inv[None, :]
    return np.einsum("nh,nhj->nj", ph, coef).real


def periodic_terms(p: ParametersLike, k: npt.ArrayLike, tau: npt.ArrayLike,
                   ) -> tuple[_FloatArray, _FloatArray]:
    """Zero-mean periodic terms U1(K, tau), U2(K, tau) of the vector averaging (method 3).

    k = K + U1 + U2 + O(m^3) with d_tau U1 = m - <m> and
    d_tau U2 = Dm U1 - DU1 A1 - A2 (K frozen, zero tau-mean); polynomial in K (regular at
    the poles). Evaluated spectrally (exact FFT quadrature, see ``_spectral``); the sympy
    polynomials of tools/derive_averaging.py (and the generated C) agree on |K| = 1.

    Args:
        p: coefficients and latitude.
        k: averaged axes K, shape (n, 3) or (3,), unit vectors.
        tau: dimensionless times, shape (n,) or scalar.

    Returns:
        (U1, U2), each of shape (n, 3) (dimensionless).
    """
    k_arr = np.atleast_2d(np.asarray(k, dtype=float))
    tau_arr = np.broadcast_to(np.asarray(tau, dtype=float), k_arr.shape[:1]).astype(float)
    sp_ = _spectral(p, k_arr)
    u1 = _eval_antiderivative(sp_["c1"], sp_["inv"], sp_["freq"], tau_arr)
    u2 = _eval_antiderivative(sp_["c2"], sp_["inv"], sp_["freq"], tau_arr)
    return u1, u2


def averaged_field(p: ParametersLike, k: npt.ArrayLike) -> tuple[_FloatArray, _FloatArray]:
    """A1 = <m>(K) and A2 = <Dm U1 - DU1 A1>(K) (spectral), shape (n, 3) each.

    On |K| = 1, A1 + A2 = Omega z x K + W K x (z x K) (see :func:`second_order_rates`).
    """
    k_arr = np.atleast_2d(np.asarray(k, dtype=float))
    sp_ = _spectral(p, k_arr)
    return sp_["A1"], sp_["A2"]


def _normalize(v: _FloatArray) -> _FloatArray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _vector_axis(p: ParametersLike, k: _FloatArray, tau: _FloatArray,
                 include_u2: bool) -> _FloatArray:
    u1, u2 = periodic_terms(p, k, tau)
    return _normalize(k + u1 + (u2 if include_u2 else 0.0))


def _invert_initial(p: ParametersLike, k0: _FloatArray, include_u2: bool,
                    max_iter: int = 100) -> _FloatArray:
    """K0 on the unit sphere with (K0 + U1(K0, 0) + U2(K0, 0))/|.| = k0 (fixed point)."""
    big_k = k0.copy()
    zero = np.zeros(1)
    for _ in range(max_iter):
        pred = _vector_axis(p, big_k[None, :], zero, include_u2)[0]
        new = _normalize(big_k + (k0 - pred))
        if np.max(np.abs(new - big_k)) <= 1e-16:
            big_k = new
            break
        big_k = new
    return big_k


def _integrate_averaged(p: ParametersLike, mu0: float, nu0: float, tau: _FloatArray,
                        rtol: float) -> tuple[_FloatArray, _FloatArray, _FloatArray]:
    """Integrate the averaged equations in z = atanh(mu): z' = W(tanh z), psi' = Omega(tanh z)
    with DOP853 (tau of any sign). nu = 1/cosh z keeps its relative accuracy however close
    the axis comes to a pole, also when it leaves a repelling one from nu ~ 1e-17."""
    if harmonics.has_harmonics(p):
        om_poly, w_poly = _harmonic_rate_polynomials(p)

        def rates(k3: float) -> tuple[float, float]:
            return float(om_poly(k3)), float(w_poly(k3))
    else:
        def rates(k3: float) -> tuple[float, float]:
            om_, w_ = second_order_rates(p, k3)
            return float(om_), float(w_)
    if nu0 == 0.0:  # on a pole the averaged axis stays there and turns about it
        om, _ = rates(float(np.sign(mu0)))
        return np.full_like(tau, np.sign(mu0)), np.zeros_like(tau), float(om) * tau
    z0 = math.asinh(mu0 / nu0)

    def rhs(_t: float, y: _FloatArray) -> _FloatArray:
        om, w = rates(math.tanh(y[0]))
        return np.array([w, om])

    z = np.empty_like(tau)
    psi = np.empty_like(tau)
    for mask in (tau >= 0, tau < 0):
        if not np.any(mask):
            continue
        t = tau[mask]
        order = np.argsort(np.abs(t))
        ts = t[order]
        end = float(ts[-1])
        if end == 0.0:
            z[mask], psi[mask] = z0, 0.0
            continue
        sol = solve_ivp(rhs, (0.0, end), [z0, 0.0], method="DOP853", t_eval=ts,
                        rtol=rtol, atol=1e-15)
        if not sol.success:  # pragma: no cover - DOP853 on a polynomial field
            raise RuntimeError(sol.message)
        y = np.empty((2, ts.size))
        y[:, order] = sol.y
        z[mask], psi[mask] = y[0], y[1]
    return np.tanh(z), 1.0 / np.cosh(np.clip(z, -700.0, 700.0)), psi


def second_order_approximation(p: ParametersLike, tau: npt.ArrayLike, *,
                               include_u2: bool = True, rtol: float = 1e-13) -> Prediction:
    """Second-order averaging, zero-mean variant, pole-regular vector form (method 3).

    K' = Omega(K3) z x K + W(K3) K x (z x K) on the unit sphere (1-D in K3 plus a rotation
    about z), k = (K + U1(K, tau) + U2(K, tau))/|.|, K(0) from the fixed-point inversion of
    k(0) = k0 (with U1 + U2). ``include_u2=False`` keeps the same averaged solution K(tau)
    and drops U2 from the output only: the second-order averaged equations with the
    first-order periodic terms (error ~ m^2, bounded; k(0) = k0 + O(m^2)).

    Args:
        p: coefficients (dimensionless), latitude, rho0, sigma0 (rad).
        tau: dimensionless times (any shape; flattened, any order, any sign).
        include_u2: add the second-order periodic terms U2 to the output.
        rtol: relative tolerance of the DOP853 integration of the averaged equations.

    Returns:
        The predicted axis and the averaged state (mu-bar = K3, nu-bar, sigma-bar).
    """
    tau_arr = np.atleast_1d(np.asarray(tau, dtype=float)).ravel()
    k0 = _initial_axis(p)
    big_k0 = _invert_initial(p, k0, True)
    mu0, nu0 = float(big_k0[2]), float(math.hypot(big_k0[0], big_k0[1]))
    sig0 = float(math.atan2(big_k0[1], big_k0[0])) if nu0 > 0 else float(p.sigma0)
    mu, nu, psi = _integrate_averaged(p, mu0, nu0, tau_arr, rtol)
    sigma = sig0 + psi
    big_k = _axis(mu, nu, sigma)
    axis = _vector_axis(p, big_k, tau_arr, include_u2)
    return Prediction(tau_arr, axis, mu, nu, sigma)


def predict_axis(p: ParametersLike, tau: npt.ArrayLike, method: int = 3) -> _FloatArray:
    """Predicted unit axis k-hat (n, 3) in xi by method 1, 2 or 3 at the times tau."""
    if method == 1:
        return first_approximation(p, tau).axis
    if method == 2:
        return improved_first_approximation(p, tau).axis
    if method == 3:
        return second_order_approximation(p, tau).axis
    raise ValueError(f"method must be 1, 2 or 3, got {method!r}")
