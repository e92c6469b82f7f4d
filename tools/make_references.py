"""Write tests/references/ from the FMUs in dist/; rerun when an FMU's output changes on purpose.

It runs the FMUs that ``ngfmu build`` left in dist/ (about 2 s). The references are in the
FMI cross-check layout; for each model it writes into ``tests/references/<Model>/``:

* ``<Model>_ref.csv``: time and every output (``%.17g``), as produced by
  ``fmpy.simulate_fmu`` with the settings of ``<Model>_ref.opt``;
* ``<Model>_ref.opt``: ``StepSize``, ``StartTime``, ``StopTime``, ``RelTol``;
* ``<Model>_start.opt``: the start values of the case (``name, value``), for ``ngfmu regress``;
* ``NGCompensator_in.csv``: the compensator's inputs k_meas_x/y/z = NGDrift's k_x/y/z on
  the same grid (the reference of NGDrift above);
* ``README.md``: the case and the checks.

Before anything is written, each result is checked against an independent computation
and the script refuses (exit status 1, nothing written) if a check fails:

* NGDrift against ``ngfmu.models.reference.simulate_vector`` (scipy DOP853): great-circle angle
  of k <= 1e-9 rad; mu, rho, sigma, drift_angle derived from the reference axis <= 1e-9;
* NGCompensator (method 3, the default) against
  ``ngfmu.models.compensation.second_order_approximation``: great-circle angle of k_hat <= 1e-9
  rad, rho_hat and sigma_hat (mod 2 pi) <= 1e-9 rad, regime and mu_star as
  ``ngfmu.models.compensation.regime`` / ``mu_star`` / ``limit_mu``; and its residual against
  ``great_circle_angle`` of the inputs and the prediction with fmpy's timing (below);
* NGCompensator's k_hat against the full model, NGDrift's k on the same grid (checked above
  against scipy): the method-3 error, 25.6 arcsec at most over the 3 days, within
  ``LIMIT_FULL_MODEL`` (1.25 times that + 0.5 arcsec). The Python twin shares the
  derivation of the C: a wrong term in both passes the check against it, not this one
  (swapping 3 m11 m22 + m12 m21 for m11 m22 + 3 m12 m21 in W gives 1816 arcsec).

Timing of the inputs (fmpy, Co-Simulation): fmpy applies the inputs of time t_i before
``fmi2DoStep(t_i, h)`` and records the outputs after it, at t_{i+1} = t_i + h. The FMU's
residual compares the inputs that are set with the prediction it holds, so the recorded
row i >= 1 has residual = angle(k_meas(t_{i-1}), k_hat(t_i)) (a zero-order hold of the
measurement over the step), and row 0 (inputs applied in initialization mode) has
residual = angle(k_meas(t_0), k_hat(t_0)). The reference is what fmpy does.

Usage: python tools/make_references.py [--fmu-dir dist] [--out tests/references]
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import fmpy
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from ngfmu.fmu.variables import MODELS, RAD_TO_ARCSEC  # noqa: E402
from ngfmu.models import compensation  # noqa: E402
from ngfmu.models.reference import DriftParameters, great_circle_angle, simulate_vector  # noqa: E402

START_TIME = 0.0
STOP_TIME = 3 * 86400.0
STEP_SIZE = 3600.0
REL_TOL = 1e-12

#: The case (non-default values of every parameter that matters). Angles in rad.
DRIFT_PARAMETERS: dict[str, float] = {
    "m11": 0.02,
    "m12": -0.015,
    "m21": 0.01,
    "m22": 0.03,
    "latitude": math.radians(40.0),
    "rho0": math.radians(60.0),
    "sigma0": math.radians(10.0),
}
#: The compensator gets the true coefficients; its method is left at the default (3, second).
COMPENSATOR_PARAMETERS: dict[str, float] = dict(DRIFT_PARAMETERS)
#: The case with six harmonics (harmonics.md), written to ``harmonics/`` beside the other:
#: the same site and axis, every higher coefficient of its own size and sign.
HARMONIC_PARAMETERS: dict[str, float] = {
    **DRIFT_PARAMETERS, "m13": 0.008, "m14": -0.006, "m15": 0.004, "m16": -0.003,
    "m23": -0.007, "m24": 0.005, "m25": 0.0035, "m26": -0.002}
INPUTS = ("k_meas_x", "k_meas_y", "k_meas_z")

LIMIT_INDEPENDENT = 1e-9
"""rad: FMU against the independent Python computation."""
LIMIT_RESIDUAL = 1e-12
"""rad: the residual output against great_circle_angle of inputs and prediction."""
LIMIT_FULL_MODEL = (1.25 * 25.6 + 0.5) / RAD_TO_ARCSEC
"""rad: NGCompensator's k_hat (method 3) against NGDrift's k, 1.25 x measured + 0.5 arcsec."""
LIMIT_FULL_MODEL_HARMONICS = (1.25 * 169.6 + 0.5) / RAD_TO_ARCSEC
"""rad: the same for the six-harmonic case (larger coefficients: 169.6 arcsec measured over
the 3 days, error order 2.96 in a scale factor of the coefficients)."""


def outputs(model: str) -> list[str]:
    """Every output of ``model`` in value-reference order."""
    return [v.name for v in MODELS[model].variables if v.causality == "output"]


def opt_text() -> str:
    """The ``_ref.opt`` file (FMI cross-check rules)."""
    return (f"StepSize, {STEP_SIZE!r}\nStartTime, {START_TIME!r}\nStopTime, {STOP_TIME!r}\n"
            f"RelTol, {REL_TOL!r}\n")


def start_text(parameters: dict[str, float]) -> str:
    """The ``_start.opt`` file: the start values of the case (read by ``ngfmu regress``)."""
    return "".join(f"{name}, {value!r}\n" for name, value in parameters.items())


def simulate(fmu: Path, parameters: dict[str, float],
             inputs: np.ndarray | None = None) -> np.ndarray:
    """The run as fmpy does it with the .opt settings."""
    model = fmpy.read_model_description(str(fmu)).coSimulation.modelIdentifier
    return fmpy.simulate_fmu(str(fmu), start_time=START_TIME, stop_time=STOP_TIME,
                             output_interval=STEP_SIZE, relative_tolerance=REL_TOL,
                             start_values=parameters, input=inputs, output=outputs(model),
                             validate=False)


def csv_text(result: np.ndarray, names: list[str]) -> str:
    """CSV with a header line and %.17g values (integers as integers)."""
    lines = [",".join(names)]
    for row in result:
        lines.append(",".join(str(int(row[n])) if np.issubdtype(result.dtype[n], np.integer)
                              else f"{float(row[n]):.17g}" for n in names))
    return "\n".join(lines) + "\n"


def _axis(result: np.ndarray, names: tuple[str, str, str]) -> np.ndarray:
    return np.column_stack([result[n] for n in names])


def _wrap(x: np.ndarray) -> np.ndarray:
    return (x + math.pi) % (2 * math.pi) - math.pi


def check_drift(result: np.ndarray, parameters: dict[str, float] = DRIFT_PARAMETERS) -> list[str]:
    """Problems of the NGDrift run against scipy (empty: all good)."""
    p = DriftParameters(**parameters)
    k_ref = simulate_vector(p, result["time"], rtol=1e-13, atol=1e-15)
    k_ref /= np.linalg.norm(k_ref, axis=1, keepdims=True)
    k = _axis(result, ("k_x", "k_y", "k_z"))
    expected = {
        "k (great circle)": (great_circle_angle(k, k_ref), 0.0),
        "mu": (result["mu"], k_ref[:, 2]),
        "rho": (result["rho"], np.arctan2(np.hypot(k_ref[:, 0], k_ref[:, 1]), k_ref[:, 2])),
        "sigma (mod 2 pi)": (_wrap(result["sigma"] - np.arctan2(k_ref[:, 1], k_ref[:, 0])), 0.0),
        "drift_angle": (result["drift_angle"], great_circle_angle(k_ref, p.initial_axis())),
    }
    return _compare("NGDrift", expected, LIMIT_INDEPENDENT)


def check_compensator(result: np.ndarray, inputs: np.ndarray,
                      parameters: dict[str, float] = COMPENSATOR_PARAMETERS,
                      full_model_limit: float = LIMIT_FULL_MODEL) -> list[str]:
    """Problems of the NGCompensator run (method 3) against ngfmu.models.compensation."""
    p = DriftParameters(**parameters)
    spec = MODELS["NGCompensator"]
    problems = []
    if spec.variable("method").start != 3:
        problems.append(f"the default method is {spec.variable('method').start}, not 3")
    tau = p.earth_rate * result["time"]
    k_ref = compensation.second_order_approximation(p, tau).axis
    k_hat = _axis(result, ("k_hat_x", "k_hat_y", "k_hat_z"))
    measured = _axis(inputs, INPUTS)
    measured /= np.linalg.norm(measured, axis=1, keepdims=True)
    held = np.vstack([measured[:1], measured[:-1]])  # fmpy: the inputs of the previous step
    mu_star = compensation.mu_star(p)
    expected = {
        "k_hat (great circle)": (great_circle_angle(k_hat, k_ref), 0.0),
        "rho_hat": (result["rho_hat"],
                    np.arctan2(np.hypot(k_ref[:, 0], k_ref[:, 1]), k_ref[:, 2])),
        "sigma_hat (mod 2 pi)": (_wrap(result["sigma_hat"]
                                       - np.arctan2(k_ref[:, 1], k_ref[:, 0])), 0.0),
        "mu_star": (result["mu_star"],
                    compensation.limit_mu(p) if mu_star is None else mu_star),
    }
    problems += _compare("NGCompensator", expected, LIMIT_INDEPENDENT)
    problems += _compare("NGCompensator", {
        "residual (fmpy timing)": (result["residual"], great_circle_angle(held, k_hat))},
        LIMIT_RESIDUAL)
    problems += _compare("NGCompensator", {
        "k_hat against NGDrift's k (great circle)": (great_circle_angle(k_hat, measured), 0.0)},
        full_model_limit)
    if np.any(result["regime"] != compensation.regime(p)):
        problems.append(f"NGCompensator: regime {sorted(set(result['regime']))} != "
                        f"{compensation.regime(p)}")
    return problems


def _compare(model: str, expected: dict[str, tuple[np.ndarray, np.ndarray | float]],
             limit: float) -> list[str]:
    problems = []
    for name, (got, want) in expected.items():
        err = np.abs(np.asarray(got, dtype=float) - want)
        if not np.all(err <= limit):
            i = int(np.argmax(err > limit)) if np.any(err > limit) else int(np.argmax(err))
            problems.append(f"{model}: {name} differs by {np.max(err):.3g} > {limit:g} "
                            f"(first at row {i})")
        else:
            print(f"  {model}: {name}: max deviation {np.max(err):.2e} <= {limit:g}")
    return problems


def readme_text() -> str:
    """README.md of the references folder."""
    def row(name: str, value: float) -> str:
        unit = MODELS["NGDrift"].variable(name).unit or "1"
        shown = f"{value!r}" + (f" ({math.degrees(value):g} deg)" if unit == "rad" else "")
        return f"| `{name}` | {shown} | {unit} |"

    params = "\n".join(row(n, v) for n, v in DRIFT_PARAMETERS.items())
    return f"""# Regression references (FMI cross-check layout)

Generated by `python tools/make_references.py` from the FMUs of the working tree; checked
by `tests/test_regression.py`. Do not edit by hand: rerun the script (it refuses to write
unless every check below passes).

## Case

Both FMUs, start values (all others at their defaults, `earth_rate` = 7.292115e-5 rad/s):

| parameter | value | unit |
|---|---|---|
{params}

NGCompensator gets the true coefficients as its estimates and the default `method` = 3
(second). Its inputs, `NGCompensator/NGCompensator_in.csv`, are NGDrift's `k_x`, `k_y`,
`k_z` of `NGDrift/NGDrift_ref.csv` on the same time grid, renamed `k_meas_x/y/z`.

Settings (`<Model>_ref.opt`): StartTime {START_TIME!r} s, StopTime {STOP_TIME!r} s (3 days),
StepSize {STEP_SIZE!r} s (73 rows), RelTol {REL_TOL!r} (passed to fmi2SetupExperiment).
The start values above are also in `<Model>_start.opt` (`name, value` lines, as in
`_ref.opt`; not part of the cross-check layout, which runs at the defaults), so that
`ngfmu regress FMU --references tests/references` runs the case.

## How the references were made and checked

Each `_ref.csv` is the output of `fmpy.simulate_fmu` (fmpy {fmpy.__version__}) with these
settings, every output in value-reference order, `%.17g`. Before writing, the script checks:

- NGDrift against the scipy reference `ngfmu.models.reference.simulate_vector` (DOP853,
  rtol 1e-13): great-circle angle of k, and mu, rho, sigma (mod 2 pi), drift_angle, each
  within {LIMIT_INDEPENDENT:g} rad;
- NGCompensator against `ngfmu.models.compensation.second_order_approximation`: k_hat
  (great-circle), rho_hat, sigma_hat (mod 2 pi) and mu_star within {LIMIT_INDEPENDENT:g},
  regime exactly `ngfmu.models.compensation.regime`;
- NGCompensator's residual against `great_circle_angle(inputs, k_hat)` within
  {LIMIT_RESIDUAL:g} rad, with fmpy's timing;
- NGCompensator's k_hat against the full model, NGDrift's k of the reference above (the
  error of the second approximation, 25.6 arcsec at most over the 3 days): within
  {LIMIT_FULL_MODEL:.3g} rad (1.25 times the measured error + 0.5 arcsec).

## Timing of the inputs (what fmpy does)

fmpy sets the inputs of time t_i (interpolated from `_in.csv`, here exactly the grid
values) before `fmi2DoStep(t_i, h)` and records the outputs after the step, at
t_(i+1). The measurement is thus held over the step and the recorded residual of row
i >= 1 is angle(k_meas(t_(i-1)), k_hat(t_i)); row 0 (inputs set in initialization mode)
is angle(k_meas(t_0), k_hat(t_0)). With this one-step lag the residual of the reference is
about the drift of the axis over one hour, not the prediction error; an importer that sets
the inputs of t_(i+1) after the step and then reads the outputs gets the zero-lag residual
angle(k_meas(t_(i+1)), k_hat(t_(i+1))) (the FMU updates the residual on fmi2SetReal).
"""


def harmonics_readme_text() -> str:
    """README.md of the references with six harmonics."""
    rows = "\n".join(f"| `{n}` | {v!r} |" for n, v in HARMONIC_PARAMETERS.items())
    return f"""# Regression references with six harmonics (harmonics.md)

Made and checked by `python tools/make_references.py` exactly as the references one folder
up (same settings, same checks against the scipy reference and
`ngfmu.models.compensation`), for this case; checked by `tests/test_harmonics.py`.

| parameter | value |
|---|---|
{rows}
"""


def make_case(fmu_dir: Path, parameters: dict[str, float], prefix: str, readme: str,
              full_model_limit: float) -> dict[str, str] | None:
    """The files of one case (None: a check failed, reported on stderr)."""
    drift = simulate(fmu_dir / "NGDrift.fmu", parameters)
    inputs = np.empty(len(drift), dtype=[("time", float)] + [(n, float) for n in INPUTS])
    inputs["time"] = drift["time"]
    for name, source in zip(INPUTS, ("k_x", "k_y", "k_z"), strict=True):
        inputs[name] = drift[source]
    comp = simulate(fmu_dir / "NGCompensator.fmu", parameters, inputs)

    print(f"checking {prefix or 'the case'} against the independent computations:")
    problems = check_drift(drift, parameters) + check_compensator(comp, inputs, parameters,
                                                                    full_model_limit)
    if problems:
        print("REFUSING to write the references:", *problems, sep="\n  ", file=sys.stderr)
        return None
    return {
        f"{prefix}NGDrift/NGDrift_ref.csv": csv_text(drift, ["time", *outputs("NGDrift")]),
        f"{prefix}NGDrift/NGDrift_ref.opt": opt_text(),
        f"{prefix}NGCompensator/NGCompensator_ref.csv": csv_text(
            comp, ["time", *outputs("NGCompensator")]),
        f"{prefix}NGCompensator/NGCompensator_ref.opt": opt_text(),
        f"{prefix}NGCompensator/NGCompensator_in.csv": csv_text(inputs, ["time", *INPUTS]),
        f"{prefix}NGDrift/NGDrift_start.opt": start_text(parameters),
        f"{prefix}NGCompensator/NGCompensator_start.opt": start_text(parameters),
        f"{prefix}README.md": readme,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--fmu-dir", type=Path, default=ROOT / "dist")
    parser.add_argument("--out", type=Path, default=ROOT / "tests" / "references")
    args = parser.parse_args(argv)

    files: dict[str, str] = {}
    for parameters, prefix, readme, limit in (
            (DRIFT_PARAMETERS, "", readme_text(), LIMIT_FULL_MODEL),
            (HARMONIC_PARAMETERS, "harmonics/", harmonics_readme_text(),
             LIMIT_FULL_MODEL_HARMONICS)):
        case = make_case(args.fmu_dir, parameters, prefix, readme, limit)
        if case is None:
            return 1
        files.update(case)
    for name, text in files.items():
        path = args.out / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="utf-8")
        print(f"wrote {path.relative_to(ROOT) if path.is_relative_to(ROOT) else path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
