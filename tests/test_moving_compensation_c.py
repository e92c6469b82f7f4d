"""The moving compensator's vertical (fmu_src/core/moving_compensation.c,
navigation_specific_force and wgs84_radii) against the independent model
ngfmu.models.vehicle.

On a steady loxodrome at height 0 the navigation equations' specific force
f = r'' + 2 Omega x r' + gamma up is exact; the reference is the eighth-order central
difference of the vehicle's ECEF position in mpmath (specific_force_xi), projected on the
local north, east and up of the route point. The C is reached through ctypes.
"""

from __future__ import annotations

import ctypes
import math
from pathlib import Path

import numpy as np
import pytest

from ngfmu.fmu.compiler import compile_executable
from ngfmu.models.vehicle import Leg, Route, Vehicle, normal_gravity, specific_force_xi
from ngfmu.units import EARTH_RATE

ROOT = Path(__file__).resolve().parents[1]
CORE = ROOT / "fmu_src" / "core"
F64 = ctypes.POINTER(ctypes.c_double)
WGS84_A, WGS84_E2 = 6378137.0, 0.0066943799901413165
SOURCES = ("moving_compensation.c", "first_approximation.c", "harmonic_first.c",
           "harmonic_terms.c", "second_approximation.c", "second_order_terms.c",
           "harmonic_second.c", "dop853.c", "drift_field.c")
"""The moving compensator and the fixed-base one it is compared with."""


@pytest.fixture(scope="module")
def lib(tmp_path_factory: pytest.TempPathFactory) -> ctypes.CDLL:
    path = compile_executable(CORE, SOURCES, tmp_path_factory.mktemp("nav") / "libnav.so",
                              ["-O1", "-fPIC", "-shared"])
    library = ctypes.CDLL(str(path))
    library.navigation_specific_force.argtypes = [ctypes.c_double] * 4 + [F64] * 3
    library.navigation_specific_force.restype = None
    library.wgs84_radii.argtypes = [ctypes.c_double, F64, F64]
    library.wgs84_radii.restype = None
    return library


def _navigation(lib: ctypes.CDLL, latitude: float, v_north: float,
                v_east: float) -> tuple[float, float, float]:
    out = [ctypes.c_double() for _ in range(3)]
    lib.navigation_specific_force(latitude, v_north, v_east, EARTH_RATE,
                                  *(ctypes.byref(x) for x in out))
    return out[0].value, out[1].value, out[2].value


def _local_frame(latitude: float, longitude: float) -> np.ndarray:
    """Rows: north, east, up of geodetic (latitude, longitude) in the Earth frame."""
    sl, cl, so, co = (math.sin(latitude), math.cos(latitude), math.sin(longitude),
                      math.cos(longitude))
    return np.array([[-sl * co, -sl * so, cl], [-so, co, 0.0], [cl * co, cl * so, sl]])


@pytest.mark.parametrize(("latitude_deg", "heading_deg", "speed"),
                         [(44.0, 35.0, 20 * 0.5144444444444445), (-33.0, 300.0, 230.0),
                          (61.0, 170.0, 250.0), (-5.0, 90.0, 180.0)])
def test_vertical_of_a_steady_loxodrome_is_the_independent_specific_force(
        lib, latitude_deg, heading_deg, speed):
    psi = math.radians(heading_deg)
    vehicle = Vehicle(latitude0=math.radians(latitude_deg), longitude0=math.radians(-20.0),
                      legs=(Leg(psi, speed, 4000.0),))
    route = Route(vehicle)
    for t in (300.0, 1700.0, 3500.0):
        latitude, longitude = route.position(t)
        rotation = vehicle.earth_rate * t - vehicle.longitude0
        c, s = math.cos(rotation), math.sin(rotation)
        f_xi = specific_force_xi(route, t)
        f_e = np.array([c * f_xi[0] + s * f_xi[1], -s * f_xi[0] + c * f_xi[1], f_xi[2]])
        f_north, f_east, f_up = _local_frame(latitude, longitude) @ f_e
        tilt_north, tilt_east, magnitude = _navigation(lib, latitude, speed * math.cos(psi),
                                                       speed * math.sin(psi))
        assert magnitude == pytest.approx(float(np.linalg.norm(f_e)), rel=1e-10, abs=0)
        assert tilt_north == pytest.approx(math.atan2(f_north, f_up), rel=0, abs=1e-10)
        assert tilt_east == pytest.approx(math.atan2(f_east, f_up), rel=0, abs=1e-10)
        # the motion matters: at rest the tilts are 0 and |f| is gamma
        assert abs(magnitude - normal_gravity(latitude, 0.0)) > 1e-4
        assert max(abs(tilt_north), abs(tilt_east)) > 1e-5


def test_wgs84_radii_are_the_textbook_formulas(lib):
    for latitude in (-1.2, -0.3, 0.0, 0.7, 1.5):
        n, m = ctypes.c_double(), ctypes.c_double()
        lib.wgs84_radii(latitude, ctypes.byref(n), ctypes.byref(m))
        w = 1 - WGS84_E2 * math.sin(latitude) ** 2
        assert n.value == pytest.approx(WGS84_A / math.sqrt(w), rel=1e-15)
        assert m.value == pytest.approx(WGS84_A * (1 - WGS84_E2) / w**1.5, rel=1e-15)
    # the poles' common radius a^2/b and the equator's a, b^2/a
    b = WGS84_A * math.sqrt(1 - WGS84_E2)
    lib.wgs84_radii(0.0, ctypes.byref(n), ctypes.byref(m))
    assert (n.value, m.value) == pytest.approx((WGS84_A, b * b / WGS84_A), rel=1e-15)


# ------------------------------------------------------------ the averaged methods (C)


class DriftEstimate(ctypes.Structure):
    _fields_ = [(name, ctypes.c_double) for name in
                ("m11", "m12", "m21", "m22", "latitude", "rho0", "sigma0")] + [
        ("m1h", ctypes.c_double * 4), ("m2h", ctypes.c_double * 4)]


class MovingVertical(ctypes.Structure):
    _fields_ = [(name, ctypes.c_double) for name in
                ("tau", "latitude", "latitude_rate", "phase", "phase_rate", "scale")]


M = {"m11": 0.012, "m12": -0.007, "m21": 0.009, "m22": 0.011}
RHO0, SIGMA0, PHI = math.radians(50.0), math.radians(20.0), 0.7
TOLERANCE = 1e-12


@pytest.fixture(scope="module")
def clib(lib: ctypes.CDLL) -> ctypes.CDLL:
    estimate, vertical = ctypes.POINTER(DriftEstimate), ctypes.POINTER(MovingVertical)
    lib.moving_compensator_init.argtypes = [ctypes.c_void_p, ctypes.c_int, estimate, vertical,
                                            ctypes.c_double]
    lib.moving_compensator_set_vertical.argtypes = [ctypes.c_void_p, vertical]
    lib.moving_compensator_axis.argtypes = [ctypes.c_void_p, ctypes.c_double, F64, F64]
    lib.first_approximation_init.argtypes = [ctypes.c_void_p, estimate]
    lib.first_approximation_axis.argtypes = [ctypes.c_void_p, ctypes.c_double, F64, F64]
    lib.improved_first_approximation_axis.argtypes = [ctypes.c_void_p, ctypes.c_double, F64,
                                                      F64]
    lib.second_approximation_init.argtypes = [ctypes.c_void_p, estimate, ctypes.c_double]
    lib.second_approximation_axis.argtypes = [ctypes.c_void_p, ctypes.c_double, F64, F64]
    for name in ("moving_compensator_init", "moving_compensator_set_vertical",
                 "moving_compensator_axis", "second_approximation_init",
                 "second_approximation_axis", "improved_first_approximation_axis"):
        getattr(lib, name).restype = ctypes.c_int
    return lib


def _estimate(m: dict[str, float], latitude: float = PHI) -> DriftEstimate:
    return DriftEstimate(m["m11"], m["m12"], m["m21"], m["m22"], latitude, RHO0, SIGMA0)


def _moving(lib: ctypes.CDLL, method: int, m: dict[str, float],
            verticals: list[tuple[float, ...]], taus: np.ndarray) -> np.ndarray:
    """The moving compensator's axis at ``taus``; ``verticals``: (tau, latitude,
    latitude_rate, phase, phase_rate, scale) of each step, the first at tau = 0."""
    state = ctypes.create_string_buffer(1 << 16)
    estimate = _estimate(m)
    assert lib.moving_compensator_init(state, method, ctypes.byref(estimate),
                                       ctypes.byref(MovingVertical(*verticals[0])),
                                       TOLERANCE) == 0
    out, k, sigma, following = [], (ctypes.c_double * 3)(), ctypes.c_double(), 1
    for tau in taus:
        while following < len(verticals) and verticals[following][0] <= tau:
            v = MovingVertical(*verticals[following])
            assert lib.moving_compensator_set_vertical(state, ctypes.byref(v)) == 0
            following += 1
        assert lib.moving_compensator_axis(state, tau, k, ctypes.byref(sigma)) == 0
        out.append(list(k))
    return np.array(out)


def _fixed(lib: ctypes.CDLL, method: int, m: dict[str, float], taus: np.ndarray) -> np.ndarray:
    """The fixed-base compensator (first_approximation.c, second_approximation.c)."""
    state = ctypes.create_string_buffer(1 << 20)
    estimate = _estimate(m)
    if method == 3:
        assert lib.second_approximation_init(state, ctypes.byref(estimate), TOLERANCE) == 0
    else:
        lib.first_approximation_init(state, ctypes.byref(estimate))
    axis = {1: lib.first_approximation_axis, 2: lib.improved_first_approximation_axis,
            3: lib.second_approximation_axis}[method]
    out, k, sigma = [], (ctypes.c_double * 3)(), ctypes.c_double()
    for tau in taus:
        axis(state, tau, k, ctypes.byref(sigma))
        out.append(list(k))
    return np.array(out)


def _angle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.arctan2(np.linalg.norm(np.cross(a, b), axis=1), np.sum(a * b, axis=1))


TAUS = np.linspace(0.0, 3 * 2 * math.pi, 61)[1:]  # three sidereal turns, ~3 days


@pytest.mark.parametrize("method", [1, 2, 3])
def test_moving_methods_with_the_vertical_at_rest_are_the_fixed_base(clib, method):
    """phi fixed, phase tau, rate 1, scale 1: the moving compensator is the fixed-base one
    (a separate code path, checked against the full model elsewhere)."""
    moving = _moving(clib, method, M, [(0.0, PHI, 0.0, 0.0, 1.0, 1.0)], TAUS)
    fixed = _fixed(clib, method, M, TAUS)
    assert np.max(_angle(moving, fixed)) < 1e-9
    # the axis moves by far more: the comparison means something
    k0 = np.array([math.sin(RHO0) * math.cos(SIGMA0), math.sin(RHO0) * math.sin(SIGMA0),
                   math.cos(RHO0)])
    assert np.max(_angle(fixed, np.tile(k0, (len(TAUS), 1)))) > 0.05


@pytest.mark.parametrize("method", [1, 2, 3])
def test_time_rescaling_of_the_vertical_is_a_rescaling_of_the_coefficients(clib, method):
    """dk/dtau = s T(k; up(theta0 + q tau)) is, in tau' = q tau, the model of the vertical at
    rate 1 with the coefficients s m / q: the axis at tau equals that one's at q tau."""
    q, s, theta0 = 1.031, 1.0042, 0.37
    moving = _moving(clib, method, M, [(0.0, PHI, 0.0, theta0, q, s)], TAUS)
    rescaled = {name: value * s / q for name, value in M.items()}
    reference = _moving(clib, method, rescaled, [(0.0, PHI, 0.0, theta0, 1.0, 1.0)], q * TAUS)
    assert np.max(_angle(moving, reference)) < 1e-9
    # q and s matter: unscaled coefficients at the same tau are far off
    plain = _moving(clib, method, M, [(0.0, PHI, 0.0, theta0, 1.0, 1.0)], TAUS)
    assert np.max(_angle(moving, plain)) > 1e-4


def _truth(verticals: list[tuple[float, ...]], taus: np.ndarray) -> np.ndarray:
    """scipy DOP853 (1e-13) of dk/dtau = s [A (n x k) + B (n - c k)], n the vertical of
    latitude phi + phi' (tau - tau_i) and phase theta_i + q (tau - tau_i) over step i."""
    from scipy.integrate import solve_ivp

    k = np.array([math.sin(RHO0) * math.cos(SIGMA0), math.sin(RHO0) * math.sin(SIGMA0),
                  math.cos(RHO0)])
    bounds = [v[0] for v in verticals] + [float(taus[-1])]
    out = []
    for i, (t0, lat, lat_rate, phase, rate, scale) in enumerate(verticals):
        def rhs(tau, y, t0=t0, lat=lat, lat_rate=lat_rate, phase=phase, rate=rate,
                scale=scale):
            phi, theta = lat + lat_rate * (tau - t0), phase + rate * (tau - t0)
            n = np.array([math.cos(phi) * math.cos(theta), math.cos(phi) * math.sin(theta),
                          math.sin(phi)])
            c = float(y @ n)
            a, b = M["m11"] - 2 * M["m12"] * c, M["m21"] - 2 * M["m22"] * c
            return scale * (a * np.cross(n, y) + b * (n - c * y))

        inside = taus[(taus > bounds[i]) & (taus < bounds[i + 1])]
        sol = solve_ivp(rhs, (bounds[i], bounds[i + 1]), k, method="DOP853", rtol=1e-13,
                        atol=1e-14, t_eval=[*inside, bounds[i + 1]])
        out += list(sol.y.T[:len(inside)])
        k = sol.y[:, -1]
    out.append(k)  # at taus[-1]
    return np.array(out)


def test_second_on_a_varying_vertical_against_scipy(clib):
    """A vehicle heading north-east at changing speed: the latitude rises, the phase rate and
    the scale change from step to step (steps of 0.05 rad of tau, ~11.5 min). `second` stays
    within three times its error at rest (measured 8.9" against 3.7" over 20 rad of tau, the
    latitude risen by 0.12 rad); `first` (no periodic terms, 6300") is far worse."""
    h, n_steps = 0.05, 400
    verticals, lat, phase = [], PHI, 0.0
    for i in range(n_steps):
        lat_rate = 0.006 + 0.002 * math.sin(i / 23.0)
        rate = 1.02 + 0.006 * math.cos(i / 17.0)
        scale = 1.0 + 0.003 * math.sin(i / 11.0)
        verticals.append((i * h, lat, lat_rate, phase, rate, scale))
        lat += lat_rate * h
        phase += rate * h
    taus = np.arange(1, n_steps + 1) * h - 0.5 * h  # inside the steps
    truth = _truth(verticals, taus)
    arcsec = math.radians(1.0 / 3600.0)
    error = np.max(_angle(_moving(clib, 3, M, verticals, taus), truth)) / arcsec
    rest = [(0.0, PHI, 0.0, 0.0, 1.0, 1.0)]
    at_rest = np.max(_angle(_moving(clib, 3, M, rest, taus), _truth(rest, taus))) / arcsec
    assert error < 3 * at_rest, (error, at_rest)
    first = np.max(_angle(_moving(clib, 1, M, verticals, taus), truth)) / arcsec
    assert first > 20 * error, (first, error)
