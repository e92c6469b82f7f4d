"""Run the FMUs with fmpy: parameters by name, results as structured arrays or CSV."""

from __future__ import annotations

import math
import zipfile
from collections.abc import Mapping, Sequence
from pathlib import Path

import fmpy
import fmpy.model_description
import numpy as np

from ngfmu.errors import UserError
from ngfmu.fmu.variables import DAY, MODELS, ModelSpec, Variable
from ngfmu.run import stream


class ParameterError(UserError, ValueError):
    """A parameter name or value that the FMU would reject."""


class NotAnFmuError(UserError, ValueError):
    """A file that is not an FMU (not a zip archive, or no readable modelDescription.xml)."""


def read_description(fmu: str | Path, option: str | None = None,
                     ) -> fmpy.model_description.ModelDescription:
    """The model description of the FMU file ``fmu`` (given with ``option``, if any).

    Raises :class:`NotAnFmuError` naming the option and the file when it is missing, not
    a zip archive, or holds no valid modelDescription.xml.
    """
    path = Path(fmu)
    option = f"{option} " if option else ""
    if not path.is_file():
        raise NotAnFmuError(f"{option}{path}: no such file")
    if not zipfile.is_zipfile(path):
        raise NotAnFmuError(f"{option}{path}: not an FMU (not a zip archive)")
    try:
        return fmpy.read_model_description(str(path), validate=False)
    except Exception as error:  # fmpy raises bare Exceptions for a bad or missing XML
        raise NotAnFmuError(f"{option}{path}: not an FMU (no valid modelDescription.xml: "
                            f"{str(error).splitlines()[0] if str(error) else error!r})"
                            ) from error


def model_spec(fmu: str | Path, option: str | None = None) -> ModelSpec:
    """The :class:`ModelSpec` of an FMU file built by this project (see
    :func:`read_description`)."""
    description = read_description(fmu, option)
    cosimulation = description.coSimulation
    spec = MODELS.get(cosimulation.modelIdentifier) if cosimulation else None
    if spec is None or spec.guid != description.guid:
        raise NotAnFmuError(f"{option + ' ' if option else ''}{fmu}: not an FMU of this "
                            "version of ngfmu "
                            "(rebuild it with 'ngfmu build')")
    return spec


def csv_units(spec: ModelSpec) -> dict[str, str | None]:
    """The unit of each variable of ``spec`` and of ``time`` (s), for CSV headers."""
    return {"time": "s", **{v.name: v.unit for v in spec.variables}}


def _shortest(x: float) -> str:
    """The shortest %g text that reads back as ``x``, as the FMUs' messages print it."""
    for digits in (15, 16):
        text = f"{x:.{digits}g}"
        if float(text) == x:
            return text
    return f"{x:.17g}"


def valid_range(var: Variable) -> str:
    """The valid range of ``var`` as the FMUs' setters state it: ``[lo, hi]``, or
    ``(0, hi]`` for a positive parameter (an open end is ``-inf`` / ``+inf``)."""
    low = "-inf" if var.minimum is None else _shortest(var.minimum)
    high = "+inf" if var.maximum is None else _shortest(var.maximum)
    if var.positive:
        return f"(0, {high}]"
    if var.type == "Real":
        return f"[{low}, {high}]"
    return (f"[{-2147483648 if var.minimum is None else var.minimum:.0f}, "
            f"{2147483647 if var.maximum is None else var.maximum:.0f}]")


def check_parameters(spec: ModelSpec, parameters: Mapping[str, float]) -> dict[str, float]:
    """Check names and ranges of ``parameters`` as the FMU's setters would.

    Raises :class:`ParameterError` naming the parameter, its value and the valid range.
    """
    checked = {}
    names = [v.name for v in spec.variables if v.causality == "parameter"]
    for name, value in parameters.items():
        if name not in names:
            raise ParameterError(f"{spec.identifier} has no parameter {name!r}; "
                                 f"parameters: {', '.join(names)}")
        var = spec.variable(name)
        number = float(value)
        if var.type != "Real" and number != int(number):
            raise ParameterError(f"{name} = {value} must be a whole number")
        low = -math.inf if var.minimum is None else var.minimum
        high = math.inf if var.maximum is None else var.maximum
        if not math.isfinite(number) or not low <= number <= high or (var.positive and number <= 0):
            raise ParameterError(f"{name} = {number} is outside its valid range "
                                 f"{valid_range(var)}" + (f" {var.unit}" if var.unit else ""))
        checked[name] = number
    return checked


def simulate(fmu: str | Path, parameters: Mapping[str, float] | None = None, *,
             stop_time: float = 3 * DAY, output_interval: float = 3600.0,
             start_time: float = 0.0, tolerance: float | None = None,
             outputs: Sequence[str] | None = None) -> np.ndarray:
    """Simulate ``fmu`` with fmpy and return a structured array with a ``time`` field.

    Times are in seconds; ``tolerance`` (dimensionless) is passed to
    fmi2SetupExperiment, else the FMU's default experiment tolerance applies.
    """
    spec = model_spec(fmu)
    start_values = check_parameters(spec, parameters or {})
    if outputs is None:
        outputs = [v.name for v in spec.variables if v.causality == "output"]
    if not (math.isfinite(stop_time) and stop_time > start_time):
        raise ParameterError(f"stop_time = {stop_time} s must be finite and > start_time")
    if not (math.isfinite(output_interval) and output_interval > 0):
        raise ParameterError(f"output_interval = {output_interval} s must be finite and > 0")
    return fmpy.simulate_fmu(
        str(fmu), start_time=start_time, stop_time=stop_time, output_interval=output_interval,
        relative_tolerance=tolerance, start_values=start_values, output=list(outputs),
        validate=False)


def write_csv(result: np.ndarray, path: str | Path, spec: ModelSpec | None = None) -> Path:
    """Write a structured result array as CSV; headers carry the units of ``spec``'s
    variables (``time_s``, ``rho_rad``; see :mod:`ngfmu.run.stream`)."""
    return stream.write_csv(result, path, csv_units(spec) if spec else {"time": "s"})
