"""Symbolic (sympy) checks of the equation the fixed base's Taylor integrator expands
(fmu_src/core/drift_taylor.c), derived here from the vector form of model.md section 2 and
harmonics.md:

- in the frame turning with the Earth, K = Rz(-tau) k, the vertical is the constant
  U = (cos phi, 0, sin phi) and dK/dtau = A(C) (U x K) + B(C) (U |K|^2 - K C) + (K_y, -K_x, 0),
  C = U . K, for any A and B (so for any number of harmonics);
- the equation keeps |K| fixed (so each step may take |K|^2 as the constant of its start);
- with two harmonics, the form of six Cauchy products an order that the C uses,
  U x (a0 K + a1 P) + b0 (U |K|^2 - P) + b1 (U |K|^2 C - Q), P = C K, Q = C P, is the same
  right-hand side.
"""

from __future__ import annotations

import sympy as sp

TAU, PHI = sp.symbols("tau phi", real=True)
A_FN, B_FN = sp.Function("A"), sp.Function("B")
K_FNS = [sp.Function(f"K{i}")(TAU) for i in range(3)]
K = sp.Matrix(K_FNS)
U = sp.Matrix([sp.cos(PHI), 0, sp.sin(PHI)])


def rz(angle: sp.Expr) -> sp.Matrix:
    c, s = sp.cos(angle), sp.sin(angle)
    return sp.Matrix([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def torque(k: sp.Matrix, up: sp.Matrix) -> sp.Matrix:
    """drift_torque as model.md and harmonics.md write it: A(c) k x g + B(c) (up |k|^2 - k c),
    g = -up, c = k . up, A and B any functions."""
    c = k.dot(up)
    return A_FN(c) * k.cross(-up) + B_FN(c) * (up * k.dot(k) - k * c)


def earth_frame_rhs(k: sp.Matrix) -> sp.Matrix:
    """The right-hand side drift_taylor.h states."""
    c = U.dot(k)
    return (A_FN(c) * U.cross(k) + B_FN(c) * (U * k.dot(k) - k * c)
            + sp.Matrix([k[1], -k[0], 0]))


def test_earth_frame_equation() -> None:
    up = sp.Matrix([sp.cos(PHI) * sp.cos(TAU), sp.cos(PHI) * sp.sin(TAU), sp.sin(PHI)])
    k = rz(TAU) * K  # the inertial axis of an Earth-frame K(tau)
    # dk/dtau - m(k, up(tau)) = Rz(tau) (dK/dtau - G(K)): k solves model.md's equation
    # exactly when K solves G's
    lhs = rz(-TAU) * (k.diff(TAU) - torque(k, up))
    rhs = K.diff(TAU) - earth_frame_rhs(K)
    assert sp.simplify(sp.expand_trig(lhs - rhs)) == sp.zeros(3, 1)


def test_earth_frame_equation_wrong_turn_fails() -> None:
    """The check above can fail: the Earth's turn with the wrong sign is not the equation."""
    up = sp.Matrix([sp.cos(PHI) * sp.cos(TAU), sp.cos(PHI) * sp.sin(TAU), sp.sin(PHI)])
    k = rz(TAU) * K
    lhs = rz(-TAU) * (k.diff(TAU) - torque(k, up))
    wrong = K.diff(TAU) - (earth_frame_rhs(K) - 2 * sp.Matrix([K[1], -K[0], 0]))
    assert sp.simplify(sp.expand_trig(lhs - wrong)) != sp.zeros(3, 1)


def test_norm_is_constant() -> None:
    assert sp.simplify(K.dot(earth_frame_rhs(K))) == 0


def test_two_harmonic_form() -> None:
    a0, a1, b0, b1 = sp.symbols("a0 a1 b0 b1", real=True)
    x = sp.Matrix(sp.symbols("x0:3", real=True))
    c = U.dot(x)
    kk = x.dot(x)
    direct = (a0 + a1 * c) * U.cross(x) + (b0 + b1 * c) * (U * kk - x * c)
    p = x * c
    q = p * c
    used = U.cross(a0 * x + a1 * p) + b0 * (U * kk - p) + b1 * (U * kk * c - q)
    assert sp.expand(direct - used) == sp.zeros(3, 1)
