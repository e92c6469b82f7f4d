"""Numerical tests of the numpy/scipy reference implementation ``ngfmu.models.reference``."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ngfmu.models import reference as ref

U = 7.292115e-5
SIDEREAL_DAY = 2.0 * math.pi / U  # s
T30 = np.linspace(0.0, 30.0 * SIDEREAL_DAY, 30 * 24 + 1)  # hourly-ish samples, 30 days
T3 = np.linspace(0.0, 3.0 * SIDEREAL_DAY, 3 * 96 + 1)
TOL = 1e-9  # rad


def deg(x: float) -> float:
    return math.radians(x)


def all_m(value: float, **kw: float) -> ref.DriftParameters:
    return ref.DriftParameters(m11=value, m12=value, m21=value, m22=value, **kw)


def axis_from_mu_sigma(y: np.ndarray) -> np.ndarray:
    mu, sigma = y[:, 0], y[:, 1]
    nu = np.sqrt(1.0 - mu**2)
    return np.stack([nu * np.cos(sigma), nu * np.sin(sigma), mu], axis=-1)


# ---------------------------------------------------------------------------
# parameters
# ---------------------------------------------------------------------------


def test_defaults():
    p = ref.DriftParameters()
    assert (p.m11, p.m12, p.m21, p.m22) == (0.0, 0.0, 0.0, 0.0)
    assert (p.latitude, p.rho0, p.sigma0) == (0.0, 0.0, 0.0)
    assert p.earth_rate == U
    np.testing.assert_array_equal(p.initial_axis(), [0.0, 0.0, 1.0])


def test_frozen():
    p = ref.DriftParameters()
    with pytest.raises(AttributeError):
        p.m11 = 1.0  # type: ignore[misc]


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("latitude", math.pi / 2 + 1e-9),
        ("latitude", -math.pi / 2 - 1e-9),
        ("latitude", math.nan),
        ("rho0", -1e-12),
        ("rho0", math.pi + 1e-9),
        ("rho0", math.inf),
        ("earth_rate", 0.0),
        ("earth_rate", -U),
        ("earth_rate", math.inf),
        ("m11", math.nan),
        ("m12", math.inf),
        ("m21", -math.inf),
        ("m22", math.nan),
        ("sigma0", math.inf),
    ],
)
def test_validation_names_field(field, value):
    with pytest.raises(ValueError, match=rf"DriftParameters\.{field} = .*valid range") as exc:
        ref.DriftParameters(**{field: value})
    assert repr(value) in str(exc.value)


@pytest.mark.parametrize("field", ["m11", "latitude", "rho0", "earth_rate"])
def test_non_numeric_rejected(field):
    with pytest.raises(TypeError, match=field):
        ref.DriftParameters(**{field: "0.1"})


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("latitude", math.pi / 2),
        ("latitude", -math.pi / 2),
        ("rho0", 0.0),
        ("rho0", math.pi),
        ("sigma0", -100.0),
        ("m11", 5),
    ],
)
def test_boundary_values_accepted(field, value):
    p = ref.DriftParameters(**{field: value})
    assert getattr(p, field) == value
    assert isinstance(getattr(p, field), float)


@pytest.mark.parametrize(
    ("rho0", "sigma0", "expected"),
    [
        (0.0, 1.0, [0.0, 0.0, 1.0]),
        (math.pi, 0.0, [0.0, 0.0, -1.0]),
        (math.pi / 2, 0.0, [1.0, 0.0, 0.0]),
        (math.pi / 2, math.pi / 2, [0.0, 1.0, 0.0]),
        (
            deg(50),
            deg(30),
            [
                math.sin(deg(50)) * math.cos(deg(30)),
                math.sin(deg(50)) * math.sin(deg(30)),
                math.cos(deg(50)),
            ],
        ),
    ],
)
def test_initial_axis(rho0, sigma0, expected):
    k0 = ref.DriftParameters(rho0=rho0, sigma0=sigma0).initial_axis()
    np.testing.assert_allclose(k0, expected, rtol=0, atol=1e-15)


# ---------------------------------------------------------------------------
# elementary functions
# ---------------------------------------------------------------------------


def test_up_vector_vectorised():
    tau = np.linspace(0.0, 7.0, 12).reshape(3, 4)
    up = ref.up_vector(tau, deg(40))
    assert up.shape == (3, 4, 3)
    np.testing.assert_allclose(np.linalg.norm(up, axis=-1), 1.0, rtol=0, atol=1e-15)
    np.testing.assert_allclose(up[..., 2], math.sin(deg(40)))
    np.testing.assert_allclose(ref.up_vector(0.0, 0.0), [1.0, 0.0, 0.0])
    np.testing.assert_allclose(ref.up_vector(math.pi / 2, 0.0), [0.0, 1.0, 0.0], atol=1e-16)


def test_torque_vector_broadcasts_and_is_orthogonal():
    rng = np.random.default_rng(3)
    k = rng.normal(size=(50, 3))
    k /= np.linalg.norm(k, axis=1, keepdims=True)
    tau = rng.uniform(0, 20, 50)
    p = ref.DriftParameters(m11=0.1, m12=-0.2, m21=0.3, m22=0.05, latitude=deg(-35))
    m = ref.torque_vector(k, tau, p)
    assert m.shape == (50, 3)
    np.testing.assert_allclose(np.sum(m * k, axis=1), 0.0, atol=1e-15)
    np.testing.assert_allclose(m[7], ref.torque_vector(k[7], tau[7], p), rtol=0, atol=1e-17)


def test_torque_vector_zero_on_vertical():
    """k along the local vertical: sin(gamma) = 0, no torque."""
    p = all_m(0.1, latitude=deg(20))
    up = ref.up_vector(1.3, p.latitude)
    np.testing.assert_allclose(ref.torque_vector(up, 1.3, p), 0.0, atol=1e-16)


def test_scalar_rhs_singular_at_pole():
    with pytest.raises(ValueError, match="singular"):
        ref.scalar_rhs(0.0, 1.0, 0.0, all_m(0.01))


def test_great_circle_angle():
    a = np.array([[1.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 2.0], [1.0, 0.0, 0.0]])
    b = np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 3.0], [1.0, 1e-13, 0.0]])
    np.testing.assert_allclose(
        ref.great_circle_angle(a, b), [math.pi / 2, math.pi, 0.0, 1e-13], rtol=1e-12, atol=0
    )


def test_axis_angles_known_values():
    k = np.array(
        [
            [0.0, 0.0, 1.0],  # pole first: sigma backfilled from the first defined value
            [math.sin(0.5) * math.cos(3.0), math.sin(0.5) * math.sin(3.0), math.cos(0.5)],
            [math.sin(0.5) * math.cos(3.2), math.sin(0.5) * math.sin(3.2), math.cos(0.5)],
            [0.0, 0.0, -1.0],  # pole: hold previous
            [math.sin(2.0) * math.cos(3.4), math.sin(2.0) * math.sin(3.4), math.cos(2.0)],
        ]
    )
    mu, rho, sigma = ref.axis_angles(k)
    np.testing.assert_allclose(rho, [0.0, 0.5, 0.5, math.pi, 2.0], atol=1e-15)
    np.testing.assert_allclose(mu, np.cos(rho), atol=1e-15)
    np.testing.assert_allclose(sigma, [3.0, 3.0, 3.2, 3.2, 3.4], atol=1e-14)


def test_axis_angles_unwraps():
    s = np.linspace(0.0, 20.0, 400)
    k = np.stack([np.cos(s), np.sin(s), np.zeros_like(s)], axis=-1)
    _, _, sigma = ref.axis_angles(k)
    np.testing.assert_allclose(sigma, s, atol=1e-12)


@pytest.mark.parametrize("bad_t", [[], [[0.0, 1.0]], [-1.0, 0.0], [0.0, 2.0, 1.0], [0.0, np.nan]])
def test_time_grid_validation(bad_t):
    with pytest.raises(ValueError, match="t must"):
        ref.simulate_vector(all_m(0.01, rho0=0.5), bad_t)


# ---------------------------------------------------------------------------
# vector vs scalar form
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("lat_deg", [-60.0, 0.0, 30.0])
def test_vector_matches_scalar_form(lat_deg):
    p = all_m(0.01, latitude=deg(lat_deg), rho0=deg(50), sigma0=0.2)
    kv = ref.simulate_vector(p, T30)
    ys = ref.simulate_scalar(p, T30)
    assert ref.great_circle_angle(kv, axis_from_mu_sigma(ys)).max() < TOL
    mu, _, sigma = ref.axis_angles(kv)
    np.testing.assert_allclose(mu, ys[:, 0], rtol=0, atol=TOL)
    np.testing.assert_allclose(sigma, ys[:, 1], rtol=0, atol=TOL)


def test_simulate_scalar_rejects_pole():
    with pytest.raises(ValueError, match="pole"):
        ref.simulate_scalar(all_m(0.01, rho0=0.0), T3)


def test_start_time_after_zero():
    """t need not start at 0; the state at t = 0 is still k0."""
    p = all_m(0.05, latitude=deg(10), rho0=deg(40))
    full = ref.simulate_vector(p, T3)
    late = ref.simulate_vector(p, T3[100:])
    assert ref.great_circle_angle(full[100:], late).max() < TOL
    np.testing.assert_allclose(ref.simulate_vector(p, [0.0]), [p.initial_axis()])


# ---------------------------------------------------------------------------
# exact m11-only solution
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("rho_deg", [0.0, 50.0, 180.0])
@pytest.mark.parametrize("lat_deg", [-90.0, -30.0, 0.0, 45.0, 90.0])
def test_exact_m11_matches_integration(lat_deg, rho_deg):
    p = ref.DriftParameters(m11=0.01, latitude=deg(lat_deg), rho0=deg(rho_deg), sigma0=0.3)
    err = ref.great_circle_angle(ref.simulate_vector(p, T30), ref.exact_m11_only(p, T30))
    assert err.max() < TOL


@pytest.mark.parametrize(("m11", "lat_deg"), [(0.2, 30.0), (-0.3, -70.0), (1.0, 90.0)])
def test_exact_m11_large_coefficient(m11, lat_deg):
    p = ref.DriftParameters(m11=m11, latitude=deg(lat_deg), rho0=deg(70), sigma0=-1.0)
    err = ref.great_circle_angle(ref.simulate_vector(p, T3), ref.exact_m11_only(p, T3))
    assert err.max() < TOL


@pytest.mark.parametrize("field", ["m12", "m21", "m22"])
def test_exact_m11_rejects_other_coefficients(field):
    p = ref.DriftParameters(m11=0.01, rho0=0.5, **{field: 1e-6})
    with pytest.raises(ValueError, match=field):
        ref.exact_m11_only(p, T3)


def test_exact_m11_reproduces_paper_4_1():
    """Equator, m11 only: (4.1) holds to O(m^2), including the secular term -m11^2 tau/2."""
    m11 = 0.01
    p = ref.DriftParameters(m11=m11, rho0=deg(50))
    tau = p.earth_rate * T30
    mu, _, sigma = ref.axis_angles(ref.exact_m11_only(p, T30))
    mu0, nu0 = math.cos(p.rho0), math.sin(p.rho0)
    mu_41 = mu0 + m11 * nu0 * (np.cos(tau) - 1.0)
    secular = -(m11**2) * tau / 2.0
    sigma_41 = secular - (mu0 / nu0) * m11 * np.sin(tau)
    assert np.abs(mu - mu_41).max() < 5 * m11**2
    assert np.abs(sigma - sigma_41).max() < 0.1 * abs(secular[-1])
    # without the secular term ((4.2)) the error is of the order of that term
    assert np.abs(sigma - (sigma_41 - secular)).max() > 0.9 * abs(secular[-1])


# ---------------------------------------------------------------------------
# invariants
# ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    "params",
    [
        pytest.param(all_m(0.01, latitude=deg(30), rho0=deg(50)), id="all-0.01"),
        pytest.param(all_m(0.1, latitude=deg(30), rho0=deg(30)), id="fig5"),
        pytest.param(all_m(0.1, latitude=deg(-60), rho0=0.0), id="start-at-north-pole"),
        pytest.param(
            ref.DriftParameters(m21=0.1, latitude=deg(45), rho0=deg(80)), id="m21-to-pole"
        ),
    ],
)
def test_unit_norm_preserved(params):
    k = ref.simulate_vector(params, T30)
    assert k.shape == (T30.size, 3)
    assert np.abs(np.linalg.norm(k, axis=1) - 1.0).max() < 1e-10


def test_m21_drives_axis_to_north_pole():
    """Sanity check of the physics (model.md section 3): f1mu = m21 sin(phi) > 0 -> mu -> +1."""
    p = ref.DriftParameters(m21=0.1, latitude=deg(45), rho0=deg(80))
    mu, _, _ = ref.axis_angles(ref.simulate_vector(p, T30))
    assert mu[-1] > 0.99


def test_direction_converged_near_attractor():
    """All m = 0.1 at -60 deg: the axis settles near an attracting direction, where the
    literal off-sphere extension of m is radially unstable (about 2e-8 rad error after
    30 days); the homogeneous extension used by simulate_vector stays at ~1e-12."""
    p = all_m(0.1, latitude=deg(-60), rho0=0.0)
    coarse = ref.simulate_vector(p, T30)
    fine = ref.simulate_vector(p, T30, rtol=1e-13, atol=1e-16)
    assert ref.great_circle_angle(coarse, fine).max() < TOL
