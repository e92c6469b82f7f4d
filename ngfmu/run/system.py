"""The gyro + compensator system: NGDrift's readings k_meas feed NGCompensator's k_meas.

Five engines couple the two FMUs with a communication step h (``[run] step_s``) at the
points t_i = i h, i = 0 .. n - 1, and t_n = the run length exactly (a shorter last step
when h does not divide the run; the osp engine needs an h that divides it):

``driver`` (:func:`run_driver`)
    Two :class:`ngfmu.run.driver.FmuInstance` objects stepped in lock-step in Python,
    Gauss-Seidel: NGDrift steps t_i -> t_i+1, its k(t_i+1) is set as k_meas, then
    NGCompensator steps t_i -> t_i+1. No delay: the compensator's own ``residual``
    read after its step is angle(k(t_i+1), k_hat(t_i+1)). The reference.

``ssp`` (:func:`write_ssp`, :func:`run_ssp`)
    ``fmpy.ssp.simulation.simulate_ssp``. Its master is Jacobi: in each step every
    component first sets its inputs from the connector values, steps, and reads its
    outputs; the connections are applied only after all components have stepped. So over
    [t_i, t_i+1] the compensator sees k(t_i) (one step of delay), and over the first
    step it sees 0 (connector values start at 0.0, not at the start values; the FMU maps
    a zero vector to residual 0). fmpy's master has no shorter last step, so its
    component steps are clipped to end at the run length. Its rows are labelled with the
    start of the step but hold the values at the end of it, and there is no row for the
    start time. This module therefore (a) relabels the rows t_i -> t_i+1, (b) prepends
    the t_0 row read from freshly initialised FMUs, (c) recomputes the residual from the
    row's own k and k_hat (both at t_i: k_hat does not depend on the inputs). The FMU's
    own residual in that row would be angle(k(t_i-1), k_hat(t_i)). fmpy also ignores the
    ``ParameterBindings`` of the SSD (it parses them but only applies a
    ``parameter_set`` passed to ``simulate_ssp``), so :func:`run_ssp` reads the bindings
    back from the .ssp and passes them as that parameter set (names prefixed with the
    component name, as fmpy expects).

``coupled`` (:func:`run_coupled`)
    ``dist/NGSystem.fmu``, the native coupled FMU (:data:`ngfmu.fmu.variables.NGSYSTEM`):
    the C glue of both FMUs in one binary, stepped Gauss-Seidel inside each
    fmi2DoStep (NGDrift first, its k copied to NGCompensator's k_meas, then
    NGCompensator): the driver's arithmetic, so the same bits. Run with
    ``fmpy.simulate_fmu``. Variables: parameters ``NGDrift.<p>`` and
    ``NGCompensator.<p>`` (``NGCompensator.method`` the CompensationMethod
    enumeration), outputs ``NGDrift.<output>`` and ``NGCompensator.<output>``; units,
    bounds and FMU state as the separate FMUs.

``container`` (:func:`build_container`, :func:`run_container`)
    The alternative coupled FMU, made by fmu-manipulation-toolbox's ``fmucontainer``
    in *sequential* mode with NGDrift listed first: the embedded FMUs step one after
    the other, each with the outputs just computed by the previous ones (Gauss-Seidel,
    as the driver), so no delay. (The toolbox's default, non-sequential mode would step
    both with the previous step's outputs: a one-step delay as in the SSP master.)
    Built into a temporary folder for the run and run with ``fmpy.simulate_fmu``; its
    runtime logs an error and two warnings of its own at instantiation, and it has
    the same variable names as ``coupled`` (``NGCompensator.method`` an Integer 0..4).
    The container steps its FMUs with a fixed internal step, which must divide every
    communication step: h, or (with a shorter last step) the largest common divisor of h
    and the last step in whole milliseconds.

``osp`` (:func:`run_osp`)
    OSP libcosim (``libcosimpy``) with its fixed-step algorithm, both FMUs loaded as
    local slaves and k_meas_<a> -> k_meas_<a> connected. The algorithm is Jacobi: every
    slave steps, then the connections are applied, so over [t_i, t_i+1] the
    compensator sees k(t_i) (one step of delay; at t_0 libcosim's initialization has
    already passed k(t_0)). A time-series observer records every communication point,
    t_0 included; k and k_hat do not depend on the delayed input, so they are the
    driver's, and the residual is recomputed from the row's own k and k_hat (the
    FMU's own residual in row i would be angle(k(t_i-1), k_hat(t_i))). libcosim
    counts time in integer nanoseconds (``step_s`` must be a whole number of them)
    and, with libcosimpy 0.0.6, ignores FMI 2.0 Enumeration variables, so
    NGCompensator runs its default method ``second``; another method is refused.

On a moving base (a scenario with ``[vehicle]``, moving-base.md) a third FMU, NGVehicle,
feeds its specific force f_x, f_y, f_z to NGDrift and NGCompensator and its latitude,
longitude to NGCompensator's nav_latitude, nav_longitude (:data:`MOVING_LINKS`). The
driver (:func:`moving_driver_chunks`) passes f at the start of each step with its first
and second time derivatives (NGVehicle's output derivatives as input derivatives, to an
FMU that can interpolate its inputs: NGDrift and NGCompensator, whose ``numerical`` then
integrates the same quadratic f as NGDrift) or feeds f from a recorded trajectory
(:mod:`ngfmu.run.trajectory`); ssp and container hold f over each step (fmpy's SSP master
and fmucontainer pass no input derivatives; the ssp engine starts the vehicle's
connections at its initial outputs; the container steps NGVehicle last), the driver's
results with ``input_derivatives=0``. coupled and osp refuse a moving base
(:data:`MOVING_ENGINES`). The result then also has the vehicle's ``latitude``,
``longitude``, ``heading`` (rad, :data:`MOVING_COLUMNS`).

Every engine returns the same structured array (:data:`COLUMNS`): ``time`` (s), ``k_x``,
``k_y``, ``k_z`` (NGDrift's axis), ``k_hat_x``, ``k_hat_y``, ``k_hat_z``
(NGCompensator's prediction) and ``residual`` (rad): the great-circle angle between the
reading k_meas and the k_hat of the same row, i.e. at the same instant t_i whatever the
engine. The compensator is fed NGDrift's pick-off readings k_meas (NGDrift.k_meas_<a> ->
NGCompensator.k_meas_<a>); without a ``[noise]`` table they are k itself, bit for bit,
and the result is as before. With ``[noise]`` the result adds ``k_meas_x``,
``k_meas_y``, ``k_meas_z`` (:data:`READING_COLUMNS`) after k_hat.

Memory: the driver streams (:func:`driver_chunks`: one chunk of rows at a time, written
to results.csv as it comes, a decimated copy kept for the plots), so its memory does not
grow with the run. fmpy keeps every step of the ssp and container engines in memory
(about 0.8 kB a step, measured), so those refuse runs of more than
:data:`IN_MEMORY_STEPS` steps with a message that names the engine.
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
import xml.etree.ElementTree as ET
import zipfile
from collections.abc import Callable, Iterator, Sequence
from contextlib import ExitStack, contextmanager
from dataclasses import replace
from pathlib import Path

import numpy as np
from fmpy.fmi1 import FMICallException

from ngfmu.errors import UserError
from ngfmu.fmu import build
from ngfmu.fmu.container import SYSTEM_LINKS, Link, build_container
from ngfmu.fmu.variables import (
    AXIS,
    DAY,
    LINKS,
    MODELS,
    NGCOMPENSATOR,
    NGDRIFT,
    NGSYSTEM,
    PREDICTION,
    RAD_TO_ARCSEC,
    READING,
    ModelSpec,
)
from ngfmu.models.reference import great_circle_angle
from ngfmu.plots.figures import plot_system_axes, plot_system_residual
from ngfmu.run.driver import FmuInstance, input_derivative_order
from ngfmu.run.outputs import output_dir
from ngfmu.run.scenario import ENGINES, Scenario, ScenarioError, load_scenario
from ngfmu.run.stream import CHUNK_ROWS, CsvWriter, Decimator, Progress

__all__ = ["COLUMNS", "IN_MEMORY_STEPS", "READING_COLUMNS", "UNITS", "Progress", "result_columns",
           "run_driver", "run_engine", "run_scenario"]

COLUMNS: tuple[str, ...] = ("time", "k_x", "k_y", "k_z", "k_hat_x", "k_hat_y", "k_hat_z",
                            "residual")
"""The columns of every engine's result (SI units: s, unit vectors, rad)."""

READING_COLUMNS: tuple[str, ...] = READING
"""The columns a scenario with ``[noise]`` adds: NGDrift's readings (unit vector)."""


def result_columns(scenario: Scenario) -> tuple[str, ...]:
    """The columns of ``scenario``'s result: :data:`COLUMNS`, the vehicle's :data:`TRACK`
    on a moving base, and the readings when the scenario has a ``[noise]`` table."""
    return (*COLUMNS, *(TRACK if scenario.moving else ()),
            *(() if scenario.noise is None else READING_COLUMNS))

UNITS: dict[str, str] = {"time": "s", "residual": "rad"}
"""The units of :data:`COLUMNS` (the others are dimensionless); results.csv headers carry
them (``time_s``, ``residual_rad``)."""

IN_MEMORY_STEPS = 250_000
"""The most steps the ssp and container engines run (fmpy keeps them all in memory)."""

SSD_NS = "http://ssp-standard.org/SSP1/SystemStructureDescription"
SSC_NS = "http://ssp-standard.org/SSP1/SystemStructureCommon"
SSV_NS = "http://ssp-standard.org/SSP1/SystemStructureParameterValues"

FMU_TYPE = "application/x-fmu-sharedlibrary"


FORCE: tuple[str, ...] = ("f_x", "f_y", "f_z")
"""The specific force in the inertial frame (m/s^2): NGVehicle's outputs, NGDrift's and
NGCompensator's inputs on a moving base."""

NAVIGATION: tuple[tuple[str, str], ...] = (("latitude", "nav_latitude"),
                                           ("longitude", "nav_longitude"))
"""NGVehicle's position (rad) -> NGCompensator's navigation inputs."""

TRACK: tuple[str, ...] = ("latitude", "longitude", "heading")
"""The vehicle's route point and heading (rad), added to the result on a moving base."""

MOVING_COLUMNS: tuple[str, ...] = (*COLUMNS, *TRACK)
"""The columns of a moving-base result: :data:`COLUMNS` and :data:`TRACK`."""

MOVING_UNITS: dict[str, str] = {**UNITS, **dict.fromkeys(TRACK, "rad")}
"""The units of :data:`MOVING_COLUMNS` (``latitude_rad``, ``longitude_rad``, ``heading_rad``)."""

VEHICLE = "NGVehicle"
"""The model identifier of the vehicle FMU."""

MOVING_LINKS: tuple[Link, ...] = (
    *((VEHICLE, f, "NGDrift", f) for f in FORCE),
    *((VEHICLE, f, "NGCompensator", f) for f in FORCE),
    *((VEHICLE, a, "NGCompensator", b) for a, b in NAVIGATION),
    *SYSTEM_LINKS,
)
"""The three-FMU wiring: NGVehicle's f to NGDrift and NGCompensator, its position to
NGCompensator's nav_latitude, nav_longitude, NGDrift's k to NGCompensator's k_meas."""


def vehicle_spec() -> ModelSpec:
    """NGVehicle's variable table."""
    return MODELS[VEHICLE]


def system_links(scenario: Scenario) -> tuple[Link, ...]:
    """The connections of ``scenario``'s system (:data:`MOVING_LINKS` on a moving base)."""
    return MOVING_LINKS if scenario.moving else SYSTEM_LINKS


def parts(scenario: Scenario) -> list[tuple[ModelSpec, dict[str, float]]]:
    """The FMUs of ``scenario``'s system with their parameter values, NGVehicle first."""
    models = [(NGDRIFT, scenario.drift_parameters()),
              (NGCOMPENSATOR, scenario.compensator_parameters())]
    if scenario.moving:
        models.insert(0, (vehicle_spec(), scenario.vehicle_parameters()))
    return models


def _result(times: np.ndarray, k: np.ndarray, k_hat: np.ndarray,
            k_meas: np.ndarray | None = None, track: np.ndarray | None = None) -> np.ndarray:
    """The rows; the residual is angle(k_meas, k_hat), or angle(k, k_hat) without
    readings (the same: without noise the readings are k). With ``k_meas`` the readings
    are columns too, with ``track`` the vehicle's (:data:`TRACK`)."""
    names = (*(COLUMNS if track is None else MOVING_COLUMNS),
             *(() if k_meas is None else READING_COLUMNS))
    result = np.empty(len(times), dtype=[(name, float) for name in names])
    result["time"] = times
    for j, name in enumerate(AXIS):
        result[name] = k[:, j]
    for j, name in enumerate(PREDICTION):
        result[name] = k_hat[:, j]
    if k_meas is not None:
        for j, name in enumerate(READING_COLUMNS):
            result[name] = k_meas[:, j]
    result["residual"] = great_circle_angle(k if k_meas is None else k_meas, k_hat)
    if track is not None:
        for j, name in enumerate(TRACK):
            result[name] = track[:, j]
    return result


def _readings(scenario: Scenario, rows: dict | np.ndarray, prefix: str = "NGDrift.",
              initial: np.ndarray | None = None) -> np.ndarray | None:
    """The readings of an engine's rows when the scenario has ``[noise]`` (else None),
    after the ``initial`` row when the engine has no row for the start."""
    if scenario.noise is None:
        return None
    k_meas = np.column_stack([rows[f"{prefix}{n}"] for n in READING])
    if initial is not None:
        k_meas = np.vstack([[initial[n][0] for n in READING], k_meas])
    return k_meas


# --------------------------------------------------------------------------- driver


def run_driver(scenario: Scenario, fmu_dir: str | Path, progress: bool = False,
               input_derivatives: int = 2, other_methods: Sequence[str] = ()) -> np.ndarray:
    """Couple the FMUs in Python, Gauss-Seidel; exact at the communication points.

    On a moving base the specific force reaches NGDrift and NGCompensator with its time
    derivatives up to ``input_derivatives`` (0: held over each step), as far as the
    source gives them and the FMU takes them, and ``other_methods`` run further
    compensators beside the scenario's (see :func:`moving_driver_chunks`)."""
    if other_methods and not scenario.moving:
        raise ValueError("other_methods is for a moving base")
    if scenario.moving:
        return np.concatenate(list(moving_driver_chunks(
            scenario, fmu_dir, progress, input_derivatives=input_derivatives,
            other_methods=other_methods)))
    return np.concatenate(list(driver_chunks(scenario, fmu_dir, progress)))


def driver_chunks(scenario: Scenario, fmu_dir: str | Path, progress: bool = False,
                  chunk_rows: int = CHUNK_ROWS, input_derivatives: int = 2
                  ) -> Iterator[np.ndarray]:
    """The rows of :func:`run_driver`, at most ``chunk_rows`` at a time (bounded memory)."""
    if scenario.moving:
        yield from moving_driver_chunks(scenario, fmu_dir, progress, chunk_rows,
                                        input_derivatives)
        return
    fmu_dir = Path(fmu_dir)
    stop = scenario.stop_time
    report = Progress("driver", stop, progress)
    with FmuInstance(fmu_dir / "NGDrift.fmu", instance_name="NGDrift") as plant, \
            FmuInstance(fmu_dir / "NGCompensator.fmu", instance_name="NGCompensator") as comp:
        plant.set_parameters(scenario.drift_parameters())
        comp.set_parameters(scenario.compensator_parameters())
        for fmu in (plant, comp):
            fmu.slave.setupExperiment(tolerance=None, startTime=0.0, stopTime=stop)
            fmu.slave.enterInitializationMode()
            fmu.slave.exitInitializationMode()
        axis_vrs = plant.value_references(AXIS)
        reading_vrs = plant.value_references([r for r, _ in LINKS])
        meas_vrs = comp.value_references([m for _, m in LINKS])
        hat_vrs = comp.value_references(PREDICTION)
        previous = 0.0
        for first in range(0, scenario.n_steps + 1, chunk_rows):
            times = np.asarray(scenario.time_points(first, first + chunk_rows))
            k = np.empty((len(times), 3))
            k_hat = np.empty((len(times), 3))
            k_meas = np.empty((len(times), 3))
            for i, t in enumerate(times):
                if first + i > 0:
                    plant.slave.doStep(previous, t - previous)
                k[i] = plant.slave.getReal(axis_vrs)
                k_meas[i] = plant.slave.getReal(reading_vrs)
                comp.slave.setReal(meas_vrs, list(k_meas[i]))
                if first + i > 0:
                    comp.slave.doStep(previous, t - previous)
                k_hat[i] = comp.slave.getReal(hat_vrs)
                previous = t
            report.update(float(times[-1]))
            yield _result(times, k, k_hat, None if scenario.noise is None else k_meas)
        for fmu in (plant, comp):
            fmu.slave.terminate()
    report.done()


class _RouteSource:
    """The vehicle as NGVehicle.fmu: its specific force (with output derivatives), position
    and heading at the communication points."""

    def __init__(self, fmu: FmuInstance, scenario: Scenario) -> None:
        self.fmu = fmu
        self.order = fmu.max_output_derivative_order
        self._force = fmu.value_references(FORCE)
        # one fmi2GetReal for f and the track; the navigation outputs are part of the track
        assert tuple(a for a, _ in NAVIGATION) == TRACK[:2]
        self._values = fmu.value_references([*FORCE, *TRACK])
        fmu.set_parameters(scenario.vehicle_parameters())
        fmu.slave.setupExperiment(tolerance=None, startTime=0.0, stopTime=scenario.stop_time)
        fmu.slave.enterInitializationMode()
        fmu.slave.exitInitializationMode()

    def sample(self, t: float, order: int) -> tuple[np.ndarray, list[float], list[float]]:
        """At the current communication point ``t`` (s): f and its derivatives up to
        ``order`` (rows), nav latitude and longitude, the :data:`TRACK` values."""
        values = self.fmu.slave.getReal(self._values)
        force = np.empty((order + 1, 3))
        force[0] = values[:3]
        for j in range(1, order + 1):
            force[j] = self.fmu.slave.getRealOutputDerivatives(self._force, [j] * 3)
        track = values[3:]
        return force, track[:2], track

    def advance(self, t: float, step: float) -> None:
        """Step from ``t`` over ``step`` (s)."""
        self.fmu.slave.doStep(t, step)

    def close(self) -> None:
        """Terminate the instance."""
        self.fmu.slave.terminate()


def _vehicle_source(scenario: Scenario, fmu_dir: Path, stack: ExitStack) -> _RouteSource:
    assert scenario.vehicle is not None
    if scenario.vehicle.track is not None:
        from ngfmu.run.trajectory import TrackSource

        return TrackSource(scenario)
    fmu = stack.enter_context(FmuInstance(fmu_dir / f"{VEHICLE}.fmu", instance_name=VEHICLE))
    return _RouteSource(fmu, scenario)


def moving_driver_chunks(scenario: Scenario, fmu_dir: str | Path, progress: bool = False,
                         chunk_rows: int = CHUNK_ROWS, input_derivatives: int = 2,
                         other_methods: Sequence[str] = ()) -> Iterator[np.ndarray]:
    """The rows of :func:`run_driver` on a moving base (:data:`MOVING_COLUMNS`).

    At each communication point t_i the vehicle's f(t_i) (NGVehicle's outputs, or the
    splined recorded track) is set on NGDrift and NGCompensator with its first and second
    time derivatives (fmi2SetRealInputDerivatives, up to ``input_derivatives``, the
    source's MaxOutputDerivativeOrder, and only on an FMU that can interpolate inputs),
    and its position on NGCompensator's nav_latitude, nav_longitude; then NGDrift steps
    to t_i+1, its k(t_i+1) is set as k_meas, NGCompensator steps, the vehicle steps.

    ``other_methods``: further NGCompensator instances with these methods, fed alike;
    each adds a column ``residual_<method>`` (rad), the angle of its k_hat from k.
    """
    fmu_dir = Path(fmu_dir)
    stop = scenario.stop_time
    report = Progress("driver", stop, progress)
    methods = (scenario.method, *other_methods)
    with ExitStack() as stack:
        plant = stack.enter_context(FmuInstance(fmu_dir / "NGDrift.fmu", instance_name="NGDrift"))
        comps = [stack.enter_context(FmuInstance(fmu_dir / "NGCompensator.fmu",
                                                 instance_name=f"NGCompensator_{method}"))
                 for method in methods]
        source = _vehicle_source(scenario, fmu_dir, stack)
        fmus = (plant, *comps)
        orders = [input_derivative_order(fmu, source.order, input_derivatives) for fmu in fmus]
        wanted = max(orders)
        plant.set_parameters(scenario.drift_parameters())
        for comp, method in zip(comps, methods, strict=True):
            comp.set_parameters(replace(scenario, method=method).compensator_parameters())
        force_vrs = [fmu.value_references(FORCE) for fmu in fmus]
        nav_vrs = comps[0].value_references([b for _, b in NAVIGATION])
        force, nav, track = source.sample(0.0, wanted)
        for fmu, vrs in zip(fmus, force_vrs, strict=True):
            fmu.slave.setupExperiment(tolerance=None, startTime=0.0, stopTime=stop)
            fmu.slave.enterInitializationMode()
            fmu.slave.setReal(vrs, list(force[0]))
        for comp in comps:
            comp.slave.setReal(nav_vrs, list(nav))
        for fmu in fmus:
            fmu.slave.exitInitializationMode()
        axis_vrs = plant.value_references(AXIS)
        reading_vrs = plant.value_references([r for r, _ in LINKS])
        meas_vrs = comps[0].value_references([m for _, m in LINKS])
        hat_vrs = comps[0].value_references(PREDICTION)
        previous = 0.0
        try:
            for first in range(0, scenario.n_steps + 1, chunk_rows):
                times = np.asarray(scenario.time_points(first, first + chunk_rows))
                k = np.empty((len(times), 3))
                k_hat = np.empty((len(comps), len(times), 3))
                k_meas = np.empty((len(times), 3))
                tracks = np.empty((len(times), len(TRACK)))
                for i, t in enumerate(times):
                    if first + i > 0:
                        plant.slave.doStep(previous, t - previous)
                    k[i] = plant.slave.getReal(axis_vrs)
                    k_meas[i] = plant.slave.getReal(reading_vrs)
                    for j, comp in enumerate(comps):
                        comp.slave.setReal(meas_vrs, list(k_meas[i]))
                        if first + i > 0:
                            comp.slave.doStep(previous, t - previous)
                        k_hat[j, i] = comp.slave.getReal(hat_vrs)
                    if first + i > 0:
                        source.advance(previous, t - previous)
                        force, nav, track = source.sample(t, wanted)
                    tracks[i] = track
                    for fmu, vrs, n in zip(fmus, force_vrs, orders, strict=True):
                        fmu.set_with_derivatives(vrs, force[: n + 1])
                    for comp in comps:
                        comp.slave.setReal(nav_vrs, list(nav))
                    previous = t
                report.update(float(times[-1]))
                readings = None if scenario.noise is None else k_meas
                rows = _result(times, k, k_hat[0], readings, tracks)
                yield _with_methods(rows, other_methods, k, k_hat[1:])
        except FMICallException as error:
            raise UserError(_failure(scenario, previous, [*fmus, source], error)) from error
        for fmu in fmus:
            fmu.slave.terminate()
        source.close()
    report.done()


def _failure(scenario: Scenario, t: float, instances: Sequence[object],
             error: Exception) -> str:
    """One line for a run an FMU stopped: the time and the FMUs' own error messages."""
    messages = []
    for instance in instances:
        fmu = getattr(instance, "fmu", instance)
        if isinstance(fmu, FmuInstance) and fmu.last_error():
            messages.append(f"{fmu.spec.identifier}: {fmu.last_error()}")
    return (f"{scenario.name}: the run stopped in the step from t = {t:g} s; "
            + ("; ".join(messages) or str(error)))


def _with_methods(result: np.ndarray, methods: Sequence[str], k: np.ndarray,
                  k_hats: np.ndarray) -> np.ndarray:
    """``result`` with a column ``residual_<method>`` per method of the further
    compensators (their k_hat in ``k_hats``)."""
    if not methods:
        return result
    names = [*result.dtype.names, *(f"residual_{m}" for m in methods)]
    extended = np.empty(len(result), dtype=[(name, float) for name in names])
    for name in result.dtype.names:
        extended[name] = result[name]
    for method, k_hat in zip(methods, k_hats, strict=True):
        extended[f"residual_{method}"] = great_circle_angle(k, k_hat)
    return extended


# --------------------------------------------------------------------------- SSP


def _connector_type(spec: ModelSpec, name: str) -> str:
    kind = spec.variable(name).type
    return "Integer" if kind == "Enumeration" else kind


def _parameter_names(spec: ModelSpec, values: dict[str, float]) -> list[str]:
    """The parameters, and the inputs, of ``spec`` that ``values`` binds."""
    return [v.name for v in spec.variables
            if v.causality in ("parameter", "input") and v.name in values]


def vehicle_start(scenario: Scenario, fmu_dir: str | Path) -> dict[str, float]:
    """NGVehicle's outputs at the start time (its f and track, by name)."""
    with FmuInstance(Path(fmu_dir) / f"{VEHICLE}.fmu", instance_name=VEHICLE) as fmu:
        source = _RouteSource(fmu, scenario)
        force, _, track = source.sample(0.0, 0)
        source.close()
    return {**dict(zip(FORCE, force[0], strict=True)), **dict(zip(TRACK, track, strict=True))}


def _start_inputs(scenario: Scenario, spec: ModelSpec, start: dict[str, float]
                  ) -> dict[str, float]:
    """Start values of the inputs NGVehicle feeds: its outputs ``start`` at the start time.
    fmpy's SSP master initialises every FMU before it passes any connection, and the
    FMUs take their start state (the compensator its position) at initialisation."""
    if not scenario.moving:
        return {}
    return {end: start[out] for model, out, end_model, end in MOVING_LINKS
            if model == VEHICLE and end_model == spec.identifier}


def _component(parent: ET.Element, spec: ModelSpec, values: dict[str, float],
               inputs: Sequence[str]) -> None:
    """An SSD component for ``spec`` with its parameter bindings; of its inputs only the
    connected ``inputs`` are connectors (fmpy's master sets every input connector)."""
    name = spec.identifier
    comp = ET.SubElement(parent, f"{{{SSD_NS}}}Component", name=name, type=FMU_TYPE,
                         source=f"resources/{name}.fmu")
    connectors = ET.SubElement(comp, f"{{{SSD_NS}}}Connectors")
    parameters = _parameter_names(spec, values)
    for var in spec.variables:
        if (var.causality == "output" or var.name in parameters
                or (var.causality == "input" and var.name in inputs)):
            c = ET.SubElement(connectors, f"{{{SSD_NS}}}Connector", name=var.name,
                              kind=var.causality)
            attrs = {"unit": var.unit} if var.unit and var.type == "Real" else {}
            ET.SubElement(c, f"{{{SSC_NS}}}{_connector_type(spec, var.name)}", **attrs)
    bindings = ET.SubElement(comp, f"{{{SSD_NS}}}ParameterBindings")
    binding = ET.SubElement(bindings, f"{{{SSD_NS}}}ParameterBinding")
    holder = ET.SubElement(binding, f"{{{SSD_NS}}}ParameterValues")
    pset = ET.SubElement(holder, f"{{{SSV_NS}}}ParameterSet", version="1.0",
                         name=f"{name}-parameters")
    plist = ET.SubElement(pset, f"{{{SSV_NS}}}Parameters")
    for pname in parameters:
        p = ET.SubElement(plist, f"{{{SSV_NS}}}Parameter", name=pname)
        kind = _connector_type(spec, pname)
        value = values[pname]
        text = repr(float(value)) if kind == "Real" else str(int(value))
        ET.SubElement(p, f"{{{SSV_NS}}}{kind}", value=text)


def write_ssp(scenario: Scenario, fmu_dir: str | Path, path: str | Path) -> Path:
    """Write the system as an SSP 1.0 archive at ``path`` and return the path.

    SystemStructure.ssd holds the components (resources/NGDrift.fmu and
    resources/NGCompensator.fmu, and resources/NGVehicle.fmu first on a moving base),
    their connectors, the connections of :func:`system_links` (NGDrift.k_meas_<a> ->
    NGCompensator.k_meas_<a>; on a moving base also NGVehicle's f and position), the
    scenario's parameter values as inline ParameterBindings/ParameterValues/
    ssv:ParameterSet (on a moving base also the start values of the inputs NGVehicle
    feeds: its outputs at the start time), and a DefaultExperiment.
    """
    fmu_dir = Path(fmu_dir)
    path = Path(path)
    for prefix, uri in (("ssd", SSD_NS), ("ssc", SSC_NS), ("ssv", SSV_NS)):
        ET.register_namespace(prefix, uri)
    root = ET.Element(f"{{{SSD_NS}}}SystemStructureDescription", version="1.0",
                      name="NGSystem", generationTool="ngfmu")
    description = ("Non-contact gyro drift (NGDrift) measured by the onboard drift "
                   "compensator (NGCompensator)")
    if scenario.moving:
        description += " on a moving vehicle (NGVehicle)"
    system = ET.SubElement(root, f"{{{SSD_NS}}}System", name="NGSystem",
                           description=description)
    elements = ET.SubElement(system, f"{{{SSD_NS}}}Elements")
    links = system_links(scenario)
    models = parts(scenario)
    start = vehicle_start(scenario, fmu_dir) if scenario.moving else {}
    for spec, values in models:
        inputs = [end for _, _, model, end in links if model == spec.identifier]
        _component(elements, spec, {**values, **_start_inputs(scenario, spec, start)}, inputs)
    connections = ET.SubElement(system, f"{{{SSD_NS}}}Connections")
    for start_model, start, end_model, end in links:
        ET.SubElement(connections, f"{{{SSD_NS}}}Connection", startElement=start_model,
                      startConnector=start, endElement=end_model, endConnector=end)
    ET.SubElement(root, f"{{{SSD_NS}}}DefaultExperiment", startTime="0.0",
                  stopTime=repr(float(scenario.times[-1])))
    ET.indent(root)
    xml = ET.tostring(root, encoding="UTF-8", xml_declaration=True)
    path.parent.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as archive:
        archive.writestr("SystemStructure.ssd", xml)
        for spec, _ in models:
            archive.write(fmu_dir / f"{spec.identifier}.fmu", f"resources/{spec.identifier}.fmu")
    return path


def ssp_parameter_set(ssp: str | Path) -> object:
    """The SSD's ParameterBindings as one fmpy ParameterSet named ``<component>.<name>``."""
    from fmpy.ssp.ssd import Parameter, ParameterSet, find_components, read_ssd

    ssd = read_ssd(str(ssp))
    merged = ParameterSet(name="bindings")
    for component in find_components(ssd.system):
        for binding in component.parameterBindings:
            prefix = binding.prefix or ""
            for pset in binding.parameterValues:
                for p in pset.parameters:
                    q = Parameter(name=f"{component.name}.{prefix}{p.name}")
                    q.type, q.value, q.unit = p.type, p.value, p.unit
                    merged.parameters.append(q)
    return merged


def _initial_vehicle_values(system: object) -> None:
    """Start the input connectors fed by NGVehicle at its initial outputs (fmpy's master
    starts every connector at 0.0, a specific force NGDrift refuses)."""
    import fmpy.ssp.simulation as ssp_simulation

    components = {c.name: c for c in system.elements}
    for start_model, start, end_model, end in MOVING_LINKS:
        if start_model != VEHICLE:
            continue
        value = ssp_simulation.get_value(components[start_model], start)
        for connector in components[end_model].connectors:
            if connector.name == end:
                connector.value = value


@contextmanager
def _ssp_steps(callback: Callable[[float], None], stop_time: float,
               moving: bool = False) -> Iterator[None]:
    """Clip each component step of fmpy's SSP master to end at ``stop_time`` (s), and
    call ``callback(t_end)`` after it; on a ``moving`` base, start the connectors fed by
    NGVehicle at its initial outputs before the first step."""
    import fmpy.ssp.simulation as ssp_simulation

    original = ssp_simulation.do_step
    started = not moving

    def do_step(component: object, time: float, step_size: float) -> None:
        nonlocal started
        if not started:
            _initial_vehicle_values(component.parent)
            started = True
        step = min(step_size, stop_time - time)
        original(component, time, step)
        callback(time + step)

    ssp_simulation.do_step = do_step
    try:
        yield
    finally:
        ssp_simulation.do_step = original


def run_ssp(scenario: Scenario, fmu_dir: str | Path, ssp: str | Path | None = None,
            progress: bool = False) -> np.ndarray:
    """Run the system with fmpy's SSP master (writing the .ssp to ``ssp``, or a temp file).

    The rows are realigned to the communication points (see the module docstring). On a
    moving base NGDrift and NGCompensator see NGVehicle's outputs of the start of each
    step, held over it (the master passes no derivatives).
    """
    from fmpy.ssp.simulation import simulate_ssp

    check_engine(scenario)
    times = np.asarray(scenario.times)
    with tempfile.TemporaryDirectory(prefix="ngfmu-ssp-") as tmp:
        path = write_ssp(scenario, fmu_dir, ssp or Path(tmp) / "NGSystem.ssp")
        report = Progress("ssp", times[-1], progress)
        with _ssp_steps(report.update, float(times[-1]), scenario.moving):
            rows = simulate_ssp(str(path), start_time=0.0, stop_time=float(times[-1]),
                                step_size=scenario.step_s, parameter_set=ssp_parameter_set(path))
        report.done()
    # fmpy accumulates time += h: guard against one extra step from rounding
    rows = rows[: len(times) - 1]
    if len(rows) != len(times) - 1:
        raise RuntimeError(f"simulate_ssp made {len(rows)} steps, expected {len(times) - 1}")
    initial = run_driver(_one_step(scenario), fmu_dir)[:1]

    def column(model: str, names: Sequence[str]) -> np.ndarray:
        return np.vstack([[initial[n][0] for n in names],
                          np.column_stack([rows[f"{model}.{n}"] for n in names])])

    track = column(VEHICLE, TRACK) if scenario.moving else None
    return _result(times, column("NGDrift", AXIS), column("NGCompensator", PREDICTION),
                   _readings(scenario, rows, initial=initial), track)


def _one_step(scenario: Scenario) -> Scenario:
    return replace(scenario, days=scenario.step_s / DAY)


# --------------------------------------------------------------------------- container

CONTAINER_SUBSTEPS = 10_000
"""The most internal container steps per communication step (see :func:`container_step`)."""


def container_step(scenario: Scenario) -> float:
    """The container's internal step (s): step_s, or, when the last step is shorter, the
    largest common divisor of both in whole milliseconds.

    Raises :class:`ScenarioError` (naming the engine) when there is none, or it would
    take more than :data:`CONTAINER_SUBSTEPS` internal steps per communication step.
    """
    step, last = scenario.step_s, scenario.last_step_s
    if abs(last - step) <= 1e-9 * step:
        return step
    step_ms, last_ms = round(step * 1000), round(last * 1000)
    exact = abs(step_ms - step * 1000) < 1e-6 and abs(last_ms - last * 1000) < 1e-6
    divisor = math.gcd(step_ms, last_ms) / 1000 if exact and last_ms > 0 else 0.0
    if divisor <= 0 or step / divisor > CONTAINER_SUBSTEPS:
        raise ScenarioError(
            f"[run] step_s = {step:g} does not divide the run (days * 86400 = "
            f"{scenario.stop_time:g} s, last step {last:g} s) and engine = 'container' "
            "steps NGSystem.fmu at a fixed step that must divide both; choose a step_s "
            "that divides the run, or engine = 'driver' or 'ssp'")
    return divisor



def container_start_values(scenario: Scenario) -> dict[str, float]:
    """The container's parameter values for ``scenario``, by container variable name."""
    return {f"{spec.identifier}.{n}": v for spec, values in parts(scenario)
            for n, v in values.items()}


def container_parts(scenario: Scenario) -> list[ModelSpec]:
    """The container's FMUs in their sequential order: NGDrift, NGCompensator, and on a
    moving base NGVehicle last, so that over each step the gyro and the compensator see
    the vehicle's outputs of the start of the step (held, as on the other engines)."""
    specs = [spec for spec, _ in parts(scenario)]
    return specs[1:] + specs[:1] if scenario.moving else specs


def _run_system_fmu(scenario: Scenario, fmu: Path, label: str, progress: bool) -> np.ndarray:
    """Run a coupled FMU with NGSystem's variable names (native or container) with fmpy."""
    import fmpy

    times = np.asarray(scenario.times)
    report = Progress(label, times[-1], progress)

    def step_finished(t: float, recorder: object) -> bool:
        report.update(t)
        return True

    track = [f"{VEHICLE}.{n}" for n in TRACK] if scenario.moving else []
    rows = fmpy.simulate_fmu(
        str(fmu), start_time=0.0, stop_time=float(times[-1]),
        output_interval=scenario.step_s, start_values=container_start_values(scenario),
        output=[f"NGDrift.{n}" for n in (*AXIS, *READING)]
        + [f"NGCompensator.{n}" for n in PREDICTION] + track,
        step_finished=step_finished, validate=False)
    report.done()
    if len(rows) != len(times) or not np.allclose(rows["time"], times, rtol=0, atol=1e-6):
        # not a user's mistake: fmpy and the coupled FMU disagree on the grid
        raise RuntimeError(f"the {label} run gave {len(rows)} rows, expected {len(times)}")
    k = np.column_stack([rows[f"NGDrift.{n}"] for n in AXIS])
    k_hat = np.column_stack([rows[f"NGCompensator.{n}"] for n in PREDICTION])
    vehicle = np.column_stack([rows[name] for name in track]) if track else None
    return _result(times, k, k_hat, _readings(scenario, rows), vehicle)


def run_container(scenario: Scenario, fmu_dir: str | Path, container: str | Path | None = None,
                  progress: bool = False) -> np.ndarray:
    """Run the container FMU with fmpy (building it into a temp dir if ``container`` is None).

    ``container`` may also be the native ``NGSystem.fmu``: both have the same variables.
    """
    with tempfile.TemporaryDirectory(prefix="ngfmu-container-") as tmp:
        if container is None:
            container = build_container(fmu_dir, Path(tmp) / "NGSystem.fmu",
                                        container_step(scenario), container_parts(scenario),
                                        system_links(scenario))
        return _run_system_fmu(scenario, Path(container), "container", progress)


def run_coupled(scenario: Scenario, fmu_dir: str | Path, progress: bool = False) -> np.ndarray:
    """Run the native coupled FMU ``fmu_dir/NGSystem.fmu`` with fmpy."""
    return _run_system_fmu(scenario, Path(fmu_dir) / f"{NGSYSTEM.identifier}.fmu", "coupled",
                           progress)


# --------------------------------------------------------------------------- OSP


NANOSECONDS = 1_000_000_000
"""libcosim's time unit is the nanosecond (integer)."""


def _osp_step_ns(scenario: Scenario) -> int:
    step_ns = round(scenario.step_s * NANOSECONDS)
    if step_ns < 1 or step_ns != scenario.step_s * NANOSECONDS:
        raise ScenarioError(f"[run] step_s = {scenario.step_s!r}: engine osp needs a whole "
                            "number of nanoseconds (libcosim counts time in them)")
    return step_ns


def _osp_method_check(scenario: Scenario) -> None:
    default = NGCOMPENSATOR.variable("method").start
    if scenario.method_value != default:
        name = NGCOMPENSATOR.variable("method").declared_type.items[int(default)][0]
        raise ScenarioError(f"[compensator] method = {scenario.method!r}: engine osp runs only "
                            f"{name!r}, the FMU's default (libcosim ignores FMI 2.0 Enumeration "
                            "variables, so the method cannot be set); use another engine")


def _import_libcosimpy() -> object:
    try:
        import libcosimpy  # noqa: F401
    except ImportError as error:
        raise UserError(f"engine osp needs libcosimpy ({error}); install it with "
                        "'pip install libcosimpy' (Linux x86_64, Windows)") from error
    from libcosimpy import CosimExecution, CosimLogging, CosimObserver, CosimSlave

    return CosimExecution, CosimLogging, CosimObserver, CosimSlave


def osp_samples(scenario: Scenario, fmu_dir: str | Path,
                observed: dict[str, tuple[str, ...]], progress: bool = False
                ) -> dict[str, np.ndarray]:
    """Run the system on libcosim and return each observed variable at every
    communication point t_0 .. t_n, by ``<Model>.<name>`` (``observed`` maps a model
    identifier to names of its Real variables). See the module docstring for the
    semantics (Jacobi: the compensator's input is one step late)."""
    execution_module, logging_module, observer_module, slave_module = _import_libcosimpy()
    from libcosimpy.CosimEnums import CosimVariableType

    _osp_method_check(scenario)
    step_ns = _osp_step_ns(scenario)
    n = scenario.n_steps
    fmu_dir = Path(fmu_dir)
    execution = execution_module.CosimExecution.from_step_size(step_ns)
    # libcosim's FMI Library wrongly logs an error for the start-less 'time' variable
    # that FMI 2.0 prescribes (fmi-library#21, libcosimpy#12) and a warning for the
    # Enumeration it skips; loading is quiet, stepping reports from warnings up
    logging_module.log_output_level(logging_module.CosimLogLevel.FATAL)
    try:
        slaves = {spec.identifier: execution.add_local_slave(slave_module.CosimLocalSlave(
            fmu_path=str(fmu_dir / f"{spec.identifier}.fmu"), instance_name=spec.identifier))
            for spec in (NGDRIFT, NGCOMPENSATOR)}
    finally:
        logging_module.log_output_level(logging_module.CosimLogLevel.WARNING)
    if min(slaves.values()) < 0:
        raise RuntimeError(f"libcosim could not load the FMUs in {fmu_dir}")
    refs = {ident: {v.name.decode(): v.reference for v in execution.slave_variables(index)}
            for ident, index in slaves.items()}
    for spec, values in ((NGDRIFT, scenario.drift_parameters()),
                         (NGCOMPENSATOR, scenario.compensator_parameters())):
        for name, value in values.items():
            kind = spec.variable(name).type
            if kind == "Enumeration":
                continue  # the method, checked above
            setter = (execution.real_initial_value if kind == "Real"
                      else execution.integer_initial_value)  # NGDrift's seed
            number = float(value) if kind == "Real" else int(value)
            if not setter(slaves[spec.identifier], refs[spec.identifier][name], number):
                raise RuntimeError(f"libcosim refused {spec.identifier}.{name} = {value!r}")
    for output, input_ in LINKS:
        status = execution.connect_real_variables(
            slaves["NGDrift"], refs["NGDrift"][output],
            slaves["NGCompensator"], refs["NGCompensator"][input_])
        if status != 0:
            raise RuntimeError(f"libcosim could not connect {output} -> {input_}")
    observer = observer_module.CosimObserver.create_time_series()
    execution.add_observer(observer)
    for ident, names in observed.items():
        for name in names:
            observer.start_time_series(slaves[ident], refs[ident][name], CosimVariableType.REAL)
    report = Progress("osp", n * scenario.step_s, progress)
    done = 0
    while done < n:
        chunk = min(n - done, 144)
        if not execution.step(chunk):
            raise RuntimeError(f"libcosim failed at step {done}: {execution.status()}")
        done += chunk
        report.update(done * scenario.step_s)
    report.done()
    expected = [i * step_ns for i in range(n + 1)]
    samples = {}
    for ident, names in observed.items():
        for name in names:
            # libcosimpy 0.0.6 trims a sample list at its first step number 0, so the
            # sample of step 0 is read alone (the first of two) and steps 1..n after it
            first = observer.time_series_real_samples(slaves[ident], refs[ident][name], 0, 2)
            rest = observer.time_series_real_samples(slaves[ident], refs[ident][name], 1, n)
            times = [*first[0][:1], *rest[0]]
            if times != expected:
                raise RuntimeError(f"libcosim recorded {ident}.{name} at {len(times)} points, "
                                   f"not at the {n + 1} communication points")
            samples[f"{ident}.{name}"] = np.array([*first[2][:1], *rest[2]])
    return samples


def run_osp(scenario: Scenario, fmu_dir: str | Path, progress: bool = False) -> np.ndarray:
    """Run the system on OSP libcosim (fixed step, Jacobi); see the module docstring."""
    samples = osp_samples(scenario, fmu_dir, {"NGDrift": (*AXIS, *READING),
                                              "NGCompensator": PREDICTION}, progress)
    k = np.column_stack([samples[f"NGDrift.{n}"] for n in AXIS])
    k_hat = np.column_stack([samples[f"NGCompensator.{n}"] for n in PREDICTION])
    return _result(np.asarray(scenario.times), k, k_hat, _readings(scenario, samples))


# --------------------------------------------------------------------------- scenario


MOVING_ENGINES: tuple[str, ...] = ("driver", "ssp", "container")
"""The engines that run a moving base (NGSystem.fmu holds no vehicle; libcosim's engine
is not wired for it)."""


def _moving_engine_check(scenario: Scenario) -> None:
    assert scenario.vehicle is not None
    if scenario.engine not in MOVING_ENGINES:
        raise ScenarioError(
            f"[run] engine = {scenario.engine!r} runs the gyro on a fixed base only; a "
            f"[vehicle] runs on engine = {' | '.join(MOVING_ENGINES)}")
    if scenario.vehicle.track is not None and scenario.engine != "driver":
        raise ScenarioError(
            f"[run] engine = {scenario.engine!r}: a recorded [vehicle] trajectory feeds the "
            "FMUs from Python; it runs on engine = 'driver'")


def check_engine(scenario: Scenario) -> None:
    """Refuse, before it starts, a run that the scenario's engine cannot do.

    The ssp, container, coupled and osp engines keep every step in memory (fmpy,
    libcosim's observer): at most :data:`IN_MEMORY_STEPS`; the container needs an internal
    step (:func:`container_step`); osp a fixed step that divides the run, in whole
    nanoseconds, and the default method. A moving base runs on :data:`MOVING_ENGINES`,
    a recorded trajectory on the driver only.
    """
    if scenario.engine != "driver" and scenario.n_steps > IN_MEMORY_STEPS:
        raise ScenarioError(
            f"[run] engine = {scenario.engine!r} keeps every step in memory and "
            f"{scenario.days:g} days of {scenario.step_s:g} s steps are {scenario.n_steps} "
            f"steps, more than {IN_MEMORY_STEPS}; use engine = 'driver' (it streams) or "
            "a larger step_s")
    if scenario.moving:
        _moving_engine_check(scenario)
    if scenario.engine == "container":
        container_step(scenario)
    if scenario.engine == "osp":
        _osp_step_ns(scenario)
        _osp_method_check(scenario)
        if abs(scenario.last_step_s - scenario.step_s) > 1e-9 * scenario.step_s:
            raise ScenarioError(
                f"[run] step_s = {scenario.step_s:g} does not divide the run (days * 86400 = "
                f"{scenario.stop_time:g} s) and engine = 'osp' steps at a fixed step; choose "
                "a step_s that divides the run, or engine = 'driver'")


def run_engine(scenario: Scenario, fmu_dir: str | Path, progress: bool = False) -> np.ndarray:
    """Run ``scenario`` with its engine; the whole result in memory (see :func:`run_scenario`)."""
    check_engine(scenario)
    engines = {"driver": run_driver, "ssp": run_ssp, "container": run_container,
               "coupled": run_coupled, "osp": run_osp}
    return engines[scenario.engine](scenario, fmu_dir, progress=progress)


def result_chunks(scenario: Scenario, fmu_dir: str | Path,
                  progress: bool = False) -> Iterator[np.ndarray]:
    """The rows of ``scenario``'s run in chunks: streamed by the driver, cut from the
    whole result by the other engines."""
    if scenario.engine == "driver":
        yield from driver_chunks(scenario, fmu_dir, progress)
        return
    result = run_engine(scenario, fmu_dir, progress)
    for start in range(0, len(result), CHUNK_ROWS):
        yield result[start : start + CHUNK_ROWS]


def _title(scenario: Scenario) -> str:
    gyro = ", ".join(f"{m} = {v:g}" for m, v in scenario.gyro.items())
    if scenario.compensator == scenario.gyro:
        estimates = "estimates = true"
    else:
        estimates = "estimates " + ", ".join(f"{v:g}" for v in scenario.compensator.values())
    return (f"{scenario.name}: gyro {gyro}; {estimates}; method {scenario.method}\n"
            f"φ = {scenario.latitude_deg:g}°, ρ0 = {scenario.rho0_deg:g}°, "  # noqa: RUF001
            f"σ0 = {scenario.sigma0_deg:g}°; {scenario.days:g} d, "  # noqa: RUF001
            f"step {scenario.step_s:g} s, "
            f"engine {scenario.engine}" + _noise_title(scenario))


def _noise_title(scenario: Scenario) -> str:
    if scenario.noise is None:
        return ""
    n = scenario.noise
    period = f"/{n['pickoff_period']:g} s" if n["pickoff_period"] else ""
    text = f"; noise {n['pickoff_noise'] * RAD_TO_ARCSEC:g}″{period}, seed {n['seed']}"
    if n["coefficient_noise"]:
        text += (f", δm {n['coefficient_noise']:g} "
                 f"τc {n['coefficient_correlation_time'] / 3600:g} h")
    return text


def run_and_write(scenario: Scenario, fmu_dir: str | Path, out_dir: str | Path,
                  progress: bool = True) -> tuple[dict[str, Path], np.ndarray]:
    """:func:`run_scenario`, also returning the last row of the result."""
    check_engine(scenario)
    out_dir = output_dir(out_dir)
    shown = Decimator(scenario.n_steps + 1, key="residual")
    with CsvWriter(out_dir / "results.csv", result_columns(scenario), MOVING_UNITS) as csv:
        for chunk in result_chunks(scenario, fmu_dir, progress):
            csv.write(chunk)
            shown.add(chunk)
    kept = shown.result()
    title = _title(scenario)
    written = {
        "csv": csv.path,
        "axes": plot_system_axes(kept, out_dir / "axes.png", title),
        "residual": plot_system_residual(kept, out_dir / "residual.png", title),
    }
    assert shown.last is not None
    return written, shown.last[0]


def run_scenario(scenario: Scenario, fmu_dir: str | Path, out_dir: str | Path,
                 progress: bool = True) -> dict[str, Path]:
    """Run ``scenario``; write out_dir/results.csv, axes.png and residual.png.

    results.csv is written as the rows come (headers with units: ``time_s``, ...,
    ``residual_rad``); the plots show a decimated copy. Returns the paths written, by
    kind ("csv", "axes", "residual"). A bad ``out_dir`` or a run the engine cannot do is
    refused (:class:`ngfmu.errors.UserError`) before the run starts.
    """
    return run_and_write(scenario, fmu_dir, out_dir, progress)[0]


# --------------------------------------------------------------------------- CLI


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``ngfmu system SCENARIO.toml --out DIR``."""
    parser.add_argument("scenario", type=Path, help="the TOML scenario file")
    parser.add_argument("--out", type=Path, default=Path("out/system"),
                        help="folder for results.csv and the plots (default: %(default)s)")
    parser.add_argument("--dist", type=Path, default=build.DEFAULT_DIST,
                        help="folder with NGDrift.fmu and NGCompensator.fmu "
                        "(default: %(default)s)")
    parser.add_argument("--engine", choices=ENGINES,
                        help="override the scenario's [run] engine")
    parser.add_argument("--quiet", action="store_true",
                        help="no progress line on stderr")


def run(args: argparse.Namespace) -> int:
    """Run ``ngfmu system``: 0 on success, 1 if the FMUs are missing, 2 on a bad scenario."""
    scenario = load_scenario(args.scenario)
    if args.engine:
        scenario = replace(scenario, engine=args.engine)
    needed = ["NGDrift.fmu", "NGCompensator.fmu"]
    if scenario.moving and scenario.vehicle.track is None:
        needed.append(f"{VEHICLE}.fmu")
    if scenario.engine == "coupled":
        needed = [f"{NGSYSTEM.identifier}.fmu"]
    missing = [n for n in needed if not (args.dist / n).is_file()]
    if missing:
        print(f"error: {', '.join(missing)} not in {args.dist}; "
              "run 'ngfmu build' first", file=sys.stderr)
        return 1
    check_engine(scenario)
    output_dir(args.out)
    if scenario.defaults:
        print(f"note: {args.scenario} leaves out {'; '.join(scenario.defaults)} (defaults)",
              file=sys.stderr)
    written, final = run_and_write(scenario, args.dist, args.out, progress=not args.quiet)
    print(f"{scenario.name}: engine {scenario.engine}, method {scenario.method}, "
          f"{scenario.n_steps} steps of {scenario.step_s:g} s to {scenario.days:g} d; "
          f"final residual {final['residual'] * RAD_TO_ARCSEC:.6g} arcsec "
          f"({math.degrees(final['residual']):.3g} deg)")
    for path in written.values():
        print(f"wrote {path}")
    return 0
