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
    latitude   = latitude_deg + latitude_sigma_deg * z3,   rho0 = rho0_deg + rho0_sigma_deg * z4
    sigma0     = 360 * u  if sigma0_uniform  else sigma0_deg

(the nominal miscalibration compensator - gyro of the scenario is kept). With a
``[noise]`` table (NGDrift's pick-off readings and random drift, :mod:`ngfmu.run.scenario`)
run ``i`` also gets its own noise seed, :func:`noise_seeds`, drawn apart from the inputs
above (a study without ``[noise]`` draws what it always drew); the compensator is fed the
readings and the residual is angle(k_meas, k_hat), as ``ngfmu system``'s. Samples outside
the valid ranges are clipped to them (coefficients to [-1, 1], the latitude to [-90, 90],
rho0 to [0, 180]); every clipped input is counted, reported by the command and named in
the ``clipped`` column of ``summary.csv``. Every run draws from its own generator,
``SeedSequence(seed, spawn_key=(i,))``: run ``i`` gets the same inputs whatever the batch
size, the batching order or the number of workers.

Runs. The communication points are ``[run] step_s`` apart and the last one is the
requested end ``days * 86400`` s (the last step is shorter when ``step_s`` does not
divide the run). Couplings and results are those of :func:`ngfmu.run.system.run_driver`
(Gauss-Seidel, no delay), with the residual at every communication point.

Workers. The runs go to dask.distributed in batches of ``batch_size`` (a LocalCluster
with one single-threaded worker process per core by default, or the scheduler at
ADDRESS). A worker needs only this package installed: no C compiler, no shared file
system. The client reads the C batch runner ``ngfmu_batch.so`` (compiled by ``ngfmu
build`` beside the FMUs, from ``fmu_src/batch/ngfmu_batch.c``) and the linux64 binaries
of NGDrift and NGCompensator from ``--dist`` and scatters their bytes to every worker
through dask (:class:`Binaries`). A worker writes them into a temporary folder once,
loads them (the runner dlopens both FMU binaries and reuses one instance of each with
fmi2Reset) and removes the files again; the loaded runner is cached per worker thread
by the bytes' content hash.

Percentiles at scale. No residual trace is kept: each batch bins its residuals, per
output time, into a fixed histogram (:class:`ResidualHistogram`), and the study adds the
batches' counts, so the memory of the client and of a worker does not grow with the
number of runs. Bins: one for [0, 1e-4) arcsec, then 200 per decade (edges
``1e-4 * 10**(j / 200)`` arcsec) up to pi rad = 648000 arcsec. A percentile is
interpolated between the geometric centres of the bins that hold the two order
statistics of numpy's default (linear) definition, so it is within
``0.58 % * exact + 5e-5 arcsec`` of ``numpy.percentile`` on all residuals
(:data:`RELATIVE_ACCURACY`, :data:`ABSOLUTE_ACCURACY_ARCSEC`). A batch's residuals are
counted in C in one call (:meth:`BatchRunner.histogram`) against the edges where
:func:`bin_index` steps (:func:`bin_edges`), so the counts are those of
:meth:`ResidualHistogram.sparse`, bit for bit.

Resume and reuse. Each finished batch is kept as ``DIR/batches/runs_<start>-<stop>.npz``
(the inputs, max and final residual, clipped flags and the histogram counts of runs
start .. stop - 1), named by its runs and stamped with a fingerprint of the scenario and
the sampling settings (not the run count, not the batch size). A rerun computes only the
runs no batch file covers: an interrupted study resumes, and a study with more runs
reuses the batches of a smaller one (a smaller one reuses the first runs of a larger).
Batch files of another scenario or seed in DIR are removed.

Outputs: ``DIR/summary.csv`` (per run: the sampled inputs, max and final residual in
arcsec, the clipped inputs; streamed, one batch at a time), ``DIR/percentiles.csv``
(time, p50, p95, p99.7 of the residual in arcsec) and ``DIR/percentiles.png``.
"""

from __future__ import annotations

import argparse
import ctypes
import functools
import hashlib
import io
import json
import math
import os
import re
import resource
import signal
import sys
import tempfile
import threading
import time
import xml.etree.ElementTree as ET
import zipfile
from collections.abc import Iterator
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ngfmu.errors import UserError
from ngfmu.fmu import build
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
from ngfmu.run.seeding import run_generators

PERCENTILES = (50.0, 95.0, 99.7)
CLIPPED_INPUTS = (*(f"{m}_true" for m in ALL_COEFFICIENTS),
                  *(f"{m}_estimate" for m in ALL_COEFFICIENTS), "latitude_deg", "rho0_deg")
"""The inputs that may be clipped, in the order of the bits of a run's clipped flags."""
_N_CLIPPED_COEFFICIENTS = 2 * len(ALL_COEFFICIENTS)
VALID_RANGES = {**dict.fromkeys(CLIPPED_INPUTS[:_N_CLIPPED_COEFFICIENTS], (-1.0, 1.0)),
                "latitude_deg": (-90.0, 90.0), "rho0_deg": (0.0, 180.0)}
SUMMARY_TAIL = ("latitude_deg", "rho0_deg", "sigma0_deg", "max_residual_arcsec",
                "final_residual_arcsec", "clipped")
"""The columns of summary.csv after the coefficients."""
CONNECT_TIMEOUT_S = 10.0
"""How long to wait for the dask scheduler at ``--scheduler`` to answer."""
_DRAWS = 11
"""Draws per run: 4 true-m, 4 calibration, latitude, rho0 normals, 1 uniform for sigma0."""
_HARMONIC_DRAWS = 2 * len(HARMONICS)
"""Then, in a study with higher harmonics: 8 true-m and 8 calibration normals."""
_FORMAT = 5
"""Version of the batch files: part of the fingerprint."""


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
            *SUMMARY_TAIL)


SUMMARY_COLUMNS = summary_columns()
"""The columns of summary.csv of a two-harmonic study."""


class MonteCarloError(RuntimeError):
    """The batch runner cannot be loaded, or a run failed."""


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
    if "vehicle" in rest:
        raise ScenarioError(f"{name}: [vehicle]: Monte Carlo studies run on a fixed base (the "
                            "C batch runner has no vehicle); use 'ngfmu system' for a moving "
                            "base")
    return scenario_from_dict(rest, name=name), montecarlo_from_dict(data.get("montecarlo", {}))


def load_study(path: str | Path) -> tuple[Scenario, MonteCarloConfig]:
    """Read the TOML scenario at ``path`` with its ``[montecarlo]`` table."""
    return study_from_dict(read_toml(path), name=Path(path).stem)


def communication_times(scenario: Scenario) -> np.ndarray:
    """The communication points in s: ``i * step_s``, the last one exactly ``days * 86400``."""
    times = np.asarray(scenario.times, dtype=float)
    times[-1] = scenario.stop_time
    return times


# --------------------------------------------------------------------------- sampling


def sample_inputs(scenario: Scenario, config: MonteCarloConfig, start: int,
                  stop: int) -> dict[str, np.ndarray]:
    """The inputs of runs ``start .. stop - 1``: m_true, m_estimate (n, 4), or (n, 12) with
    the higher harmonics (:func:`sampled_coefficients`), degrees (n,), and ``clipped``
    (n,): bit j set when input :data:`CLIPPED_INPUTS`\\ [j] was clipped."""
    n = stop - start
    names = sampled_coefficients(scenario)
    h = len(names) - len(COEFFICIENTS)
    draws = np.empty((n, _DRAWS + 2 * h))
    for j, rng in enumerate(run_generators(config.seed, start, stop)):
        rng.standard_normal(out=draws[j, :_DRAWS - 1])
        draws[j, _DRAWS - 1] = rng.random()
        if h:
            rng.standard_normal(out=draws[j, _DRAWS:])
    gyro = np.array([scenario.gyro[m] for m in names])
    bias = np.array([scenario.compensator[m] for m in names]) - gyro
    z_true = np.hstack([draws[:, 0:4], draws[:, _DRAWS:_DRAWS + h]])
    z_cal = np.hstack([draws[:, 4:8], draws[:, _DRAWS + h:_DRAWS + 2 * h]])
    raw_true = gyro + config.m_sigma * z_true
    m_true = np.clip(raw_true, -1.0, 1.0)
    raw_estimate = m_true + bias + config.calibration_sigma * z_cal  # about the clipped truth
    coefficients = np.zeros((n, _N_CLIPPED_COEFFICIENTS))  # absent harmonics: 0, never clipped
    coefficients[:, :len(names)] = raw_true
    coefficients[:, len(ALL_COEFFICIENTS):len(ALL_COEFFICIENTS) + len(names)] = raw_estimate
    raw = np.column_stack([
        coefficients, scenario.latitude_deg + config.latitude_sigma_deg * draws[:, 8],
        scenario.rho0_deg + config.rho0_sigma_deg * draws[:, 9]])
    low, high = np.array([VALID_RANGES[name] for name in CLIPPED_INPUTS]).T
    clipped_values = np.clip(raw, low, high)
    flags = (clipped_values != raw) @ (1 << np.arange(len(CLIPPED_INPUTS)))
    sigma0 = (360.0 * draws[:, 10] if config.sigma0_uniform
              else np.full(n, scenario.sigma0_deg))
    first_estimate = len(ALL_COEFFICIENTS)
    return {"run": np.arange(start, stop), "m_true": clipped_values[:, 0:len(names)],
            "m_estimate": clipped_values[:, first_estimate:first_estimate + len(names)],
            "latitude_deg": clipped_values[:, -2], "rho0_deg": clipped_values[:, -1],
            "sigma0_deg": sigma0, "clipped": flags.astype(np.uint32)}


def clipped_names(flags: int) -> list[str]:
    """The names of the inputs whose bits are set in ``flags``."""
    return [name for j, name in enumerate(CLIPPED_INPUTS) if int(flags) >> j & 1]


# --------------------------------------------------------------------------- histogram

HISTOGRAM_LOW_ARCSEC = 1e-4
"""Upper edge of the first bin [0, 1e-4) arcsec."""
HISTOGRAM_HIGH_ARCSEC = math.pi * RAD_TO_ARCSEC
"""The largest possible residual, pi rad."""
BINS_PER_DECADE = 200
_LOG_BINS = math.ceil(math.log10(HISTOGRAM_HIGH_ARCSEC / HISTOGRAM_LOW_ARCSEC) * BINS_PER_DECADE)
N_BINS = 1 + _LOG_BINS
RELATIVE_ACCURACY = 10 ** (0.5 / BINS_PER_DECADE) - 1
"""Relative error bound of an estimated percentile (the half-width of a bin, 0.577 %)."""
ABSOLUTE_ACCURACY_ARCSEC = HISTOGRAM_LOW_ARCSEC / 2
"""Absolute error bound added to the relative one (half the first bin), arcsec."""


def bin_index(arcsec: np.ndarray) -> np.ndarray:
    """The histogram bin (0 .. N_BINS - 1) of each residual in arcsec (>= 0)."""
    values = np.asarray(arcsec, dtype=float)
    with np.errstate(divide="ignore"):  # in place: the same operations, fewer temporaries
        index = np.divide(values, HISTOGRAM_LOW_ARCSEC)
        np.log10(index, out=index)
    index *= BINS_PER_DECADE
    np.floor(index, out=index)
    index += 1
    index[values < HISTOGRAM_LOW_ARCSEC] = 0
    np.clip(index, 0, N_BINS - 1, out=index)
    return index.astype(np.int64)


@functools.cache
def bin_edges() -> np.ndarray:
    """The lower edge (arcsec) of bins 1 .. N_BINS - 1 as :func:`bin_index` draws them: the
    smallest double that it puts in each bin or above (found by bisection on the bits of
    the doubles, whose order is that of the values), so that counting the edges at or
    below a value gives its bin index, bit for bit whatever numpy's log10 rounds to. Read
    only; computed once per process."""
    targets = np.arange(1, N_BINS)
    low = np.zeros(len(targets), dtype=np.int64)  # the bits of 0.0, in bin 0
    high = np.full(len(targets), np.float64(HISTOGRAM_HIGH_ARCSEC).view(np.int64))
    while np.any(high - low > 1):
        middle = low + (high - low) // 2
        above = bin_index(middle.view(np.float64)) >= targets
        high = np.where(above, middle, high)
        low = np.where(above, low, middle)
    edges = high.view(np.float64)
    edges.flags.writeable = False
    return edges


def bin_centres() -> np.ndarray:
    """The value (arcsec) that stands for each bin: its geometric centre; LOW / 2 for bin 0."""
    j = np.arange(N_BINS - 1)
    return np.concatenate([[HISTOGRAM_LOW_ARCSEC / 2],
                           HISTOGRAM_LOW_ARCSEC * 10 ** ((j + 0.5) / BINS_PER_DECADE)])


class ResidualHistogram:
    """Counts of the residual per output time and bin, and the exact smallest and largest
    residual per output time; mergeable, of fixed size."""

    def __init__(self, n_times: int) -> None:
        self.counts = np.zeros((n_times, N_BINS), dtype=np.int64)
        self.minimum = np.full(n_times, np.inf)
        self.maximum = np.full(n_times, -np.inf)

    @staticmethod
    def sparse(arcsec: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The counts of residuals (runs, times) in arcsec as (flat index, count) pairs."""
        arcsec = np.asarray(arcsec)
        flat = (np.arange(arcsec.shape[1]) * N_BINS + bin_index(arcsec)).ravel()
        index, count = np.unique(flat, return_counts=True)
        return index.astype(np.int32), count.astype(np.int32)

    @staticmethod
    def packed(index: np.ndarray, count: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`sparse`'s pairs as a batch file keeps them: each index as its step from the
        one before (from -1), both in the smallest unsigned type that holds them. The
        indices rise by at most two histograms' widths, the counts are at most the batch's
        runs: a file a third the size, and as much less for the client to compress."""
        steps = np.diff(np.asarray(index, dtype=np.int64), prepend=-1)
        count = np.asarray(count)
        return (steps.astype(np.min_scalar_type(int(steps.max(initial=0)))),
                count.astype(np.min_scalar_type(int(count.max(initial=0)))))

    @staticmethod
    def unpacked(steps: np.ndarray, count: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The (flat index, count) pairs of :meth:`packed`."""
        return np.cumsum(steps, dtype=np.int64) - 1, count.astype(np.int64)

    def add_sparse(self, index: np.ndarray, count: np.ndarray, minimum: np.ndarray,
                   maximum: np.ndarray) -> None:
        """Add the counts of :meth:`sparse` (unique indices) and the per-time extremes."""
        self.counts.reshape(-1)[index] += count
        np.minimum(self.minimum, minimum, out=self.minimum)
        np.maximum(self.maximum, maximum, out=self.maximum)

    def add(self, arcsec: np.ndarray) -> None:
        """Add residuals of shape (runs, times) in arcsec."""
        arcsec = np.asarray(arcsec)
        self.add_sparse(*self.sparse(arcsec), arcsec.min(axis=0), arcsec.max(axis=0))

    @property
    def runs(self) -> int:
        """Number of runs counted."""
        return int(self.counts[0].sum()) if len(self.counts) else 0

    def _order_statistic(self, cumulative: np.ndarray, centres: np.ndarray, rank: int,
                         n: int) -> np.ndarray:
        """x[rank] per time: exact for the smallest and the largest, else its bin's centre."""
        if rank == 0:
            return self.minimum
        if rank == n - 1:
            return self.maximum
        return centres[(cumulative <= rank).sum(axis=1)]

    def percentiles(self, levels: tuple[float, ...] = PERCENTILES) -> np.ndarray:
        """Estimated percentiles (len(levels), times) in arcsec; see the module docstring.

        numpy's linear percentile of n values is ``x[k] + f (x[k+1] - x[k])`` at the rank
        ``r = q / 100 (n - 1)``, ``k = floor(r)``, ``f = r - k`` (x sorted). Here x[k] and
        x[k+1] are replaced by the centres of their bins, each within RELATIVE_ACCURACY
        * x + ABSOLUTE_ACCURACY_ARCSEC of the value, hence the same bound for the result;
        the smallest and the largest value are exact, and the result is clamped to them.
        """
        n = self.runs
        if n == 0:
            raise ValueError("no runs in the histogram")
        cumulative = np.cumsum(self.counts, axis=1)
        centres = bin_centres()
        result = np.empty((len(levels), len(self.counts)))
        for i, level in enumerate(levels):
            rank = level / 100.0 * (n - 1)
            k = math.floor(rank)
            f = rank - k
            low, high = (self._order_statistic(cumulative, centres, rank, n)
                         for rank in (k, min(k + 1, n - 1)))
            result[i] = np.clip(low + f * (high - low), self.minimum, self.maximum)
        return result


# --------------------------------------------------------------------------- C batch runner


def _fmu_binary(fmu: Path) -> tuple[bytes, str]:
    """The linux64 binary of ``fmu`` and its GUID; checks that it is this ngfmu's FMU."""
    with zipfile.ZipFile(fmu) as archive:
        root = ET.fromstring(archive.read("modelDescription.xml"))
        identifier = root.find("CoSimulation").get("modelIdentifier")
        guid = root.get("guid")
        data = archive.read(f"binaries/linux64/{identifier}.so")
    spec = MODELS.get(identifier)
    if spec is None or spec.guid != guid:
        raise MonteCarloError(f"{fmu} is not an FMU of this version of ngfmu")
    return data, guid


@dataclass(frozen=True)
class Binaries:
    """What a worker needs to run batches: the bytes of the batch runner and of the two
    FMUs' linux64 binaries, with the FMUs' GUIDs. Sent to the workers through dask."""

    runner: bytes
    drift: bytes
    drift_guid: str
    compensator: bytes
    compensator_guid: str
    key: str = field(default="")
    """sha256 of the bytes (hex, 16 digits): what the workers cache the loaded runner by."""

    def __post_init__(self) -> None:
        if not self.key:
            digest = hashlib.sha256()
            for part in (self.runner, self.drift, self.drift_guid.encode(), self.compensator,
                         self.compensator_guid.encode()):
                digest.update(hashlib.sha256(part).digest())
            object.__setattr__(self, "key", digest.hexdigest()[:16])

    @classmethod
    def from_dist(cls, dist: str | Path) -> Binaries:
        """Read ngfmu_batch.so, NGDrift.fmu and NGCompensator.fmu from ``dist``."""
        dist = Path(dist)
        drift, drift_guid = _fmu_binary(dist / "NGDrift.fmu")
        compensator, compensator_guid = _fmu_binary(dist / "NGCompensator.fmu")
        return cls((dist / build.BATCH_RUNNER).read_bytes(), drift, drift_guid, compensator,
                   compensator_guid)


def missing_files(dist: Path) -> list[str]:
    """The files of ``dist`` that a study needs and that are not there."""
    return [name for name in ("NGDrift.fmu", "NGCompensator.fmu", build.BATCH_RUNNER)
            if not (dist / name).is_file()]


def _value_references() -> list[int]:
    names = (*ALL_COEFFICIENTS, "latitude", "rho0", "sigma0")
    return [*(NGDRIFT.value_reference(n) for n in (*names, "k_x", "k_y", "k_z")),
            *(NGCOMPENSATOR.value_reference(n) for n in (
                *names, "method", "k_meas_x", "k_meas_y", "k_meas_z",
                "k_hat_x", "k_hat_y", "k_hat_z"))]


NOISE_PARAMETERS = ("pickoff_noise", "pickoff_period", "pickoff_resolution", "coefficient_noise",
                    "coefficient_correlation_time", "coefficient_noise_period")
"""NGDrift's noise parameters in the order the batch runner's ngb_set_noise takes them."""


def _noise_value_references() -> list[int]:
    return [NGDRIFT.value_reference(n)
            for n in (*NOISE_PARAMETERS, "seed", "k_meas_x", "k_meas_y", "k_meas_z")]


def noise_seeds(scenario: Scenario, config: MonteCarloConfig, start: int,
                stop: int) -> np.ndarray:
    """NGDrift's seed of runs ``start .. stop - 1``: a pure function of the study's seed,
    the ``[noise]`` seed and the run, from ``SeedSequence((seed, noise seed),
    spawn_key=(run,))`` (whatever the batching), in [0, 2^31 - 1]."""
    base = int((scenario.noise or {}).get("seed", 0))
    return np.array([np.random.SeedSequence((config.seed, base), spawn_key=(run,))
                     .generate_state(1)[0] & 0x7FFFFFFF for run in range(start, stop)],
                    dtype=np.intc)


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
    """The C batch runner with one NGDrift and one NGCompensator instance, reused.

    The three shared libraries are written from ``binaries`` into a temporary folder,
    loaded, and deleted again (a loaded library needs no file): nothing is left on disk.
    """

    def __init__(self, binaries: Binaries) -> None:
        self._message = ctypes.create_string_buffer(1024)
        self._handle: ctypes.c_void_p | None = ctypes.c_void_p()
        with tempfile.TemporaryDirectory(prefix="ngfmu-mc-") as tmp:
            paths = {}
            for name, data in (("ngfmu_batch", binaries.runner), ("NGDrift", binaries.drift),
                               ("NGCompensator", binaries.compensator)):
                paths[name] = Path(tmp) / f"{name}.so"
                paths[name].write_bytes(data)
            try:
                self._lib = ctypes.CDLL(str(paths["ngfmu_batch"]))
            except OSError as error:
                raise MonteCarloError(f"cannot load the batch runner: {error}") from error
            self._lib.ngb_open.restype = ctypes.c_int
            self._lib.ngb_open.argtypes = [ctypes.c_char_p] * 4 + [
                ctypes.POINTER(ctypes.c_uint), ctypes.POINTER(ctypes.c_void_p),
                ctypes.c_char_p, ctypes.c_size_t]
            self._lib.ngb_close.restype = None
            self._lib.ngb_close.argtypes = [ctypes.c_void_p]
            self._lib.ngb_set_noise.restype = ctypes.c_int
            self._lib.ngb_set_noise.argtypes = [
                ctypes.c_void_p, ctypes.POINTER(ctypes.c_uint), ctypes.c_void_p, ctypes.c_void_p,
                ctypes.c_char_p, ctypes.c_size_t]
            self._lib.ngb_histogram.restype = ctypes.c_int
            self._lib.ngb_histogram.argtypes = [
                _DOUBLES, ctypes.c_size_t, ctypes.c_size_t, _DOUBLES, ctypes.c_size_t, _INTS,
                _INTS, ctypes.POINTER(ctypes.c_size_t), ctypes.c_char_p, ctypes.c_size_t]
            self._lib.ngb_run.restype = ctypes.c_int
            self._lib.ngb_run.argtypes = [
                ctypes.c_void_p, ctypes.c_size_t, _DOUBLES, _DOUBLES, _INTS, _DOUBLES,
                _DOUBLES, _DOUBLES, _DOUBLES, ctypes.c_size_t, ctypes.c_size_t, _DOUBLES,
                ctypes.c_char_p, ctypes.c_size_t]
            vrs = _value_references()
            vr_array = (ctypes.c_uint * len(vrs))(*vrs)
            status = self._lib.ngb_open(
                str(paths["NGDrift"]).encode(), binaries.drift_guid.encode(),
                str(paths["NGCompensator"]).encode(), binaries.compensator_guid.encode(),
                vr_array, ctypes.byref(self._handle), self._message, len(self._message))
        if status != 0:
            raise MonteCarloError(self._message.value.decode(errors="replace"))
        self._lock = threading.Lock()

    def run(self, m_true: np.ndarray, m_estimate: np.ndarray, method: int | np.ndarray,
            latitude: np.ndarray, rho0: np.ndarray, sigma0: np.ndarray, *,
            times: np.ndarray, output_every: int = 1, noise: dict[str, float] | None = None,
            seeds: np.ndarray | None = None) -> np.ndarray:
        """Residuals (rad) at every ``output_every``-th of the communication points
        ``times`` (s, increasing), shape (n, (len(times) - 1) // output_every + 1);
        angles in rad. With ``noise`` (NGDrift's noise parameters, SI units) and ``seeds``
        (one per run), the compensator reads NGDrift's readings and the residual is
        angle(k_meas, k_hat)."""
        m_true, m_estimate = (_all_coefficients(m) for m in (m_true, m_estimate))
        n = len(m_true)
        if m_estimate.shape != m_true.shape:
            raise ValueError(f"m_estimate has shape {m_estimate.shape}, m_true {m_true.shape}")
        methods = np.ascontiguousarray(np.broadcast_to(method, (n,)), dtype=np.intc)
        latitude, rho0, sigma0 = (np.ascontiguousarray(np.broadcast_to(a, (n,)), dtype=np.float64)
                                  for a in (latitude, rho0, sigma0))
        times = np.ascontiguousarray(times, dtype=np.float64)
        n_steps = len(times) - 1
        if output_every <= 0 or n_steps <= 0 or n_steps % output_every:
            raise ValueError(f"output_every = {output_every} must divide the "
                             f"{n_steps} steps of times")
        residual = np.empty((n, n_steps // output_every + 1))
        noise_values = np.array([(noise or {}).get(k, 0.0) for k in NOISE_PARAMETERS])
        seed_array = np.ascontiguousarray(np.broadcast_to(0 if seeds is None else seeds, (n,)),
                                          dtype=np.intc)
        vrs = _noise_value_references()
        noise_vrs = (ctypes.c_uint * len(vrs))(*vrs) if noise is not None else None
        with self._lock:
            if self._handle is None:
                raise MonteCarloError("the batch runner is closed")
            if self._lib.ngb_set_noise(self._handle, noise_vrs, noise_values.ctypes.data,
                                       seed_array.ctypes.data, self._message,
                                       len(self._message)):
                raise MonteCarloError(self._message.value.decode(errors="replace"))
            status = self._lib.ngb_run(self._handle, n, m_true, m_estimate, methods, latitude,
                                       rho0, sigma0, times, n_steps, output_every,
                                       residual, self._message, len(self._message))
            if status != 0:
                raise MonteCarloError(self._message.value.decode(errors="replace"))
        return residual

    def histogram(self, arcsec: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`ResidualHistogram.sparse` of residuals (runs, times) in arcsec (finite,
        >= 0), counted in C in one call: the same (flat index, count) pairs, bit for bit."""
        arcsec = np.ascontiguousarray(arcsec, dtype=np.float64)
        n_runs, n_times = arcsec.shape
        edges = np.ascontiguousarray(bin_edges())
        index = np.empty(arcsec.size, dtype=np.intc)
        count = np.empty(arcsec.size, dtype=np.intc)
        n_pairs = ctypes.c_size_t()
        with self._lock:
            if self._lib.ngb_histogram(arcsec, n_runs, n_times, edges, len(edges), index, count,
                                       ctypes.byref(n_pairs), self._message,
                                       len(self._message)):
                raise MonteCarloError(self._message.value.decode(errors="replace"))
        return (index[:n_pairs.value].astype(np.int32), count[:n_pairs.value].astype(np.int32))

    def close(self) -> None:
        """Free the instances (the FMU libraries are unloaded)."""
        with self._lock:
            if self._handle is not None:
                self._lib.ngb_close(self._handle)
                self._handle = None


_RUNNERS: dict[tuple[str, int], BatchRunner] = {}
_RUNNERS_LOCK = threading.Lock()


def cached_runner(binaries: Binaries) -> BatchRunner:
    """The process's runner for these binaries (one per thread: a handle is not shared)."""
    key = (binaries.key, threading.get_ident())
    with _RUNNERS_LOCK:
        runner = _RUNNERS.get(key)
        if runner is None:
            runner = _RUNNERS[key] = BatchRunner(binaries)
        return runner


def run_batch(scenario: Scenario, config: MonteCarloConfig, binaries: Binaries, start: int,
              stop: int) -> dict[str, np.ndarray]:
    """Sample and run runs ``start .. stop - 1``; the dask task.

    Returns the inputs, ``max_residual`` and ``final_residual`` (arcsec) per run, the
    residuals binned per output time (``hist_step`` and ``hist_count``, packed by
    :meth:`ResidualHistogram.packed`; ``hist_min``, ``hist_max``, see
    :class:`ResidualHistogram`) and the compute time ``seconds``."""
    runner = cached_runner(binaries)
    inputs = sample_inputs(scenario, config, start, stop)
    began = time.perf_counter()
    seeds = None if scenario.noise is None else noise_seeds(scenario, config, start, stop)
    residual = runner.run(inputs["m_true"], inputs["m_estimate"], scenario.method_value,
                          np.radians(inputs["latitude_deg"]), np.radians(inputs["rho0_deg"]),
                          np.radians(inputs["sigma0_deg"]), times=communication_times(scenario),
                          noise=scenario.noise, seeds=seeds)
    residual *= RAD_TO_ARCSEC
    if not np.isfinite(residual).all():
        bad = int(np.flatnonzero(~np.isfinite(residual).all(axis=1))[0])
        raise MonteCarloError(f"run {start + bad}: a residual is not finite")
    steps, count = ResidualHistogram.packed(*runner.histogram(residual))
    return {**inputs, "max_residual": residual.max(axis=1), "final_residual": residual[:, -1],
            "hist_step": steps, "hist_count": count, "hist_min": residual.min(axis=0),
            "hist_max": residual.max(axis=0),
            "seconds": np.array(time.perf_counter() - began)}


def peak_rss_bytes() -> int:
    """The peak resident memory of this process so far, in bytes (Linux: ru_maxrss in KiB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024


# --------------------------------------------------------------------------- batch files


def fingerprint(scenario: Scenario, config: MonteCarloConfig) -> str:
    """What the batch files depend on: the scenario and the sampling, not the run count nor
    the batch size (a run does not depend on them), and the histogram's bins."""
    fields = {k: v for k, v in asdict(scenario).items() if k not in ("name", "engine")
              and not (k == "noise" and v is None)}  # a noise-free study keeps its stamp
    settings = {k: v for k, v in asdict(config).items() if k != "batch_size"}
    grid = [_FORMAT, HISTOGRAM_LOW_ARCSEC, BINS_PER_DECADE, N_BINS]
    text = json.dumps([fields, settings, grid], sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


_BATCH_NAME = re.compile(r"runs_(\d+)-(\d+)\.npz")


def batch_path(out_dir: Path, start: int, stop: int) -> Path:
    """The file of the batch of runs ``start .. stop - 1``."""
    return out_dir / "batches" / f"runs_{start}-{stop}.npz"


BATCH_COMPRESSION_LEVEL = 1
"""zlib level of the batch files: the fastest (the client compresses every batch beside the
workers; level 6, numpy's savez_compressed, takes 4.5 times as long for files 6 % smaller).
The histogram's pairs are packed first (:meth:`ResidualHistogram.packed`): 7 ms a batch of
500 30-day runs and 141 kB, where the plain int32 pairs took 20 ms and 338 kB."""


def _save_batch(path: Path, stamp: str, result: dict[str, np.ndarray]) -> None:
    """The arrays of a batch as an .npz file (what np.savez_compressed writes, at
    :data:`BATCH_COMPRESSION_LEVEL`), written to a temporary name and moved into place."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.stem + ".part.npz")
    with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_DEFLATED,
                         compresslevel=BATCH_COMPRESSION_LEVEL) as archive:
        for name, array in {"fingerprint": np.array(stamp), **result}.items():
            with archive.open(f"{name}.npy", "w", force_zip64=True) as member:
                np.lib.format.write_array(member, np.asanyarray(array), allow_pickle=False)
    os.replace(tmp, path)


def _stamp_of(path: Path) -> str | None:
    try:
        with np.load(path) as data:
            return str(data["fingerprint"])
    except (OSError, KeyError, ValueError, EOFError, zipfile.BadZipFile):
        return None


@dataclass
class Plan:
    """Which batch files cover runs 0 .. runs - 1, and which runs are still to compute."""

    kept: list[tuple[int, int, Path]]
    """(start, stop, path) of the files to use, in run order."""
    todo: list[tuple[int, int]]
    """(start, stop) of the batches to compute, in run order."""
    foreign: list[Path]
    """Batch files of another scenario or seed, or unreadable."""

    @property
    def todo_runs(self) -> int:
        """Number of runs to compute."""
        return sum(stop - start for start, stop in self.todo)


def plan_study(out_dir: Path, stamp: str, runs: int, batch_size: int) -> Plan:
    """Match the batch files in ``out_dir/batches`` against runs 0 .. runs - 1.

    The runs no file covers are split into batches at multiples of ``batch_size``, so that
    a later, larger study finds whole batches. A file that holds runs beyond ``runs`` is
    not used (its histogram cannot be cut): a smaller study recomputes that one batch."""
    files: list[tuple[int, int, Path]] = []
    foreign: list[Path] = []
    for path in sorted((out_dir / "batches").glob("runs_*.npz")):
        match = _BATCH_NAME.fullmatch(path.name)
        if match is None:
            continue
        start, stop = int(match[1]), int(match[2])
        if start >= stop or _stamp_of(path) != stamp:
            foreign.append(path)
        else:
            files.append((start, stop, path))
    files.sort(key=lambda f: (f[0], -f[1]))
    kept: list[tuple[int, int, Path]] = []
    gaps: list[tuple[int, int]] = []
    position = 0
    for start, stop, path in files:
        if position >= runs:
            break
        if start < position or stop > runs:
            continue  # overlaps a file already used, or holds runs beyond this study
        if start > position:
            gaps.append((position, min(start, runs)))
        kept.append((start, stop, path))
        position = stop
    if position < runs:
        gaps.append((position, runs))
    todo = []
    for low, high in gaps:
        cut = low
        while cut < high:
            end = min((cut // batch_size + 1) * batch_size, high)
            todo.append((cut, end))
            cut = end
    return Plan(kept=kept, todo=todo, foreign=foreign)


# --------------------------------------------------------------------------- the study


@dataclass
class StudyResult:
    """What :func:`run_study` did and wrote."""

    runs: int
    computed_runs: int
    computed_batches: list[tuple[int, int]]
    """(start, stop) of the batches computed in this call."""
    seconds: float
    """Wall time of the computing phase (0 when everything was on disk)."""
    paths: dict[str, Path]
    clipped: dict[str, int]
    """Per input, how many of the runs had it clipped to its valid range."""
    clipped_runs: int
    """Runs with at least one clipped input."""
    removed: int = 0
    """Batch files of another scenario or seed that were removed."""
    client_peak_rss: int | None = None
    """Peak resident memory of this process (the dask client), bytes."""
    worker_peak_rss: dict[str, int] = field(default_factory=dict)
    """Peak resident memory of each dask worker after the computation, bytes."""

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


def connect(scheduler: str | None, workers: int | None) -> Any:
    """A dask client: of the scheduler at ``scheduler``, else of a new LocalCluster.

    An address that does not answer within :data:`CONNECT_TIMEOUT_S` raises
    :class:`UserError` naming ``--scheduler``."""
    from dask.distributed import Client, LocalCluster

    if scheduler:
        try:
            return Client(scheduler, timeout=CONNECT_TIMEOUT_S)
        except (OSError, ValueError, TypeError) as error:
            reason = str(error).splitlines()[0] if str(error) else type(error).__name__
            raise UserError(f"--scheduler {scheduler}: no dask scheduler answered within "
                            f"{CONNECT_TIMEOUT_S:g} s ({reason})") from None
    n = workers or os.cpu_count() or 1
    # Ctrl-C reaches every process of the terminal's group: the worker processes inherit
    # an ignored SIGINT, so that only this process stops (and says so) and closes them
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        # the workers import the tasks' module as they start (with the cluster), not when
        # the first batch arrives
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                               dashboard_address="127.0.0.1:0",
                               silence_logs=40, preload=[__name__])
    finally:
        signal.signal(signal.SIGINT, previous)
    return Client(cluster)


def _close(client: Any, futures: list[Any]) -> None:
    """Cancel what is left and close the client and its LocalCluster, quietly: after Ctrl-C
    the in-process scheduler logs every task it drops as CRITICAL."""
    import logging

    cluster = getattr(client, "cluster", None)
    log = logging.getLogger("distributed")
    level = log.level
    log.setLevel(logging.CRITICAL + 1)
    try:
        if futures:
            client.cancel(futures)
        if cluster is not None:
            cluster.close()
        client.close()
    finally:
        log.setLevel(level)


def run_study(scenario: Scenario, config: MonteCarloConfig, runs: int, fmu_dir: str | Path,
              out_dir: str | Path, *, scheduler: str | None = None, workers: int | None = None,
              client: Any = None, progress: bool = True) -> StudyResult:
    """Run (or resume, or extend) the study and write the outputs; see the module docstring.

    ``client``: a dask client to use (else one is made from ``scheduler``/``workers`` and
    closed at the end)."""
    if runs <= 0:
        raise ValueError(f"runs = {runs} must be > 0")
    out_dir = Path(out_dir)
    binaries = Binaries.from_dist(fmu_dir)
    stamp = fingerprint(scenario, config)
    plan = plan_study(out_dir, stamp, runs, config.batch_size)
    seconds = 0.0
    worker_rss: dict[str, int] = {}
    own = client is None and bool(plan.todo)
    if own:
        client = connect(scheduler, workers)  # before anything is removed: it may fail
    removed = len(plan.foreign)
    for path in plan.foreign:
        path.unlink()
    if plan.todo:
        bar = _Progress(runs, runs - plan.todo_runs, progress)
        futures: dict[Any, tuple[int, int]] = {}
        try:
            from dask.distributed import as_completed

            began = time.perf_counter()
            shipped = client.scatter(binaries, broadcast=True, hash=True)
            futures = {client.submit(run_batch, scenario, config, shipped, start, stop,
                                     key=f"ngfmu-mc-{stamp}-{start}-{stop}", pure=False):
                       (start, stop) for start, stop in plan.todo}
            for future in as_completed(futures):
                result = future.result()
                _save_batch(batch_path(out_dir, *futures[future]), stamp, result)
                bar.update(len(result["run"]))
                future.release()
            seconds = time.perf_counter() - began
            worker_rss = client.run(peak_rss_bytes)
        finally:
            bar.close()
            pending = [future for future in futures if not future.done()]
            if own:
                _close(client, pending)
            elif pending:
                client.cancel(pending)
        computed = plan.todo
        plan = plan_study(out_dir, stamp, runs, config.batch_size)
        if plan.todo:  # a file vanished under us
            raise MonteCarloError(f"batches {plan.todo} missing in {out_dir / 'batches'}")
    else:
        computed = []
    paths, clipped, clipped_runs = write_outputs(scenario, out_dir, plan.kept)
    return StudyResult(runs=runs, computed_runs=sum(b - a for a, b in computed),
                       computed_batches=computed, seconds=seconds, paths=paths, clipped=clipped,
                       clipped_runs=clipped_runs, removed=removed,
                       client_peak_rss=peak_rss_bytes() if computed else None,
                       worker_peak_rss=worker_rss)


def load_batches(kept: list[tuple[int, int, Path]]) -> Iterator[dict[str, np.ndarray]]:
    """The arrays of each batch file, in run order, one file at a time."""
    for _, _, path in kept:
        with np.load(path) as data:
            yield {key: data[key] for key in data.files}


def _summary_lines(batch: dict[str, np.ndarray]) -> str:
    numbers = np.column_stack([
        batch["run"], batch["m_true"], batch["m_estimate"], batch["latitude_deg"],
        batch["rho0_deg"], batch["sigma0_deg"], batch["max_residual"], batch["final_residual"]])
    text = io.StringIO()
    np.savetxt(text, numbers, delimiter=",", fmt=["%d", *["%.17g"] * (numbers.shape[1] - 1)])
    names = {int(f): " ".join(clipped_names(f)) for f in np.unique(batch["clipped"])}
    return "".join(f"{line},{names[int(f)]}\n" for line, f in zip(
        text.getvalue().splitlines(), batch["clipped"], strict=True))


def write_outputs(scenario: Scenario, out_dir: Path, kept: list[tuple[int, int, Path]]
                  ) -> tuple[dict[str, Path], dict[str, int], int]:
    """summary.csv, percentiles.csv and percentiles.png from the batch files ``kept`` (in
    run order), read one at a time; the paths, the clipped count per input and the number
    of runs with a clipped input."""
    times = communication_times(scenario)
    histogram = ResidualHistogram(len(times))
    clipped = dict.fromkeys(CLIPPED_INPUTS, 0)
    clipped_runs = 0
    out_dir.mkdir(parents=True, exist_ok=True)
    summary_path = out_dir / "summary.csv"
    partial = summary_path.with_name("summary.csv.part")
    with partial.open("w") as summary:
        summary.write(",".join(summary_columns(sampled_coefficients(scenario))) + "\n")
        for batch in load_batches(kept):
            summary.write(_summary_lines(batch))
            pairs = ResidualHistogram.unpacked(batch["hist_step"], batch["hist_count"])
            histogram.add_sparse(*pairs, batch["hist_min"], batch["hist_max"])
            flags = batch["clipped"].astype(np.int64)
            clipped_runs += int(np.count_nonzero(flags))
            for j, name in enumerate(CLIPPED_INPUTS):
                clipped[name] += int(np.count_nonzero(flags >> j & 1))
    partial.replace(summary_path)
    levels = histogram.percentiles(PERCENTILES)
    percentiles_path = out_dir / "percentiles.csv"
    np.savetxt(percentiles_path, np.column_stack([times, levels.T]), delimiter=",",
               header="time,p50_arcsec,p95_arcsec,p99.7_arcsec", comments="", fmt="%.17g")
    paths = {"summary": summary_path, "percentiles": percentiles_path,
             "plot": plot_percentiles(times, levels, histogram.runs, scenario,
                                      out_dir / "percentiles.png")}
    return paths, {k: v for k, v in clipped.items() if v}, clipped_runs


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
                        help="folder with NGDrift.fmu, NGCompensator.fmu and ngfmu_batch.so "
                        "(default: %(default)s)")
    parser.add_argument("--scheduler", metavar="ADDRESS",
                        help="address of a running dask scheduler, e.g. tcp://HOST:8786 "
                        "(default: a LocalCluster)")
    parser.add_argument("--workers", type=int,
                        help="worker processes of the LocalCluster (default: one per core)")
    parser.add_argument("--quiet", action="store_true", help="no progress bar on stderr")


def _check_out(out: Path) -> None:
    """--out must be a folder that exists or can be made: checked before any work."""
    if out.exists() and not out.is_dir():
        raise UserError(f"--out {out}: is a file, not a folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise UserError(f"--out {out}: cannot make the folder: "
                        f"{error.strerror or error}") from None
    if not os.access(out, os.W_OK):
        raise UserError(f"--out {out}: the folder is not writable")


def _megabytes(n: int) -> str:
    return f"{n / 2**20:.0f} MiB"


def run(args: argparse.Namespace) -> int:
    """Run ``ngfmu montecarlo``: 0 on success, 1 if the FMUs are missing or a run fails;
    a bad scenario or option, or Ctrl-C, raise :class:`UserError` (one line, exit 2)."""
    if args.runs <= 0:
        raise UserError(f"--runs {args.runs}: must be an integer > 0")
    if args.workers is not None and args.workers <= 0:
        raise UserError(f"--workers {args.workers}: must be an integer > 0")
    missing = missing_files(args.dist)
    if missing:
        print(f"error: {', '.join(missing)} not in {args.dist}; run 'ngfmu build' first",
              file=sys.stderr)
        return 1
    scenario, config = load_study(args.scenario)
    _check_out(args.out)
    try:
        result = run_study(scenario, config, args.runs, args.dist, args.out,
                           scheduler=args.scheduler, workers=args.workers,
                           progress=not args.quiet)
    except MonteCarloError as error:
        print(f"error: {error}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        plan = plan_study(args.out, fingerprint(scenario, config), args.runs, config.batch_size)
        raise UserError(f"interrupted: {args.runs - plan.todo_runs} of {args.runs} runs are "
                        f"done and kept in {args.out / 'batches'}; run the same command again "
                        "to resume") from None
    if result.removed:
        print(f"removed {result.removed} batch files of another scenario or seed from "
              f"{args.out / 'batches'}")
    if result.computed_runs:
        print(f"{scenario.name}: {result.computed_runs} runs of {scenario.days:g} d "
              f"({scenario.n_steps} steps of {scenario.step_s:g} s) in {result.seconds:.2f} s: "
              f"{result.runs_per_second:.0f} runs/s"
              + (f" ({result.runs - result.computed_runs} reused)"
                 if result.computed_runs < result.runs else ""))
        if result.worker_peak_rss and result.client_peak_rss:
            print(f"peak memory (RSS): client {_megabytes(result.client_peak_rss)}, "
                  f"workers up to {_megabytes(max(result.worker_peak_rss.values()))}")
    else:
        print(f"{scenario.name}: all {result.runs} runs already in {args.out / 'batches'}")
    if result.clipped_runs:
        detail = ", ".join(f"{name} {count} to [{VALID_RANGES[name][0]:g}, "
                           f"{VALID_RANGES[name][1]:g}]" for name, count in result.clipped.items()
                           if count)
        print(f"clipped to the valid range: {result.clipped_runs} of {result.runs} runs "
              f"({detail}); see the clipped column of summary.csv")
    for path in result.paths.values():
        print(f"wrote {path}")
    return 0
