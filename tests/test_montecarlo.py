"""Monte Carlo runs: [montecarlo] validation, the C batch runner, seeding, clipping, the
streaming percentiles, resume and reuse, the command's errors, and a cluster of `dask
worker` processes that have neither a compiler nor the dist folder."""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from ngfmu.cli import main
from ngfmu.fmu.build import build_batch_runner, build_fmu
from ngfmu.fmu.variables import DAY, NGCOMPENSATOR, NGDRIFT, RAD_TO_ARCSEC
from ngfmu.models.reference import great_circle_angle
from ngfmu.run import montecarlo as mc
from ngfmu.run.scenario import ALL_COEFFICIENTS, COEFFICIENTS, ScenarioError, scenario_from_dict
from ngfmu.run.system import run_driver

SCENARIO = {
    "gyro": {"m11": 0.01, "m12": 0.008, "m21": 0.006, "m22": 0.004},
    "compensator": {"m11": 0.011},
    "run": {"days": 1.0, "step_s": 3600.0, "engine": "driver"},
}
CONFIG = mc.MonteCarloConfig(seed=3, batch_size=7, m_sigma=1e-3, calibration_sigma=1e-4,
                             latitude_sigma_deg=3.0, rho0_sigma_deg=5.0, sigma0_uniform=True)
STUDY_TOML = """\
[gyro]
m11 = 0.01
m12 = 0.008
m21 = 0.006
m22 = 0.004
[compensator]
m11 = 0.011
[run]
days = 1.0
step_s = 7000.0
[montecarlo]
seed = 5
batch_size = 25
m_sigma = 0.001
calibration_sigma = 1e-4
latitude_sigma_deg = 3.0
rho0_sigma_deg = 30.0
sigma0_uniform = true
"""
"""A study whose step does not divide the day and whose rho0 is sometimes clipped at 0."""


@pytest.fixture(scope="module")
def fmus(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """NGDrift.fmu, NGCompensator.fmu (linux64 only: quicker) and ngfmu_batch.so."""
    dist = tmp_path_factory.mktemp("mc-dist")
    for spec in (NGDRIFT, NGCOMPENSATOR):
        build_fmu(spec, dist, cross=False)
    build_batch_runner(dist)
    return dist


@pytest.fixture(scope="module")
def binaries(fmus: Path) -> mc.Binaries:
    return mc.Binaries.from_dist(fmus)


@pytest.fixture(scope="module")
def client():
    """A two-worker LocalCluster shared by the tests of this module."""
    distributed = pytest.importorskip("dask.distributed")
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                       dashboard_address="127.0.0.1:0", silence_logs=40)
    with distributed.Client(cluster) as dask_client:
        yield dask_client
    cluster.close()


@pytest.mark.parametrize(("table", "message"), [
    ({"seed": -1}, "[montecarlo] seed = -1"),
    ({"seed": 1.5}, "[montecarlo] seed = 1.5"),
    ({"batch_size": 0}, "[montecarlo] batch_size = 0"),
    ({"batch_size": True}, "[montecarlo] batch_size = True"),
    ({"m_sigma": -0.1}, "[montecarlo] m_sigma = -0.1"),
    ({"calibration_sigma": "big"}, "[montecarlo] calibration_sigma = 'big'"),
    ({"latitude_sigma_deg": float("inf")}, "[montecarlo] latitude_sigma_deg = inf"),
    ({"rho0_sigma_deg": -1}, "[montecarlo] rho0_sigma_deg = -1"),
    ({"sigma0_uniform": 1}, "[montecarlo] sigma0_uniform = 1"),
    ({"runs": 10}, "[montecarlo] unknown key 'runs'"),
])
def test_bad_montecarlo_table_names_the_key(table: dict, message: str) -> None:
    with pytest.raises(ScenarioError) as error:
        mc.study_from_dict({**SCENARIO, "montecarlo": table})
    assert message in str(error.value)


def test_montecarlo_table_and_scenario_errors(tmp_path: Path) -> None:
    scenario, config = mc.study_from_dict({**SCENARIO, "montecarlo": {"seed": 5,
                                                                      "m_sigma": 0.002}})
    assert config == mc.MonteCarloConfig(seed=5, m_sigma=0.002)
    assert scenario.gyro["m12"] == 0.008
    with pytest.raises(ScenarioError, match=r"\[montecarlo\] must be a table"):
        mc.study_from_dict({"montecarlo": 3})
    with pytest.raises(ScenarioError, match=r"\[site\] latitude_deg"):
        mc.study_from_dict({"site": {"latitude_deg": 95}, "montecarlo": {}})
    path = tmp_path / "study.toml"
    path.write_text('[run]\ndays = 2.0\n[montecarlo]\nseed = 4\nsigma0_uniform = true\n')
    scenario, config = mc.load_study(path)
    assert (scenario.days, scenario.name, config.seed, config.sigma0_uniform) == (
        2.0, "study", 4, True)


def test_zero_spread_reproduces_the_scenario() -> None:
    scenario = scenario_from_dict(SCENARIO)
    inputs = mc.sample_inputs(scenario, mc.MonteCarloConfig(), 0, 3)
    np.testing.assert_array_equal(inputs["m_true"], [[0.01, 0.008, 0.006, 0.004]] * 3)
    np.testing.assert_array_equal(inputs["m_estimate"][:, 0], 0.011)
    np.testing.assert_array_equal(inputs["rho0_deg"], 50.0)
    np.testing.assert_array_equal(inputs["clipped"], 0)


def test_clipped_inputs_are_flagged() -> None:
    """A flag is set exactly where the value sits on the bound of its range (a normal draw
    lands on a bound with probability 0), and only then."""
    scenario = scenario_from_dict({**SCENARIO, "site": {"latitude_deg": 85.0},
                                   "axis": {"rho0_deg": 5.0}, "gyro": {"m11": 0.99},
                                   "compensator": {"m11": 0.99}})
    config = mc.MonteCarloConfig(seed=1, m_sigma=0.01, calibration_sigma=0.01,
                                 latitude_sigma_deg=5.0, rho0_sigma_deg=5.0)
    inputs = mc.sample_inputs(scenario, config, 0, 400)
    absent = np.zeros((len(inputs["run"]), len(ALL_COEFFICIENTS) - len(COEFFICIENTS)))
    values = np.column_stack([inputs["m_true"], absent, inputs["m_estimate"], absent,
                              inputs["latitude_deg"], inputs["rho0_deg"]])
    low, high = np.array([mc.VALID_RANGES[name] for name in mc.CLIPPED_INPUTS]).T
    on_bound = (values == low) | (values == high)
    bits = (inputs["clipped"][:, None].astype(int) >> np.arange(len(mc.CLIPPED_INPUTS))) & 1
    np.testing.assert_array_equal(bits.astype(bool), on_bound)
    # about 16 % of the draws cross a bound that the nominal value is one sigma inside
    for name in ("m11_true", "m11_estimate", "latitude_deg", "rho0_deg"):
        column = mc.CLIPPED_INPUTS.index(name)
        assert 0.08 < on_bound[:, column].mean() < 0.25, name
    assert not on_bound[:, mc.CLIPPED_INPUTS.index("m12_true")].any()
    assert not on_bound[:, mc.CLIPPED_INPUTS.index("m13_true")].any()  # not sampled: 0
    assert mc.clipped_names(1 | 1 << mc.CLIPPED_INPUTS.index("rho0_deg")) == [
        "m11_true", "rho0_deg"]


def _reference(scenario, inputs, j, fmu_dir):
    sample = replace(scenario, gyro=dict(zip(COEFFICIENTS, inputs["m_true"][j], strict=True)),
                     compensator=dict(zip(COEFFICIENTS, inputs["m_estimate"][j], strict=True)),
                     latitude_deg=float(inputs["latitude_deg"][j]),
                     rho0_deg=float(inputs["rho0_deg"][j]),
                     sigma0_deg=float(inputs["sigma0_deg"][j]))
    return run_driver(sample, fmu_dir)


def _run(runner, inputs, scenario, times, **kwargs):
    return runner.run(inputs["m_true"], inputs["m_estimate"], scenario.method_value,
                      np.radians(inputs["latitude_deg"]), np.radians(inputs["rho0_deg"]),
                      np.radians(inputs["sigma0_deg"]), times=times, **kwargs)


def test_batch_runner_agrees_with_the_driver(fmus: Path, binaries: mc.Binaries) -> None:
    scenario = scenario_from_dict(SCENARIO)
    inputs = mc.sample_inputs(scenario, CONFIG, 10, 13)
    runner = mc.BatchRunner(binaries)
    try:
        times = mc.communication_times(scenario)
        residual = _run(runner, inputs, scenario, times)
        assert residual.shape == (3, scenario.n_steps + 1)
        for j in range(3):
            reference = _reference(scenario, inputs, j, fmus)
            np.testing.assert_array_equal(reference["time"], times)
            np.testing.assert_allclose(residual[j], reference["residual"], rtol=0, atol=1e-12)
            assert reference["residual"][-1] > 1e-5  # a real residual, not a trivial zero
        # every 6th point only: the same values
        sparse = _run(runner, inputs, scenario, times, output_every=6)
        np.testing.assert_array_equal(sparse, residual[:, ::6])
        # a bad sample fails with the FMU's message, and the runner recovers
        with pytest.raises(mc.MonteCarloError, match=r"sample 0: fmi2SetReal.*latitude"):
            runner.run(inputs["m_true"][:1], inputs["m_estimate"][:1], 3, 3.0, 0.5, 0.0,
                       times=times[:5])
        with pytest.raises(mc.MonteCarloError, match=r"times must be finite and increasing"):
            runner.run(inputs["m_true"][:1], inputs["m_estimate"][:1], 3, 0.5, 0.5, 0.0,
                       times=np.array([0.0, 10.0, 10.0]))
        again = _run(runner, {k: v[:1] for k, v in inputs.items()}, scenario, times)
        np.testing.assert_array_equal(again[0], residual[0])
    finally:
        runner.close()


def test_a_step_that_does_not_divide_the_run_ends_at_the_requested_time(
        fmus: Path, binaries: mc.Binaries) -> None:
    """days = 1, step_s = 7000: points 0, 7000, ..., 84000 and a last, shorter step to
    86400 s. Checked against the driver on a 200 s step, which passes through all of these
    points (the FMUs' results at a time do not depend on the communication step)."""
    scenario = scenario_from_dict({**SCENARIO, "run": {"days": 1.0, "step_s": 7000.0}})
    times = mc.communication_times(scenario)
    assert times[-1] == DAY
    np.testing.assert_array_equal(times[:-1], 7000.0 * np.arange(13))
    inputs = mc.sample_inputs(scenario, CONFIG, 0, 2)
    runner = mc.BatchRunner(binaries)
    try:
        residual = _run(runner, inputs, scenario, times)
    finally:
        runner.close()
    fine = replace(scenario, step_s=200.0)
    for j in range(2):
        reference = _reference(fine, inputs, j, fmus)
        at = np.searchsorted(reference["time"], times)
        np.testing.assert_array_equal(reference["time"][at], times)
        np.testing.assert_allclose(residual[j], reference["residual"][at], rtol=1e-9, atol=1e-13)


def _exact_vs_estimate(values: np.ndarray) -> None:
    histogram = mc.ResidualHistogram(values.shape[1])
    for part in np.array_split(values, 7):  # merged from pieces, as the batches are
        histogram.add(part)
    assert histogram.runs == len(values)
    estimate = histogram.percentiles((0.0, 1.0, 50.0, 95.0, 99.7, 100.0))
    exact = np.percentile(values, (0.0, 1.0, 50.0, 95.0, 99.7, 100.0), axis=0)
    bound = mc.RELATIVE_ACCURACY * exact + mc.ABSOLUTE_ACCURACY_ARCSEC
    assert np.all(np.abs(estimate - exact) <= bound * (1 + 1e-9))
    np.testing.assert_array_equal(estimate[[0, -1]], exact[[0, -1]])  # the exact extremes


def test_streaming_percentiles_are_within_the_stated_accuracy() -> None:
    """10^4 samples per time: log-normal over six decades, exact zeros, values below the
    first bin, ties, a point mass on a bin edge and the largest possible residual."""
    rng = np.random.default_rng(7)
    n = 10_000
    columns = [
        np.zeros(n),
        10 ** rng.uniform(-2, 4, n),
        np.exp(rng.normal(3.0, 0.2, n)),
        np.where(rng.random(n) < 0.6, 0.0, 10 ** rng.uniform(-6, -3, n)),
        np.round(rng.normal(100, 5, n)),
        np.full(n, mc.HISTOGRAM_LOW_ARCSEC * 10 ** (37 / mc.BINS_PER_DECADE)),
        np.where(rng.random(n) < 0.01, mc.HISTOGRAM_HIGH_ARCSEC, rng.uniform(1, 2, n)),
    ]
    _exact_vs_estimate(np.column_stack(columns))
    assert 0.005 < mc.RELATIVE_ACCURACY < 0.006


def test_bin_edges_are_where_bin_index_steps() -> None:
    """Each edge is the first double of its bin: bin_index steps there and nowhere among the
    64 doubles on either side; the edges are 1e-4 * 10^(j / 200) arcsec to rounding."""
    edges = mc.bin_edges()
    assert len(edges) == mc.N_BINS - 1
    window = np.arange(-64, 64)
    near = (edges.view(np.int64)[:, None] + window).view(np.float64)
    expected = np.arange(1, mc.N_BINS)[:, None] - (window < 0)
    np.testing.assert_array_equal(mc.bin_index(near), expected)
    j = np.arange(mc.N_BINS - 1)
    nominal = mc.HISTOGRAM_LOW_ARCSEC * 10.0 ** (j / mc.BINS_PER_DECADE)
    np.testing.assert_allclose(edges, nominal, rtol=1e-13, atol=0)
    assert edges[0] == mc.HISTOGRAM_LOW_ARCSEC


def test_histogram_in_c_counts_as_numpy(binaries: mc.Binaries) -> None:
    """The batch runner's binning gives ResidualHistogram.sparse's (index, count) pairs bit
    for bit: on the doubles next to every edge, zeros, values below the first bin, pi rad
    and beyond, log-uniform values over the whole range with ties; it refuses a NaN or a
    negative value, naming it."""
    edges = mc.bin_edges()
    rng = np.random.default_rng(11)
    near = (edges.view(np.int64)[:, None] + np.arange(-3, 4)).view(np.float64).ravel()
    special = [0.0, 5e-324, 1e-300, 0.5 * mc.HISTOGRAM_LOW_ARCSEC, mc.HISTOGRAM_LOW_ARCSEC,
               mc.HISTOGRAM_HIGH_ARCSEC, 1e7, 1e300]
    log_uniform = 10 ** rng.uniform(-6, 6.5, 40_000)
    values = np.concatenate([near, special, log_uniform, np.round(log_uniform[:3000], 2)])
    values = rng.permutation(values)[: len(values) // 13 * 13].reshape(-1, 13)
    runner = mc.BatchRunner(binaries)
    try:
        for rows in (values, values[:1], values[:, :1], values[:37, 5:]):
            index, count = runner.histogram(rows)
            expected_index, expected_count = mc.ResidualHistogram.sparse(rows)
            assert index.dtype == expected_index.dtype
            assert count.dtype == expected_count.dtype
            np.testing.assert_array_equal(index, expected_index)
            np.testing.assert_array_equal(count, expected_count)
        assert int(count.sum()) == rows.size
        for bad in (np.nan, -1e-9, np.inf):
            broken = values[:4].copy()
            broken[2, 3] = bad
            with pytest.raises(mc.MonteCarloError, match=rf"value \[2, 3\] = {bad:g}"):
                runner.histogram(broken)
    finally:
        runner.close()


def test_packed_histogram_pairs_unpack_to_the_same_pairs() -> None:
    """The batch files' packing of the histogram's (flat index, count) pairs: the same pairs
    back, in small unsigned types (steps within two histograms' widths, counts of a batch)."""
    rng = np.random.default_rng(5)
    residual = np.abs(rng.standard_cauchy((500, 721))) * 10.0 ** rng.uniform(-4, 3, 721)
    residual[:, 0] = 0.0  # every run in one bin
    index, count = mc.ResidualHistogram.sparse(residual)
    steps, small = mc.ResidualHistogram.packed(index, count)
    assert steps.dtype == np.uint16
    assert small.dtype == np.uint16
    assert int(small.max()) == 500
    back_index, back_count = mc.ResidualHistogram.unpacked(steps, small)
    np.testing.assert_array_equal(back_index, index)
    np.testing.assert_array_equal(back_count, count)
    # a single pair and counts that fit a byte
    steps, small = mc.ResidualHistogram.packed(np.array([7], np.int32), np.array([3], np.int32))
    assert steps.dtype == np.uint8
    assert small.dtype == np.uint8
    assert [int(v) for v in mc.ResidualHistogram.unpacked(steps, small)[0]] == [7]


def test_batch_files_hold_the_arrays_exactly(tmp_path: Path) -> None:
    """A batch file (zlib level 1) reads back as the same arrays, dtypes and shapes."""
    rng = np.random.default_rng(2)
    batch = {"run": np.arange(5, 9), "m_true": rng.normal(size=(4, 12)),
             "clipped": np.array([0, 3, 0, 1 << 20], dtype=np.uint32),
             "hist_index": rng.integers(0, 10**6, 1000).astype(np.int32),
             "seconds": np.array(1.25)}
    path = mc.batch_path(tmp_path, 5, 9)
    mc._save_batch(path, "abc", batch)
    with np.load(path) as data:
        assert sorted(data.files) == sorted(["fingerprint", *batch])
        assert str(data["fingerprint"]) == "abc"
        for key, value in batch.items():
            assert data[key].dtype == value.dtype
            assert data[key].shape == value.shape
            np.testing.assert_array_equal(data[key], value)
    assert not list(tmp_path.glob("batches/*.part.npz"))


def test_study_percentiles_match_exact_ones_at_ten_thousand_runs(
        fmus: Path, binaries: mc.Binaries, tmp_path: Path, client) -> None:
    """The study's percentiles.csv against numpy.percentile on every residual of the same
    10^4 runs, computed here in one call of the runner."""
    scenario = replace(scenario_from_dict(SCENARIO), days=0.5, step_s=7200.0)
    config = replace(CONFIG, batch_size=2500, rho0_sigma_deg=20.0)
    runs = 10_000
    result = mc.run_study(scenario, config, runs, fmus, tmp_path, client=client, progress=False)
    assert result.computed_runs == runs
    inputs = mc.sample_inputs(scenario, config, 0, runs)
    runner = mc.BatchRunner(binaries)
    try:
        residual = _run(runner, inputs, scenario, mc.communication_times(scenario))
    finally:
        runner.close()
    residual *= RAD_TO_ARCSEC
    exact = np.percentile(residual, mc.PERCENTILES, axis=0).T
    table = np.loadtxt(tmp_path / "percentiles.csv", delimiter=",", skiprows=1)
    np.testing.assert_array_equal(table[:, 0], mc.communication_times(scenario))
    bound = mc.RELATIVE_ACCURACY * exact + mc.ABSOLUTE_ACCURACY_ARCSEC
    assert np.all(np.abs(table[:, 1:] - exact) <= bound * (1 + 1e-9))
    assert exact[-1, 2] > 1.3 * exact[-1, 0] > 0  # a spread, not a degenerate case
    summary = _summary(tmp_path)
    np.testing.assert_array_equal(summary["max_residual_arcsec"], residual.max(axis=1))
    np.testing.assert_array_equal(summary["final_residual_arcsec"], residual[:, -1])
    # rho0 = 50 +- 20 deg: about 0.6 % of the runs are clipped at 0, and counted
    at_zero = int(np.count_nonzero(inputs["rho0_deg"] == 0.0))
    assert 20 < at_zero < 150
    assert result.clipped == {"rho0_deg": at_zero}
    assert result.clipped_runs == at_zero


def _summary(out: Path) -> np.ndarray:
    return np.genfromtxt(out / "summary.csv", delimiter=",", names=True, dtype=None,
                         encoding="utf-8")


def _outputs(out: Path) -> tuple[np.ndarray, str]:
    return _summary(out), (out / "percentiles.csv").read_text()


def test_reproducible_and_independent_of_batching(binaries: mc.Binaries, tmp_path: Path) -> None:
    scenario = scenario_from_dict(SCENARIO)
    inputs = {size: mc.sample_inputs(scenario, replace(CONFIG, batch_size=size), 0, 20)
              for size in (3, 20)}
    pieces = [mc.sample_inputs(scenario, CONFIG, a, b) for a, b in ((0, 7), (7, 20))]
    for key in ("m_true", "m_estimate", "latitude_deg", "rho0_deg", "sigma0_deg", "clipped"):
        np.testing.assert_array_equal(inputs[3][key], inputs[20][key])
        np.testing.assert_array_equal(np.concatenate([p[key] for p in pieces]), inputs[3][key])
    other = mc.sample_inputs(scenario, replace(CONFIG, seed=4), 0, 20)
    assert not np.array_equal(other["m_true"], inputs[3]["m_true"])

    # the same study in-process on batches of 7 and of 5: the same outputs
    results = {}
    for size in (7, 5):
        out = tmp_path / f"b{size}"
        kept = []
        for start in range(0, 20, size):
            stop = min(start + size, 20)
            batch = mc.run_batch(scenario, replace(CONFIG, batch_size=size), binaries, start,
                                 stop)
            mc._save_batch(mc.batch_path(out, start, stop), "x", batch)
            kept.append((start, stop, mc.batch_path(out, start, stop)))
        mc.write_outputs(scenario, out, kept)
        results[size] = _outputs(out)
    np.testing.assert_array_equal(results[7][0], results[5][0])
    assert results[7][1] == results[5][1]


def test_plan_reuses_batch_files(tmp_path: Path) -> None:
    (tmp_path / "batches").mkdir()
    for start, stop in ((0, 50), (50, 100), (150, 175)):
        np.savez(mc.batch_path(tmp_path, start, stop), fingerprint=np.array("s"))
    np.savez(mc.batch_path(tmp_path, 100, 150), fingerprint=np.array("other"))
    plan = mc.plan_study(tmp_path, "s", 230, 50)
    assert [(a, b) for a, b, _ in plan.kept] == [(0, 50), (50, 100), (150, 175)]
    assert plan.todo == [(100, 150), (175, 200), (200, 230)]
    assert plan.foreign == [mc.batch_path(tmp_path, 100, 150)]
    assert plan.todo_runs == 105
    # fewer runs: a file beyond them is not cut but its runs are recomputed
    plan = mc.plan_study(tmp_path, "s", 70, 50)
    assert [(a, b) for a, b, _ in plan.kept] == [(0, 50)]
    assert plan.todo == [(50, 70)]


def test_study_resumes_and_reuses_batches_when_runs_grow(fmus: Path, tmp_path: Path,
                                                         client) -> None:
    scenario = replace(scenario_from_dict(SCENARIO), days=3.0)
    config = replace(CONFIG, batch_size=50)
    out = tmp_path / "study"
    first = mc.run_study(scenario, config, 200, fmus, out, client=client, progress=False)
    assert first.computed_runs == 200
    assert first.computed_batches == [(0, 50), (50, 100), (100, 150), (150, 200)]
    assert first.runs_per_second > 0
    assert first.client_peak_rss > 10 * 2**20
    assert len(first.worker_peak_rss) == 2
    summary = _summary(out)
    assert summary.shape == (200,)
    np.testing.assert_array_equal(summary["run"], np.arange(200))
    assert np.all(summary["max_residual_arcsec"] >= summary["final_residual_arcsec"])
    assert np.all(summary["final_residual_arcsec"] > 0)
    text = (out / "percentiles.csv").read_text()
    assert text.startswith("time,p50_arcsec,p95_arcsec,p99.7_arcsec\n")
    times, p50, p95, p997 = np.loadtxt(out / "percentiles.csv", delimiter=",", skiprows=1).T
    assert len(times) == scenario.n_steps + 1
    assert times[-1] == pytest.approx(3 * 86400.0)
    assert np.all(p50 <= p95)
    assert np.all(p95 <= p997)
    assert p997[-1] > p50[-1] > 0
    assert (out / "percentiles.png").stat().st_size > 1000

    # resume: nothing to do, then one deleted batch is the only one recomputed
    again = mc.run_study(scenario, config, 200, fmus, out, client=client, progress=False)
    assert again.computed_runs == 0
    mc.batch_path(out, 100, 150).unlink()
    kept = mc.batch_path(out, 50, 100).stat().st_mtime_ns
    resumed = mc.run_study(scenario, config, 200, fmus, out, client=client, progress=False)
    assert resumed.computed_batches == [(100, 150)]
    assert mc.batch_path(out, 50, 100).stat().st_mtime_ns == kept
    np.testing.assert_array_equal(_summary(out), summary)

    # more runs: only the new batches; the outputs equal those of a fresh study
    grown = mc.run_study(scenario, config, 320, fmus, out, client=client, progress=False)
    assert grown.computed_batches == [(200, 250), (250, 300), (300, 320)]
    assert mc.batch_path(out, 50, 100).stat().st_mtime_ns == kept
    fresh = mc.run_study(scenario, replace(config, batch_size=64), 320, fmus, tmp_path / "fresh",
                         client=client, progress=False)
    assert fresh.computed_runs == 320
    np.testing.assert_array_equal(_summary(out), _summary(tmp_path / "fresh"))
    assert (out / "percentiles.csv").read_text() == (tmp_path / "fresh" / "percentiles.csv"
                                                     ).read_text()
    np.testing.assert_array_equal(_summary(out)[:200], summary)

    # another seed in the same folder: the old batches go, every run is computed
    other = mc.run_study(scenario, replace(config, seed=9), 100, fmus, out, client=client,
                         progress=False)
    assert other.removed == 7
    assert other.computed_runs == 100
    assert not np.array_equal(_summary(out)["m11_true"], summary["m11_true"][:100])


# --------------------------------------------------------------------------- the command


def _study(tmp_path: Path, text: str = STUDY_TOML) -> Path:
    path = tmp_path / "study.toml"
    path.write_text(text)
    return path


def _one_line_error(capsys, code: int) -> str:
    captured = capsys.readouterr()
    assert code == 2
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1, captured.err
    assert lines[0].startswith("error: ")
    return lines[0]


def test_command_reports_clipping_and_ends_at_the_requested_time(fmus, tmp_path, capsys):
    out = tmp_path / "mc"
    code = main(["montecarlo", str(_study(tmp_path)), "--runs", "60", "--out", str(out),
                 "--dist", str(fmus), "--workers", "1", "--quiet"])
    assert code == 0
    stdout = capsys.readouterr().out
    summary = _summary(out)
    at_zero = int(np.count_nonzero(summary["rho0_deg"] == 0.0))
    assert at_zero > 0
    assert f"clipped to the valid range: {at_zero} of 60 runs (rho0_deg {at_zero} to [0, 180])" \
        in stdout
    assert sorted(set(summary["clipped"])) == ["", "rho0_deg"]
    assert np.all((summary["clipped"] == "rho0_deg") == (summary["rho0_deg"] == 0.0))
    times = np.loadtxt(out / "percentiles.csv", delimiter=",", skiprows=1)[:, 0]
    assert times[-1] == DAY
    assert times[-2] == 84000.0
    assert "peak memory (RSS): client" in stdout
    # more runs: the first 60 are reused
    code = main(["montecarlo", str(_study(tmp_path)), "--runs", "80", "--out", str(out),
                 "--dist", str(fmus), "--workers", "1", "--quiet"])
    assert code == 0
    stdout = capsys.readouterr().out
    assert "20 runs of 1 d" in stdout
    assert "(60 reused)" in stdout


@pytest.mark.parametrize(("argv", "message"), [
    (["--runs", "0"], "error: --runs 0: must be an integer > 0"),
    (["--runs", "5", "--workers", "0"], "error: --workers 0: must be an integer > 0"),
])
def test_command_rejects_bad_counts(fmus, tmp_path, capsys, argv, message):
    code = main(["montecarlo", str(_study(tmp_path)), "--out", str(tmp_path / "mc"),
                 "--dist", str(fmus), *argv])
    assert _one_line_error(capsys, code) == message


def test_out_naming_a_file_is_one_line_before_any_work(fmus, tmp_path, capsys):
    out = tmp_path / "taken"
    out.write_text("not a folder")
    began = time.monotonic()
    code = main(["montecarlo", str(_study(tmp_path)), "--runs", "10", "--out", str(out),
                 "--dist", str(fmus), "--quiet"])
    assert _one_line_error(capsys, code) == f"error: --out {out}: is a file, not a folder"
    assert time.monotonic() - began < 5  # no cluster was started
    assert out.read_text() == "not a folder"
    code = main(["montecarlo", str(_study(tmp_path)), "--runs", "10", "--out",
                 str(out / "below"), "--dist", str(fmus), "--quiet"])
    assert f"error: --out {out / 'below'}: cannot make the folder" in _one_line_error(capsys,
                                                                                       code)


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def test_a_scheduler_that_does_not_answer_is_one_line(fmus, tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(mc, "CONNECT_TIMEOUT_S", 2.0)
    address = f"tcp://127.0.0.1:{_free_port()}"
    began = time.monotonic()
    code = main(["montecarlo", str(_study(tmp_path)), "--runs", "10", "--out",
                 str(tmp_path / "mc"), "--dist", str(fmus), "--scheduler", address, "--quiet"])
    line = _one_line_error(capsys, code)
    assert line.startswith(f"error: --scheduler {address}: no dask scheduler answered "
                           "within 2 s")
    assert time.monotonic() - began < 20


def _default_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def test_ctrl_c_keeps_the_finished_batches_and_says_how_to_resume(fmus, tmp_path):
    """SIGINT to the command's process group (as Ctrl-C in a terminal): one line naming
    the runs kept, exit 2; the same command then computes only the rest."""
    runs = 2000
    # Long runs (a batch of 25 takes about a second, the study a minute): the interrupt lands
    # while most batches are still to come, however fast the machine or slow the polling.
    study = _study(tmp_path, STUDY_TOML.replace("days = 1.0", "days = 400.0")
                   .replace("step_s = 7000.0", "step_s = 600.0"))
    out = tmp_path / "mc"
    command = [sys.executable, "-m", "ngfmu.cli", "montecarlo", str(study), "--runs", str(runs),
               "--out", str(out), "--dist", str(fmus), "--workers", "1", "--quiet"]
    stamp = mc.fingerprint(*mc.load_study(study))
    # the with block closes the pipes whatever happens (no ResourceWarning in a later test)
    # SIGINT as a terminal gives it, also when this test runs in a background job (which
    # starts with SIGINT ignored, and a child would inherit that)
    with subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                          text=True, start_new_session=True,
                          preexec_fn=_default_sigint) as process:
        try:
            deadline = time.monotonic() + 120
            while not mc.plan_study(out, stamp, runs, 25).kept and time.monotonic() < deadline:
                assert process.poll() is None, process.communicate()
                time.sleep(0.2)
            os.killpg(process.pid, signal.SIGINT)
            _, stderr = process.communicate(timeout=60)
        finally:
            if process.poll() is None:
                os.killpg(process.pid, signal.SIGKILL)
                process.wait()
    assert process.returncode == 2, stderr
    lines = stderr.strip().splitlines()
    assert len(lines) == 1, stderr
    kept = mc.plan_study(out, stamp, runs, 25).kept
    assert 0 < len(kept) < runs // 25
    assert lines[0] == (f"error: interrupted: {25 * len(kept)} of {runs} runs are done and kept "
                        f"in {out / 'batches'}; run the same command again to resume")


# --------------------------------------------------------------------------- a real cluster


def _compiler_free_path(tmp_path: Path) -> str:
    """A PATH with only the interpreter's bin folder (dask, python), checked compiler-free."""
    folder = Path(sys.executable).parent
    path = str(folder)
    for name in ("cc", "gcc", "clang", "c99", "tcc"):
        if shutil.which(name, path=path):  # pragma: no cover - a venv has none
            pytest.skip(f"{folder} holds a C compiler ({name})")
    return path


def _wait_for_workers(address: str, n: int, timeout: float) -> None:
    from dask.distributed import Client

    with Client(address, timeout=timeout) as probe:
        probe.wait_for_workers(n, timeout=timeout)


def test_cluster_of_workers_without_compiler_or_dist(fmus, tmp_path, capsys):
    """A scheduler and two `dask worker` processes on 127.0.0.1, each in its own empty
    folder with a PATH without a C compiler and nothing of the dist folder: the runner and
    the FMU binaries reach them through dask. Results equal a LocalCluster's."""
    dask = Path(sys.executable).parent / "dask"
    if not dask.is_file():
        pytest.skip("the dask command is not installed beside the interpreter")
    env = {key: value for key, value in os.environ.items() if key not in ("CC", "PYTHONPATH")}
    env["PATH"] = _compiler_free_path(tmp_path)
    address = f"tcp://127.0.0.1:{_free_port()}"
    host, port = address.removeprefix("tcp://").split(":")
    folders = [tmp_path / name for name in ("scheduler", "worker-a", "worker-b")]
    for folder in folders:
        folder.mkdir()
    processes = []
    try:
        processes.append(subprocess.Popen(
            [str(dask), "scheduler", "--host", host, "--port", port, "--no-dashboard"],
            cwd=folders[0], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        for folder in folders[1:]:
            processes.append(subprocess.Popen(
                [str(dask), "worker", address, "--nthreads", "1", "--no-nanny",
                 "--no-dashboard", "--host", "127.0.0.1", "--local-directory",
                 str(folder / "dask")],
                cwd=folder, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        _wait_for_workers(address, 2, timeout=60)
        study = _study(tmp_path)
        code = main(["montecarlo", str(study), "--runs", "150", "--out", str(tmp_path / "remote"),
                     "--dist", str(fmus), "--scheduler", address, "--quiet"])
        stdout = capsys.readouterr().out
        assert code == 0, stdout
        assert "150 runs of 1 d" in stdout
    finally:
        for process in processes:
            process.terminate()
        for process in processes:
            try:
                process.wait(timeout=20)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()
    for folder in folders[1:]:  # nothing but dask's own scratch space was written there
        assert [p.name for p in folder.iterdir()] == ["dask"]
    # the same runs in this process
    scenario, config = mc.load_study(study)
    for start in range(0, 150, config.batch_size):
        batch = mc.run_batch(scenario, config, mc.Binaries.from_dist(fmus), start,
                             start + config.batch_size)
        mc._save_batch(mc.batch_path(tmp_path / "local", start, start + config.batch_size),
                       "x", batch)
    kept = mc.plan_study(tmp_path / "local", "x", 150, config.batch_size).kept
    mc.write_outputs(scenario, tmp_path / "local", kept)
    np.testing.assert_array_equal(_summary(tmp_path / "remote"), _summary(tmp_path / "local"))
    assert (tmp_path / "remote" / "percentiles.csv").read_text() == (
        tmp_path / "local" / "percentiles.csv").read_text()


NOISE = {"pickoff_noise_arcsec": 2.0, "pickoff_period_s": 1800.0, "seed": 4,
         "coefficient_noise": 1e-3, "coefficient_correlation_time_s": 7200.0,
         "coefficient_noise_period_s": 3600.0}


def test_noise_seeds_per_run_and_the_readings_reach_the_compensator(
        fmus: Path, binaries: mc.Binaries) -> None:
    """[noise]: each run its own seed (whatever the batching), the runner as the driver with
    that seed; and a noise-free call after it as before."""
    scenario = scenario_from_dict({**SCENARIO, "noise": NOISE})
    seeds = mc.noise_seeds(scenario, CONFIG, 10, 13)
    np.testing.assert_array_equal(seeds, mc.noise_seeds(scenario, CONFIG, 0, 20)[10:13])
    assert len(set(seeds.tolist())) == 3
    assert np.all((seeds >= 0) & (seeds <= 2**31 - 1))
    other = scenario_from_dict({**SCENARIO, "noise": {**NOISE, "seed": 5}})
    assert not np.any(mc.noise_seeds(other, CONFIG, 10, 13) == seeds)
    inputs = mc.sample_inputs(scenario, CONFIG, 10, 13)
    plain = scenario_from_dict(SCENARIO)
    for name, values in mc.sample_inputs(plain, CONFIG, 10, 13).items():
        np.testing.assert_array_equal(inputs[name], values)  # [noise] draws apart
    runner = mc.BatchRunner(binaries)
    try:
        times = mc.communication_times(scenario)
        residual = _run(runner, inputs, scenario, times, noise=scenario.noise, seeds=seeds)
        quiet = _run(runner, inputs, plain, times)
        for j in range(3):
            noisy = replace(scenario, noise={**scenario.noise, "seed": int(seeds[j])})
            reference = _reference(noisy, inputs, j, fmus)
            np.testing.assert_allclose(residual[j], reference["residual"], rtol=0, atol=1e-12)
            k_meas = np.column_stack([reference[f"k_meas_{a}"] for a in "xyz"])
            k_hat = np.column_stack([reference[f"k_hat_{a}"] for a in "xyz"])
            np.testing.assert_allclose(residual[j], great_circle_angle(k_meas, k_hat),
                                       rtol=0, atol=1e-12)
            np.testing.assert_allclose(quiet[j], _reference(plain, inputs, j, fmus)["residual"],
                                       rtol=0, atol=1e-12)
        assert np.max(np.abs(residual - quiet)) > 1e-6  # the noise is there
    finally:
        runner.close()
    assert mc.fingerprint(plain, CONFIG) != mc.fingerprint(scenario, CONFIG)


def test_a_batch_with_noise_runs_each_run_on_its_seed(binaries: mc.Binaries) -> None:
    scenario = scenario_from_dict({**SCENARIO, "noise": NOISE})
    whole = mc.run_batch(scenario, CONFIG, binaries, 0, 4)
    part = mc.run_batch(scenario, CONFIG, binaries, 2, 4)
    np.testing.assert_array_equal(whole["final_residual"][2:], part["final_residual"])
    plain = mc.run_batch(scenario_from_dict(SCENARIO), CONFIG, binaries, 0, 4)
    assert np.all(whole["final_residual"] != plain["final_residual"])
    runner = mc.cached_runner(binaries)
    inputs = mc.sample_inputs(scenario, CONFIG, 0, 4)
    residual = _run(runner, inputs, scenario, mc.communication_times(scenario),
                    noise=scenario.noise, seeds=mc.noise_seeds(scenario, CONFIG, 0, 4))
    np.testing.assert_array_equal(whole["final_residual"], residual[:, -1] * RAD_TO_ARCSEC)
