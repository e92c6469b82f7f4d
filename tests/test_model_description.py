"""The XML and the binary come from one table: prove they agree, through the binary."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
import zipfile

import fmpy
import pytest

from ngfmu.fmu.variables import MODELS
from ngfmu.run.driver import FmuInstance
from ngfmu.run.simulation import ParameterError, check_parameters


@pytest.fixture(scope="module", params=sorted(MODELS))
def fmu(request, fmu_dir):
    return fmu_dir / f"{request.param}.fmu"


def xml_variables(fmu):
    return fmpy.read_model_description(str(fmu)).modelVariables


def test_value_references_are_unique_and_dense(fmu):
    vrs = [v.valueReference for v in xml_variables(fmu)]
    assert sorted(vrs) == list(range(len(vrs)))


def test_start_values_within_bounds(fmu):
    for v in xml_variables(fmu):
        if v.start is None:
            continue
        start = float(v.start)
        assert v.min is None or float(v.min) <= start, v.name
        assert v.max is None or start <= float(v.max), v.name


def test_every_variable_has_description_and_every_angle_a_unit(fmu):
    for v in xml_variables(fmu):
        assert v.description, v.name
    names = {v.name: v for v in xml_variables(fmu)}
    for name in ("latitude", "rho0", "sigma0", "rho", "sigma", "drift_angle"):
        if name in names:
            assert names[name].unit == "rad"
            assert names[name].displayUnit in ("deg", "arcsec")


def test_outputs_and_initial_unknowns_as_the_standard_defines(fmu):
    description = fmpy.read_model_description(str(fmu))
    variables = description.modelVariables
    outputs = [v for v in variables if v.causality == "output"]
    assert [u.variable for u in description.outputs] == outputs
    # InitialUnknowns: the outputs with initial calculated/approx and the derivatives, in
    # index order (the states are outputs here)
    derivatives = [v for v in variables if v.derivative is not None]
    calculated = [v for v in variables
                  if (v in outputs and v.initial in ("calculated", "approx")) or v in derivatives]
    assert [u.variable for u in description.initialUnknowns] == calculated
    assert [u.variable for u in description.derivatives] == derivatives
    assert all(d.derivative.causality == "output" for d in derivatives)
    root = ET.fromstring(zipfile.ZipFile(fmu).read("modelDescription.xml"))
    indices = [int(u.get("index")) for u in root.iter("Unknown")]
    assert all(1 <= i <= len(variables) for i in indices)


def test_binary_guid_equals_xml_guid(fmu, tmp_path):
    description = fmpy.read_model_description(str(fmu))
    unzipped = fmpy.extract(str(fmu), unzipdir=str(tmp_path / "u"))
    slave = fmpy.fmi2.FMU2Slave(guid=description.guid, unzipDirectory=unzipped,
                                modelIdentifier=description.coSimulation.modelIdentifier)
    slave.instantiate()
    slave.freeInstance()
    wrong = fmpy.fmi2.FMU2Slave(guid="{00000000-0000-0000-0000-000000000000}",
                                unzipDirectory=unzipped,
                                modelIdentifier=description.coSimulation.modelIdentifier)
    with pytest.raises(Exception, match="Failed to instantiate"):
        wrong.instantiate()


def test_binary_table_matches_xml(fmu):
    """Types, start values, bounds and settability of every XML variable, as the C sees them."""
    variables = xml_variables(fmu)
    with FmuInstance(fmu) as inst:
        slave = inst.slave
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        for v in variables:
            getter = {"Real": slave.getReal, "Integer": slave.getInteger,
                      "Enumeration": slave.getInteger, "Boolean": slave.getBoolean}[v.type]
            value = getter([v.valueReference])[0]
            if v.causality == "parameter":
                assert value == pytest.approx(float(v.start), rel=0, abs=0), v.name
        n = len(variables)
        with pytest.raises(fmpy.fmi1.FMICallException):
            slave.getReal([n])
        assert f"unknown value reference {n}" in inst.log[-1].message


@pytest.mark.parametrize("bound", ["min", "max"])
def test_binary_enforces_xml_bounds(fmu, bound):
    for v in xml_variables(fmu):
        limit = getattr(v, bound)
        if v.causality != "parameter" or limit is None:
            continue
        limit = float(limit)
        outside = limit + (-1 if bound == "min" else 1) * max(1.0, abs(limit)) * 1e-9
        if v.type in ("Integer", "Enumeration"):
            outside = int(limit) + (-1 if bound == "min" else 1)
        with FmuInstance(fmu) as inst:
            setter = inst.slave.setReal if v.type == "Real" else inst.slave.setInteger
            setter([v.valueReference], [type(outside)(limit)])  # the bound itself is valid
            with pytest.raises(fmpy.fmi1.FMICallException):
                setter([v.valueReference], [outside])
            assert v.name in inst.log[-1].message
            assert "valid range" in inst.log[-1].message


def test_type_mismatch_is_rejected(fmu):
    variables = xml_variables(fmu)
    real = next(v for v in variables if v.type == "Real" and v.causality == "parameter")
    with FmuInstance(fmu) as inst:
        with pytest.raises(fmpy.fmi1.FMICallException):
            inst.slave.setInteger([real.valueReference], [1])
        assert "of type Real" in inst.log[-1].message


def test_default_experiment_and_units(fmu):
    description = fmpy.read_model_description(str(fmu))
    assert description.defaultExperiment.stopTime is not None
    assert float(description.defaultExperiment.tolerance) <= 1e-10
    units = {u.name: u for u in description.unitDefinitions}
    factors = {d.name: d.factor for d in units["rad"].displayUnits}
    assert factors["deg"] == pytest.approx(180 / math.pi)
    assert factors["arcsec"] == pytest.approx(648000 / math.pi)
    assert {d.name: d.factor for d in units["rad/s"].displayUnits}["deg/h"] == pytest.approx(
        3600 * 180 / math.pi)
    assert description.generationTool.startswith("ngfmu")


def test_python_checker_states_the_binarys_range(fmu):
    # ngfmu's own parameter check (simulate, the CLI) and the C setters are separate
    # implementations of the same table: for a value just outside each bound both must name
    # the same valid range.
    spec = MODELS[fmu.stem]
    for v in xml_variables(fmu):
        var = spec.variable(v.name)
        if v.causality != "parameter" or v.type != "Real" or \
                (var.minimum is None and var.maximum is None and not var.positive):
            continue
        outside = (var.maximum * (1 + 1e-9) + 1e-9) if var.maximum is not None else -1.0
        with pytest.raises(ParameterError) as raised:
            check_parameters(spec, {v.name: outside})
        with FmuInstance(fmu) as inst:
            with pytest.raises(fmpy.fmi1.FMICallException):
                inst.slave.setReal([v.valueReference], [outside])
            logged = inst.log[-1].message
        stated = str(raised.value).split("valid range ", 1)[1]
        assert f"valid range {stated}" in logged, (v.name, stated, logged)
