"""Benchmarks measured side by side in one run and reported as ratios (no timed asserts).

``drift_vs_scipy``: a 30-day NGDrift run through the FMU against the scipy DOP853
reference, each at the loosest tolerance of a common ladder that keeps its great-circle
error to a tighter reference within the accuracy target.
``compensator_numpy_costs``: the numpy prediction methods 1-3 per output time, beside
the C costs of ``compensator_costs``.  ``fmpy_vs_driver``: the same 30-day hourly NGDrift
run through ``fmpy.simulate_fmu`` and through the reused lean driver.  ``c_peers``: NGDrift
against GSL (rk8pd, rkf45) and SUNDIALS CVODE (Adams, BDF) on the same right-hand side at
equal accuracy (benchmarks/bench_peers.c).
"""

from __future__ import annotations

import json
import subprocess
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from ngfmu.fmu.build import REPO_ROOT, stage_sources
from ngfmu.fmu.compiler import compile_executable, links
from ngfmu.fmu.variables import DAY, NGCOMPENSATOR, NGDRIFT, RAD_TO_ARCSEC, ModelSpec
from ngfmu.models.compensation import EARTH_RATE, predict_axis
from ngfmu.models.reference import DriftParameters, great_circle_angle, simulate_vector
from ngfmu.run.driver import FmuInstance

TOLERANCE_LADDER = (1e-6, 1e-7, 1e-8, 1e-9, 1e-10, 1e-11, 1e-12, 1e-13)
BENCH_CASE = dict(m11=0.01, m12=0.01, m21=0.01, m22=0.01, latitude=0.7853981633974483,
                  rho0=0.8726646259971648, sigma0=0.0)


@dataclass(frozen=True)
class Timing:
    """The best of several timed repetitions of one configuration."""

    name: str
    tolerance: float
    error_arcsec: float
    seconds: float


def best_time(run: Callable[[], object], repeats: int) -> float:
    """The shortest wall time of ``repeats`` calls of ``run``, in seconds."""
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        run()
        times.append(time.perf_counter() - start)
    return min(times)


def _loosest_accurate(name: str, solve: Callable[[float], np.ndarray], truth: np.ndarray,
                      target_arcsec: float, repeats: int) -> Timing:
    for tolerance in TOLERANCE_LADDER:
        error = great_circle_angle(solve(tolerance), truth).max() * RAD_TO_ARCSEC
        if error <= target_arcsec:
            seconds = best_time(lambda tol=tolerance: solve(tol), repeats)
            return Timing(name, tolerance, float(error), seconds)
    raise RuntimeError(f"{name} misses {target_arcsec} arcsec even at the tightest tolerance")


def drift_vs_scipy(fmu: Path, days: float = 30.0, output_interval: float = 3600.0,
                   target_arcsec: float = 1e-3, repeats: int = 5) -> dict[str, object]:
    """Time NGDrift (FMU via the lean driver) and scipy at equal accuracy; return the figures."""
    times = np.arange(0.0, days * DAY + output_interval / 2, output_interval)
    parameters = DriftParameters(**BENCH_CASE)
    truth = simulate_vector(parameters, times, rtol=3e-14, atol=1e-16)
    with FmuInstance(fmu) as inst:
        def solve_fmu(tolerance: float) -> np.ndarray:
            r = inst.run(BENCH_CASE, stop_time=times[-1], output_interval=output_interval,
                         tolerance=tolerance, outputs=["k_x", "k_y", "k_z"])
            return np.column_stack([r["k_x"], r["k_y"], r["k_z"]])

        fmu_timing = _loosest_accurate("NGDrift FMU (fmpy ctypes calls)", solve_fmu, truth,
                                       target_arcsec, repeats)

    def solve_scipy(tolerance: float) -> np.ndarray:
        return simulate_vector(parameters, times, rtol=tolerance, atol=tolerance * 1e-2)

    scipy_timing = _loosest_accurate("scipy DOP853 reference", solve_scipy, truth,
                                     target_arcsec, repeats)
    return {
        "benchmark": f"NGDrift {days:g} days, outputs every {output_interval:g} s, "
                     f"accuracy target {target_arcsec:g} arcsec",
        "fmu": asdict(fmu_timing),
        "scipy": asdict(scipy_timing),
        "speedup": scipy_timing.seconds / fmu_timing.seconds,
    }


def _run_c_benchmark(spec: ModelSpec, program: str, args: Sequence[str],
                     c_files: Sequence[str] | None = None, flags: Sequence[str] = (),
                     libraries: Sequence[str] = ()) -> str:
    """Compile benchmarks/<program>.c with ``spec``'s staged sources (all of them, or
    ``c_files`` of them) and return what it prints."""
    with tempfile.TemporaryDirectory(prefix="ngfmu-bench-") as tmp:
        sources = Path(tmp) / "sources"
        staged = stage_sources(spec, sources)
        executable = compile_executable(
            sources, [*(staged if c_files is None else c_files),
                      str(REPO_ROOT / "benchmarks" / f"{program}.c")], Path(tmp) / program,
            flags, libraries)
        return subprocess.run([str(executable), *args], capture_output=True, text=True,
                              check=True).stdout


def _key_values(output: str, prefix: str) -> list[dict[str, float]]:
    """The ``key=value ...`` lines of a C benchmark that start with ``prefix``."""
    return [{key: float(value) for key, value in (item.split("=", 1) for item in line.split())}
            for line in output.splitlines() if line.startswith(prefix)]


def fmi_overhead(repeats: int = 3) -> list[dict[str, float]]:
    """30-day NGDrift through fmi2DoStep/fmi2GetReal vs the bare C propagator loop.

    A C driver linked with the FMU's sources times both at communication steps of 1 s,
    60 s and 1 h (best of ``repeats``); returns one dict per step size.
    """
    output = _run_c_benchmark(NGDRIFT, "bench_ngdrift", [str(repeats)])
    return [{k: v for k, v in row.items() if k != "sink"}
            for row in _key_values(output, "step_s=")]


def compensator_costs(repeats: int = 5, harmonics: bool = False) -> list[dict[str, float]]:
    """C cost per output time of each compensator method (hourly outputs, 30 days); with
    ``harmonics``, of the case with six harmonics (m_ij = +-0.01/j)."""
    output = _run_c_benchmark(
        NGCOMPENSATOR, "bench_compensator", [str(repeats), "1e-12", str(int(harmonics))],
        ["first_approximation.c", "harmonic_first.c", "harmonic_terms.c", "harmonic_second.c",
         "second_approximation.c",
         "second_order_terms.c", "dop853.c",
         "drift_field.c", "drift_propagator.c", "drift_taylor.c"])
    return _key_values(output, "method=")


def compensator_numpy_costs(repeats: int = 5) -> list[dict[str, float]]:
    """numpy cost per output time of methods 1-3 (ngfmu.models.compensation.predict_axis).

    The case and output times of benchmarks/bench_compensator.c (BENCH_CASE, 720 hourly
    times over 30 days); one vectorised call over all times, best of ``repeats``, divided
    by the number of times (so, unlike the C figure, it includes the set-up).
    """
    parameters = DriftParameters(**BENCH_CASE)
    tau = EARTH_RATE * 3600.0 * np.arange(1, 721, dtype=float)
    rows = []
    for method in (1, 2, 3):
        seconds = best_time(lambda m=method: predict_axis(parameters, tau, m), repeats)
        rows.append({"method": float(method), "ns_per_output": seconds * 1e9 / tau.size,
                     "outputs": float(tau.size)})
    return rows


def fmpy_vs_driver(fmu: Path, days: float = 30.0, output_interval: float = 3600.0,
                   repeats: int = 5) -> dict[str, float]:
    """The same NGDrift run through ``fmpy.simulate_fmu`` (each call loads the FMU, as
    usual with fmpy) and through a reused :class:`FmuInstance`; best of ``repeats`` each."""
    import fmpy

    outputs = ["k_x", "k_y", "k_z"]
    stop_time = days * DAY

    def via_fmpy() -> np.ndarray:
        r = fmpy.simulate_fmu(str(fmu), start_values=dict(BENCH_CASE), stop_time=stop_time,
                              output_interval=output_interval, output=outputs)
        return np.column_stack([r[name] for name in outputs])

    with FmuInstance(fmu) as inst:
        def via_driver() -> np.ndarray:
            r = inst.run(BENCH_CASE, stop_time=stop_time, output_interval=output_interval,
                         outputs=outputs)
            return np.column_stack([r[name] for name in outputs])

        driver_s = best_time(via_driver, repeats)
        k_driver = via_driver()
    fmpy_s = best_time(via_fmpy, repeats)
    k_fmpy = via_fmpy()
    return {"days": days, "output_interval": output_interval, "outputs": float(len(k_driver)),
            "fmpy_s": fmpy_s, "driver_s": driver_s, "ratio": fmpy_s / driver_s,
            "max_diff": float(np.max(np.abs(k_fmpy - k_driver)))
            if k_fmpy.shape == k_driver.shape else float("nan")}


GSL_LIBRARIES = ("-lgsl", "-lgslcblas")
CVODE_LIBRARIES = ("-lsundials_cvode", "-lsundials_nvecserial", "-lsundials_sunmatrixdense",
                   "-lsundials_sunlinsoldense", "-lsundials_sunnonlinsolfixedpoint")
_GSL_PROBE = ("#include <gsl/gsl_odeiv2.h>\n"
              "int main(void) { return gsl_odeiv2_step_rk8pd == 0; }\n")
_CVODE_PROBE = ("#include <cvode/cvode.h>\n#include <sunnonlinsol/sunnonlinsol_fixedpoint.h>\n"
                "#include <sunlinsol/sunlinsol_dense.h>\n#include <nvector/nvector_serial.h>\n"
                "int main(void) { return CVodeCreate(CV_BDF, 0) != 0; }\n")
PEER_METHODS = {
    "fmu_k": "NGDrift FMU: fmi2DoStep + fmi2GetReal(k)",
    "fmu_all": "NGDrift FMU, reading all outputs",
    "propagator": "project propagator loop (rho, sigma, angle)",
    "dop853": "DOP853 bare loop (drift_rhs by pointer)",
    "gsl_rk8pd": "GSL rk8pd",
    "gsl_rkf45": "GSL rkf45",
    "cvode_adams": "CVODE Adams",
    "cvode_bdf": "CVODE BDF",
}
PEERS = ("gsl_rk8pd", "gsl_rkf45", "cvode_adams", "cvode_bdf")


def c_peers(repeats: int = 51) -> dict[str, object]:
    """NGDrift against GSL rk8pd/rkf45 and CVODE Adams/BDF at equal accuracy (30 days,
    hourly outputs, benchmarks/bench_peers.c), every integrator on ``drift_rhs``.

    For each accuracy target (1e-3, 1e-5, 1e-7 arcsec) every method runs at the loosest
    tolerance of a common ladder (four per decade) that meets the target against a
    reference at 1e-15; the chosen runs are timed in ``repeats`` interleaved repetitions
    (medians, microseconds). A library that does not compile and link here (Debian:
    libgsl-dev, libsundials-dev) is skipped with a note. Returns ``rows`` (one per target
    and method), ``rhs_ns`` (one call of drift_rhs; ``rhs6_ns`` with six harmonics,
    ``rhs_moving_ns`` with six harmonics on a moving base), ``floors`` (per target: the fewest
    RHS calls of any method times ``rhs_ns``), ``skipped`` and ``reference_check``.
    """
    flags: list[str] = []
    libraries: list[str] = []
    skipped = []
    with tempfile.TemporaryDirectory(prefix="ngfmu-probe-") as tmp:
        for name, macro, probe, libs in (("gsl", "NGFMU_HAVE_GSL", _GSL_PROBE, GSL_LIBRARIES),
                                         ("cvode", "NGFMU_HAVE_CVODE", _CVODE_PROBE,
                                          CVODE_LIBRARIES)):
            if links(probe, libs, Path(tmp)):
                flags.append(f"-D{macro}")
                libraries += libs
            else:
                skipped.append(name)
    output = _run_c_benchmark(NGDRIFT, "bench_peers", [str(repeats)], flags=flags,
                              libraries=libraries)
    rows = []
    for line in output.splitlines():
        if not line.startswith("target="):
            continue
        row: dict[str, object] = {}
        for key, value in (item.split("=", 1) for item in line.split()):
            row[key] = value if key == "method" else float(value)
        rows.append(row)
    rhs = _key_values(output, "rhs_ns=")[0]
    six = _key_values(output, "rhs6_ns=")
    moving = _key_values(output, "rhs_moving_ns=")
    check = _key_values(output, "reference_check=")
    floors = {}
    for target in sorted({float(str(r["target"])) for r in rows}, reverse=True):
        counts = [float(str(r["rhs"])) for r in rows
                  if r["target"] == target and not r.get("missed") and float(str(r["rhs"])) > 0]
        floors[target] = {"rhs": min(counts), "us": min(counts) * rhs["rhs_ns"] * 1e-3}
    return {"rows": rows, "rhs_ns": rhs["rhs_ns"], "rhs_q1": rhs["rhs_q1"],
            "rhs_q3": rhs["rhs_q3"], "rhs6_ns": six[0]["rhs6_ns"] if six else None,
            "rhs_moving_ns": moving[0]["rhs_moving_ns"] if moving else None,
            "floors": floors, "skipped": skipped,
            "reference_check": check[0]["reference_check"] if check else None,
            "repeats": repeats}


def format_peers(result: dict[str, object]) -> str:
    """The table of :func:`c_peers`: per target, each method's tolerance, error, RHS calls
    and median time, its ratio to the FMU path, and the floor."""
    rows = result["rows"]
    floors = result["floors"]
    assert isinstance(rows, list)
    assert isinstance(floors, dict)
    lines = [f"NGDrift against C integrators on the same drift_rhs, 30 days, hourly outputs, "
             f"m = (0.012, -0.007, 0.009, 0.011), latitude 41 deg, rho0 37 deg "
             f"(medians of {result['repeats']} interleaved runs, q1-q3)",
             f"one drift_rhs call: {result['rhs_ns']:.1f} ns ({result['rhs_q1']:.1f}-"
             f"{result['rhs_q3']:.1f})"]
    if result.get("rhs6_ns") is not None and result.get("rhs_moving_ns") is not None:
        lines.append(f"with six harmonics: {result['rhs6_ns']:.1f} ns "
                     f"({float(str(result['rhs6_ns'])) / float(str(result['rhs_ns'])):.2f}x); "
                     f"six harmonics on a moving base: {result['rhs_moving_ns']:.1f} ns "
                     f"({float(str(result['rhs_moving_ns'])) / float(str(result['rhs_ns'])):.2f}x)")
    if result.get("reference_check") is not None:
        lines.append(f"reference (DOP853 at 1e-15) against GSL rk8pd at 1e-14: "
                     f"{result['reference_check']:.1e} arcsec")
    for name in result.get("skipped") or []:
        lines.append(f"skipped {name}: its library does not compile and link here "
                     f"(Debian: {'libgsl-dev' if name == 'gsl' else 'libsundials-dev'})")
    for target in sorted(floors, reverse=True):
        here = {str(r["method"]): r for r in rows if r["target"] == target}
        fmu = here.get("fmu_k")
        lines += ["", f"accuracy target {target:g} arcsec",
                  f"{'method':45s} {'tolerance':>9s} {'error':>9s} {'RHS':>6s} "
                  f"{'time (us)':>10s} {'q1-q3':>15s} {'/FMU':>6s}"]
        for key, label in PEER_METHODS.items():
            row = here.get(key)
            if row is None:
                continue
            if row.get("missed"):
                lines.append(f"{label:45s} misses the target at every tolerance of the ladder")
                continue
            ratio = (float(str(row["us"])) / float(str(fmu["us"]))
                     if fmu and not fmu.get("missed") else float("nan"))
            rhs = f"{row['rhs']:6.0f}" if float(str(row["rhs"])) > 0 else f"{'':6s}"
            lines.append(f"{label:45s} {row['tol']:9.2e} {row['error']:9.2e} {rhs} "
                         f"{row['us']:10.1f} {row['q1']:7.1f}-{row['q3']:<7.1f} {ratio:6.2f}")
        floor = floors[target]
        peers = [here[p] for p in PEERS if p in here and not here[p].get("missed")]
        text = (f"floor {floor['rhs']:.0f} RHS x {result['rhs_ns']:.1f} ns = "
                f"{floor['us']:.1f} us")
        if fmu and not fmu.get("missed"):
            text += f"; FMU / floor {float(str(fmu['us'])) / floor['us']:.2f}"
            if peers:
                best = min(peers, key=lambda r: float(str(r["us"])))
                text += (f"; fastest peer ({PEER_METHODS[str(best['method'])]}) / FMU "
                         f"{float(str(best['us'])) / float(str(fmu['us'])):.2f}")
        lines.append(text)
    return "\n".join(lines)


def format_table(result: dict[str, object]) -> str:
    """A plain-text table of :func:`drift_vs_scipy`'s figures."""
    lines = [str(result["benchmark"]),
             f"{'run':34s} {'tolerance':>9s} {'error (arcsec)':>14s} {'time (ms)':>10s}"]
    for key in ("fmu", "scipy"):
        row = result[key]
        assert isinstance(row, dict)
        lines.append(f"{row['name']:34s} {row['tolerance']:9.0e} {row['error_arcsec']:14.2e} "
                     f"{row['seconds'] * 1e3:10.2f}")
    lines.append(f"speed-up of the FMU over scipy: {result['speedup']:.1f}x")
    overhead = result.get("fmi_overhead")
    if isinstance(overhead, list):
        lines += ["", "FMI layer overhead, 30 days (C driver calling fmi2DoStep vs the bare loop)",
                  f"{'step (s)':>8s} {'steps':>8s} {'bare (ms)':>10s} {'FMI (ms)':>10s} "
                  f"{'ratio':>6s}"]
        lines += [f"{row['step_s']:8g} {row['steps']:8.0f} {row['bare_s'] * 1e3:10.2f} "
                  f"{row['fmi_s'] * 1e3:10.2f} {row['ratio']:6.2f}" for row in overhead]
    costs = result.get("compensator_costs")
    if isinstance(costs, list):
        names = {1: "first", 2: "improved", 3: "second", 4: "numerical"}
        numpy_costs = result.get("compensator_numpy_costs")
        numpy_ns = ({int(row["method"]): row["ns_per_output"] for row in numpy_costs}
                    if isinstance(numpy_costs, list) else {})
        lines += ["", "Compensator cost per output time in C (hourly outputs, 30 days), "
                  "and in numpy (one vectorised call)",
                  f"{'method':>10s} {'ns/output':>10s} {'init (us)':>10s} "
                  f"{'numpy ns':>10s} {'numpy/C':>8s}"]
        for row in costs:
            method = int(row["method"])
            line = (f"{names[method]:>10s} {row['ns_per_output']:10.0f} "
                    f"{row['init_us']:10.2f}")
            if method in numpy_ns:
                line += (f" {numpy_ns[method]:10.0f} "
                         f"{numpy_ns[method] / row['ns_per_output']:8.2f}")
            lines.append(line)
    harmonic_costs = result.get("compensator_costs_harmonics")
    if isinstance(harmonic_costs, list):
        names = {1: "first", 2: "improved", 3: "second", 4: "numerical"}
        lines += ["", "The same with six harmonics (m_ij = +-0.01/j, harmonics.md)",
                  f"{'method':>10s} {'ns/output':>10s} {'init (us)':>10s}"]
        lines += [f"{names[int(row['method'])]:>10s} {row['ns_per_output']:10.0f} "
                  f"{row['init_us']:10.2f}" for row in harmonic_costs]
    versus = result.get("fmpy_vs_driver")
    if isinstance(versus, dict):
        lines += ["", f"NGDrift {versus['days']:g} days, outputs every "
                  f"{versus['output_interval']:g} s: fmpy.simulate_fmu vs the reused driver",
                  f"{'fmpy (ms)':>10s} {'driver (ms)':>11s} {'ratio':>6s} {'max diff':>9s}",
                  f"{versus['fmpy_s'] * 1e3:10.2f} {versus['driver_s'] * 1e3:11.2f} "
                  f"{versus['ratio']:6.1f} {versus['max_diff']:9.1e}"]
    peers = result.get("c_peers")
    if isinstance(peers, dict):
        lines += ["", format_peers(peers)]
    return "\n".join(lines)


def run(fmu: Path, json_path: Path | None = None) -> str:
    """Run the benchmark, write JSON if asked, and return the table."""
    result = drift_vs_scipy(fmu)
    result["fmi_overhead"] = fmi_overhead()
    result["compensator_costs"] = compensator_costs()
    result["compensator_costs_harmonics"] = compensator_costs(harmonics=True)
    result["compensator_numpy_costs"] = compensator_numpy_costs()
    result["fmpy_vs_driver"] = fmpy_vs_driver(fmu)
    result["c_peers"] = c_peers()
    if json_path is not None:
        json_path.parent.mkdir(parents=True, exist_ok=True)
        json_path.write_text(json.dumps(result, indent=2) + "\n")
    return format_table(result)
