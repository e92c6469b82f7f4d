"""Run the FMUs with fmpy: parameters by name, results as structured arrays or CSV."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path

import fmpy
import numpy as np

from ngfmu.errors import UserError
from ngfmu.fmu.variables import DAY, MODELS, ModelSpec


class ParameterError(UserError, ValueError):
    """A parameter name or value that the FMU would reject."""


def model_spec(fmu: str | Path) -> ModelSpec:
    """The :class:`ModelSpec` of an FMU file built by this project."""
    description = fmpy.read_model_description(str(fmu))
    spec = MODELS.get(description.coSimulation.modelIdentifier)
    if spec is None or spec.guid != description.guid:
        raise ParameterError(f"{fmu} is not an FMU of this version of ngfmu")
    return spec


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
            valid = "(0, inf)" if var.positive else f"[{low}, {high}]"
            raise ParameterError(f"{name} = {number} is outside its valid range {valid}"
                                 + (f" {var.unit}" if var.unit else ""))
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


def write_csv(result: np.ndarray, path: str | Path) -> Path:
    """Write a structured result array as CSV with a header of the field names."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    header = ",".join(result.dtype.names or ())
    columns = np.column_stack([result[name] for name in result.dtype.names or ()])
    np.savetxt(path, columns, delimiter=",", header=header, comments="", fmt="%.17g")
    return path
