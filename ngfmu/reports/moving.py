# ruff: noqa: RUF001  (the figures and the report use Greek letters on purpose)
"""The gyro on a moving base: the communication step it needs, and the paper's check (§5).

:func:`step_errors` and :func:`needed_step` measure the communication step that keeps
NGDrift, fed by the vehicle through the driver, within a target (1e-3″) of the
continuous specific force, with the input derivatives (fmi2SetRealInputDerivatives of
order 2, from NGVehicle's output derivatives) and without them (f held over each step).

:func:`moving_check` answers the question of the paper's conclusion: how large is the
error of each compensation method (the paper's improved first approximation first)
against the full model when the gyro rides a ship or an aircraft, beside the same
coefficients on a fixed base at the start point, with and without the sea motion. It
draws ``fig7.png`` (ship) and ``fig8.png`` (aircraft) and returns the numbers the report
prints (:func:`report_lines`).

Angles in rad inside; arc-seconds in tables and figures; times in s (hours, days in
figures).
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np

from ngfmu.errors import UserError
from ngfmu.fmu import build
from ngfmu.fmu.variables import AXIS, RAD_TO_ARCSEC
from ngfmu.models.reference import great_circle_angle
from ngfmu.plots.sphere import time_unit
from ngfmu.run.scenario import Scenario, load_scenario
from ngfmu.run.system import driver_chunks, run_driver

__all__ = ["MOVING_METHODS", "STEP_LADDER_S", "Case", "StepMeasurement", "moving_check",
           "needed_step", "report_lines", "step_errors"]

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
"""The scenario files of the check (examples/ship.toml, examples/aircraft.toml)."""

STEP_LADDER_S: tuple[float, ...] = (0.25, 0.5, 1.0, 2.0, 5.0, 10.0, 20.0, 30.0, 60.0, 120.0,
                                    300.0, 600.0)
"""The communication steps tried (s); each divides 600 s, the grid the errors are read on."""

GRID_S = 600.0
"""The errors of :func:`step_errors` are read every 600 s (common to every step)."""

TARGET_ARCSEC = 1e-3
"""The accuracy the communication step must keep (arc-seconds)."""

ABOVE_REFERENCE = 20.0
"""Errors under this many times the reference's own are left out of orders and growth."""

MOVING_METHODS: tuple[str, ...] = ("improved", "first", "second", "numerical")
"""The methods of the check, the paper's improved first approximation first."""


# --------------------------------------------------------------------------- step


@dataclass(frozen=True)
class StepMeasurement:
    """Errors of NGDrift's axis against a reference, per communication step, measured over
    ``horizon_s`` of a run of ``run_s``."""

    input_derivatives: int
    """The order of the input derivatives passed (0: f held over each step)."""
    steps_s: tuple[float, ...]
    errors_arcsec: tuple[float, ...]
    """Max over the horizon of the great-circle angle from the reference (arc-seconds)."""
    half_errors_arcsec: tuple[float, ...]
    """The same over the first half of the horizon."""
    target_arcsec: float
    horizon_s: float
    run_s: float
    reference_arcsec: float = 0.0
    """The reference's own error: errors below :data:`ABOVE_REFERENCE` times it are not
    used for the order and the growth."""

    def _measured(self) -> list[int]:
        """Indices of the steps by size whose errors stand clear of the reference's own."""
        order = sorted(range(len(self.steps_s)), key=lambda i: self.steps_s[i])
        clear = [i for i in order
                 if self.errors_arcsec[i] > ABOVE_REFERENCE * self.reference_arcsec]
        return clear or order

    @property
    def growth(self) -> float:
        """The exponent of the error's growth in time (1: linear), from the first half of
        the horizon to the whole, at the smallest step clear of the reference's error."""
        i = self._measured()[0]
        return math.log(self.errors_arcsec[i] / self.half_errors_arcsec[i]) / math.log(2.0)

    @property
    def run_errors_arcsec(self) -> tuple[float, ...]:
        """The errors extrapolated to the whole run (growing as :attr:`growth` says,
        taken as at least linear)."""
        factor = (self.run_s / self.horizon_s) ** max(1.0, self.growth)
        return tuple(e * factor for e in self.errors_arcsec)

    @property
    def needed_s(self) -> float | None:
        """The largest step measured within the target over the whole run (None: none)."""
        within = [h for h, e in zip(self.steps_s, self.run_errors_arcsec, strict=True)
                  if e <= self.target_arcsec]
        return max(within) if within else None

    @property
    def order(self) -> float:
        """The slope of log(error) against log(step) over the two smallest steps clear of
        the reference's error."""
        i, j = self._measured()[:2]
        return (math.log(self.errors_arcsec[j] / self.errors_arcsec[i])
                / math.log(self.steps_s[j] / self.steps_s[i]))

    @property
    def estimated_s(self) -> float:
        """The step that meets the target over the whole run: :attr:`needed_s`, or
        extrapolated at :attr:`order` from the smallest step clear of the reference's
        error when none measured does."""
        if self.needed_s is not None:
            return self.needed_s
        i = self._measured()[0]
        return self.steps_s[i] * (self.target_arcsec / self.run_errors_arcsec[i]) ** (
            1.0 / self.order)


def _axis_on_grid(result: np.ndarray, grid_s: float) -> np.ndarray:
    on_grid = np.abs(result["time"] / grid_s - np.round(result["time"] / grid_s)) < 1e-9
    return np.column_stack([result[n][on_grid] for n in AXIS])


def drift_axis(scenario: Scenario, fmu_dir: str | Path, step_s: float,
               input_derivatives: int, grid_s: float = GRID_S,
               progress: bool = False) -> np.ndarray:
    """NGDrift's axis every ``grid_s`` seconds, fed by the vehicle of ``scenario`` at a
    communication step of ``step_s`` with input derivatives up to ``input_derivatives``
    (the driver engine; the compensator runs method ``none``, which costs nothing)."""
    run = replace(scenario, step_s=step_s, engine="driver", method="none")
    # Chunk by chunk, keeping only the grid's rows: ten days at 0.1 s are 8.6e6 rows.
    return np.concatenate([_axis_on_grid(chunk, grid_s) for chunk in driver_chunks(
        run, fmu_dir, progress=progress, input_derivatives=input_derivatives)])


def step_errors(scenario: Scenario, fmu_dir: str | Path, input_derivatives: int,
                reference: np.ndarray, steps_s: Sequence[float] = STEP_LADDER_S,
                target_arcsec: float = TARGET_ARCSEC, run_s: float | None = None,
                reference_arcsec: float = 0.0, progress: bool = False,
                known: dict[float, np.ndarray] | None = None) -> StepMeasurement:
    """The max error (arc-seconds) of NGDrift's axis against ``reference`` (its axis every
    :data:`GRID_S`, e.g. from :func:`drift_axis` at a much smaller step with second
    derivatives) for each step of ``steps_s``, over ``scenario``'s run; ``run_s`` is the
    length of the run the step is for (default: the same), ``reference_arcsec`` the
    reference's own error; ``known`` the axes (as :func:`drift_axis` gives them) already
    computed for some of the steps."""
    errors, half = [], []
    middle = (len(reference) - 1) // 2
    for step in steps_s:
        axis = (known or {}).get(step)
        if axis is None:
            axis = drift_axis(scenario, fmu_dir, step, input_derivatives, progress=progress)
        angle = great_circle_angle(axis, reference) * RAD_TO_ARCSEC
        errors.append(float(np.max(angle)))
        half.append(float(np.max(angle[: middle + 1])))
    return StepMeasurement(input_derivatives, tuple(steps_s), tuple(errors), tuple(half),
                           target_arcsec, scenario.stop_time, run_s or scenario.stop_time,
                           reference_arcsec)


def needed_step(scenario: Scenario, fmu_dir: str | Path, days: float | None = None,
                reference_step_s: float = 0.1, steps_s: Sequence[float] = STEP_LADDER_S,
                target_arcsec: float = TARGET_ARCSEC, progress: bool = False,
                held_steps_s: Sequence[float] | None = None
                ) -> tuple[StepMeasurement, StepMeasurement, float]:
    """Measure the communication step ``scenario`` needs for ``target_arcsec`` over its
    run, with second-order input derivatives and without any, over ``days`` (default: the
    whole run; a shorter horizon is extrapolated to the run, see
    :attr:`StepMeasurement.run_errors_arcsec`). Returns both measurements and the
    reference's own error (arc-seconds: its difference from a run at twice its step, an
    upper bound for a method of order 3). ``held_steps_s``: the steps tried with f held
    (default: ``steps_s``)."""
    run_s = scenario.stop_time
    if days is not None:
        scenario = replace(scenario, days=days)
    if abs(scenario.stop_time / GRID_S - round(scenario.stop_time / GRID_S)) > 1e-9 or \
            scenario.stop_time < 2 * GRID_S:
        raise UserError(f"the horizon ({scenario.stop_time:g} s) must be a multiple of "
                        f"{GRID_S:g} s, at least two")
    reference = drift_axis(scenario, fmu_dir, reference_step_s, 2, progress=progress)
    coarser = drift_axis(scenario, fmu_dir, 2 * reference_step_s, 2, progress=progress)
    own = float(np.max(great_circle_angle(reference, coarser))) * RAD_TO_ARCSEC
    with_derivatives = step_errors(scenario, fmu_dir, 2, reference, steps_s, target_arcsec,
                                   run_s, own, progress, {2 * reference_step_s: coarser})
    held = step_errors(scenario, fmu_dir, 0, reference,
                       steps_s if held_steps_s is None else held_steps_s, target_arcsec,
                       run_s, own, progress)
    return with_derivatives, held, own


def step_table(measurements: Sequence[StepMeasurement]) -> list[str]:
    """A markdown table of the errors per step of ``measurements``: over the horizon and,
    extrapolated, over the run."""
    # The extrapolated column only when the horizon is shorter than the run.
    both = any(m.horizon_s != m.run_s for m in measurements)
    lines = ["| step (s) | " + " | ".join(
        f"{_derivatives_label(m.input_derivatives)}: {_span(m.horizon_s)}"
        + (f" | {_span(m.run_s)}" if both else "")
        for m in measurements) + " |",
        "|---|" + ("---|---|" if both else "---|") * len(measurements)]
    for step in sorted({h for m in measurements for h in m.steps_s}):
        cells = []
        for m in measurements:
            if step in m.steps_s:
                i = m.steps_s.index(step)
                cells.append(f"{m.errors_arcsec[i]:.3g}″"
                             + (f" | {m.run_errors_arcsec[i]:.3g}″" if both else ""))
            else:
                cells.append("– | –" if both else "–")
        lines.append(f"| {step:g} | " + " | ".join(cells) + " |")
    return lines


def _span(seconds: float) -> str:
    return f"{seconds / 86400:g} d" if seconds >= 86400 else f"{seconds / 3600:g} h"


def _derivatives_label(order: int) -> str:
    return "f held over the step" if order == 0 else f"input derivatives up to order {order}"


# --------------------------------------------------------------------------- the check


@dataclass(frozen=True)
class Case:
    """One run of the check: the error of each method against the full model."""

    label: str
    scenario: Scenario
    times: np.ndarray
    """Communication points (s)."""
    errors: dict[str, np.ndarray]
    """Great-circle angle (rad) of each method's k_hat from NGDrift's k."""
    plotted: bool = True
    """Whether the figure shows it (not when another case's curve holds it)."""

    def worst_arcsec(self, method: str) -> float:
        """The largest error of ``method`` over the run (arc-seconds)."""
        return float(np.max(self.errors[method])) * RAD_TO_ARCSEC

    def final_arcsec(self, method: str) -> float:
        """The error of ``method`` at the end of the run (arc-seconds)."""
        return float(self.errors[method][-1]) * RAD_TO_ARCSEC


def _fixed(scenario: Scenario, step_s: float) -> Scenario:
    """The same gyro, coefficients, axis and run length on a fixed base at the start."""
    assert scenario.vehicle is not None
    return replace(scenario, vehicle=None, g_ref=None, force_exponent=None, step_s=step_s,
                   latitude_deg=scenario.vehicle.latitude_deg, engine="driver")


def run_case(label: str, scenario: Scenario, fmu_dir: str | Path, plotted: bool = True,
             methods: Sequence[str] = MOVING_METHODS) -> Case:
    """Run ``scenario`` with every method of ``methods`` (one NGDrift; on a moving base the
    compensators side by side in one driver run)."""
    errors: dict[str, np.ndarray] = {}
    if scenario.moving:
        first, *others = methods
        result = run_driver(replace(scenario, method=first, engine="driver"), fmu_dir,
                            other_methods=others)
        errors[first] = result["residual"]
        errors.update({m: result[f"residual_{m}"] for m in others})
    else:
        for method in methods:
            result = run_driver(replace(scenario, method=method, engine="driver"), fmu_dir)
            errors[method] = result["residual"]
    return Case(label, scenario, result["time"], errors, plotted)


def _limit(scenario: Scenario, days: float | None) -> Scenario:
    return scenario if days is None else replace(scenario, days=min(scenario.days, days))


SEA_DAYS = 1.0
"""The ship's run in its sea in the check (days): it needs 0.5 s steps (ngfmu step), so
it is kept to the first day of the voyage (beside it the calm route and the fixed base
over the same day); the calm and fixed runs take all ten days too."""

SEA_STEP_S = 0.5
"""The step of the ship's run in its sea (s): about 0.03″ of NGDrift's own error a day."""

CALM_STEP_S = 60.0
"""The step of the calm runs (s), with input derivatives."""

FIXED_STEP_S = 600.0
"""The step of the fixed-base runs (s): NGDrift's results do not depend on it."""


def moving_check(fmu_dir: str | Path, out_dir: str | Path, days: float | None = None
                 ) -> dict[str, list[Case]]:
    """Run the check on examples/ship.toml and examples/aircraft.toml (at most ``days``
    each; default: their whole length, the sea's :data:`SEA_DAYS`), draw fig7.png and
    fig8.png into ``out_dir``, and return the cases by vehicle: the ship in its sea (at
    :data:`SEA_STEP_S`), the ship's route in a calm sea (at :data:`CALM_STEP_S`) and the
    fixed base (at :data:`FIXED_STEP_S`); the aircraft and its fixed base (at the
    example's step)."""
    out_dir = Path(out_dir)
    ship = _limit(load_scenario(EXAMPLES / "ship.toml"), days)
    aircraft = _limit(load_scenario(EXAMPLES / "aircraft.toml"), days)
    assert ship.vehicle is not None
    sea = replace(_limit(ship, SEA_DAYS), step_s=SEA_STEP_S)
    calm = replace(ship, vehicle=ship.vehicle.calm(), step_s=CALM_STEP_S)
    sea_days = sea.days
    first = f"first {_span(sea_days * 86400.0)}"
    whole = f"{_span(ship.stop_time)}"
    cases = {
        "ship": [run_case(f"ship in its sea, {first}", sea, fmu_dir),
                 run_case(f"ship, calm sea, {first}",
                          replace(calm, days=sea_days, step_s=SEA_STEP_S), fmu_dir, False),
                 run_case(f"fixed base, {first}", _fixed(sea, FIXED_STEP_S), fmu_dir, False),
                 run_case(f"ship, calm sea, {whole}", calm, fmu_dir),
                 run_case(f"fixed base at the ship's start, {whole}", _fixed(ship, FIXED_STEP_S),
                          fmu_dir)],
        "aircraft": [run_case("aircraft", aircraft, fmu_dir),
                     run_case("fixed base at the aircraft's start",
                              _fixed(aircraft, aircraft.step_s), fmu_dir)],
    }
    _figure(out_dir / "fig7.png", "Fig. 7: the gyro on a ship", cases["ship"])
    _figure(out_dir / "fig8.png", "Fig. 8: the gyro on an aircraft", cases["aircraft"])
    return cases


COLOURS = {"improved": "C3", "first": "C0", "second": "C2", "numerical": "C1"}


def _figure(path: Path, title: str, cases: Sequence[Case]) -> Path:
    scenario = cases[0].scenario
    scale, unit = time_unit(max(float(case.times[-1]) for case in cases))
    fig, axes = plt.subplots(1, len(MOVING_METHODS), figsize=(4.2 * len(MOVING_METHODS), 4.2),
                             sharey=True)
    floor = 1e-6
    for ax, method in zip(axes, MOVING_METHODS, strict=True):
        for case in (c for c in cases if c.plotted):
            # from the first step on: at the start every error is 0
            error = np.maximum(case.errors[method][1:] * RAD_TO_ARCSEC, floor)
            style = ":" if case.label.startswith("fixed") else "--" if "calm" in case.label else "-"
            ax.plot(case.times[1:] / scale, error, style,
                    color=COLOURS[method], label=case.label, lw=1.0)
        ax.set_yscale("log")
        ax.set_title(method + (" (the paper's)" if method == "improved" else ""))
        ax.set_xlabel(f"time ({unit})")
        ax.grid(True, which="both", lw=0.3)
        ax.legend(fontsize=8)
    axes[0].set_ylabel("error against NGDrift (arcsec)")
    gyro = ", ".join(f"{m} = {scenario.gyro[m]:g}" for m in ("m11", "m12", "m21", "m22"))
    fig.suptitle(f"{title}: {gyro}, ρ0 = {scenario.rho0_deg:g}°, σ0 = "
                 f"{scenario.sigma0_deg:g}°; "
                 "moving base against the fixed base at the start point", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def report_lines(cases: dict[str, list[Case]]) -> list[str]:
    """The markdown section of report.md for the cases of :func:`moving_check`."""
    ship = cases["ship"][3].scenario
    aircraft = cases["aircraft"][0].scenario
    lines = [
        "## On a moving base (the paper's section 5): Figs. 7 and 8",
        "",
        "The paper's conclusion asks that the compensation be simulated for the real motions "
        "of the vehicle before its improved first approximation is trusted. Here the gyro "
        "rides NGVehicle (moving-base.md: WGS-84, normal gravity, the specific force f in "
        "place of the local vertical, torques scaled by |f|/g_ref), NGDrift and "
        "NGCompensator are fed f with its first and second time derivatives, and "
        "NGCompensator the vehicle's position; every method runs in the same driver run "
        "beside the full model, with the coefficients known exactly, so the error is the "
        "method's own (`numerical`, the full model fed the same f and derivatives, is "
        "NGDrift to rounding). Beside each run: the same gyro on a fixed base at the start "
        "point.",
        "",
        f"Ship (examples/ship.toml): {ship.days * 24:g} h at 20 kn on four legs from "
        f"{ship.vehicle.latitude_deg:g}°, {ship.vehicle.longitude_deg:g}°; its sea (heave "
        f"1.5 m at 9 s, sway 1 m at 11 s, surge 0.5 m at 13 s) over the first "
        f"{cases['ship'][0].scenario.days * 24:g} h at {cases['ship'][0].scenario.step_s:g} "
        "s steps; the calm route over the whole voyage at "
        f"{cases['ship'][1].scenario.step_s:g} s; the fixed base beside both. Aircraft "
        "(examples/aircraft.toml): "
        f"{aircraft.days * 24:g} h at 230 m/s and {aircraft.vehicle.height_m:g} m eastwards "
        f"with three turns, {aircraft.step_s:g} s steps.",
        "",
        "![Fig. 7](fig7.png)",
        "",
        "![Fig. 8](fig8.png)",
        "",
        "Max error against NGDrift over the run (final error in brackets), arc-seconds:",
        "",
        "| case | " + " | ".join(MOVING_METHODS) + " |",
        "|---|" + "---|" * len(MOVING_METHODS),
    ]
    for runs in cases.values():
        for case in runs:
            lines.append(f"| {case.label} | " + " | ".join(
                f"{case.worst_arcsec(m):.4g} ({case.final_arcsec(m):.4g})"
                for m in MOVING_METHODS) + " |")
    lines.append("")
    return lines


# --------------------------------------------------------------------------- CLI


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``ngfmu step SCENARIO.toml``."""
    parser.add_argument("scenario", type=Path, help="a TOML scenario with a [vehicle] route")
    parser.add_argument("--dist", type=Path, default=build.DEFAULT_DIST,
                        help="folder with the FMUs (default: %(default)s)")
    parser.add_argument("--days", type=float, default=None,
                        help="measure over this many days (default: the scenario's run)")
    parser.add_argument("--reference-step", type=float, default=0.1,
                        help="step (s) of the reference run, with input derivatives "
                        "(default: %(default)s)")
    parser.add_argument("--steps", type=float, nargs="+", default=list(STEP_LADDER_S),
                        help="the steps to try, s (each must divide 600 s; default: "
                        "%(default)s)")
    parser.add_argument("--held-steps", type=float, nargs="+", default=None,
                        help="the steps to try with f held (default: --steps)")
    parser.add_argument("--target-arcsec", type=float, default=TARGET_ARCSEC,
                        help="accuracy to keep (default: %(default)s)")


def run(args: argparse.Namespace) -> int:
    """Run ``ngfmu step``: print the error per step with and without input derivatives and
    the step each needs for the target; 0 on success, 2 on a bad scenario."""
    scenario = load_scenario(args.scenario)
    if not scenario.moving:
        raise UserError(f"{args.scenario}: no [vehicle]; the communication step matters on a "
                        "moving base")
    for step in [*args.steps, *(args.held_steps or ())]:
        if not (step > 0 and abs(GRID_S / step - round(GRID_S / step)) < 1e-9):
            raise UserError(f"--steps {step:g}: each step must divide {GRID_S:g} s")
    measured = needed_step(scenario, args.dist, args.days, args.reference_step, args.steps,
                           args.target_arcsec, progress=sys.stderr.isatty(),
                           held_steps_s=args.held_steps)
    with_derivatives, held, own = measured
    print(f"{scenario.name}: NGDrift's axis over {_span(with_derivatives.horizon_s)} against "
          f"a run at {args.reference_step:g} s with input derivatives (its own error <= "
          f"{own:.2g}″), extrapolated to the run of {_span(with_derivatives.run_s)}")
    print("\n".join(step_table([with_derivatives, held])))
    for m in (with_derivatives, held):
        found = (f"{m.needed_s:g} s" if m.needed_s is not None else
                 f"none measured; about {m.estimated_s:.2g} s at order {m.order:.2f}")
        print(f"{_derivatives_label(m.input_derivatives)}: error growing as t^{m.growth:.2f}, "
              f"step for {m.target_arcsec:g}″ over {_span(m.run_s)}: {found}")
    return 0
