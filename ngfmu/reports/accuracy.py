"""Accuracy of the compensator's methods, measured on the FMUs.

Each case runs NGDrift (the full model, itself checked against scipy to 1e-3 arcsec) and
NGCompensator with the true coefficients for every method, and takes the maximum
great-circle angle between the predicted and the true axis over [0, T]. The grid is that
of second-order.md: latitude in {-60, -30, 0, 30, 60} deg, rho0 in {30, 50, 80} deg,
sigma0 = 0, m in {0.003, 0.01, 0.03} with all four coefficients equal and each alone,
horizons 1, 3 and 30 days; tables give the median over (latitude, rho0). Near-pole cases
are reported separately. A spectrum of six harmonics (harmonics.md: m_1j, m_2j = +-eps/j,
mixed signs, eps in {0.003, 0.01, 0.03}) on the same grid of sites and axes gives the
error orders with the higher harmonics.
"""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ngfmu.fmu.variables import COMPENSATION_METHOD, DAY, RAD_TO_ARCSEC
from ngfmu.models.reference import great_circle_angle
from ngfmu.run.driver import FmuInstance
from ngfmu.run.outputs import output_file

HORIZONS_DAYS = (1, 3, 30)
LATITUDES_DEG = (-60, -30, 0, 30, 60)
RHO0_DEG = (30, 50, 80)
MAGNITUDES = (0.003, 0.01, 0.03)
COMBINATIONS = ("all", "m11", "m12", "m21", "m22")
METHODS = ("none", "first", "improved", "second", "numerical")
OUTPUT_INTERVAL = 600.0
TARGETS_ARCSEC = {1: 3.0, 3: 6.0, 30: 30.0}
"""Method 3 at m = 0.01, all four equal, median over the grid."""

NEAR_POLE_CASES: dict[str, dict[str, float]] = {
    "starts at the north pole": dict(m11=0.01, m12=0.01, m21=0.01, m22=-0.01, latitude=20,
                                     rho0=0.0),
    "starts 1 deg from the pole": dict(m11=0.01, m12=0.01, m21=0.01, m22=0.01, latitude=45,
                                       rho0=1.0),
    "starts at the south pole": dict(m11=0.01, m12=-0.01, m21=0.01, m22=0.01, latitude=-30,
                                     rho0=180.0),
    "settles at the north pole": dict(m11=0.01, m12=0.0, m21=0.03, m22=0.0, latitude=60,
                                      rho0=50.0),
    "settles at the south pole": dict(m11=0.0, m12=0.01, m21=-0.03, m22=0.0, latitude=45,
                                      rho0=60.0),
}


HARMONIC_SIGNS = {"m1": (1, -1, -1, 1, 1, -1), "m2": (-1, 1, -1, -1, 1, 1)}
"""Signs of m_1j and m_2j, j = 1 ... 6, of the spectrum of harmonics."""


def spectrum(eps: float) -> dict[str, float]:
    """The spectrum of harmonics m_ij = +-eps/j (dimensionless), signs HARMONIC_SIGNS."""
    return {f"{i}{j}": HARMONIC_SIGNS[i][j - 1] * eps / j for i in ("m1", "m2")
            for j in range(1, 7)}


@dataclass(frozen=True)
class Case:
    """One cell of the grid: coefficients, site and initial axis (angles in degrees)."""

    combination: str
    magnitude: float
    latitude_deg: float
    rho0_deg: float

    def parameters(self) -> dict[str, float]:
        """FMU parameters (SI units)."""
        if self.combination == "harmonics":
            m = spectrum(self.magnitude)
        else:
            names = ("m11", "m12", "m21", "m22")
            m = {n: (self.magnitude if self.combination in ("all", n) else 0.0) for n in names}
        return {**m, "latitude": math.radians(self.latitude_deg),
                "rho0": math.radians(self.rho0_deg), "sigma0": 0.0}


def grid(combinations: tuple[str, ...] = COMBINATIONS) -> Iterator[Case]:
    """Every case of the accuracy grid (``("harmonics",)``: the spectrum of harmonics)."""
    for combination in combinations:
        for magnitude in MAGNITUDES:
            for latitude in LATITUDES_DEG:
                for rho0 in RHO0_DEG:
                    yield Case(combination, magnitude, latitude, rho0)


def case_errors(drift: FmuInstance, compensator: FmuInstance,
                parameters: dict[str, float]) -> dict[str, dict[int, float]]:
    """Max error (arcsec) of each method up to each horizon."""
    stop = max(HORIZONS_DAYS) * DAY
    truth = drift.run(parameters, stop_time=stop, output_interval=OUTPUT_INTERVAL,
                      outputs=["k_x", "k_y", "k_z"])
    k_true = np.column_stack([truth["k_x"], truth["k_y"], truth["k_z"]])
    errors = {}
    for method in METHODS:
        value = COMPENSATION_METHOD.value(method)
        r = compensator.run({**parameters, "method": value}, stop_time=stop,
                            output_interval=OUTPUT_INTERVAL, outputs=["k_hat_x", "k_hat_y",
                                                                      "k_hat_z"])
        k_hat = np.column_stack([r["k_hat_x"], r["k_hat_y"], r["k_hat_z"]])
        error = great_circle_angle(k_hat, k_true) * RAD_TO_ARCSEC
        errors[method] = {d: float(error[truth["time"] <= d * DAY].max())
                          for d in HORIZONS_DAYS}
    return errors


def measure(fmu_dir: Path, progress: bool = True) -> dict[str, object]:
    """Run the grid, the spectrum of harmonics and the near-pole cases; return all figures."""
    cases = list(grid((*COMBINATIONS, "harmonics")))
    rows = []
    with FmuInstance(fmu_dir / "NGDrift.fmu") as drift, \
            FmuInstance(fmu_dir / "NGCompensator.fmu") as compensator:
        for i, case in enumerate(cases, start=1):
            rows.append({"case": case.__dict__,
                         "errors": case_errors(drift, compensator, case.parameters())})
            if progress and (i % 15 == 0 or i == len(cases)):
                print(f"\r  {i}/{len(cases)} cases", end="", file=sys.stderr, flush=True)
        if progress:
            print(file=sys.stderr)
        poles = {}
        for name, p in NEAR_POLE_CASES.items():
            parameters = {**p, "latitude": math.radians(p["latitude"]),
                          "rho0": math.radians(p["rho0"]), "sigma0": 0.0}
            poles[name] = {"parameters": p, "errors": case_errors(drift, compensator,
                                                                  parameters)}
    return {"grid": rows, "near_pole": poles}


def medians(rows: list[dict], combination: str, magnitude: float, method: str) -> list[float]:
    """Median over (latitude, rho0) of the error per horizon, arcsec."""
    cells = [r["errors"][method] for r in rows
             if r["case"]["combination"] == combination and r["case"]["magnitude"] == magnitude]
    return [float(np.median([c[d] for c in cells])) for d in HORIZONS_DAYS]


def order_fit(rows: list[dict], method: str, horizon: int, combination: str = "all") -> float:
    """Slope of log(median error) against log(m), all four equal (or the spectrum)."""
    index = HORIZONS_DAYS.index(horizon)
    errors = [medians(rows, combination, m, method)[index] for m in MAGNITUDES]
    return float(np.polyfit(np.log(MAGNITUDES), np.log(errors), 1)[0])


def _fmt(x: float) -> str:
    return f"{x:.3g}" if x < 1000 else f"{x:.0f}"


def report(figures: dict[str, object]) -> str:
    """The Markdown report of :func:`measure`'s figures."""
    rows = figures["grid"]
    assert isinstance(rows, list)
    head = " | ".join(f"{d} d" for d in HORIZONS_DAYS)
    lines = [
        "# Accuracy of the compensation methods",
        "",
        "Maximum great-circle angle (arc-seconds) between NGCompensator's predicted axis "
        "and NGDrift's axis (the full model) with the true coefficients, over [0, T], "
        f"sampled every {OUTPUT_INTERVAL:g} s; median over latitude "
        f"{list(LATITUDES_DEG)} deg and rho0 {list(RHO0_DEG)} deg, sigma0 = 0. "
        "Generated by `ngfmu accuracy` from runs of the FMUs.",
        "",
    ]
    combinations = COMBINATIONS + (("harmonics",) if any(
        r["case"]["combination"] == "harmonics" for r in rows) else ())
    for combination in combinations:
        title = {"all": "all four coefficients equal to m",
                 "harmonics": "six harmonics, m_1j, m_2j = +-m/j (harmonics.md)"}.get(
            combination, f"{combination} = m alone")
        lines += [f"## {title}", "", f"| m | method | {head} |",
                  "|---|---|" + "---|" * len(HORIZONS_DAYS)]
        for magnitude in MAGNITUDES:
            for method in METHODS[1:]:
                values = " | ".join(_fmt(v) for v in medians(rows, combination, magnitude,
                                                               method))
                lines.append(f"| {magnitude:g} | {method} | {values} |")
        lines.append("")
    lines += ["## Error orders", "",
              "Slope of log(median error) against log(m), all four equal "
              "(expected: first ~ m, improved ~ m^2 tau, second ~ m^3 tau).", "",
              f"| method | {head} |", "|---|" + "---|" * len(HORIZONS_DAYS)]
    for method in ("first", "improved", "second"):
        lines.append(f"| {method} | " + " | ".join(f"{order_fit(rows, method, d):.2f}"
                                                    for d in HORIZONS_DAYS) + " |")
    if "harmonics" in combinations:
        signs = ", ".join(f"{i}{j} {'+' if HARMONIC_SIGNS[i][j - 1] > 0 else '-'}"
                          for i in ("m1", "m2") for j in range(1, 7))
        lines += ["", "With six harmonics, every m_ij = +-m/j (signs: " + signs + "):", "",
                  f"| method | {head} |", "|---|" + "---|" * len(HORIZONS_DAYS)]
        for method in ("first", "improved", "second"):
            lines.append(f"| {method} | " + " | ".join(
                f"{order_fit(rows, method, d, 'harmonics'):.2f}" for d in HORIZONS_DAYS) + " |")
    target = medians(rows, "all", 0.01, "second")
    verdict = all(v <= TARGETS_ARCSEC[d] for v, d in zip(target, HORIZONS_DAYS, strict=True))
    lines += ["", "Targets for the second approximation at m = 0.01, all four equal: "
              + ", ".join(f"<= {TARGETS_ARCSEC[d]:g} arcsec at {d} d" for d in HORIZONS_DAYS)
              + f": {'met' if verdict else 'NOT met'} ("
              + ", ".join(_fmt(v) for v in target) + ").", ""]
    poles = figures["near_pole"]
    assert isinstance(poles, dict)
    lines += ["## Near the celestial poles", "",
              f"| case | method | {head} |", "|---|---|" + "---|" * len(HORIZONS_DAYS)]
    for name, entry in poles.items():
        for method in METHODS[1:]:
            lines.append(f"| {name} | {method} | "
                         + " | ".join(_fmt(entry["errors"][method][d]) for d in HORIZONS_DAYS)
                         + " |")
    lines += ["", "Method `numerical` integrates the full model with the same integrator as "
              "NGDrift: its error is zero to the last bit for known coefficients.", ""]
    return "\n".join(lines)


def run(fmu_dir: Path, out: Path) -> Path:
    """Measure, write ``out`` (Markdown) and ``out`` with suffix .json; return ``out``.

    Both paths are checked before the measurements start.
    """
    output_file(out, "--out")
    output_file(out.with_suffix(".json"), "--out")
    figures = measure(fmu_dir)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(report(figures))
    out.with_suffix(".json").write_text(json.dumps(figures, indent=1) + "\n")
    return out
