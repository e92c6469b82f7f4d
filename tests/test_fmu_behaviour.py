"""NGDrift through fmpy as an importer drives it: errors, FMU state, reset, threads."""

from __future__ import annotations

import math
import os
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import fmi2LastSuccessfulTime, fmi2Terminated

from ngfmu.fmu.variables import DAY
from ngfmu.run.driver import FmuInstance

OUTPUTS = ["k_x", "k_y", "k_z", "mu", "rho", "sigma", "drift_angle"]


@pytest.fixture
def inst(ngdrift_fmu):
    with FmuInstance(ngdrift_fmu) as instance:
        yield instance


def start(inst, parameters=None, stop_time=None):
    s = inst.slave
    if parameters:
        s.setReal(inst.value_references(list(parameters)), list(parameters.values()))
    s.setupExperiment(startTime=0.0, stopTime=stop_time)
    s.enterInitializationMode()
    s.exitInitializationMode()


def steps(inst, t0, h, n):
    vrs = inst.value_references(OUTPUTS)
    rows = []
    for i in range(n):
        inst.slave.doStep(t0 + i * h, h)
        rows.append(inst.slave.getReal(vrs))
    return np.array(rows)


@pytest.mark.parametrize(("name", "value", "fragment"), [
    ("latitude", 1.6, "[-1.5707963267948966, 1.5707963267948966]"),
    ("latitude", -2.0, "latitude = -2"),
    ("rho0", -0.1, "[0, 3.141592653589793] rad"),
    ("rho0", 3.2, "rho0 = 3.2"),
    ("earth_rate", 0.0, "(0, 0.01] rad/s"),
    ("earth_rate", 1e300, "earth_rate = 1e+300"),
    ("m12", 1.5, "m12 = 1.5 is out of range; valid range [-1, 1]"),
    ("earth_rate", -1.0, "earth_rate = -1"),
    ("m11", math.nan, "not finite"),
    ("m22", math.inf, "not finite"),
    ("sigma0", -math.inf, "not finite"),
    ("tolerance", 0.1, "tolerance = 0.1 is out of range; valid range [1e-15, 0.001]"),
])
def test_bad_parameter_is_rejected_with_reason(inst, name, value, fragment):
    with pytest.raises(FMICallException):
        inst.slave.setReal(inst.value_references([name]), [value])
    message = inst.log[-1].message
    assert inst.log[-1].status == "Error"
    assert message.startswith("fmi2SetReal: ")
    assert name in message
    assert fragment in message
    inst.slave.reset()  # the instance stays usable
    start(inst)


@pytest.mark.parametrize(("parameters", "name"), [
    ({"rho0": 0.0}, "north pole"), ({"rho0": math.pi}, "south pole"),
    ({"latitude": math.pi / 2}, "at the north pole"), ({"latitude": -math.pi / 2}, "south"),
    ({"latitude": math.pi / 2, "rho0": 0.0}, "both"),
])
def test_poles_are_valid_input(inst, parameters, name):
    start(inst, parameters)
    rows = steps(inst, 0.0, DAY, 30)
    assert np.isfinite(rows).all(), name
    assert np.linalg.norm(rows[:, :3], axis=1) == pytest.approx(1.0, abs=1e-12)


@pytest.mark.parametrize(("call", "fragment"), [
    (lambda s: s.doStep(0.0, 1.0), "fmi2DoStep: illegal call sequence"),
    (lambda s: s.exitInitializationMode(), "fmi2ExitInitializationMode: illegal call sequence"),
    (lambda s: s.terminate(), "fmi2Terminate: illegal call sequence"),
    (lambda s: s.getReal([10]), "fmi2GetReal: illegal call sequence"),
])
def test_illegal_call_in_instantiated(inst, call, fragment):
    with pytest.raises(FMICallException):
        call(inst.slave)
    assert fragment in inst.log[-1].message


@pytest.mark.parametrize(("step", "fragment"), [
    ((0.0, 0.0), "must be finite and > 0"),
    ((0.0, -5.0), "must be finite and > 0"),
    ((0.0, math.nan), "must be finite and > 0"),
    ((10.0, 60.0), "is not the current time"),
    ((0.0, 2 * DAY), "past stopTime"),
])
def test_bad_do_step_is_rejected(inst, step, fragment):
    start(inst, stop_time=DAY)
    with pytest.raises(FMICallException):
        inst.slave.doStep(*step)
    assert fragment in inst.log[-1].message


def test_fixed_parameter_cannot_change_after_initialization(inst):
    start(inst)
    with pytest.raises(FMICallException):
        inst.slave.setReal(inst.value_references(["m11"]), [0.02])
    assert "m11 is a fixed parameter and cannot be set" in inst.log[-1].message


def test_status_queries(inst):
    start(inst)
    inst.slave.doStep(0.0, 600.0)
    assert inst.slave.getRealStatus(fmi2LastSuccessfulTime) == 600.0
    assert inst.slave.getBooleanStatus(fmi2Terminated) is False


def test_fmu_state_restore_and_serialization_are_bit_exact(inst):
    start(inst, {"m11": 0.03, "m22": -0.02})
    steps(inst, 0.0, 3600.0, 24)
    state = inst.slave.getFMUstate()
    serialized = inst.slave.serializeFMUstate(state)
    first = steps(inst, DAY, 3600.0, 48)
    inst.slave.setFMUstate(state)
    again = steps(inst, DAY, 3600.0, 48)
    restored = inst.slave.deSerializeFMUstate(serialized)
    inst.slave.setFMUstate(restored)
    third = steps(inst, DAY, 3600.0, 48)
    inst.slave.freeFMUstate(state)
    inst.slave.freeFMUstate(restored)
    assert first.tobytes() == again.tobytes() == third.tobytes()


def test_reset_then_rerun_equals_fresh_instance(ngdrift_fmu):
    parameters = {"m12": 0.05, "m21": 0.02, "latitude": 0.3}
    with FmuInstance(ngdrift_fmu) as fresh:
        expected = fresh.run(parameters, stop_time=10 * DAY, output_interval=3600.0)
    with FmuInstance(ngdrift_fmu) as reused:
        reused.run({"m11": 0.1}, stop_time=2 * DAY, output_interval=600.0)
        got = reused.run(parameters, stop_time=10 * DAY, output_interval=3600.0)
    assert got.tobytes() == expected.tobytes()


def test_results_do_not_depend_on_the_communication_step(ngdrift_fmu):
    with FmuInstance(ngdrift_fmu) as inst:
        coarse = inst.run(stop_time=5 * DAY, output_interval=DAY)
        fine = inst.run(stop_time=5 * DAY, output_interval=60.0)
    assert fine[::1440].tobytes() == coarse.tobytes()


def _run_case(fmu, m11):
    with FmuInstance(fmu, instance_name=f"thread-{m11}") as inst:
        return inst.run({"m11": m11, "m21": -m11 / 2}, stop_time=10 * DAY, output_interval=600.0)


def test_instances_in_threads_give_serial_bits(ngdrift_fmu):
    cases = [0.001 * (i + 1) for i in range(8)]
    serial = [_run_case(ngdrift_fmu, m) for m in cases]
    cwd = os.getcwd()
    with ThreadPoolExecutor(max_workers=8) as pool:
        parallel = list(pool.map(lambda m: _run_case(ngdrift_fmu, m), cases))
    for a, b in zip(serial, parallel, strict=True):
        assert a.tobytes() == b.tobytes()
    # fmpy loads a library from inside its folder (os.chdir): the instances take turns, so
    # the process is back where it was, not in a removed instance's folder
    assert os.getcwd() == cwd


def test_damaged_serialized_state_is_refused(inst):
    start(inst, {"m11": 0.03})
    state = inst.slave.getFMUstate()
    serialized = inst.slave.serializeFMUstate(state)
    damaged = bytearray(serialized)
    damaged[len(damaged) // 2] ^= 0x01
    with pytest.raises(FMICallException):
        inst.slave.deSerializeFMUstate(bytes(damaged))
    assert "checksum mismatch" in inst.log[-1].message
    inst.slave.freeFMUstate(state)


def test_geometry_read_late_equals_geometry_read_every_step(ngdrift_fmu, tmp_path):
    """rho, sigma and drift_angle are computed only when read: reading them after days of
    steps that read k alone gives the bits of a run that read them at every step, and the
    azimuth keeps counting its turns meanwhile (the axis here turns about xi3 in a day)."""
    import fmpy
    from fmpy.fmi2 import FMU2Slave

    unzipped = fmpy.extract(str(ngdrift_fmu), str(tmp_path / "unzipped"))
    md = fmpy.read_model_description(str(ngdrift_fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    names = ["k_x", "k_y", "k_z", "rho", "sigma", "drift_angle"]

    def run(read_every_step: bool) -> list[float]:
        slave = FMU2Slave(guid=md.guid, unzipDirectory=unzipped,
                          modelIdentifier=md.coSimulation.modelIdentifier, instanceName="late")
        slave.instantiate()
        # near the pole, so that the drift carries the axis round xi3
        slave.setReal([vr["rho0"], vr["m21"], vr["m22"]], [0.02, 0.03, -0.01])
        slave.setupExperiment(tolerance=1e-10)
        slave.enterInitializationMode()
        slave.exitInitializationMode()
        values = []
        for i in range(240):
            slave.doStep(i * 1800.0, 1800.0)
            wanted = names if read_every_step or i == 239 else names[:3]
            values = slave.getReal([vr[n] for n in wanted])
        slave.terminate()
        slave.freeInstance()
        return list(values)

    every, late = run(True), run(False)
    assert every == late
    assert abs(every[4]) > 2 * math.pi  # sigma went round at least once: turns were counted
