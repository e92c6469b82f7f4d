"""The compensator's methods with the higher harmonics of harmonics.md, in numpy/scipy.

The torque is dk/dtau = A(c)(up x k) + B(c)(up - c k), c = k.up, with
A = sum_j (-1)^(j+1) m_1j U_{j-1}(c) and B likewise with m_2j, j = 1 ... 6. This module is
the independent twin of the C code (``fmu_src/core/harmonic_first.c`` and the sympy
derivation ``tools/derive_harmonics.py``): everything here is numerical quadrature over
theta = tau - sigma (exact: the integrands are trigonometric polynomials), polynomial
interpolation on Chebyshev nodes and scipy integration, no closed forms.

Units: tau = U t dimensionless (rad of Earth rotation), angles in rad, the coefficients
dimensionless; rates per unit tau.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import numpy.typing as npt
from numpy.polynomial import Polynomial
from scipy.integrate import solve_ivp

__all__ = [
    "HARMONICS",
    "coefficients",
    "factors",
    "first_approximation",
    "first_polynomials",
    "has_harmonics",
    "improved_terms",
    "limit_mu",
    "mu_star",
    "regime",
]

HARMONICS = 6
"""Harmonics in gamma: m_i1 ... m_i6."""

_FloatArray = npt.NDArray[np.float64]

#: samples per period of the theta quadrature: exact for trigonometric polynomials of
#: degree < 32 (the first approximation needs degree 7, the periodic terms 6)
_N_THETA = 32


def coefficients(p: Any) -> tuple[_FloatArray, _FloatArray]:
    """(m11 ... m16), (m21 ... m26) of ``p`` (missing higher ones are 0), dimensionless."""
    m1 = np.array([float(getattr(p, f"m1{j}", 0.0)) for j in range(1, HARMONICS + 1)])
    m2 = np.array([float(getattr(p, f"m2{j}", 0.0)) for j in range(1, HARMONICS + 1)])
    return m1, m2


def has_harmonics(p: Any) -> bool:
    """Whether a coefficient of a harmonic above the second is non-zero."""
    m1, m2 = coefficients(p)
    return bool(np.any(m1[2:] != 0.0) or np.any(m2[2:] != 0.0))


def factors(m1: _FloatArray, m2: _FloatArray, c: npt.ArrayLike
            ) -> tuple[_FloatArray, _FloatArray, _FloatArray, _FloatArray]:
    """A(c), B(c) and their derivatives dA/dc, dB/dc (forward recurrences of U_j, U_j')."""
    c = np.asarray(c, dtype=float)
    u_prev, u = np.zeros_like(c), np.ones_like(c)
    du_prev, du = np.zeros_like(c), np.zeros_like(c)
    a, b = np.zeros_like(c), np.zeros_like(c)
    da, db = np.zeros_like(c), np.zeros_like(c)
    for j in range(HARMONICS):
        sign = 1.0 if j % 2 == 0 else -1.0
        a, b = a + sign * m1[j] * u, b + sign * m2[j] * u
        da, db = da + sign * m1[j] * du, db + sign * m2[j] * du
        u_prev, u, du_prev, du = (u, 2.0 * c * u - u_prev,
                                  du, 2.0 * u + 2.0 * c * du - du_prev)
    return a, b, da, db


def _chart_rates(p: Any, mu: _FloatArray, nu: _FloatArray, theta: _FloatArray
                 ) -> tuple[_FloatArray, _FloatArray]:
    """mu' and nu^2 sigma' on the unit sphere at (mu, nu, theta) (broadcasting)."""
    m1, m2 = coefficients(p)
    s, cphi = math.sin(p.latitude), math.cos(p.latitude)
    c = mu * s + nu * cphi * np.cos(theta)
    a, b, _, _ = factors(m1, m2, c)
    e_sin = cphi * nu * np.sin(theta)
    return -a * e_sin + b * (s - c * mu), a * (s - c * mu) + b * e_sin


def _theta_grid() -> _FloatArray:
    return 2.0 * np.pi * np.arange(_N_THETA) / _N_THETA


def first_polynomials(p: Any) -> tuple[Polynomial, Polynomial]:
    """b and G of the first approximation: mu-bar' = (1 - mu^2) b(mu), sigma-bar' = G(mu).

    From the theta-averages of mu' and nu^2 sigma' at Chebyshev nodes of mu in (-1, 1),
    divided by 1 - mu^2 and interpolated (degree <= 5).
    """
    n = HARMONICS
    mu = np.cos(np.pi * (np.arange(n) + 0.5) / n)
    nu = np.sqrt(1.0 - mu * mu)
    th = _theta_grid()
    dmu, nu2ds = _chart_rates(p, mu[:, None], nu[:, None], th[None, :])
    f = dmu.mean(axis=1) / (nu * nu)
    g = nu2ds.mean(axis=1) / (nu * nu)
    return (Polynomial.fit(mu, f, n - 1, domain=[-1, 1], window=[-1, 1]),
            Polynomial.fit(mu, g, n - 1, domain=[-1, 1], window=[-1, 1]))


def _real_roots(b: Polynomial) -> _FloatArray:
    coef = np.trim_zeros(b.coef, "b")
    if coef.size <= 1:
        return np.empty(0)
    roots = Polynomial(coef).roots()
    real = roots[np.abs(roots.imag) <= 1e-9 * np.maximum(1.0, np.abs(roots.real))].real
    return np.sort(real[(real > -1.0) & (real < 1.0)])


def _start(p: Any) -> tuple[float, float, bool]:
    mu0, nu0 = math.cos(p.rho0), abs(math.sin(p.rho0))
    on_pole = nu0 == 0.0 or abs(mu0 / nu0) > math.sinh(300.0)
    return mu0, nu0, on_pole


def _classify(p: Any) -> tuple[int, float, float]:
    """(regime, mu_star, limit of mu-bar) as documented in compensation.h."""
    b, _ = first_polynomials(p)
    mu0, _, on_pole = _start(p)
    start = math.copysign(1.0, mu0) if on_pole else mu0
    b0 = float(b(start))
    direction = float(np.sign(b0))
    roots = _real_roots(b)
    if direction > 0:
        ahead = roots[roots > start]
        behind = roots[roots < start]
        target = float(ahead[0]) if ahead.size else 1.0
        back = float(behind[-1]) if behind.size else None
    elif direction < 0:
        ahead = roots[roots < start]
        behind = roots[roots > start]
        target = float(ahead[-1]) if ahead.size else -1.0
        back = float(behind[0]) if behind.size else None
    else:
        target, back = start, None
    limit = start if on_pole or direction == 0 else target
    scale = max(float(np.max(np.abs(b.coef))), 1e-300)
    fprime = (1 - target * target) * float(b.deriv()(target))
    if float(b(1.0)) == 0.0 or float(b(-1.0)) == 0.0:
        return 0, (target if direction else start), limit
    if direction == 0:
        fp0 = (1 - start * start) * float(b.deriv()(start))
        code = 5 if abs(fp0) <= 1e-12 * scale else (3 if fp0 < 0 else 4)
        return code, start, limit
    if abs(target) == 1.0:
        if back is None:
            return (1 if target > 0 else 2), (start if on_pole else target), limit
        return 4, back, limit
    return (5 if abs(fprime) <= 1e-12 * scale else 3), target, limit


def regime(p: Any) -> int:
    """The regime code of the first approximation with harmonics (compensation.h)."""
    return _classify(p)[0]


def mu_star(p: Any) -> float:
    """The equilibrium of the regime (compensation.h), dimensionless."""
    return _classify(p)[1]


def limit_mu(p: Any) -> float:
    """lim mu-bar(tau) as tau -> infinity (mu0 for an axis that does not move)."""
    return _classify(p)[2]


def first_approximation(p: Any, tau: npt.ArrayLike, rtol: float = 1e-13
                        ) -> tuple[_FloatArray, _FloatArray, _FloatArray, _FloatArray]:
    """(tau, mu-bar, nu-bar, sigma-bar) of the first approximation at tau >= 0.

    z = atanh(mu-bar): z' = b(tanh z), sigma-bar' = G(tanh z), integrated by DOP853 (nu-bar =
    1/cosh z keeps its relative accuracy near the poles); an axis on a pole stays there.
    """
    tau_arr = np.atleast_1d(np.asarray(tau, dtype=float)).ravel()
    if np.any(tau_arr < 0):
        raise ValueError("first_approximation with harmonics: tau must be >= 0")
    b, g = first_polynomials(p)
    mu0, nu0, on_pole = _start(p)
    sigma0 = p.sigma0 + (math.pi if math.sin(p.rho0) < 0 else 0.0)
    if on_pole:
        return (tau_arr, np.full_like(tau_arr, mu0), np.full_like(tau_arr, nu0),
                sigma0 + float(g(math.copysign(1.0, mu0))) * tau_arr)
    z0 = math.asinh(mu0 / nu0)

    def rhs(_t: float, y: _FloatArray) -> list[float]:
        m = math.tanh(y[0])
        return [float(b(m)), float(g(m))]

    order = np.argsort(tau_arr)
    ts = tau_arr[order]
    z = np.full_like(ts, z0)
    psi = np.zeros_like(ts)
    if ts[-1] > 0:
        sol = solve_ivp(rhs, (0.0, float(ts[-1])), [z0, 0.0], method="DOP853", t_eval=ts,
                        rtol=rtol, atol=1e-15)
        if not sol.success:  # pragma: no cover - DOP853 on a polynomial field
            raise RuntimeError(sol.message)
        z, psi = sol.y
    z_out, psi_out = np.empty_like(z), np.empty_like(psi)
    z_out[order], psi_out[order] = z, psi
    return (tau_arr, np.tanh(z_out), 1.0 / np.cosh(np.clip(z_out, -700.0, 700.0)),
            sigma0 + psi_out)


def improved_terms(p: Any, mu: _FloatArray, nu: _FloatArray, sigma: _FloatArray,
                   tau: _FloatArray) -> tuple[_FloatArray, _FloatArray]:
    """(u, v): the first-order periodic terms of the chart form, integrals from 0 (the
    construction of (3.4)): u = int_0^tau (mu' - F) dtau', v = int_0^tau (sigma' - G) dtau'
    at frozen mu-bar, nu-bar, sigma-bar (theta' = tau' - sigma-bar). v has a factor 1/nu-bar.
    Evaluated from the theta-Fourier coefficients (FFT, exact)."""
    th = _theta_grid()
    dmu, nu2ds = _chart_rates(p, mu[:, None], nu[:, None], th[None, :])
    out = []
    theta1 = tau - sigma
    theta0 = -sigma
    for f in (dmu, nu2ds):
        coef = np.fft.fft(f, axis=1) / _N_THETA
        h = np.fft.fftfreq(_N_THETA, 1.0 / _N_THETA)
        keep = (h != 0) & (np.abs(h) < _N_THETA // 2)
        ph1 = np.exp(1j * h[None, keep] * theta1[:, None])
        ph0 = np.exp(1j * h[None, keep] * theta0[:, None])
        out.append(np.sum(coef[:, keep] * (ph1 - ph0) / (1j * h[None, keep]), axis=1).real)
    with np.errstate(divide="ignore", invalid="ignore"):
        return out[0], out[1] / (nu * nu)
