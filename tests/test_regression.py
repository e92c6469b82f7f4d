"""Regression of both FMUs against tests/references (FMI cross-check layout).

The references were made by tools/make_references.py (which checked them against the
independent Python computations before writing). Here each FMU is run as fmpy runs it,
with the settings of ``<Model>_ref.opt`` and, for NGCompensator, the inputs of
``NGCompensator_in.csv`` (fmpy applies the inputs of t before fmi2DoStep(t, h) and records
after the step; see tests/references/README.md), once through ``fmpy.simulate_fmu`` and
once through fmpy's command line, and every output is compared column by column.
"""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

import fmpy
import numpy as np
import pytest
from fmpy.util import read_csv

ROOT = Path(__file__).resolve().parents[1]
REFERENCES = Path(__file__).resolve().parent / "references"
MODELS = ("NGDrift", "NGCompensator")

#: Absolute limits per column: angles in rad, unit-vector components and mu dimensionless.
ANGLE_LIMIT = 1e-12
LIMITS: dict[str, float] = {
    "time": 1e-9,  # s
    "regime": 0.0,  # exact
}


def _case():
    """The parameters of tools/make_references.py (one source for the case)."""
    spec = importlib.util.spec_from_file_location("make_references",
                                                  ROOT / "tools" / "make_references.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


CASE = _case()


def _parameters(model: str) -> dict[str, float]:
    return CASE.DRIFT_PARAMETERS if model == "NGDrift" else CASE.COMPENSATOR_PARAMETERS


def _options(model: str) -> dict[str, float]:
    options = {}
    for line in (REFERENCES / model / f"{model}_ref.opt").read_text().splitlines():
        name, value = (part.strip() for part in line.split(","))
        options[name] = float(value)
    assert set(options) == {"StepSize", "StartTime", "StopTime", "RelTol"}
    return options


def _input_file(model: str) -> Path | None:
    path = REFERENCES / model / f"{model}_in.csv"
    return path if path.exists() else None


def _compare(model: str, result: np.ndarray, reference: np.ndarray) -> None:
    """Every reference column, within its limit; the message names column and first bad row."""
    names = reference.dtype.names
    assert result.dtype.names is not None
    missing = [n for n in names if n not in result.dtype.names]
    assert not missing, f"{model}: result lacks the columns {missing}"
    extra = [n for n in result.dtype.names if n not in names]
    assert not extra, f"{model}: result has columns {extra} that the reference lacks"
    assert len(result) == len(reference), (
        f"{model}: {len(result)} rows, the reference has {len(reference)}")
    failures = []
    for name in names:
        limit = LIMITS.get(name, ANGLE_LIMIT)
        got = np.asarray(result[name], dtype=float)
        want = np.asarray(reference[name], dtype=float)
        bad = ~(np.abs(got - want) <= limit)
        if np.any(bad):
            i = int(np.argmax(bad))
            failures.append(
                f"{model}: column {name!r}, first bad row {i} "
                f"(time {float(reference['time'][i])!r} s): got {float(got[i])!r}, "
                f"reference {float(want[i])!r}, |diff| {abs(got[i] - want[i]):.3g} > "
                f"limit {limit:g}; {int(bad.sum())} bad rows")
    assert not failures, "\n".join(failures)


@pytest.mark.parametrize("model", MODELS)
def test_simulate_fmu_matches_reference(fmu_dir: Path, model: str) -> None:
    options = _options(model)
    reference = read_csv(REFERENCES / model / f"{model}_ref.csv")
    inputs = _input_file(model)
    result = fmpy.simulate_fmu(
        str(fmu_dir / f"{model}.fmu"), start_time=options["StartTime"],
        stop_time=options["StopTime"], output_interval=options["StepSize"],
        relative_tolerance=options["RelTol"], start_values=_parameters(model),
        input=None if inputs is None else read_csv(inputs),
        output=[n for n in reference.dtype.names if n != "time"], validate=False)
    _compare(model, result, reference)


@pytest.mark.parametrize("model", MODELS)
def test_fmpy_command_line_matches_reference(fmu_dir: Path, model: str,
                                             tmp_path: Path) -> None:
    """``python -m fmpy simulate`` as a user would run it, all outputs to a CSV."""
    options = _options(model)
    reference = read_csv(REFERENCES / model / f"{model}_ref.csv")
    out = tmp_path / f"{model}_out.csv"
    start_values = [item for name, value in _parameters(model).items()
                    for item in (name, repr(float(value)))]
    command = [sys.executable, "-m", "fmpy", "simulate", str(fmu_dir / f"{model}.fmu"),
               "--start-time", repr(options["StartTime"]),
               "--stop-time", repr(options["StopTime"]),
               "--output-interval", repr(options["StepSize"]),
               "--relative-tolerance", repr(options["RelTol"]),
               "--start-values", *start_values,
               "--output-file", str(out)]
    inputs = _input_file(model)
    if inputs is not None:
        command += ["--input-file", str(inputs)]
    run = subprocess.run(command, capture_output=True, text=True, timeout=120, check=False)
    assert run.returncode == 0, f"{' '.join(command)}\n{run.stdout}\n{run.stderr}"
    _compare(model, read_csv(out), reference)


def test_references_are_consistent() -> None:
    """The files agree with each other: same grid, inputs = NGDrift's axis."""
    drift = read_csv(REFERENCES / "NGDrift" / "NGDrift_ref.csv")
    comp = read_csv(REFERENCES / "NGCompensator" / "NGCompensator_ref.csv")
    inputs = read_csv(REFERENCES / "NGCompensator" / "NGCompensator_in.csv")
    options = _options("NGDrift")
    assert options == _options("NGCompensator")
    grid = options["StartTime"] + options["StepSize"] * np.arange(len(drift))
    np.testing.assert_array_equal(drift["time"], grid)
    assert drift["time"][-1] == options["StopTime"]
    np.testing.assert_array_equal(comp["time"], drift["time"])
    np.testing.assert_array_equal(inputs["time"], drift["time"])
    for meas, axis in zip(("k_meas_x", "k_meas_y", "k_meas_z"), ("k_x", "k_y", "k_z"),
                          strict=True):
        np.testing.assert_array_equal(inputs[meas], drift[axis])


def test_references_pass_the_checks_of_make_references(capsys) -> None:
    """The committed files still pass what make_references checked before writing them:
    NGDrift against scipy, NGCompensator against its Python twin and the full model."""
    drift = read_csv(REFERENCES / "NGDrift" / "NGDrift_ref.csv")
    comp = read_csv(REFERENCES / "NGCompensator" / "NGCompensator_ref.csv")
    inputs = read_csv(REFERENCES / "NGCompensator" / "NGCompensator_in.csv")
    assert CASE.check_drift(drift) + CASE.check_compensator(comp, inputs) == []
    assert "k_hat against NGDrift's k" in capsys.readouterr().out
