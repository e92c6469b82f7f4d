"""NGDrift as Model Exchange: fmpy's solvers integrate the FMU's derivatives.

The ME results are checked against the Co-Simulation FMU (its own DOP853) and the
derivatives and directional derivatives against independent numpy and finite
differences; the Model Exchange state machine refuses what the standard forbids.
"""

from __future__ import annotations

import ctypes
import math
import xml.etree.ElementTree as ET
import zipfile

import fmpy
import numpy as np
import pytest
from fmpy.fmi1 import FMICallException
from scipy.integrate import solve_ivp

from ngfmu.fmu.variables import NGCOMPENSATOR, NGDRIFT
from ngfmu.models.reference import DriftParameters, torque_vector
from ngfmu.run.driver import FmuInstance
from ngfmu.units import DAY, EARTH_RATE, RAD_TO_ARCSEC

# unequal, mixed-sign coefficients; a site and an axis away from the symmetric cases
PARAMETERS = {"m11": 0.013, "m12": -0.007, "m21": 0.011, "m22": -0.017,
              "latitude": math.radians(37.0), "rho0": math.radians(61.0),
              "sigma0": math.radians(-23.0)}
HARMONIC_PARAMETERS = {**PARAMETERS, "m13": 0.009, "m14": -0.006, "m15": 0.004, "m16": -0.002,
                       "m23": -0.008, "m24": 0.005, "m25": -0.003, "m26": 0.0025}
"""The same with every higher harmonic non-zero (harmonics.md)."""
FIELDS = {"two-harmonics": PARAMETERS, "six-harmonics": HARMONIC_PARAMETERS}
STATES = ("k_x", "k_y", "k_z")
DERIVATIVES = tuple(f"der({name})" for name in STATES)
OUTPUTS = ("k_x", "k_y", "k_z", "mu", "rho", "sigma", "drift_angle")
ARCSEC = 1.0 / RAD_TO_ARCSEC


def _axis(result: np.ndarray) -> np.ndarray:
    return np.stack([result[name] for name in STATES], axis=1)


def _angle_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    a = a / np.linalg.norm(a, axis=1, keepdims=True)
    b = b / np.linalg.norm(b, axis=1, keepdims=True)
    return np.arctan2(np.linalg.norm(np.cross(a, b), axis=1), np.sum(a * b, axis=1))


@pytest.fixture(scope="module")
def cosimulation_30_days(ngdrift_fmu):
    return fmpy.simulate_fmu(str(ngdrift_fmu), fmi_type="CoSimulation", stop_time=30 * DAY,
                             output_interval=3600.0, start_values=PARAMETERS,
                             relative_tolerance=1e-12, output=list(OUTPUTS))


def test_model_description_declares_model_exchange_with_derivatives(ngdrift_fmu):
    description = fmpy.read_model_description(str(ngdrift_fmu))
    me = description.modelExchange
    assert me is not None
    assert description.coSimulation is not None
    assert me.modelIdentifier == description.coSimulation.modelIdentifier == "NGDrift"
    assert me.providesDirectionalDerivative
    assert me.canGetAndSetFMUstate
    assert description.numberOfEventIndicators == 0
    states = [d.variable.derivative.name for d in description.derivatives]
    assert states == list(STATES)
    assert [d.variable.name for d in description.derivatives] == list(DERIVATIVES)
    for unknown in description.derivatives:
        assert [v.name for v in unknown.dependencies] == list(STATES)
        assert unknown.variable.unit == "1/s"
        assert unknown.variable.causality == "local"
    root = ET.fromstring(zipfile.ZipFile(ngdrift_fmu).read("modelDescription.xml"))
    assert root.find("ModelExchange").get("completedIntegratorStepNotNeeded") == "false"


def test_cvode_agrees_with_cosimulation_over_30_days(ngdrift_fmu, cosimulation_30_days):
    me = fmpy.simulate_fmu(str(ngdrift_fmu), fmi_type="ModelExchange", solver="CVode",
                           relative_tolerance=1e-12, stop_time=30 * DAY, output_interval=3600.0,
                           start_values=PARAMETERS, output=list(OUTPUTS))
    cs = cosimulation_30_days
    assert np.array_equal(me["time"], cs["time"])
    # the axis really moves: tens of degrees over a month
    assert np.max(cs["drift_angle"]) > math.radians(5.0)
    assert np.max(_angle_between(_axis(me), _axis(cs))) < 1e-3 * ARCSEC
    for name in ("rho", "sigma", "drift_angle"):
        assert np.max(np.abs(me[name] - cs[name])) < 1e-3 * ARCSEC, name


def test_explicit_solver_dop853_on_the_me_interface_agrees_over_30_days(
        ngdrift_fmu, cosimulation_30_days):
    """scipy's explicit DOP853 integrates the derivatives that fmi2GetDerivatives gives."""
    with FmuInstance(ngdrift_fmu, model_exchange=True) as inst:
        model = inst.slave
        model.setupExperiment(startTime=0.0)
        model.enterInitializationMode()
        inst.set_parameters(PARAMETERS)
        model.exitInitializationMode()
        assert not model.newDiscreteStates()[0]
        model.enterContinuousTimeMode()
        x = (ctypes.c_double * 3)()
        dx = (ctypes.c_double * 3)()
        model.getContinuousStates(x, 3)

        def rhs(t: float, y: np.ndarray) -> np.ndarray:
            model.setTime(t)
            x[:] = y
            model.setContinuousStates(x, 3)
            model.getDerivatives(dx, 3)
            return np.array(dx[:])

        grid = cosimulation_30_days["time"]
        solution = solve_ivp(rhs, (0.0, grid[-1]), np.array(x[:]), method="DOP853",
                             t_eval=grid, rtol=1e-12, atol=1e-14)
    assert solution.success
    error = _angle_between(solution.y.T, _axis(cosimulation_30_days))
    assert np.max(error) < 1e-3 * ARCSEC


def test_euler_converges_at_first_order(ngdrift_fmu):
    """fmpy's explicit Euler on the ME interface: halving the step halves the error."""
    stop = 2 * DAY
    reference = fmpy.simulate_fmu(str(ngdrift_fmu), fmi_type="CoSimulation", stop_time=stop,
                                  output_interval=3600.0, start_values=PARAMETERS,
                                  output=list(STATES))
    errors = []
    for step in (600.0, 300.0):  # fmpy's Euler steps once per output interval
        result = fmpy.simulate_fmu(str(ngdrift_fmu), fmi_type="ModelExchange", solver="Euler",
                                   step_size=step, stop_time=stop, output_interval=step,
                                   start_values=PARAMETERS, output=list(STATES))
        hourly = result[np.isin(result["time"], reference["time"])]
        assert np.array_equal(hourly["time"], reference["time"])
        errors.append(np.max(_angle_between(_axis(hourly), _axis(reference))))
    assert errors[0] > 1e-6  # Euler is far from exact at these steps
    assert errors[0] / errors[1] == pytest.approx(2.0, rel=0.05)


def _me_instance(ngdrift_fmu, parameters=PARAMETERS):
    inst = FmuInstance(ngdrift_fmu, model_exchange=True)
    model = inst.slave
    model.setupExperiment(startTime=0.0)
    model.enterInitializationMode()
    inst.set_parameters(parameters)
    model.exitInitializationMode()
    model.newDiscreteStates()
    model.enterContinuousTimeMode()
    return inst


def _set(model, t: float, k) -> None:
    model.setTime(t)
    model.setContinuousStates((ctypes.c_double * 3)(*k), 3)


def _derivatives(model) -> np.ndarray:
    dx = (ctypes.c_double * 3)()
    model.getDerivatives(dx, 3)
    return np.array(dx[:])


POINTS = [  # (t in s, k): off the sphere too, where the pole-regular field is still defined
    (0.0, (0.4, -0.3, math.sqrt(1 - 0.25))),
    (12345.0, (0.1, 0.2, -0.97)),
    (3.3 * DAY, (-0.6, 0.7, 0.2)),
    (20.0 * DAY, (0.55, 0.5, 0.62)),
]


@pytest.mark.parametrize("field", sorted(FIELDS))
def test_derivatives_are_the_drift_torque_of_the_numpy_reference(ngdrift_fmu, field):
    p = DriftParameters(**FIELDS[field])
    with _me_instance(ngdrift_fmu, FIELDS[field]) as inst:
        for t, k in POINTS:
            k = np.array(k) / np.linalg.norm(k)  # the reference's literal form holds on the sphere
            _set(inst.slave, t, k)
            expected = EARTH_RATE * torque_vector(k, EARTH_RATE * t, p)
            np.testing.assert_allclose(_derivatives(inst.slave), expected, rtol=1e-12,
                                       atol=1e-15 * EARTH_RATE)


@pytest.mark.parametrize("field", sorted(FIELDS))
def test_directional_derivatives_agree_with_finite_differences(ngdrift_fmu, field):
    vr = {name: NGDRIFT.value_reference(name) for name in (*OUTPUTS, *DERIVATIVES)}
    states = [vr[name] for name in STATES]
    unknowns = list(DERIVATIVES) + list(OUTPUTS)
    sigma_vr = vr["sigma"]
    rng = np.random.default_rng(7)
    checked = 0
    with _me_instance(ngdrift_fmu, FIELDS[field]) as inst:
        model = inst.slave
        for t, k in POINTS:
            for _ in range(3):
                seed = rng.normal(size=3)
                _set(model, t, k)
                analytic = np.array(model.getDirectionalDerivative(
                    [vr[n] for n in unknowns], states, list(seed)))
                h = 1e-5
                values = []
                for sign in (1, -1):
                    _set(model, t, np.array(k) + sign * h * seed)
                    values.append(np.concatenate([_derivatives(model), model.getReal(
                        [vr[n] for n in OUTPUTS])]))
                central = (values[0] - values[1]) / (2 * h)
                # sigma is unwrapped near the last completed step: differences stay on a branch
                assert sigma_vr in [vr[n] for n in unknowns]
                scale = np.maximum(np.abs(analytic), 1e-3 * np.max(np.abs(analytic[:3])))
                relative = np.abs(analytic - central) / scale
                assert np.max(relative[:3]) < 1e-7, (t, k, relative)
                # the outputs are O(1); their differences are exact to ~1e-10
                assert np.max(np.abs(analytic[3:] - central[3:])) < 1e-7, (t, k, relative)
                checked += 1
        # knowns given in any order, and repeated, add up
        _set(model, POINTS[1][0], POINTS[1][1])
        one = model.getDirectionalDerivative([vr["der(k_x)"]], [states[2], states[0]], [0.5, 2.0])
        two = model.getDirectionalDerivative([vr["der(k_x)"]], [states[0], states[0], states[2]],
                                             [1.0, 1.0, 0.5])
        assert one == pytest.approx(two, rel=1e-15)
    assert checked == 12


def test_directional_derivative_refuses_a_known_that_is_not_a_state(ngdrift_fmu):
    with _me_instance(ngdrift_fmu) as inst:
        with pytest.raises(FMICallException):
            inst.slave.getDirectionalDerivative([NGDRIFT.value_reference("der(k_x)")],
                                                [NGDRIFT.value_reference("m11")], [1.0])
        assert "is not a continuous state" in inst.log[-1].message
        assert "k_x" in inst.log[-1].message


def test_cosimulation_refuses_directional_derivatives_and_gives_derivatives(ngdrift_fmu):
    with FmuInstance(ngdrift_fmu) as inst:
        slave = inst.slave
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        inst.set_parameters(PARAMETERS)
        slave.exitInitializationMode()
        slave.doStep(0.0, 3600.0)
        k = np.array(slave.getReal([NGDRIFT.value_reference(n) for n in STATES]))
        der = np.array(slave.getReal([NGDRIFT.value_reference(n) for n in DERIVATIVES]))
        expected = EARTH_RATE * torque_vector(k, EARTH_RATE * 3600.0, DriftParameters(**PARAMETERS))
        np.testing.assert_allclose(der, expected, rtol=1e-9)
        with pytest.raises(FMICallException):
            slave.getDirectionalDerivative([NGDRIFT.value_reference("der(k_x)")],
                                           [NGDRIFT.value_reference("k_x")], [1.0])
        assert "not provided in Co-Simulation" in inst.log[-1].message


def test_state_machine_refuses_calls_of_the_other_interface(ngdrift_fmu):
    error = 3  # fmi2Error
    with _me_instance(ngdrift_fmu) as inst:
        do_step = inst.slave.dll.fmi2DoStep
        do_step.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_int]
        assert do_step(inst.slave.component, 0.0, 60.0, 1) == error  # ME instance: no steps
        assert "a Co-Simulation function, but the instance is Model Exchange" in (
            inst.log[-1].message)
    with FmuInstance(ngdrift_fmu) as inst:
        inst.slave.setupExperiment(startTime=0.0)
        inst.slave.enterInitializationMode()
        inst.slave.exitInitializationMode()
        set_time = inst.slave.dll.fmi2SetTime
        set_time.argtypes = [ctypes.c_void_p, ctypes.c_double]
        assert set_time(inst.slave.component, 1.0) == error
        assert "a Model Exchange function, but the instance is Co-Simulation" in (
            inst.log[-1].message)


_ILLEGAL = {  # (how far to go, the illegal call, what the log says)
    "set_states_in_event_mode": (
        "event", lambda m: m.setContinuousStates((ctypes.c_double * 3)(1, 0, 0), 3),
        "not allowed in state Event Mode"),
    "completed_step_in_event_mode": (
        "event", lambda m: m.completedIntegratorStep(), "not allowed in state Event Mode"),
    "enter_ct_from_initialization": (
        "initialization", lambda m: m.enterContinuousTimeMode(),
        "not allowed in state Initialization Mode"),
    "wrong_number_of_states": (
        "continuous", lambda m: m.setContinuousStates((ctypes.c_double * 3)(1, 0, 0), 2),
        "nx = 2, but NGDrift has 3"),
    "non_finite_state": (
        "continuous", lambda m: m.setContinuousStates((ctypes.c_double * 3)(1, math.nan, 0), 3),
        "x[1] (k_y) = nan is not finite"),
    "non_finite_time": ("continuous", lambda m: m.setTime(math.inf), "time = inf is not finite"),
}


@pytest.mark.parametrize("case", sorted(_ILLEGAL))
def test_illegal_model_exchange_calls_are_logged_and_refused(ngdrift_fmu, case):
    stage, call, message = _ILLEGAL[case]
    with FmuInstance(ngdrift_fmu, model_exchange=True) as inst:
        model = inst.slave
        model.setupExperiment(startTime=0.0)
        model.enterInitializationMode()
        if stage != "initialization":
            model.exitInitializationMode()
        if stage == "continuous":
            model.enterContinuousTimeMode()
        with pytest.raises(FMICallException):
            call(model)
        assert message in inst.log[-1].message
        assert inst.log[-1].status == "Error"
        # the error state admits no further simulation
        with pytest.raises(FMICallException):
            model.enterEventMode()


def test_fmu_state_round_trip_in_model_exchange(ngdrift_fmu):
    with _me_instance(ngdrift_fmu) as inst:
        model = inst.slave
        _set(model, 7200.0, (0.3, 0.4, math.sqrt(0.75)))
        model.completedIntegratorStep()
        state = model.getFMUstate()
        serialized = model.serializeFMUstate(state)
        before = model.getReal([NGDRIFT.value_reference(n) for n in (*OUTPUTS, *DERIVATIVES)])
        _set(model, 99999.0, (0.0, 0.0, 1.0))
        model.setFMUstate(model.deSerializeFMUstate(serialized))
        after = model.getReal([NGDRIFT.value_reference(n) for n in (*OUTPUTS, *DERIVATIVES)])
        assert after == before
        model.freeFMUstate(state)


def test_compensator_is_cosimulation_only_and_says_why(fmu_dir):
    fmu = fmu_dir / "NGCompensator.fmu"
    description = fmpy.read_model_description(str(fmu))
    assert description.modelExchange is None
    assert "Co-Simulation only" in description.description
    assert NGCOMPENSATOR.model_exchange is not None
    assert not NGCOMPENSATOR.has_model_exchange
    with FmuInstance(fmu) as inst:
        pass  # Co-Simulation instantiates
    model = fmpy.fmi2.FMU2Model(guid=description.guid, unzipDirectory=fmpy.extract(str(fmu)),
                                modelIdentifier="NGCompensator")
    with pytest.raises(Exception, match="Failed to instantiate"):
        model.instantiate()
    del inst
