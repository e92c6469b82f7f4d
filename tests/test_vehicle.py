"""NGVehicle against moving-base.md and the independent model ngfmu.models.vehicle.

The specific force of the FMU comes from exact derivatives (Taylor jets in C); here it is
checked against the fixed-base vertical of model.md at rest, the exact Eotvos formula on an
eastward leg, and eighth-order central differences of the independent model's r_e(t)
(mpmath) on legs, manoeuvres and in a sea; its output derivatives against finite
differences of the FMU's own outputs.
"""

from __future__ import annotations

import math
import os
import subprocess
from pathlib import Path

import fmpy
import numpy as np
import pytest
from fmpy.fmi1 import FMICallException
from fmpy.fmi3 import FMU3Slave

from ngfmu.fmu.build import stage_sources
from ngfmu.fmu.compiler import (
    SANITIZERS,
    WARNINGS,
    compiler,
    fmi_headers_dir,
    sanitizers_unavailable,
)
from ngfmu.fmu.variables import NGVEHICLE
from ngfmu.models.vehicle import (
    Leg,
    Route,
    Sinusoid,
    Vehicle,
    ecef_to_geodetic,
    normal_gravity,
    position_e,
    specific_force_xi,
    track_specific_force,
)
from ngfmu.run.driver import FmuInstance
from ngfmu.units import EARTH_RATE, KNOT

FORCE = ("f_x", "f_y", "f_z")
SEA = {"surge": (Sinusoid(0.5, 13.0, 0.3),),
       "sway": (Sinusoid(1.0, 11.0, -0.7),),
       "heave": (Sinusoid(1.5, 9.0, 1.1), Sinusoid(-0.0, 10.0), Sinusoid(0.4, 6.5, -2.0))}
SHIP = Vehicle(latitude0=math.radians(44.0), longitude0=math.radians(-12.5), height0=8.0,
               legs=(Leg(math.radians(80.0), 20 * KNOT, 2400.0),
                     Leg(math.radians(260.0), 14 * KNOT, 1800.0),
                     Leg(math.radians(-35.0), 18 * KNOT, 1500.0)),
               manoeuvre_time=150.0, **SEA)
AIRCRAFT = Vehicle(latitude0=math.radians(-33.0), longitude0=math.radians(151.0),
                   height0=10500.0, legs=(Leg(math.radians(300.0), 230.0, 1200.0),
                                          Leg(math.radians(120.0), 210.0, 900.0),
                                          Leg(math.radians(200.0), 240.0, 600.0)),
                   manoeuvre_time=240.0)


@pytest.fixture(scope="module")
def fmu(fmu_dir):
    return fmu_dir / "NGVehicle.fmu"


def sample(fmu, vehicle: Vehicle, times, outputs=FORCE, orders=(), stop_time=None):
    """Outputs at ``times`` (s, increasing, communication points), and with ``orders`` their
    derivatives: {name: array}, {(name, order): array}."""
    values = {name: [] for name in outputs}
    derivatives = {(name, k): [] for name in outputs for k in orders}
    with FmuInstance(fmu) as inst:
        slave = inst.slave
        inst.set_parameters(vehicle.start_values())
        slave.setupExperiment(startTime=0.0, stopTime=stop_time)
        slave.enterInitializationMode()
        slave.exitInitializationMode()
        vrs = inst.value_references(list(outputs))
        now = 0.0
        for t in times:
            if t > now:
                slave.doStep(now, t - now)
                now = t
            for name, value in zip(outputs, slave.getReal(vrs), strict=True):
                values[name].append(value)
            for k in orders:
                got = slave.getRealOutputDerivatives(vrs, [k] * len(vrs))
                for name, value in zip(outputs, got, strict=True):
                    derivatives[(name, k)].append(value)
    return ({n: np.array(v) for n, v in values.items()},
            {key: np.array(v) for key, v in derivatives.items()})


def force(values) -> np.ndarray:
    return np.column_stack([values[name] for name in FORCE])


def angle_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Great-circle angle between rows of a and b, rad (atan2 form: accurate near 0)."""
    cross = np.linalg.norm(np.cross(a, b), axis=1)
    return np.arctan2(cross, np.einsum("ij,ij->i", a, b))


@pytest.mark.parametrize(("latitude_deg", "height"), [(45.0, 0.0), (-61.0, 2500.0),
                                                      (0.0, -40.0), (89.5, 300.0)])
def test_at_rest_force_is_normal_gravity_along_the_fixed_base_vertical(fmu, latitude_deg,
                                                                       height):
    phi = math.radians(latitude_deg)
    vehicle = Vehicle(latitude0=phi, longitude0=math.radians(23.0), height0=height)
    times = np.array([0.0, 600.0, 3 * 3600.0, 86400.0, 3 * 86400.0])
    values, _ = sample(fmu, vehicle, times)
    f = force(values)
    tau = EARTH_RATE * times
    up = np.column_stack([math.cos(phi) * np.cos(tau), math.cos(phi) * np.sin(tau),
                          np.full_like(tau, math.sin(phi))])  # model.md's up(tau)
    assert np.max(angle_between(f, up)) < 1e-12
    gamma = normal_gravity(phi, height)
    assert np.max(np.abs(np.linalg.norm(f, axis=1) / gamma - 1)) < 1e-9
    assert 9.77 < gamma < 9.84  # Somigliana's range: not a formula fed to itself


def test_eastward_leg_shows_the_exact_eotvos_change(fmu):
    phi, speed, height = math.radians(44.0), 20 * KNOT, 15.0
    vehicle = Vehicle(latitude0=phi, height0=height,
                      legs=(Leg(math.pi / 2, speed, 6 * 3600.0),))
    times = np.array([600.0, 3600.0, 5 * 3600.0])
    values, _ = sample(fmu, vehicle, times, (*FORCE, "latitude", "longitude"))
    n = 6378137.0 / math.sqrt(1 - 0.0066943799901413165 * math.sin(phi) ** 2)
    a = 2 * EARTH_RATE * speed + speed**2 / ((n + height) * math.cos(phi))
    gamma = normal_gravity(phi, height)
    expected = math.sqrt(gamma**2 - 2 * gamma * a * math.cos(phi) + a**2)
    magnitude = np.linalg.norm(force(values), axis=1)
    assert np.max(np.abs(magnitude / expected - 1)) < 1e-12
    # first order: 2 U V cos(phi) + V^2/(N + h), about 1.1e-3 m/s2 at 20 kn, 44 deg
    first_order = 2 * EARTH_RATE * speed * math.cos(phi) + speed**2 / (n + height)
    assert 1.0e-3 < first_order < 1.2e-3
    assert np.allclose(gamma - magnitude, first_order, rtol=1e-4, atol=0)
    # on the parallel, at the rate of the loxodrome
    assert np.max(np.abs(values["latitude"] - phi)) < 1e-13
    rate = speed / ((n + height) * math.cos(phi))
    assert np.allclose(values["longitude"], rate * times, rtol=1e-12, atol=0)


def _times_inside_segments(vehicle: Vehicle, n_per_segment: int = 2) -> list[float]:
    """Times well inside each segment of the route (manoeuvres and steady parts), and at
    rest after the stop."""
    route = Route(vehicle)
    times = []
    for segment in route.segments:
        end = segment.t0 + 400.0 if math.isinf(segment.t1) else segment.t1
        times += list(np.linspace(segment.t0, end, n_per_segment + 2)[1:-1])
    return times


@pytest.mark.parametrize("vehicle", [SHIP, AIRCRAFT,
                                     Vehicle(latitude0=math.radians(-5.0), height0=-3.0,
                                             **SEA)],
                         ids=["ship", "aircraft", "sea-at-rest"])
def test_force_agrees_with_second_derivative_of_independent_position(fmu, vehicle):
    times = _times_inside_segments(vehicle)
    values, _ = sample(fmu, vehicle, times, (*FORCE, "latitude", "longitude"))
    route = Route(vehicle)
    f = force(values)
    reference = np.array([specific_force_xi(route, t) for t in times])
    error = np.linalg.norm(f - reference, axis=1) / np.linalg.norm(reference, axis=1)
    assert np.max(error) < 1e-8, dict(zip(times, error, strict=True))
    positions = np.array([route.position(t) for t in times])
    assert np.max(np.abs(values["latitude"] - positions[:, 0])) < 1e-11
    assert np.max(np.abs(values["longitude"] - positions[:, 1])) < 1e-11
    # the motion matters: without it the force would be gamma up, off by far more
    lat_lon_h = [ecef_to_geodetic(position_e(route, t)) for t in times]
    gravity_only = np.array([normal_gravity(p, h) for p, _, h in lat_lon_h])
    assert np.max(np.abs(np.linalg.norm(f, axis=1) - gravity_only)) > 1e-4


def test_route_follows_its_legs_and_stops(fmu):
    times = [100.0, 2400.0 + 75.0, 3000.0, 5700.0 + 150.0 + 10.0, 9000.0]
    values, _ = sample(fmu, SHIP, times, ("heading", "v_north", "v_east", "v_down", "height"))
    speed = np.hypot(values["v_north"], values["v_east"])
    assert speed[0] == pytest.approx(20 * KNOT, rel=1e-15)
    # halfway through the turn from 80 deg to 260 deg: 180 deg goes to starboard
    assert values["heading"][1] == pytest.approx(math.radians(170.0), abs=1e-12)
    assert speed[1] == pytest.approx(17 * KNOT, rel=1e-12)
    assert values["heading"][2] == pytest.approx(math.radians(260.0), abs=1e-12)
    # the third leg turns the shorter way, -65 deg to port, and is left at 325 deg
    assert values["heading"][3] == pytest.approx(math.radians(325.0), abs=1e-12)
    assert speed[4] == 0.0
    assert np.all(values["v_down"] == 0.0)
    assert np.all(values["height"] == SHIP.height0)


def test_output_derivatives_agree_with_finite_differences(fmu):
    step = 0.01
    centres = [500.0, 2400.0 + 40.0, 4500.0]  # a steady leg, a manoeuvre, in the sea
    names = (*FORCE, "latitude", "longitude", "height")
    for centre in centres:
        times = [centre + k * step for k in range(-2, 3)]
        values, derivatives = sample(fmu, SHIP, times, names, orders=(1, 2))
        for name in names:
            x = values[name]
            first = (x[0] - 8 * x[1] + 8 * x[3] - x[4]) / (12 * step)
            second = (-x[0] + 16 * x[1] - 30 * x[2] + 16 * x[3] - x[4]) / (12 * step**2)
            # rounding of the outputs over the step: ~1e-15 |x| / step, ~1e-13 |x| / step^2
            tolerance = (1e-8, 1e-6) if name in FORCE else (1e-12, 1e-10)
            assert derivatives[(name, 1)][2] == pytest.approx(first, abs=tolerance[0]), name
            assert derivatives[(name, 2)][2] == pytest.approx(second, abs=tolerance[1]), name
        # the sea makes the derivatives large: an order of magnitude above the noise floor
        assert max(abs(derivatives[(n, 1)][2]) for n in FORCE) > 1e-3


def test_results_do_not_depend_on_the_communication_step(fmu):
    common = [420.0 * k for k in range(1, 16)]
    coarse, _ = sample(fmu, SHIP, [60.0 * k for k in range(1, 106)],
                       (*FORCE, "latitude", "longitude"))
    fine_times = [7.0 * k for k in range(1, 901)]
    fine, _ = sample(fmu, SHIP, fine_times, (*FORCE, "latitude", "longitude"))
    for name in (*FORCE, "latitude", "longitude"):
        a = coarse[name][[int(t / 60.0) - 1 for t in common]]
        b = fine[name][[int(t / 7.0) - 1 for t in common]]
        assert np.array_equal(a, b), name


def _failing_run(fmu, parameters, *, stop_time=86400.0, step=3600.0):
    """Sets ``parameters`` in the binary (no check on the Python side) and runs the FMU
    until a call fails; the last error message."""
    with FmuInstance(fmu) as inst:
        slave = inst.slave
        try:
            inst.set_parameters(parameters)
            slave.setupExperiment(startTime=0.0, stopTime=stop_time)
            slave.enterInitializationMode()
            slave.exitInitializationMode()
            for t in np.arange(0.0, stop_time, step):
                slave.doStep(t, step)
        except FMICallException:
            return inst.log[-1].message
    pytest.fail(f"{parameters} ran without an error")


@pytest.mark.parametrize(("parameters", "words"), [
    ({"leg1_speed": -1.0}, ("leg1_speed = -1 m/s", "valid range [0, 1000] m/s")),
    ({"leg3_duration": -60.0}, ("leg3_duration = -60 s", "valid range [0, 10000000] s")),
    ({"heave2_phase": math.nan}, ("heave2_phase", "not finite")),
    ({"height0": math.inf}, ("height0", "not finite")),
    ({"manoeuvre_time": 0.0}, ("manoeuvre_time = 0 s", "valid range (0, 3600] s")),
    ({"sway1_amplitude": 1.0, "sway1_period": 0.0},
     ("sway1_period = 0 s must be > 0 when sway1_amplitude = 1 m", "valid range (0, 1e6] s")),
    ({"leg1_duration": 600.0, "leg1_speed": 5.0, "leg2_duration": 60.0},
     ("leg2_duration = 60 s is shorter than manoeuvre_time = 120 s", "valid range")),
    ({"latitude0": math.pi / 2, "leg1_speed": 5.0, "leg1_duration": 600.0},
     ("leg1:", "latitude0 = 1.5707963267948966 rad", "valid range")),
    ({"latitude0": -math.pi / 2, "heave1_amplitude": 1.0},
     ("latitude0 = -1.5707963267948966 rad", "valid range")),
    ({"latitude0": math.radians(89.0), "leg1_duration": 600.0, "leg1_speed": 10.0,
      "leg2_heading": math.radians(10.0), "leg2_speed": 300.0, "leg2_duration": 86400.0},
     ("leg2 reaches a geographic pole", "leg2_heading")),
])
def test_bad_inputs_are_refused_with_a_message_naming_them(fmu, parameters, words):
    message = _failing_run(fmu, parameters)
    for word in words:
        assert word in message, message


def test_output_derivatives_refused_for_other_outputs_and_orders(fmu):
    with FmuInstance(fmu) as inst:
        slave = inst.slave
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        slave.exitInitializationMode()
        for vr, order, words in ((NGVEHICLE.value_reference("heading"), 1,
                                  "heading has no derivative of order 1"),
                                 (NGVEHICLE.value_reference("f_x"), 3,
                                  "order = 3 for f_x; valid range [1, 2]"),
                                 (NGVEHICLE.value_reference("leg1_speed"), 1,
                                  "leg1_speed is not an output")):
            with pytest.raises(FMICallException):
                slave.getRealOutputDerivatives([vr], [order])
            assert words in inst.log[-1].message
            slave.reset()
            slave.setupExperiment(startTime=0.0)
            slave.enterInitializationMode()
            slave.exitInitializationMode()


def test_model_description_declares_output_derivatives_and_display_units(fmu, fmu_dir):
    for path in (fmu, fmu_dir / "fmi3" / "NGVehicle.fmu"):
        description = fmpy.read_model_description(str(path))
        assert description.coSimulation.maxOutputDerivativeOrder == 2
        units = {u.name: {d.name: d.factor for d in u.displayUnits}
                 for u in description.unitDefinitions}
        assert units["m/s"]["kn"] == pytest.approx(3600 / 1852)
        assert units["s"]["h"] == pytest.approx(1 / 3600)
        variables = {v.name: v for v in description.modelVariables}
        assert variables["leg5_speed"].displayUnit == "kn"
        assert variables["leg5_duration"].displayUnit == "h"
        assert variables["f_y"].unit == "m/s2"
    drift = fmpy.read_model_description(str(fmu_dir / "NGDrift.fmu"))
    assert drift.coSimulation.maxOutputDerivativeOrder == 0


def test_fmi3_edition_gives_the_same_force_and_derivatives(fmu, fmu_dir):
    t = 2400.0 + 40.0
    values, derivatives = sample(fmu, SHIP, [t], FORCE, orders=(1, 2))
    path = fmu_dir / "fmi3" / "NGVehicle.fmu"
    inst = FMU3Slave(guid=NGVEHICLE.guid, unzipDirectory=fmpy.extract(str(path)),
                     modelIdentifier="NGVehicle", instanceName="fmi3-vehicle")
    inst.instantiate()
    try:
        start = SHIP.start_values()
        inst.enterInitializationMode(startTime=0.0)
        inst.setFloat64([NGVEHICLE.value_reference(n) for n in start], list(start.values()))
        inst.exitInitializationMode()
        inst.doStep(0.0, t)
        vrs = [NGVEHICLE.value_reference(n) for n in FORCE]
        assert inst.getFloat64(vrs) == list(force(values)[0])
        for order in (1, 2):
            assert inst.getOutputDerivatives(vrs, [order] * 3) == [
                derivatives[(n, order)][0] for n in FORCE]
        inst.terminate()
    finally:
        inst.freeInstance()


def test_track_spline_recovers_the_force_of_a_recorded_track(fmu):
    """A track recorded every 0.2 s (the vehicle's own geodetic position, sea motion
    included) gives f and its derivatives through the quintic splines."""
    vehicle = Vehicle(latitude0=SHIP.latitude0, longitude0=SHIP.longitude0,
                      height0=SHIP.height0, legs=SHIP.legs[:1], **SEA)
    route = Route(vehicle)
    track_times = np.arange(0.0, 600.0 + 1e-9, 0.2)
    geodetic = np.array([ecef_to_geodetic(position_e(route, t)) for t in track_times])
    spline = track_specific_force(track_times, geodetic[:, 0], geodetic[:, 1], geodetic[:, 2],
                                  longitude0=vehicle.longitude0)
    times = [100.0, 250.3, 480.7]
    values, derivatives = sample(fmu, vehicle, times, FORCE, orders=(1, 2))
    f, d1, d2 = spline(times)
    # limited by the rounding of the recorded positions (~1e-9 m), which each derivative
    # amplifies: measured 5e-7 m/s2, 3e-6 m/s3 and 7e-4 m/s4 (of 0.36)
    assert np.max(np.abs(f - force(values))) < 2e-6
    for order, relative in ((1, 1e-4), (2, 1e-2)):
        exact = np.column_stack([derivatives[(n, order)] for n in FORCE])
        got = (d1, d2)[order - 1]
        assert np.max(np.abs(got - exact)) < relative * np.max(np.abs(exact)), order
    with pytest.raises(ValueError, match="at least 6 points"):
        track_specific_force(track_times[:3], geodetic[:3, 0], geodetic[:3, 1],
                             geodetic[:3, 2])


HARNESS = Path(__file__).resolve().parent / "c" / "test_fmi2_ngvehicle.c"


@pytest.mark.parametrize("flags", [("-O2",), ("-O1", *SANITIZERS)], ids=["plain", "asan-ubsan"])
def test_c_harness(tmp_path: Path, flags: tuple[str, ...]):
    """tests/c/test_fmi2_ngvehicle.c linked with the staged sources, plain and under
    AddressSanitizer + UndefinedBehaviorSanitizer (leak detection on)."""
    if "-O1" in flags and (reason := sanitizers_unavailable(tmp_path)) is not None:
        pytest.skip(reason)
    sources = tmp_path / "sources"
    c_files = stage_sources(NGVEHICLE, sources)
    binary = tmp_path / "harness"
    command = [compiler(), "-std=c99", "-g", *WARNINGS, *flags, "-I", str(sources),
               "-I", str(fmi_headers_dir()), *(str(sources / n) for n in c_files), str(HARNESS),
               "-o", str(binary), "-lm"]
    built = subprocess.run(command, capture_output=True, text=True, check=False)
    assert built.returncode == 0, built.stderr
    assert not built.stderr.strip(), built.stderr
    env = {**os.environ, "ASAN_OPTIONS": "detect_leaks=1:abort_on_error=1",
           "UBSAN_OPTIONS": "print_stacktrace=1:halt_on_error=1"}
    result = subprocess.run([str(binary)], capture_output=True, text=True, check=False,
                            env=env, timeout=300)
    last = result.stdout.strip().splitlines()[-1] if result.stdout.strip() else ""
    assert result.returncode == 0, result.stdout + result.stderr
    assert last.endswith(" passed, 0 failed"), result.stdout + result.stderr
    assert int(last.split()[0]) > 20, last


def test_a_half_turn_to_port_of_the_heading_goes_to_starboard(fmu):
    """From 260 deg to 80 deg, the difference -180 deg: as the other way round, exactly
    180 deg turn to starboard (+): halfway through the manoeuvre the heading is 350 deg."""
    vehicle = Vehicle(latitude0=math.radians(30.0),
                      legs=(Leg(math.radians(260.0), 10 * KNOT, 600.0),
                            Leg(math.radians(80.0), 10 * KNOT, 600.0)),
                      manoeuvre_time=120.0)
    values, _ = sample(fmu, vehicle, [660.0, 720.0 + 100.0], ("heading",))
    assert values["heading"][0] == pytest.approx(math.radians(350.0), abs=1e-12)
    assert values["heading"][1] == pytest.approx(math.radians(80.0), abs=1e-12)
