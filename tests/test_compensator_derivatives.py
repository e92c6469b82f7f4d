"""NGCompensator's input derivatives (FMI 2.0 fmi2SetRealInputDerivatives, moving-base.md).

With base = moving, `numerical` takes f over each step as the quadratic of the inputs f_x,
f_y, f_z and their first and second time derivatives set at the communication point,
exactly as NGDrift does: fed the same values and derivatives, it is NGDrift (the same
field segments of the core; only the integrator's first step size differs, since NGDrift
starts from the fixed-base field). Without derivatives the inputs hold over the step, as
before. The setter follows FMI 2.0.4 section 4.2.1: a Real input only, order >= 1 (and at
most the 2 the FMU uses), a finite value, in the states of fmi2SetReal.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import fmpy
import numpy as np
import pytest
from fmpy.fmi1 import FMICallException

from ngfmu.fmu.variables import BASE, COMPENSATION_METHOD, NGCOMPENSATOR
from ngfmu.models.reference import great_circle_angle
from ngfmu.models.vehicle import normal_gravity
from ngfmu.run.driver import FmuInstance
from ngfmu.units import DAY, EARTH_RATE, RAD_TO_ARCSEC

U = EARTH_RATE
FORCE = ("f_x", "f_y", "f_z")
MOVING = BASE.value("moving")
NUMERICAL = COMPENSATION_METHOD.value("numerical")
LATITUDE = math.radians(41.0)
G = normal_gravity(LATITUDE, 0.0)
# unequal, mixed-sign coefficients with higher harmonics (numerical takes them on the move)
GYRO = {"m11": 0.012, "m12": -0.007, "m21": 0.009, "m22": 0.011, "m13": -0.004, "m24": 0.003,
        "m15": 0.002, "rho0": math.radians(37.0), "sigma0": math.radians(-20.0),
        "g_ref": 9.79, "force_exponent": 1.4, "base": MOVING}

# f, df/dt, d2f/dt2 (m/s^2, m/s^3, m/s^4) at t (s)
ForceLaw = Callable[[float], tuple[list[float], list[float], list[float]]]

# horizontal-ish accelerations along fixed inertial directions: amplitude (m/s^2), angular
# frequency (rad/s), phase (rad) of each component
WAVES = ((0.31, 2 * math.pi / 700.0, 0.2), (-0.17, 2 * math.pi / 7200.0, -1.1),
         (0.08, 2 * math.pi / 18000.0, 0.7))


def moving_force(t: float) -> tuple[list[float], list[float], list[float]]:
    """A vehicle's specific force, not at rest: g up(U t) of 41 deg plus a sinusoid along
    each axis of xi, with its exact first and second time derivatives."""
    cp, sp = math.cos(LATITUDE), math.sin(LATITUDE)
    c, s = math.cos(U * t), math.sin(U * t)
    f = [G * cp * c, G * cp * s, G * sp]
    df = [-G * U * cp * s, G * U * cp * c, 0.0]
    d2f = [-G * U * U * cp * c, -G * U * U * cp * s, 0.0]
    for i, (a, w, phase) in enumerate(WAVES):
        f[i] += a * math.sin(w * t + phase)
        df[i] += a * w * math.cos(w * t + phase)
        d2f[i] -= a * w * w * math.sin(w * t + phase)
    return f, df, d2f


def run(fmu: Path, parameters: Mapping[str, float], outputs: Sequence[str], *, step: float,
        days: float, order: int, law: ForceLaw = moving_force,
        extra: Callable[[FmuInstance, float], None] | None = None) -> np.ndarray:
    """``outputs`` every hour of ``fmu`` stepped by ``step`` s, f from ``law`` with input
    derivatives up to ``order`` (0: held); ``extra(inst, t)`` sets more at each point."""
    with FmuInstance(fmu) as inst:
        slave = inst.slave
        inst.set_parameters(parameters)
        stop = days * DAY
        slave.setupExperiment(tolerance=None, startTime=0.0, stopTime=stop)
        slave.enterInitializationMode()
        f_vrs = inst.value_references(FORCE)
        slave.setReal(f_vrs, law(0.0)[0])
        slave.exitInitializationMode()
        out_vrs = inst.value_references(outputs)
        rows = [slave.getReal(out_vrs)]
        per_row = round(3600.0 / step)
        for i in range(round(stop / step)):
            t = i * step
            f, df, d2f = law(t)
            slave.setReal(f_vrs, f)
            if order:
                slave.setRealInputDerivatives(f_vrs * order, [1, 1, 1, 2, 2, 2][: 3 * order],
                                              [*df, *d2f][: 3 * order])
            if extra is not None:
                extra(inst, t)
            slave.doStep(t, step)
            if (i + 1) % per_row == 0:
                rows.append(slave.getReal(out_vrs))
        slave.terminate()
    return np.array(rows)


def compensator(fmu_dir: Path, *, step: float, days: float, order: int,
                extra: Callable[[FmuInstance, float], None] | None = None) -> np.ndarray:
    return run(fmu_dir / "NGCompensator.fmu", {**GYRO, "method": NUMERICAL},
               ("k_hat_x", "k_hat_y", "k_hat_z"), step=step, days=days, order=order,
               extra=extra)


def drift(fmu_dir: Path, *, step: float, days: float, order: int) -> np.ndarray:
    return run(fmu_dir / "NGDrift.fmu", {**GYRO, "latitude": LATITUDE}, ("k_x", "k_y", "k_z"),
               step=step, days=days, order=order)


def arcsec(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(great_circle_angle(a, b))) * RAD_TO_ARCSEC


@pytest.mark.parametrize("step", [10.0, 60.0])
def test_numerical_with_second_order_derivatives_is_ngdrift_fed_the_same(fmu_dir, step):
    """Over 3 days at 10 s and 60 s steps, `numerical` fed f and its first and second
    derivatives is NGDrift fed the same, to 1e-6 arcsec; the derivatives matter (held
    inputs are arc-seconds away at 60 s)."""
    k_hat = compensator(fmu_dir, step=step, days=3.0, order=2)
    k = drift(fmu_dir, step=step, days=3.0, order=2)
    difference = arcsec(k_hat, k)
    print(f"numerical with derivatives at {step:g} s, 3 days: {difference:.2e} arcsec from NGDrift")
    assert difference < 1e-6
    assert arcsec(k, k[:1]) > 1000.0  # the axis does drift
    if step == 60.0:
        held = compensator(fmu_dir, step=step, days=3.0, order=0)
        assert arcsec(held, k) > 0.1


def test_numerical_with_held_inputs_is_ngdrift_with_held_inputs(fmu_dir):
    """Without derivatives both hold the inputs over the step, as before."""
    k_hat = compensator(fmu_dir, step=600.0, days=3.0, order=0)
    k = drift(fmu_dir, step=600.0, days=3.0, order=0)
    assert arcsec(k_hat, k) < 1e-6


def test_first_order_derivatives_lie_between(fmu_dir):
    """First-order derivatives alone: the linear f of each step, between held and quadratic."""
    exact = drift(fmu_dir, step=5.0, days=0.5, order=2)
    errors = [arcsec(compensator(fmu_dir, step=60.0, days=0.5, order=n), exact) for n in (0, 1, 2)]
    assert errors[0] > 3 * errors[1] > 9 * errors[2], errors


def _set_other_derivatives(inst: FmuInstance, t: float) -> None:
    """Derivatives of the inputs numerical does not integrate: the position and the measured
    axis (accepted; the measurement is compared at its own instant)."""
    names = ["nav_latitude", "nav_longitude", "k_meas_x", "k_meas_y", "k_meas_z"]
    vrs = inst.value_references(names)
    inst.slave.setRealInputDerivatives(vrs + vrs, [1] * 5 + [2] * 5,
                                       [1e-7, -2e-6, 3e-5, -1e-5, 2e-5, 1e-11, 3e-10, 0.0,
                                        -4e-9, 1e-9])


def test_derivatives_of_the_other_inputs_leave_numerical_as_it_is(fmu_dir):
    plain = compensator(fmu_dir, step=600.0, days=0.25, order=2)
    other = compensator(fmu_dir, step=600.0, days=0.25, order=2, extra=_set_other_derivatives)
    assert np.array_equal(plain, other)


def test_derivatives_hold_for_one_step_only(fmu_dir):
    """Derivatives set at one communication point shape the next step only: the step after
    it, without new ones, holds the inputs (the same bits as setting zero derivatives)."""
    def one_run(zero_again: bool) -> list[float]:
        with FmuInstance(fmu_dir / "NGCompensator.fmu") as inst:
            inst.set_parameters({**GYRO, "method": NUMERICAL})
            slave = inst.slave
            slave.setupExperiment(startTime=0.0)
            slave.enterInitializationMode()
            slave.exitInitializationMode()
            f_vrs = inst.value_references(FORCE)
            for t, derivatives in ((0.0, True), (3600.0, False)):
                f, df, d2f = moving_force(t)
                slave.setReal(f_vrs, f)
                if derivatives:
                    slave.setRealInputDerivatives(f_vrs * 2, [1, 1, 1, 2, 2, 2], [*df, *d2f])
                elif zero_again:
                    slave.setRealInputDerivatives(f_vrs, [1, 1, 1], [0.0, 0.0, 0.0])
                slave.doStep(t, 3600.0)
            return slave.getReal(inst.value_references(["k_hat_x", "k_hat_y", "k_hat_z"]))

    assert one_run(False) == one_run(True)


def test_derivatives_set_in_initialization_mode_shape_the_first_step(fmu_dir):
    """Inputs and their derivatives may be set before the first step (where fmi2SetReal
    may); the first step then follows them as NGDrift does."""
    def first_step(fmu: Path, parameters: Mapping[str, float], outputs: list[str]) -> list[float]:
        with FmuInstance(fmu) as inst:
            inst.set_parameters(parameters)
            slave = inst.slave
            f_vrs = inst.value_references(FORCE)
            f, df, d2f = moving_force(0.0)
            slave.setupExperiment(startTime=0.0)
            slave.enterInitializationMode()
            slave.setReal(f_vrs, f)
            slave.setRealInputDerivatives(f_vrs * 2, [1, 1, 1, 2, 2, 2], [*df, *d2f])
            slave.exitInitializationMode()
            slave.doStep(0.0, 1800.0)
            return slave.getReal(inst.value_references(outputs))

    k_hat = first_step(fmu_dir / "NGCompensator.fmu", {**GYRO, "method": NUMERICAL},
                       ["k_hat_x", "k_hat_y", "k_hat_z"])
    k = first_step(fmu_dir / "NGDrift.fmu", GYRO, ["k_x", "k_y", "k_z"])
    assert arcsec(np.array([k_hat]), np.array([k])) < 1e-8


def fails_with(fmu: Path, action: Callable[[FmuInstance], None], *fragments: str,
               terminate: bool = False) -> None:
    """``action`` on an initialized moving-base numerical instance (terminated first when
    ``terminate``) must fail with fmi2Error and log a message holding every fragment."""
    with FmuInstance(fmu) as inst:
        inst.set_parameters({"base": MOVING, "method": NUMERICAL})
        inst.slave.setupExperiment(startTime=0.0)
        inst.slave.enterInitializationMode()
        inst.slave.exitInitializationMode()
        if terminate:
            inst.slave.terminate()
        with pytest.raises(FMICallException):
            action(inst)
        messages = " | ".join(record.message for record in inst.log)
    for fragment in fragments:
        assert fragment in messages, messages


def _derivatives(names: Sequence[str], orders: Sequence[int],
                 values: Sequence[float]) -> Callable[[FmuInstance], None]:
    def action(inst: FmuInstance) -> None:
        inst.slave.setRealInputDerivatives(inst.value_references(names), list(orders),
                                           list(values))
    return action


@pytest.mark.parametrize(("names", "orders", "values", "fragments"), [
    (["f_x"], [3], [1.0], ("order = 3", "f_x", "[1, 2]")),
    (["nav_latitude"], [0], [1.0], ("order = 0", "nav_latitude", "[1, 2]")),
    (["f_y", "f_z"], [1, -1], [1.0, 1.0], ("order = -1", "f_z", "[1, 2]")),
    (["m11"], [1], [1.0], ("m11", "is not an input")),
    (["k_hat_x"], [1], [1.0], ("k_hat_x", "is not an input")),
    (["residual"], [2], [0.0], ("residual", "is not an input")),
    (["f_y"], [2], [math.nan], ("f_y", "not finite")),
    (["nav_longitude"], [1], [math.inf], ("nav_longitude", "not finite")),
])
def test_bad_input_derivatives_are_refused(fmu_dir, names, orders, values, fragments):
    fails_with(fmu_dir / "NGCompensator.fmu", _derivatives(names, orders, values),
               "fmi2SetRealInputDerivatives", *fragments)


def test_unknown_value_reference_is_refused(fmu_dir):
    def action(inst: FmuInstance) -> None:
        inst.slave.setRealInputDerivatives([len(NGCOMPENSATOR.variables) + 5], [1], [1.0])
    fails_with(fmu_dir / "NGCompensator.fmu", action, "fmi2SetRealInputDerivatives",
               "unknown value reference")


def test_derivatives_after_terminate_are_refused(fmu_dir):
    fails_with(fmu_dir / "NGCompensator.fmu", _derivatives(["f_x"], [1], [1.0]),
               "fmi2SetRealInputDerivatives", "illegal call sequence", terminate=True)


def test_a_force_through_zero_within_the_step_is_refused(fmu_dir):
    def action(inst: FmuInstance) -> None:
        vrs = inst.value_references(FORCE)
        inst.slave.setReal(vrs, [9.0, 0.0, 0.0])
        inst.slave.setRealInputDerivatives(vrs[:1], [1], [-0.3])  # f = 0 at t = 30 s
        inst.slave.doStep(0.0, 60.0)
    fails_with(fmu_dir / "NGCompensator.fmu", action, "fmi2DoStep", "f_x, f_y, f_z", "t = 30 s",
               "free fall")


def test_model_description_declares_the_capability(fmu_dir):
    md = fmpy.read_model_description(str(fmu_dir / "NGCompensator.fmu"))
    assert md.coSimulation.canInterpolateInputs
    variables = {v.name: v for v in md.modelVariables}
    for name in (*FORCE, "nav_latitude", "nav_longitude"):
        assert variables[name].causality == "input"
        assert variables[name].variability == "continuous"
        assert variables[name].type == "Real"
