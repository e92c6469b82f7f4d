"""NGCompensator on a moving base (moving-base.md; issue 12).

The vehicle is NGVehicle (a ship at 20 kn on four legs, no sea motion); the compensator is
fed its specific force and route point at each communication point, as a navigation system
would (held over the step). Its predictions are judged against references written here,
independently of the C: scipy DOP853 on the moving-base model dk/dtau = s [A (n x k) +
B (n - c k)], with f held over each step (what `numerical` integrates) or splined from
minute samples (the truth for the averaged methods). `second` on the route is judged
against its own error at a fixed base for the same (unequal, mixed-sign) coefficients,
here, flying north at 230 m/s, and on examples/ship.toml's calm ten days as `ngfmu paper`
runs it. NGFMU_SLOW=1 runs the route for 10 days instead of 3.
"""

from __future__ import annotations

import math
import os
import re
from dataclasses import replace
from functools import cache
from pathlib import Path

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException
from scipy.integrate import solve_ivp
from scipy.interpolate import CubicSpline

from ngfmu.fmu.variables import BASE, COMPENSATION_METHOD
from ngfmu.models.reference import great_circle_angle
from ngfmu.models.vehicle import Leg, Vehicle, normal_gravity
from ngfmu.run.driver import FmuInstance
from ngfmu.run.scenario import load_scenario
from ngfmu.run.system import run_driver
from ngfmu.units import DAY, EARTH_RATE, KNOT, RAD_TO_ARCSEC

R = math.radians
ROOT = Path(__file__).resolve().parent.parent
HOUR = 3600.0
COEFFICIENTS = {"m11": 0.012, "m12": -0.007, "m21": 0.009, "m22": 0.011}
LATITUDE0 = R(44.0)
AXIS = {"rho0": R(50.0), "sigma0": R(20.0)}
SHIP = Vehicle(latitude0=LATITUDE0, longitude0=R(10.0), legs=(
    Leg(R(90.0), 20 * KNOT, 30 * HOUR), Leg(R(20.0), 20 * KNOT, 40 * HOUR),
    Leg(R(250.0), 20 * KNOT, 60 * HOUR), Leg(R(160.0), 20 * KNOT, 200 * HOUR)))
DAYS = 10.0 if os.environ.get("NGFMU_SLOW") == "1" else 3.0
STEP = 600.0
INPUTS = ("f_x", "f_y", "f_z", "nav_latitude", "nav_longitude")
G_REF = normal_gravity(LATITUDE0, 0.0)


@cache
def _track(fmu_dir: Path, days: float, interval: float = 60.0, route: Vehicle = SHIP
           ) -> np.ndarray:
    """NGVehicle's f and route point every ``interval`` s."""
    with FmuInstance(fmu_dir / "NGVehicle.fmu") as vehicle:
        return vehicle.run(route.start_values(), stop_time=days * DAY, output_interval=interval,
                           outputs=["f_x", "f_y", "f_z", "latitude", "longitude"])


def _forces(track: np.ndarray) -> np.ndarray:
    return np.stack([track["f_x"], track["f_y"], track["f_z"]], axis=1)


def _rhs(k: np.ndarray, f: np.ndarray, m: dict[str, float], g_ref: float = G_REF) -> np.ndarray:
    """dk/dtau on the moving base (moving-base.md), two harmonics, force_exponent 1."""
    magnitude = float(np.linalg.norm(f))
    n = f / magnitude
    c = float(k @ n)
    a = m["m11"] - 2 * m["m12"] * c
    b = m["m21"] - 2 * m["m22"] * c
    return magnitude / g_ref * (a * np.cross(n, k) + b * (n - c * k))


def _k0() -> np.ndarray:
    rho, sigma = AXIS["rho0"], AXIS["sigma0"]
    return np.array([math.sin(rho) * math.cos(sigma), math.sin(rho) * math.sin(sigma),
                     math.cos(rho)])


def _held_reference(forces: np.ndarray, steps: int) -> np.ndarray:
    """The axis at each communication point with f held over each step (STEP s)."""
    k = _k0()
    out = [k]
    h = STEP * EARTH_RATE
    for i in range(steps):
        f = forces[i]
        sol = solve_ivp(lambda _tau, y, f=f: _rhs(y, f, COEFFICIENTS), (0.0, h), k,
                        method="DOP853", rtol=1e-13, atol=1e-14)
        k = sol.y[:, -1]
        out.append(k)
    return np.array(out)


@cache
def _truth(fmu_dir: Path, days: float, step: float = STEP, route: Vehicle = SHIP,
           g_ref: float = G_REF) -> np.ndarray:
    """The axis every ``step`` s with f splined from minute samples (no sea motion: smooth)."""
    track = _track(fmu_dir, days, route=route)
    spline = CubicSpline(track["time"], _forces(track))
    times = np.arange(0.0, days * DAY + 1.0, step)
    sol = solve_ivp(lambda tau, k: _rhs(k, spline(tau / EARTH_RATE), COEFFICIENTS, g_ref),
                    (0.0, times[-1] * EARTH_RATE), _k0(), method="DOP853", rtol=1e-12,
                    atol=1e-13, t_eval=times * EARTH_RATE, max_step=0.05)
    return sol.y.T


@cache
def _force_derivatives(fmu_dir: Path, days: float) -> np.ndarray:
    """NGVehicle's df/dt and d2f/dt2 (m/s^3, m/s^4) every STEP s (its output derivatives),
    rows of [df_x, df_y, df_z, d2f_x, d2f_y, d2f_z]."""
    return _vehicle_derivatives(fmu_dir, days)[:, :6]


@cache
def _position_rates(fmu_dir: Path, days: float) -> np.ndarray:
    """NGVehicle's d(latitude)/dt, d(longitude)/dt (rad/s) every STEP s."""
    return _vehicle_derivatives(fmu_dir, days)[:, 6:]


@cache
def _vehicle_derivatives(fmu_dir: Path, days: float) -> np.ndarray:
    """Rows of [df/dt, d2f/dt2, d(latitude)/dt, d(longitude)/dt] every STEP s."""
    with FmuInstance(fmu_dir / "NGVehicle.fmu") as vehicle:
        slave = vehicle.slave
        vehicle.set_parameters(SHIP.start_values())
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        slave.exitInitializationMode()
        vrs = vehicle.value_references(["f_x", "f_y", "f_z"])
        position = vehicle.value_references(["latitude", "longitude"])
        rows = []
        for i in range(round(days * DAY / STEP) + 1):
            if i > 0:
                slave.doStep((i - 1) * STEP, STEP)
            rows.append([*slave.getRealOutputDerivatives(vrs, [1, 1, 1]),
                         *slave.getRealOutputDerivatives(vrs, [2, 2, 2]),
                         *slave.getRealOutputDerivatives(position, [1, 1])])
    return np.array(rows)


def _compensate(fmu: Path, method: str, track: np.ndarray | None, days: float, *,
                derivatives: np.ndarray | None = None, rates: np.ndarray | None = None,
                step: float = STEP, **parameters: float) -> np.ndarray:
    """k_hat every ``step`` s; on the moving base the inputs of each communication point from
    ``track`` (sampled every ``step`` s or a divisor of it), with the time derivatives of f
    ``derivatives`` (rows of :func:`_force_derivatives`) when given, else held, and those
    of the position ``rates`` (rad/s, rows of d(nav_latitude)/dt, d(nav_longitude)/dt; a
    NaN row: none at that point)."""
    every = 1 if track is None else round(step / (track["time"][1] - track["time"][0]))
    with FmuInstance(fmu) as inst:
        slave = inst.slave
        base = "fixed" if track is None else "moving"
        inst.set_parameters({**COEFFICIENTS, **AXIS, "latitude": LATITUDE0, "g_ref": G_REF,
                             "method": COMPENSATION_METHOD.value(method),
                             "base": BASE.value(base), **parameters})
        vr_in = inst.value_references(INPUTS)
        vr_out = inst.value_references(["k_hat_x", "k_hat_y", "k_hat_z"])

        def set_inputs(i: int) -> None:
            if track is not None:
                row = track[i * every]
                slave.setReal(vr_in, [row["f_x"], row["f_y"], row["f_z"], row["latitude"],
                                      row["longitude"]])
            if derivatives is not None:
                slave.setRealInputDerivatives(vr_in[:3] * 2, [1, 1, 1, 2, 2, 2],
                                              list(derivatives[i]))
            if rates is not None and not np.isnan(rates[i]).any():
                slave.setRealInputDerivatives(vr_in[3:], [1, 1], list(rates[i]))

        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        set_inputs(0)
        slave.exitInitializationMode()
        out = [slave.getReal(vr_out)]
        steps = round(days * DAY / step)
        for i in range(steps):
            set_inputs(i)
            slave.doStep(i * step, step)
            out.append(slave.getReal(vr_out))
    return np.array(out)


def _fixed_truth(fmu_dir: Path, days: float, step: float = STEP,
                 latitude: float = LATITUDE0) -> np.ndarray:
    with FmuInstance(fmu_dir / "NGDrift.fmu") as drift:
        r = drift.run({**COEFFICIENTS, **AXIS, "latitude": latitude}, stop_time=days * DAY,
                      output_interval=step, outputs=["k_x", "k_y", "k_z"])
    return np.stack([r["k_x"], r["k_y"], r["k_z"]], axis=1)


def _arcsec(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return great_circle_angle(a, b) * RAD_TO_ARCSEC


def test_numerical_agrees_with_a_reference_that_holds_f(fmu_dir):
    """`numerical` on the move: the full model with f held over each 600 s step."""
    days = 3.0
    track = _track(fmu_dir, days, STEP)
    k_hat = _compensate(fmu_dir / "NGCompensator.fmu", "numerical", track, days)
    reference = _held_reference(_forces(track), len(k_hat) - 1)
    error = _arcsec(k_hat, reference)
    print(f"numerical, 3 days: max {error.max():.1e} arcsec from the held-f reference")
    assert error.max() < 1e-3, error.max()
    # and it moves: the held f lags the continuous one, and the drift is thousands of arcsec
    assert _arcsec(reference[-1:], _k0()[None])[0] > 1000.0


def test_numerical_with_input_derivatives_on_the_route(fmu_dir):
    """`numerical` fed NGVehicle's f with its first and second derivatives at the 600 s
    points (the quadratic of each step) against the truth: on the first leg (30 h, no
    manoeuvre) the held f's lag is gone to what the quadratic leaves over a step; the turns
    (their 120 s manoeuvres start at a communication point, and the quadratic there
    extrapolates the turn over the whole 600 s step) add what the held f lost."""
    days = DAYS
    track = _track(fmu_dir, days, STEP)
    truth = _truth(fmu_dir, days)
    fmu = fmu_dir / "NGCompensator.fmu"
    quadratic = _arcsec(_compensate(fmu, "numerical", track, days,
                                    derivatives=_force_derivatives(fmu_dir, days)), truth)
    held = _arcsec(_compensate(fmu, "numerical", track, days), truth)
    first_leg = slice(0, round(30 * HOUR / STEP) + 1)
    print(f"numerical, {days:g} days on the route at 600 s: max error {quadratic.max():.3g} "
          f"arcsec with input derivatives ({quadratic[first_leg].max():.2g} on the first "
          f"leg), {held.max():.3g} held ({held[first_leg].max():.3g})")
    assert held[first_leg].max() > 10.0
    assert quadratic[first_leg].max() < held[first_leg].max() / 1000
    assert quadratic[first_leg].max() < 0.1


def test_position_rates_from_input_derivatives(fmu_dir):
    """first, improved and second take the position's rates from the first-order input
    derivatives of nav_latitude, nav_longitude when they are set: set to the backward
    differences the methods otherwise take, the results are those (to rounding); set to
    NGVehicle's own rates (the first step too, which differences cannot know), `second`
    on the route stays as close to the truth as with the differences."""
    days = 1.0
    track = _track(fmu_dir, days, STEP)
    fmu = fmu_dir / "NGCompensator.fmu"
    position = np.stack([track["latitude"], track["longitude"]], axis=1)
    differences = np.vstack([[np.nan, np.nan], np.diff(position, axis=0) / STEP])
    rates = _position_rates(fmu_dir, days)
    truth = _truth(fmu_dir, days)
    for method in ("first", "improved", "second"):
        plain = _compensate(fmu, method, track, days)
        same = _compensate(fmu, method, track, days, rates=differences)
        assert _arcsec(plain, same).max() < 1e-6, method
        wrong = _compensate(fmu, method, track, days, rates=3 * differences)
        assert _arcsec(plain, wrong).max() > 1e-3, method  # the derivatives are used
    plain = _arcsec(_compensate(fmu, "second", track, days), truth).max()
    exact = _arcsec(_compensate(fmu, "second", track, days, rates=rates), truth).max()
    print(f"second, {days:g} day on the route: max error {exact:.3f} arcsec with the "
          f"position's rates as input derivatives, {plain:.3f} with backward differences")
    assert exact < 1.1 * plain, (exact, plain)


def _drift_held(fmu: Path, track: np.ndarray, days: float) -> np.ndarray:
    """NGDrift on the moving base, fed ``track``'s f at each communication point (held)."""
    with FmuInstance(fmu) as inst:
        slave = inst.slave
        inst.set_parameters({**COEFFICIENTS, **AXIS, "latitude": LATITUDE0, "g_ref": G_REF,
                             "base": BASE.value("moving")})
        vr_in = inst.value_references(["f_x", "f_y", "f_z"])
        vr_out = inst.value_references(["k_x", "k_y", "k_z"])
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        slave.exitInitializationMode()
        out = [slave.getReal(vr_out)]
        for i in range(round(days * DAY / STEP)):
            slave.setReal(vr_in, [track[i]["f_x"], track[i]["f_y"], track[i]["f_z"]])
            slave.doStep(i * STEP, STEP)
            out.append(slave.getReal(vr_out))
    return np.array(out)


def test_numerical_is_ngdrift_fed_the_same_force(fmu_dir):
    """Done-when: `numerical` on the move is within 1e-3 arcsec of NGDrift fed the same f."""
    days = 3.0
    track = _track(fmu_dir, days, STEP)
    k_hat = _compensate(fmu_dir / "NGCompensator.fmu", "numerical", track, days)
    k = _drift_held(fmu_dir / "NGDrift.fmu", track, days)
    assert _arcsec(k_hat, k).max() < 1e-3, _arcsec(k_hat, k).max()
    assert _arcsec(k[-1:], _k0()[None])[0] > 1000.0  # the axis does move


@cache
def _route_errors(fmu_dir: Path, method: str, days: float) -> tuple[float, float]:
    """Max error over the run (arcsec) on the ship route and at the fixed base."""
    fmu = fmu_dir / "NGCompensator.fmu"
    moving = _compensate(fmu, method, _track(fmu_dir, days), days)
    fixed = _compensate(fmu, method, None, days)
    return (float(_arcsec(moving, _truth(fmu_dir, days)).max()),
            float(_arcsec(fixed, _fixed_truth(fmu_dir, days)).max()))


def test_second_on_the_ship_route_stays_within_twice_its_fixed_base_error(fmu_dir):
    moving, fixed = _route_errors(fmu_dir, "second", DAYS)
    print(f"second, {DAYS:g} days: max error {moving:.2f} arcsec on the route, "
          f"{fixed:.2f} at the fixed base")
    assert fixed > 1.0  # the fixed-base error is the method's own, not a broken truth
    assert moving < 2.0 * fixed, (moving, fixed)


AIRCRAFT_NORTH = Vehicle(latitude0=R(20.0), longitude0=R(10.0),
                        legs=(Leg(R(0.0), 230.0, 7 * HOUR),))
"""Due north at 230 m/s, height 0: phi' = 0.5 U, the latitude from 20 deg to 64 deg in 6 h."""


def test_second_flying_north_as_at_the_fixed_base(fmu_dir):
    """The slow latitude at second order (tools/derive_moving.py, claim 4): flying north at
    230 m/s (phi'/U = 0.5) the re-anchoring's secular term of order m^2 phi' is about 5e-5
    per radian of the Earth's turn; solved exactly it leaves second at its fixed-base error
    (9.4 arcsec against 1.6 with a single fixed-point step). 10 s steps, 6 h."""
    days, step = 0.25, 10.0
    g_ref = normal_gravity(AIRCRAFT_NORTH.latitude0, 0.0)
    fmu = fmu_dir / "NGCompensator.fmu"
    track = _track(fmu_dir, days, step, AIRCRAFT_NORTH)
    assert math.degrees(track["latitude"][-1]) > 60.0
    moving = _compensate(fmu, "second", track, days, step=step, g_ref=g_ref,
                         latitude=AIRCRAFT_NORTH.latitude0)
    fixed = _compensate(fmu, "second", None, days, step=step, latitude=AIRCRAFT_NORTH.latitude0)
    error = _arcsec(moving, _truth(fmu_dir, days, step, AIRCRAFT_NORTH, g_ref)).max()
    own = _arcsec(fixed, _fixed_truth(fmu_dir, days, step, AIRCRAFT_NORTH.latitude0)).max()
    print(f"second flying north, 6 h: {error:.2f} arcsec, {own:.2f} at the fixed base")
    assert own > 0.3  # the method's own error, not a broken truth
    assert error < 1.5 * own, (error, own)


def _ship_example_error(fmu_dir: Path, **change: object) -> float:
    """second's largest error (arcsec) against NGDrift over examples/ship.toml's ten days, as
    ``ngfmu paper`` runs it: the calm route at 60 s steps (NGDrift fed f with its second
    derivatives), or with ``change`` (``vehicle=None, latitude_deg=...``: a fixed base)."""
    ship = load_scenario(ROOT / "examples" / "ship.toml")
    assert ship.vehicle is not None
    calm = replace(ship, vehicle=ship.vehicle.calm(), step_s=60.0, engine="driver",
                   method="second")
    if "vehicle" in change:
        change = {"g_ref": None, "force_exponent": None, "step_s": 600.0, **change}
    result = run_driver(replace(calm, **change), fmu_dir)
    return float(np.max(result["residual"])) * RAD_TO_ARCSEC


def test_second_on_the_ship_example_within_twice_its_fixed_base_error(fmu_dir):
    """Issue 12's Done-when on examples/ship.toml (ten days at 20 kn from 40 deg N, calm): the
    route against the fixed base at the start, and beside it the fixed base at the route's
    southern and northern latitudes (30 and 50 deg), where the method's own error is larger."""
    route = _ship_example_error(fmu_dir)
    fixed = {lat: _ship_example_error(fmu_dir, vehicle=None, latitude_deg=lat)
             for lat in (40.0, 30.0, 50.0)}
    print(f"second on examples/ship.toml, 10 days calm: {route:.2f} arcsec; fixed base at "
          + ", ".join(f"{lat:g} deg: {e:.2f}" for lat, e in fixed.items()))
    assert fixed[40.0] > 1.0
    assert route < 2.0 * fixed[40.0], (route, fixed)
    assert route < min(fixed[30.0], fixed[50.0]), (route, fixed)


@pytest.mark.parametrize("method", ["first", "improved"])
def test_first_and_improved_on_the_route_as_at_the_fixed_base(fmu_dir, method):
    """Their errors (first order: the m^2 terms they leave out) are those of the fixed
    base within a quarter: the transport rate and the latitude change are taken in."""
    moving, fixed = _route_errors(fmu_dir, method, DAYS)
    print(f"{method}, {DAYS:g} days: max error {moving:.0f} arcsec on the route, "
          f"{fixed:.0f} at the fixed base")
    assert 0.75 * fixed < moving < 1.25 * fixed, (moving, fixed)


def test_the_route_matters_to_the_reference(fmu_dir):
    """The truth on the route is not the fixed-base drift: the comparison has teeth."""
    gap = _arcsec(_truth(fmu_dir, DAYS), _fixed_truth(fmu_dir, DAYS)).max()
    assert gap > 50 * _route_errors(fmu_dir, "second", DAYS)[0], gap


@pytest.mark.parametrize("method", ["first", "improved", "second", "numerical"])
def test_a_vehicle_at_rest_gives_the_fixed_base(fmu_dir, method):
    """At rest with g_ref = gamma(phi, 0): f = g_ref up(tau), the vertical's phase is tau."""
    days = 2.0
    rest = Vehicle(latitude0=LATITUDE0, longitude0=R(10.0))
    with FmuInstance(fmu_dir / "NGVehicle.fmu") as vehicle:
        track = vehicle.run(rest.start_values(), stop_time=days * DAY, output_interval=STEP,
                            outputs=["f_x", "f_y", "f_z", "latitude", "longitude"])
    fmu = fmu_dir / "NGCompensator.fmu"
    moving = _compensate(fmu, method, track, days)
    fixed = _compensate(fmu, method, None, days)
    # numerical holds f over the step (the lag of moving-base.md); the others see the
    # vertical of the position, exactly up(tau)
    limit = 200.0 if method == "numerical" else 1e-5
    error = _arcsec(moving, fixed).max()
    assert error < limit, error
    drift = _arcsec(fixed[-1:], _k0()[None])[0]
    assert drift > 1000.0


def _instance_log(fmu: Path, parameters: dict[str, float], inputs: dict[str, float],
                  steps: int = 2) -> tuple[list[str], str | None]:
    """Error messages of a short run, and the failing call (None: it ran)."""
    with FmuInstance(fmu) as inst:
        slave = inst.slave
        inst.set_parameters({"base": BASE.value("moving"), **parameters})
        failed = None
        try:
            slave.setupExperiment(startTime=0.0)
            slave.enterInitializationMode()
            failed = "setReal"
            slave.setReal(inst.value_references(list(inputs)), list(inputs.values()))
            failed = "exitInitializationMode"
            slave.exitInitializationMode()
            failed = "doStep"
            for i in range(steps):
                slave.doStep(i * STEP, STEP)
            failed = None
        except FMICallException:
            pass
        return [r.message for r in inst.log if r.status == "Error"], failed


@pytest.mark.parametrize(("name", "value", "pattern"), [
    ("f_x", math.nan, r"f_x.*not finite"),
    ("f_z", math.inf, r"f_z.*not finite"),
    ("nav_latitude", 1.6, r"nav_latitude.*1\.6.*out of range"),
    ("nav_latitude", -1.58, r"nav_latitude.*out of range"),
])
def test_bad_inputs_are_refused_with_a_message(fmu_dir, name, value, pattern):
    errors, failed = _instance_log(fmu_dir / "NGCompensator.fmu", {}, {name: value})
    assert failed == "setReal"
    assert any(re.search(pattern, e) for e in errors), errors


@pytest.mark.parametrize("method", ["second", "numerical"])
def test_a_zero_specific_force_is_refused(fmu_dir, method):
    errors, failed = _instance_log(
        fmu_dir / "NGCompensator.fmu", {"method": COMPENSATION_METHOD.value(method)},
        {"f_x": 0.0, "f_y": 0.0, "f_z": 0.0})
    assert failed == "exitInitializationMode"
    assert any("(f_x, f_y, f_z) = (0, 0, 0)" in e and "free fall" in e for e in errors), errors


def test_higher_harmonics_on_the_move_need_numerical(fmu_dir):
    errors, failed = _instance_log(fmu_dir / "NGCompensator.fmu",
                                   {"method": COMPENSATION_METHOD.value("second"), "m13": 0.002},
                                   {})
    assert failed == "exitInitializationMode"
    assert any("m13 ... m26" in e and "numerical" in e for e in errors), errors
    _, failed = _instance_log(fmu_dir / "NGCompensator.fmu",
                              {"method": COMPENSATION_METHOD.value("numerical"), "m13": 0.002}, {})
    assert failed is None


def test_a_vertical_that_stops_turning_is_refused(fmu_dir):
    """Flying west as fast as the Earth turns leaves no fast phase to average over."""
    fmu = fmu_dir / "NGCompensator.fmu"
    with FmuInstance(fmu) as inst:
        slave = inst.slave
        inst.set_parameters({"base": BASE.value("moving"),
                             "method": COMPENSATION_METHOD.value("first")})
        vr = inst.value_references(["nav_longitude"])
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        slave.exitInitializationMode()
        slave.doStep(0.0, STEP)
        slave.setReal(vr, [-0.9 * EARTH_RATE * STEP])  # lambda' = -0.9 U
        with pytest.raises(FMICallException):
            slave.doStep(STEP, STEP)
        errors = [r.message for r in inst.log if r.status == "Error"]
    assert any("1 + lambda'/U = 0.1" in e and "numerical" in e for e in errors), errors
