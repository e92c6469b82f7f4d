"""A lean co-simulation driver: one FMU instance, reused across runs, with its log kept.

fmpy's ``simulate_fmu`` extracts and instantiates the FMU on every call; this driver
extracts once, instantiates once, and reuses the instance with ``fmi2Reset``.
Results come back as structured arrays in SI units (time in s, angles in rad).
"""

from __future__ import annotations

import itertools
import math
import os
import shutil
import tempfile
import threading
from collections.abc import Iterator, Mapping, Sequence
from ctypes import byref
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType

import fmpy
import numpy as np
from fmpy.fmi1 import calloc, free, printLogMessage
from fmpy.fmi2 import (
    FMU2Model,
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)
from fmpy.logging import addLoggerProxy

from ngfmu.run.simulation import check_parameters, model_spec, read_description
from ngfmu.run.stream import CHUNK_ROWS


def sample_count(duration: float, interval: float) -> int:
    """Steps of ``interval`` (s) that cover ``duration`` (s); the last one may be shorter."""
    return max(1, math.ceil(duration / interval - 1e-9))


def input_derivative_order(target: FmuInstance, available: int, wanted: int = 2) -> int:
    """The order of the time derivatives to pass to ``target``'s inputs: ``wanted``, at
    most the ``available`` order of the source (e.g. its MaxOutputDerivativeOrder), and 0
    when the target cannot interpolate its inputs (canInterpolateInputs false)."""
    if not target.can_interpolate_inputs:
        return 0
    return max(0, min(wanted, available))


STATUS_NAMES = ("OK", "Warning", "Discard", "Error", "Fatal", "Pending")


@dataclass(frozen=True)
class LogRecord:
    """One message the FMU sent to the logger."""

    status: str
    category: str
    message: str


# fmpy's variadic-logger proxy keeps ONE Python logger for the whole process, so every
# instance shares this one, never-freed callback; componentEnvironment tells whose it is.
_LOGS: dict[int, list[LogRecord]] = {}
_LIBRARY_LOAD = threading.Lock()
"""fmpy loads an FMU's library from inside its folder: os.chdir there, and back unless the
load fails. The working directory is the process's, so instances made in threads take
turns, and a failed load does not leave the process in a folder that is then removed."""
_next_key = itertools.count(1)


def _dispatch(env: int | None, name: bytes, status: int, category: bytes,
              message: bytes) -> None:
    log = _LOGS.get(env or 0)
    if log is None:  # an instance fmpy made with its default callbacks
        printLogMessage(env, name, status, category, message)
        return
    label = STATUS_NAMES[status] if 0 <= status < len(STATUS_NAMES) else str(status)
    log.append(LogRecord(label, category.decode(errors="replace"),
                         message.decode(errors="replace")))


_LOGGER = fmi2CallbackLoggerTYPE(_dispatch)


class FmuInstance:
    """One instance of an ngfmu FMU, driven step by step; use as a context manager.

    With ``model_exchange`` the instance is fmpy's ``FMU2Model`` (the importer
    integrates; :meth:`run` is for Co-Simulation only)."""

    def __init__(self, fmu: str | Path, *, instance_name: str = "ngfmu",
                 logging_on: bool = False, model_exchange: bool = False,
                 option: str | None = None) -> None:
        """Extract and instantiate ``fmu``; ``option`` names the command-line option that
        gave it, for the message when it is not an FMU of ngfmu."""
        self.spec = model_spec(fmu, option)
        cosimulation = read_description(fmu, option).coSimulation
        self.can_interpolate_inputs = bool(cosimulation.canInterpolateInputs)
        """Whether the FMU takes fmi2SetRealInputDerivatives (canInterpolateInputs)."""
        self.max_output_derivative_order = int(cosimulation.maxOutputDerivativeOrder or 0)
        """The highest order of fmi2GetRealOutputDerivatives (0: none)."""
        self.log: list[LogRecord] = []
        self._key = next(_next_key)
        _LOGS[self._key] = self.log
        self._unzipped = Path(tempfile.mkdtemp(prefix="ngfmu-"))
        fmpy.extract(str(fmu), unzipdir=str(self._unzipped))
        self._callbacks = fmi2CallbackFunctions()
        self._callbacks.logger = _LOGGER
        self._callbacks.componentEnvironment = self._key
        self._callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self._callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        addLoggerProxy(byref(self._callbacks))
        kind = FMU2Model if model_exchange else FMU2Slave
        with _LIBRARY_LOAD:
            cwd = os.getcwd()
            try:
                self.slave = kind(guid=self.spec.guid, unzipDirectory=str(self._unzipped),
                                  modelIdentifier=self.spec.identifier,
                                  instanceName=instance_name)
            finally:
                os.chdir(cwd)
        self.slave.instantiate(callbacks=self._callbacks, loggingOn=logging_on)
        self._fresh = True

    def value_references(self, names: Sequence[str]) -> list[int]:
        """Value references of the variables ``names``."""
        return [self.spec.value_reference(name) for name in names]

    def set_with_derivatives(self, vrs: Sequence[int], values: np.ndarray) -> None:
        """Set the Real inputs ``vrs`` to ``values[0]`` and, for j >= 1, their j-th time
        derivatives to ``values[j]`` (fmi2SetRealInputDerivatives: the FMU then
        extrapolates the inputs as a polynomial in time over the next step)."""
        self.slave.setReal(list(vrs), [float(v) for v in values[0]])
        for j in range(1, len(values)):
            self.slave.setRealInputDerivatives(list(vrs), [j] * len(vrs),
                                               [float(v) for v in values[j]])

    def last_error(self) -> str | None:
        """The last message of status Error or Fatal the FMU logged, if any."""
        for record in reversed(self.log):
            if record.status in ("Error", "Fatal"):
                return record.message
        return None

    def set_parameters(self, values: Mapping[str, float]) -> None:
        """Set parameters by name, each through the setter of its type."""
        reals = {n: v for n, v in values.items() if self.spec.variable(n).type == "Real"}
        integers = {n: int(v) for n, v in values.items() if n not in reals}
        if reals:
            self.slave.setReal(self.value_references(list(reals)), list(reals.values()))
        if integers:
            self.slave.setInteger(self.value_references(list(integers)), list(integers.values()))

    def run(self, parameters: Mapping[str, float] | None = None, *, stop_time: float,
            output_interval: float, outputs: Sequence[str] | None = None,
            start_time: float = 0.0, tolerance: float | None = None) -> np.ndarray:
        """Reset (when used before), set ``parameters``, run and sample the outputs.

        Samples at start_time + i * output_interval, the last one at stop_time (a shorter
        last step when the interval does not divide the run); returns a structured array
        with ``time`` (s) and each output. :meth:`chunks` gives the same rows piecewise.
        """
        return np.concatenate(list(self.chunks(
            parameters, stop_time=stop_time, output_interval=output_interval,
            outputs=outputs, start_time=start_time, tolerance=tolerance)))

    def chunks(self, parameters: Mapping[str, float] | None = None, *, stop_time: float,
               output_interval: float, outputs: Sequence[str] | None = None,
               start_time: float = 0.0, tolerance: float | None = None,
               chunk_rows: int = CHUNK_ROWS) -> Iterator[np.ndarray]:
        """The rows of :meth:`run`, as structured arrays of at most ``chunk_rows`` rows.

        Memory stays bounded by one chunk whatever the run length.
        """
        values = check_parameters(self.spec, parameters or {})
        if outputs is None:
            outputs = [v.name for v in self.spec.variables if v.causality == "output"]
        if not (math.isfinite(output_interval) and output_interval > 0):
            raise ValueError(f"output_interval = {output_interval} s must be finite and > 0")
        n_steps = sample_count(stop_time - start_time, output_interval)
        if not self._fresh:
            self.slave.reset()
        self._fresh = False
        self.set_parameters(values)
        self.slave.setupExperiment(tolerance=tolerance, startTime=start_time, stopTime=stop_time)
        self.slave.enterInitializationMode()
        self.slave.exitInitializationMode()
        real_names = [n for n in outputs if self.spec.variable(n).type == "Real"]
        other_names = [n for n in outputs if n not in real_names]
        real_vrs = self.value_references(real_names)
        other_vrs = self.value_references(other_names)
        dtype = [("time", float)] + [(n, float if n in real_names else np.int64)
                                     for n in outputs]
        previous = start_time
        for first in range(0, n_steps + 1, chunk_rows):
            times = start_time + output_interval * np.arange(
                first, min(first + chunk_rows, n_steps + 1), dtype=float)
            if first + len(times) == n_steps + 1:
                times[-1] = stop_time
            reals = np.empty((len(times), len(real_names)))
            others = np.empty((len(times), len(other_names)), dtype=np.int64)
            for i, t in enumerate(times):
                if first + i > 0:
                    self.slave.doStep(previous, t - previous)
                previous = t
                if real_vrs:
                    reals[i] = self.slave.getReal(real_vrs)
                if other_vrs:
                    others[i] = self.slave.getInteger(other_vrs)
            chunk = np.empty(len(times), dtype=dtype)
            chunk["time"] = times
            for j, name in enumerate(real_names):
                chunk[name] = reals[:, j]
            for j, name in enumerate(other_names):
                chunk[name] = others[:, j]
            yield chunk
        self.slave.terminate()

    def close(self) -> None:
        """Free the instance and delete the extracted files."""
        if self.slave is not None:
            self.slave.freeInstance()
            self.slave = None
        _LOGS.pop(self._key, None)
        shutil.rmtree(self._unzipped, ignore_errors=True)

    def __enter__(self) -> FmuInstance:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()
