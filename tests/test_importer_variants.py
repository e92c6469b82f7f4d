"""What different importers send: resource locations in all their forms, log categories."""

from __future__ import annotations

import pytest
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import fmi2CoSimulation

from ngfmu.fmu.variables import MODELS
from ngfmu.run.driver import FmuInstance


@pytest.fixture(params=sorted(MODELS))
def inst(request, fmu_dir):
    with FmuInstance(fmu_dir / f"{request.param}.fmu", logging_on=False) as instance:
        yield instance


@pytest.mark.parametrize("location", [
    "file:///tmp/NGDrift/resources", "file:/tmp/NGDrift/resources",
    "file:///tmp/with%20space/resources", "file://localhost/tmp/r", "", None,
])
def test_any_resource_location_form_is_accepted(inst, location):
    slave = inst.slave
    component = slave.fmi2Instantiate(b"second", fmi2CoSimulation, inst.spec.guid.encode(),
                                      None if location is None else location.encode(),
                                      slave.callbacks, 0, 0)
    assert component
    slave.fmi2FreeInstance(component)


def test_calls_are_logged_only_when_asked(inst):
    inst.slave.setupExperiment(startTime=0.0)
    assert not [r for r in inst.log if r.category == "logCalls"]
    inst.slave.setDebugLogging(True, ["logCalls"])
    inst.slave.enterInitializationMode()
    calls = [r for r in inst.log if r.category == "logCalls"]
    assert calls
    assert calls[-1].message == "fmi2EnterInitializationMode"


def test_errors_can_be_silenced_by_category(inst):
    inst.slave.setDebugLogging(False, ["logStatusError"])
    with pytest.raises(FMICallException):
        inst.slave.doStep(0.0, 1.0)
    assert not [r for r in inst.log if r.category == "logStatusError"]


def test_all_categories_switch_with_empty_list(inst):
    inst.slave.setDebugLogging(True, [])
    inst.slave.setupExperiment(startTime=0.0)
    assert any(r.category == "logCalls" for r in inst.log)


def test_unknown_category_is_an_error_naming_it(inst):
    with pytest.raises(FMICallException):
        inst.slave.setDebugLogging(True, ["logEverything"])
    assert 'unknown log category "logEverything"' in inst.log[-1].message


def test_fmpy_default_logger_survives_a_closed_driver(ngdrift_fmu, tmp_path):
    """fmpy's logger proxy is process-wide: a closed FmuInstance must not leave it dangling."""
    import gc

    import fmpy

    with FmuInstance(ngdrift_fmu) as inst:
        inst.run(stop_time=3600.0, output_interval=600.0)
    del inst
    gc.collect()
    unzipped = fmpy.extract(str(ngdrift_fmu), unzipdir=str(tmp_path / "u"))
    slave = fmpy.fmi2.FMU2Slave(guid="{wrong}", unzipDirectory=unzipped,
                                modelIdentifier="NGDrift")
    with pytest.raises(Exception, match="Failed to instantiate"):
        slave.instantiate()  # logs the refusal through fmpy's default logger
    slave.freeLibrary()
