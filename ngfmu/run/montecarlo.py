"""Monte Carlo error budgets: many gyro + compensator runs with sampled inputs, on dask.

``ngfmu montecarlo SCENARIO.toml --runs N --out DIR [--scheduler ADDRESS]`` reads the
scenario (:mod:`ngfmu.run.scenario`) and its ``[montecarlo]`` table::

    [montecarlo]            # every key optional; defaults in brackets
    seed = 0                # [0]     integer >= 0: the whole study is a function of it
    batch_size = 500        # [500]   runs per dask task, > 0
    m_sigma = 0.001         # [0.0]   normal std of each true m_ij about its [gyro] value
    calibration_sigma = 1e-4    # [0.0] normal std of each estimate's error
    latitude_sigma_deg = 0.0    # [0.0] normal std of the latitude about [site] latitude_deg
    rho0_sigma_deg = 0.0        # [0.0] normal std of rho0 about [axis] rho0_deg
    sigma0_uniform = false      # [false] sigma0 uniform in [0, 360) deg, else [axis] sigma0_deg

Sampling of run ``i`` (0-based)::

    m_true     = gyro + m_sigma * z1                          (z: standard normal draws)
    m_estimate = m_true + (compensator - gyro) + calibration_sigma * z2

(m11 ... m22; the higher harmonics m13 ... m26 too when the scenario sets any of them,
with their draws after the others, so that a two-harmonic study is unchanged)
    latitude   = latitude_deg + latitude_sigma_deg * z3,   rho0 = rho0_deg + rho0_sigma_deg * z4
    sigma0     = 360 * u  if sigma0_uniform  else sigma0_deg

(the nominal miscalibration compensator - gyro of the scenario is kept; coefficients are
clipped to [-1, 1], the latitude to [-90, 90], rho0 to [0, 180]). Every run draws from
its own generator, ``SeedSequence(seed, spawn_key=(i,))``: run ``i`` gets the same
inputs whatever the batch size, the batching order or the number of workers.

The runs go to dask.distributed in batches of ``batch_size`` (a LocalCluster with one
single-threaded worker process per core by default, or the scheduler at ADDRESS). Each
worker process compiles (once, into a cache folder) and loads the C batch runner
``fmu_src/batch/ngfmu_batch.c``, which dlopens the two FMU binaries and reuses one
instance of each with fmi2Reset; the loaded runner is cached per process. Couplings and
results are those of :func:`ngfmu.run.system.run_driver` (Gauss-Seidel, no delay), with the
residual at every communication point of ``[run] step_s``.

Each finished batch goes to ``DIR/batches/batch_<i>.npz``; a rerun with the same
scenario, seed and run count skips the batches already there. Outputs:
``DIR/summary.csv`` (per run: the sampled inputs, max and final residual in arcsec),
``DIR/percentiles.csv`` (time, p50, p95, p99.7 of the residual in arcsec) and
``DIR/percentiles.png``. With a remote scheduler, the workers must see the FMU paths and
be able to run the C compiler (or share the cache folder).
"""

from __future__ import annotations

import argparse
import ctypes
import hashlib
import json
import math
import os
import subprocess
import sys
import tempfile
import threading
import time
import zipfile
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ngfmu.fmu import build, compiler
from ngfmu.fmu.variables import DAY, MODELS, NGCOMPENSATOR, NGDRIFT, RAD_TO_ARCSEC
from ngfmu.run.scenario import (
    ALL_COEFFICIENTS,
    COEFFICIENTS,
    HARMONICS,
    Scenario,
    ScenarioError,
    read_toml,
    scenario_from_dict,
)

BATCH_SOURCE = Path(__file__).resolve().parents[2] / "fmu_src" / "batch" / "ngfmu_batch.c"
PERCENTILES = (50.0, 95.0, 99.7)
SUMMARY_COLUMNS = (
    "run", *(f"{m}_true" for m in COEFFICIENTS), *(f"{m}_estimate" for m in COEFFICIENTS),
    "latitude_deg", "rho0_deg", "sigma0_deg", "max_residual_arcsec", "final_residual_arcsec")
_DRAWS = 11
"""Draws per run: 4 true-m, 4 calibration, latitude, rho0 normals, 1 uniform for sigma0."""
_HARMONIC_DRAWS = 2 * len(HARMONICS)
"""Then, in a study with higher harmonics: 8 true-m and 8 calibration normals."""


def sampled_coefficients(scenario: Scenario) -> tuple[str, ...]:
    """The coefficients a study samples: m11 ... m22, and the higher harmonics m13 ... m26
    (harmonics.md) when the scenario sets any of them in [gyro] or [compensator]; otherwise
    they stay 0 and a two-harmonic study draws what it always drew."""
    if any(scenario.gyro.get(m, 0.0) or scenario.compensator.get(m, 0.0) for m in HARMONICS):
        return ALL_COEFFICIENTS
    return COEFFICIENTS


def summary_columns(names: tuple[str, ...] = COEFFICIENTS) -> tuple[str, ...]:
    """The columns of summary.csv for the sampled coefficients ``names``."""
    return ("run", *(f"{m}_true" for m in names), *(f"{m}_estimate" for m in names),
            *SUMMARY_COLUMNS[1 + 2 * len(COEFFICIENTS):])


class MonteCarloError(RuntimeError):
    """The batch runner cannot be built or loaded, or a run failed."""


# --------------------------------------------------------------------------- configuration


@dataclass(frozen=True)
class MonteCarloConfig:
    """The ``[montecarlo]`` table."""

    seed: int = 0
    batch_size: int = 500
    m_sigma: float = 0.0
    calibration_sigma: float = 0.0
    latitude_sigma_deg: float = 0.0
    rho0_sigma_deg: float = 0.0
    sigma0_uniform: bool = False


_KEYS = tuple(MonteCarloConfig.__dataclass_fields__)


def _nonnegative(key: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ScenarioError(f"[montecarlo] {key} = {value!r}: must be a number")
    number = float(value)
    if not math.isfinite(number) or number < 0:
        raise ScenarioError(f"[montecarlo] {key} = {value!r}: must be finite and >= 0")
    return number


def montecarlo_from_dict(table: Any) -> MonteCarloConfig:
    """Check a parsed ``[montecarlo]`` table; raises :class:`ScenarioError` naming the key."""
    if not isinstance(table, dict):
        raise ScenarioError(f"[montecarlo] must be a table, not {table!r}")
    for key in table:
        if key not in _KEYS:
            raise ScenarioError(f"[montecarlo] unknown key {key!r}; keys: {', '.join(_KEYS)}")
    seed = table.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ScenarioError(f"[montecarlo] seed = {seed!r}: must be an integer >= 0")
    batch_size = table.get("batch_size", MonteCarloConfig.batch_size)
    if isinstance(batch_size, bool) or not isinstance(batch_size, int) or batch_size <= 0:
        raise ScenarioError(f"[montecarlo] batch_size = {batch_size!r}: must be an integer > 0")
    uniform = table.get("sigma0_uniform", False)
    if not isinstance(uniform, bool):
        raise ScenarioError(f"[montecarlo] sigma0_uniform = {uniform!r}: must be true or false")
    sigmas = {key: _nonnegative(key, table.get(key, 0.0))
              for key in ("m_sigma", "calibration_sigma", "latitude_sigma_deg",
                          "rho0_sigma_deg")}
    return MonteCarloConfig(seed=seed, batch_size=batch_size, sigma0_uniform=uniform, **sigmas)


def study_from_dict(data: dict[str, Any], name: str = "scenario"
                    ) -> tuple[Scenario, MonteCarloConfig]:
    """The scenario and the ``[montecarlo]`` table of a parsed TOML document."""
    rest = {key: value for key, value in data.items() if key != "montecarlo"}
    return scenario_from_dict(rest, name=name), montecarlo_from_dict(data.get("montecarlo", {}))


def load_study(path: str | Path) -> tuple[Scenario, MonteCarloConfig]:
    """Read the TOML scenario at ``path`` with its ``[montecarlo]`` table."""
    return study_from_dict(read_toml(path), name=Path(path).stem)


# --------------------------------------------------------------------------- sampling


def sample_inputs(scenario: Scenario, config: MonteCarloConfig, start: int,
                  stop: int) -> dict[str, np.ndarray]:
    """The inputs of runs ``start .. stop - 1``: m_true, m_estimate (n, 4), or (n, 12) with
    the higher harmonics (:func:`sampled_coefficients`), degrees (n,)."""
    n = stop - start
    names = sampled_coefficients(scenario)
    extra = _HARMONIC_DRAWS if len(names) > len(COEFFICIENTS) else 0
    draws = np.empty((n, _DRAWS + extra))
    for j, run in enumerate(range(start, stop)):
        rng = np.random.Generator(np.random.PCG64(
            np.random.SeedSequence(config.seed, spawn_key=(run,))))
        draws[j, :_DRAWS - 1] = rng.standard_normal(_DRAWS - 1)
        draws[j, _DRAWS - 1] = rng.random()
        draws[j, _DRAWS:] = rng.standard_normal(extra)
    gyro = np.array([scenario.gyro[m] for m in names])
    bias = np.array([scenario.compensator[m] for m in names]) - gyro
    h = len(names) - len(COEFFICIENTS)
    z_true = np.hstack([draws[:, 0:4], draws[:, _DRAWS:_DRAWS + h]])
    z_cal = np.hstack([draws[:, 4:8], draws[:, _DRAWS + h:_DRAWS + 2 * h]])
    m_true = np.clip(gyro + config.m_sigma * z_true, -1.0, 1.0)
    m_estimate = np.clip(m_true + bias + config.calibration_sigma * z_cal, -1.0, 1.0)
    latitude = np.clip(scenario.latitude_deg + config.latitude_sigma_deg * draws[:, 8], -90, 90)
    rho0 = np.clip(scenario.rho0_deg + config.rho0_sigma_deg * draws[:, 9], 0.0, 180.0)
    sigma0 = (360.0 * draws[:, 10] if config.sigma0_uniform
              else np.full(n, scenario.sigma0_deg))
    return {"run": np.arange(start, stop), "m_true": m_true, "m_estimate": m_estimate,
            "latitude_deg": latitude, "rho0_deg": rho0, "sigma0_deg": sigma0}


# --------------------------------------------------------------------------- C batch runner


def cache_dir() -> Path:
    """Where the compiled runner and the extracted FMU binaries go ($NGFMU_CACHE)."""
    root = os.environ.get("NGFMU_CACHE") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"), "ngfmu")
    return Path(root)


def _atomic_write(path: Path, data: bytes) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name + ".")
    with os.fdopen(fd, "wb") as file:
        file.write(data)
    os.replace(tmp, path)


def batch_library() -> Path:
    """Compile ``ngfmu_batch.c`` into the cache (once per source and flags); its path."""
    headers = compiler.fmi_headers_dir()
    flags = ["-std=c99", "-O2", *compiler.WARNINGS, "-fPIC", "-shared"]
    source = BATCH_SOURCE.read_bytes()
    key = hashlib.sha256(repr((source, flags, str(headers))).encode()).hexdigest()[:16]
    library = cache_dir() / "batch" / key / "ngfmu_batch.so"
    if library.is_file():
        return library
    library.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=library.parent, suffix=".so")
    os.close(fd)
    command = [compiler.compiler(), *flags, "-I", str(headers), str(BATCH_SOURCE), "-o", tmp,
               "-lm", "-ldl"]
    result = subprocess.run(command, capture_output=True, text=True, check=False)
    if result.returncode != 0:
        os.unlink(tmp)
        raise MonteCarloError(f"compiling the batch runner failed:\n{' '.join(command)}\n"
                              f"{result.stderr}")
    os.replace(tmp, library)
    return library


def _extract_binary(fmu: Path) -> tuple[Path, str]:
    """The linux64 binary of ``fmu`` extracted into the cache, and its GUID."""
    import xml.etree.ElementTree as ET

    data = fmu.read_bytes()
    key = hashlib.sha256(data).hexdigest()[:16]
    with zipfile.ZipFile(fmu) as archive:
        root = ET.fromstring(archive.read("modelDescription.xml"))
        identifier = root.find("CoSimulation").get("modelIdentifier")
        guid = root.get("guid")
        target = cache_dir() / "fmus" / key / f"{identifier}.so"
        if not target.is_file():
            _atomic_write(target, archive.read(f"binaries/linux64/{identifier}.so"))
    spec = MODELS.get(identifier)
    if spec is None or spec.guid != guid:
        raise MonteCarloError(f"{fmu} is not an FMU of this version of ngfmu")
    return target, guid


def _value_references() -> list[int]:
    names = (*ALL_COEFFICIENTS, "latitude", "rho0", "sigma0")
    return [*(NGDRIFT.value_reference(n) for n in (*names, "k_x", "k_y", "k_z")),
            *(NGCOMPENSATOR.value_reference(n) for n in (
                *names, "method", "k_meas_x", "k_meas_y", "k_meas_z",
                "k_hat_x", "k_hat_y", "k_hat_z"))]


def _all_coefficients(m: np.ndarray) -> np.ndarray:
    """(n, 4) or (n, 12) coefficients as (n, 12), the higher harmonics 0 where absent."""
    m = np.asarray(m, dtype=np.float64)
    m = m.reshape(-1, len(ALL_COEFFICIENTS) if m.shape[-1] == len(ALL_COEFFICIENTS)
                  else len(COEFFICIENTS))
    out = np.zeros((len(m), len(ALL_COEFFICIENTS)))
    out[:, :m.shape[1]] = m
    return np.ascontiguousarray(out)


_DOUBLES = np.ctypeslib.ndpointer(dtype=np.float64, flags="C_CONTIGUOUS")
_INTS = np.ctypeslib.ndpointer(dtype=np.intc, flags="C_CONTIGUOUS")


class BatchRunner:
    """The C batch runner with one NGDrift and one NGCompensator instance, reused."""

    def __init__(self, drift_fmu: str | Path, compensator_fmu: str | Path) -> None:
        self._lib = ctypes.CDLL(str(batch_library()))
        self._lib.ngb_open.restype = ctypes.c_int
        self._lib.ngb_open.argtypes = [ctypes.c_char_p] * 4 + [
            ctypes.POINTER(ctypes.c_uint), ctypes.POINTER(ctypes.c_void_p), ctypes.c_char_p,
            ctypes.c_size_t]
        self._lib.ngb_close.restype = None
        self._lib.ngb_close.argtypes = [ctypes.c_void_p]
        self._lib.ngb_run.restype = ctypes.c_int
        self._lib.ngb_run.argtypes = [
            ctypes.c_void_p, ctypes.c_size_t, _DOUBLES, _DOUBLES, _INTS, _DOUBLES, _DOUBLES,
            _DOUBLES, ctypes.c_double, ctypes.c_size_t, ctypes.c_size_t, _DOUBLES,
            ctypes.c_char_p, ctypes.c_size_t]
        drift, drift_guid = _extract_binary(Path(drift_fmu))
        comp, comp_guid = _extract_binary(Path(compensator_fmu))
        vrs = _value_references()
        vr_array = (ctypes.c_uint * len(vrs))(*vrs)
        self._message = ctypes.create_string_buffer(1024)
        self._handle = ctypes.c_void_p()
        status = self._lib.ngb_open(str(drift).encode(), drift_guid.encode(), str(comp).encode(),
                                    comp_guid.encode(), vr_array, ctypes.byref(self._handle),
                                    self._message, len(self._message))
        if status != 0:
            raise MonteCarloError(self._message.value.decode(errors="replace"))
        self._lock = threading.Lock()

    def run(self, m_true: np.ndarray, m_estimate: np.ndarray, method: int | np.ndarray,
            latitude: np.ndarray, rho0: np.ndarray, sigma0: np.ndarray, *, step: float,
            n_steps: int, output_every: int = 1) -> np.ndarray:
        """Residuals (rad), shape (n, n_steps // output_every + 1); angles in rad.

        ``m_true``, ``m_estimate``: (n, 4) m11 ... m22, or (n, 12) with the higher harmonics
        in the order of ALL_COEFFICIENTS."""
        m_true, m_estimate = (_all_coefficients(m) for m in (m_true, m_estimate))
        n = len(m_true)
        if m_estimate.shape != m_true.shape:
            raise ValueError(f"m_estimate has shape {m_estimate.shape}, m_true {m_true.shape}")
        methods = np.ascontiguousarray(np.broadcast_to(method, (n,)), dtype=np.intc)
        latitude, rho0, sigma0 = (np.ascontiguousarray(np.broadcast_to(a, (n,)), dtype=np.float64)
                                  for a in (latitude, rho0, sigma0))
        if output_every <= 0 or n_steps % output_every:
            raise ValueError(f"output_every = {output_every} must divide n_steps = {n_steps}")
        residual = np.empty((n, n_steps // output_every + 1))
        with self._lock:
            if self._handle is None:
                raise MonteCarloError("the batch runner is closed")
            status = self._lib.ngb_run(self._handle, n, m_true, m_estimate, methods, latitude,
                                       rho0, sigma0, float(step), n_steps, output_every,
                                       residual, self._message, len(self._message))
            if status != 0:
                raise MonteCarloError(self._message.value.decode(errors="replace"))
        return residual

    def close(self) -> None:
        """Free the instances (the FMU libraries are unloaded)."""
        with self._lock:
            if self._handle is not None:
                self._lib.ngb_close(self._handle)
                self._handle = None


_RUNNERS: dict[tuple[str, str, int], BatchRunner] = {}
_RUNNERS_LOCK = threading.Lock()


def cached_runner(drift_fmu: str | Path, compensator_fmu: str | Path) -> BatchRunner:
    """The process's runner for these FMUs (one per thread: the handle is not shared)."""
    key = (str(Path(drift_fmu).resolve()), str(Path(compensator_fmu).resolve()),
           threading.get_ident())
    with _RUNNERS_LOCK:
        runner = _RUNNERS.get(key)
        if runner is None:
            runner = _RUNNERS[key] = BatchRunner(drift_fmu, compensator_fmu)
        return runner


def run_batch(scenario: Scenario, config: MonteCarloConfig, fmu_dir: str, start: int,
              stop: int) -> dict[str, np.ndarray]:
    """Sample and run runs ``start .. stop - 1``; the dask task. Residuals in rad."""
    runner = cached_runner(Path(fmu_dir) / "NGDrift.fmu", Path(fmu_dir) / "NGCompensator.fmu")
    inputs = sample_inputs(scenario, config, start, stop)
    began = time.perf_counter()
    residual = runner.run(inputs["m_true"], inputs["m_estimate"], scenario.method_value,
                          np.radians(inputs["latitude_deg"]), np.radians(inputs["rho0_deg"]),
                          np.radians(inputs["sigma0_deg"]), step=scenario.step_s,
                          n_steps=scenario.n_steps)
    return {**inputs, "residual": residual,
            "seconds": np.array(time.perf_counter() - began)}


# --------------------------------------------------------------------------- the study


def fingerprint(scenario: Scenario, config: MonteCarloConfig, runs: int) -> str:
    """What the batch files depend on (not the batch size: runs do not depend on it)."""
    fields = {k: v for k, v in asdict(scenario).items() if k not in ("name", "engine")}
    settings = {k: v for k, v in asdict(config).items() if k != "batch_size"}
    text = json.dumps([fields, settings, runs], sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def batch_path(out_dir: Path, index: int) -> Path:
    """The file of batch ``index``."""
    return out_dir / "batches" / f"batch_{index}.npz"


def _batch_is_done(path: Path, stamp: str, start: int, stop: int) -> bool:
    try:
        with np.load(path) as data:
            return (str(data["fingerprint"]) == stamp and int(data["run"][0]) == start
                    and int(data["run"][-1]) == stop - 1 and len(data["run"]) == stop - start)
    except (OSError, KeyError, ValueError, IndexError, zipfile.BadZipFile):
        return False


def _save_batch(path: Path, stamp: str, result: dict[str, np.ndarray]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.stem + ".part.npz")
    np.savez(tmp, fingerprint=np.array(stamp), **result)
    os.replace(tmp, path)


@dataclass
class StudyResult:
    """What :func:`run_study` did and wrote."""

    runs: int
    computed_runs: int
    computed_batches: list[int]
    seconds: float
    """Wall time of the computing phase (0 when everything was on disk)."""
    paths: dict[str, Path]

    @property
    def runs_per_second(self) -> float:
        """Runs computed per second of wall time."""
        return self.computed_runs / self.seconds if self.seconds > 0 else math.nan


class _Progress:
    """Runs done, runs/s and ETA on stderr (tqdm)."""

    def __init__(self, total: int, initial: int, enabled: bool) -> None:
        from tqdm import tqdm

        self._bar = tqdm(total=total, initial=initial, unit="run", file=sys.stderr,
                         disable=not enabled, dynamic_ncols=True, smoothing=0.1,
                         desc="montecarlo")

    def update(self, n: int) -> None:
        self._bar.update(n)

    def close(self) -> None:
        self._bar.close()


def _client(scheduler: str | None, workers: int | None) -> Any:
    from dask.distributed import Client, LocalCluster

    if scheduler:
        return Client(scheduler)
    n = workers or os.cpu_count() or 1
    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                           dashboard_address=None, silence_logs=40)
    return Client(cluster)


def run_study(scenario: Scenario, config: MonteCarloConfig, runs: int, fmu_dir: str | Path,
              out_dir: str | Path, *, scheduler: str | None = None, workers: int | None = None,
              client: Any = None, progress: bool = True) -> StudyResult:
    """Run (or resume) the study and write the outputs; see the module docstring."""
    if runs <= 0:
        raise ValueError(f"runs = {runs} must be > 0")
    out_dir = Path(out_dir)
    fmu_dir = str(Path(fmu_dir).resolve())
    batch_library()  # compile once here rather than in every worker at the same time
    stamp = fingerprint(scenario, config, runs)
    size = config.batch_size
    ranges = [(i, start, min(start + size, runs)) for i, start in enumerate(range(0, runs, size))]
    todo = [r for r in ranges if not _batch_is_done(batch_path(out_dir, r[0]), stamp, *r[1:])]
    for stale in (out_dir / "batches").glob("batch_*.npz") if todo else ():
        index = stale.stem.removeprefix("batch_")
        if not index.isdigit() or int(index) >= len(ranges):
            stale.unlink()  # from an earlier study with more batches
    seconds = 0.0
    if todo:
        own = client is None
        if own:
            client = _client(scheduler, workers)
        bar = _Progress(runs, runs - sum(stop - start for _, start, stop in todo), progress)
        try:
            from dask.distributed import as_completed

            began = time.perf_counter()
            futures = {client.submit(run_batch, scenario, config, fmu_dir, start, stop,
                                     key=f"ngfmu-mc-{stamp}-{size}-{i}", pure=False): i
                       for i, start, stop in todo}
            for future in as_completed(futures):
                result = future.result()
                _save_batch(batch_path(out_dir, futures[future]), stamp, result)
                bar.update(len(result["run"]))
                future.release()
            seconds = time.perf_counter() - began
        finally:
            bar.close()
            if own:
                cluster = getattr(client, "cluster", None)
                client.close()
                if cluster is not None:
                    cluster.close()
    paths = write_outputs(scenario, out_dir, [batch_path(out_dir, i) for i, _, _ in ranges])
    return StudyResult(runs=runs, computed_runs=sum(stop - start for _, start, stop in todo),
                       computed_batches=[i for i, _, _ in todo], seconds=seconds, paths=paths)


def load_batches(paths: list[Path]) -> dict[str, np.ndarray]:
    """The batch files concatenated in run order."""
    parts: dict[str, list[np.ndarray]] = {}
    for path in paths:
        with np.load(path) as data:
            for key in ("run", "m_true", "m_estimate", "latitude_deg", "rho0_deg",
                        "sigma0_deg", "residual"):
                parts.setdefault(key, []).append(data[key])
    return {key: np.concatenate(value) for key, value in parts.items()}


def write_outputs(scenario: Scenario, out_dir: Path, paths: list[Path]) -> dict[str, Path]:
    """summary.csv, percentiles.csv and percentiles.png from the batch files."""
    data = load_batches(paths)
    residual = data["residual"] * RAD_TO_ARCSEC
    summary = np.column_stack([
        data["run"], data["m_true"], data["m_estimate"], data["latitude_deg"],
        data["rho0_deg"], data["sigma0_deg"], residual.max(axis=1), residual[:, -1]])
    out_dir.mkdir(parents=True, exist_ok=True)
    summary_path = out_dir / "summary.csv"
    columns = summary_columns(ALL_COEFFICIENTS if data["m_true"].shape[1] > len(COEFFICIENTS)
                              else COEFFICIENTS)
    np.savetxt(summary_path, summary, delimiter=",", header=",".join(columns),
               comments="", fmt=["%d", *["%.17g"] * (len(columns) - 1)])
    times = np.asarray(scenario.times)
    levels = np.percentile(residual, PERCENTILES, axis=0)
    percentiles_path = out_dir / "percentiles.csv"
    np.savetxt(percentiles_path, np.column_stack([times, levels.T]), delimiter=",",
               header="time,p50_arcsec,p95_arcsec,p99.7_arcsec", comments="", fmt="%.17g")
    return {"summary": summary_path, "percentiles": percentiles_path,
            "plot": plot_percentiles(times, levels, len(residual), scenario,
                                     out_dir / "percentiles.png")}


def plot_percentiles(times: np.ndarray, levels: np.ndarray, runs: int, scenario: Scenario,
                     path: Path) -> Path:
    """The p50, p95 and p99.7 curves of the residual (arcsec) against time in days."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 4.5))
    for level, values in zip(PERCENTILES, levels, strict=True):
        ax.plot(times / DAY, values, label=f"p{level:g}")
    ax.set_xlabel("time (days)")
    ax.set_ylabel("residual (arcsec)")
    ax.set_title(f"{scenario.name}: {runs} runs, method {scenario.method}")
    ax.grid(True, alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


# --------------------------------------------------------------------------- CLI


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``ngfmu montecarlo SCENARIO.toml --runs N --out DIR``."""
    parser.add_argument("scenario", type=Path,
                        help="the TOML scenario file, with an optional [montecarlo] table")
    parser.add_argument("--runs", type=int, required=True, help="number of runs (> 0)")
    parser.add_argument("--out", type=Path, default=Path("out/montecarlo"),
                        help="folder for batches/, summary.csv, percentiles.csv and "
                        "percentiles.png (default: %(default)s)")
    parser.add_argument("--dist", type=Path, default=build.DEFAULT_DIST,
                        help="folder with NGDrift.fmu and NGCompensator.fmu "
                        "(default: %(default)s)")
    parser.add_argument("--scheduler", metavar="ADDRESS",
                        help="address of a running dask scheduler (default: a LocalCluster)")
    parser.add_argument("--workers", type=int,
                        help="worker processes of the LocalCluster (default: one per core)")
    parser.add_argument("--quiet", action="store_true", help="no progress bar on stderr")


def run(args: argparse.Namespace) -> int:
    """Run ``ngfmu montecarlo``: 0 on success, 1 if the FMUs are missing or a run fails,
    2 on a bad scenario or option."""
    missing = [n for n in ("NGDrift.fmu", "NGCompensator.fmu") if not (args.dist / n).is_file()]
    if missing:
        print(f"error: {', '.join(missing)} not in {args.dist}; run 'ngfmu build' first",
              file=sys.stderr)
        return 1
    if args.runs <= 0 or (args.workers is not None and args.workers <= 0):
        print("error: --runs and --workers must be > 0", file=sys.stderr)
        return 2
    try:
        scenario, config = load_study(args.scenario)
    except ScenarioError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    try:
        result = run_study(scenario, config, args.runs, args.dist, args.out,
                           scheduler=args.scheduler, workers=args.workers,
                           progress=not args.quiet)
    except MonteCarloError as error:
        print(f"error: {error}", file=sys.stderr)
        return 1
    if result.computed_runs:
        print(f"{scenario.name}: {result.computed_runs} runs of {scenario.days:g} d "
              f"({scenario.n_steps} steps of {scenario.step_s:g} s) in {result.seconds:.2f} s: "
              f"{result.runs_per_second:.0f} runs/s")
    else:
        print(f"{scenario.name}: all {result.runs} runs already in {args.out / 'batches'}")
    for path in result.paths.values():
        print(f"wrote {path}")
    return 0
