"""Monte Carlo runs: [montecarlo] validation, the C batch runner, seeding, resume, dask."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from ngfmu.fmu.build import build_fmu
from ngfmu.fmu.variables import NGCOMPENSATOR, NGDRIFT
from ngfmu.run import montecarlo as mc
from ngfmu.run.scenario import COEFFICIENTS, ScenarioError, scenario_from_dict
from ngfmu.run.system import run_driver

SCENARIO = {
    "gyro": {"m11": 0.01, "m12": 0.008, "m21": 0.006, "m22": 0.004},
    "compensator": {"m11": 0.011},
    "run": {"days": 1.0, "step_s": 3600.0, "engine": "driver"},
}
CONFIG = mc.MonteCarloConfig(seed=3, batch_size=7, m_sigma=1e-3, calibration_sigma=1e-4,
                             latitude_sigma_deg=3.0, rho0_sigma_deg=5.0, sigma0_uniform=True)


@pytest.fixture(scope="module")
def fmus(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """NGDrift.fmu and NGCompensator.fmu (linux64 only: quicker than the session's)."""
    dist = tmp_path_factory.mktemp("mc-dist")
    for spec in (NGDRIFT, NGCOMPENSATOR):
        build_fmu(spec, dist, cross=False)
    return dist


@pytest.fixture(scope="module")
def client():
    """A two-worker LocalCluster shared by the tests of this module."""
    distributed = pytest.importorskip("dask.distributed")
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                       dashboard_address=None, silence_logs=40)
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


def test_batch_runner_agrees_with_the_driver(fmus: Path) -> None:
    scenario = scenario_from_dict(SCENARIO)
    inputs = mc.sample_inputs(scenario, CONFIG, 10, 13)
    runner = mc.BatchRunner(fmus / "NGDrift.fmu", fmus / "NGCompensator.fmu")
    try:
        residual = runner.run(inputs["m_true"], inputs["m_estimate"], scenario.method_value,
                              np.radians(inputs["latitude_deg"]), np.radians(inputs["rho0_deg"]),
                              np.radians(inputs["sigma0_deg"]), step=scenario.step_s,
                              n_steps=scenario.n_steps)
        assert residual.shape == (3, scenario.n_steps + 1)
        for j in range(3):
            sample = replace(scenario, gyro=dict(zip(COEFFICIENTS, inputs["m_true"][j],
                                                     strict=True)),
                             compensator=dict(zip(COEFFICIENTS, inputs["m_estimate"][j],
                                                  strict=True)),
                             latitude_deg=float(inputs["latitude_deg"][j]),
                             rho0_deg=float(inputs["rho0_deg"][j]),
                             sigma0_deg=float(inputs["sigma0_deg"][j]))
            reference = run_driver(sample, fmus)["residual"]
            np.testing.assert_allclose(residual[j], reference, rtol=0, atol=1e-12)
            assert reference[-1] > 1e-5  # a real residual, not a trivial zero
        # every 6th point only: the same values
        sparse = runner.run(inputs["m_true"], inputs["m_estimate"], scenario.method_value,
                            np.radians(inputs["latitude_deg"]), np.radians(inputs["rho0_deg"]),
                            np.radians(inputs["sigma0_deg"]), step=scenario.step_s,
                            n_steps=scenario.n_steps, output_every=6)
        np.testing.assert_array_equal(sparse, residual[:, ::6])
        # a bad sample fails with the FMU's message, and the runner recovers
        with pytest.raises(mc.MonteCarloError, match=r"sample 0: fmi2SetReal.*latitude"):
            runner.run(inputs["m_true"][:1], inputs["m_estimate"][:1], 3, 3.0, 0.5, 0.0,
                       step=3600.0, n_steps=4)
        again = runner.run(inputs["m_true"][:1], inputs["m_estimate"][:1],
                           scenario.method_value, np.radians(inputs["latitude_deg"][:1]),
                           np.radians(inputs["rho0_deg"][:1]), np.radians(inputs["sigma0_deg"][:1]),
                           step=scenario.step_s, n_steps=scenario.n_steps)
        np.testing.assert_array_equal(again[0], residual[0])
    finally:
        runner.close()


def _summary(out: Path) -> np.ndarray:
    return np.genfromtxt(out / "summary.csv", delimiter=",", names=True)


def test_reproducible_and_independent_of_batching(fmus: Path, tmp_path: Path) -> None:
    scenario = scenario_from_dict(SCENARIO)
    inputs = {size: mc.sample_inputs(scenario, replace(CONFIG, batch_size=size), 0, 20)
              for size in (3, 20)}
    pieces = [mc.sample_inputs(scenario, CONFIG, a, b) for a, b in ((0, 7), (7, 20))]
    for key in ("m_true", "m_estimate", "latitude_deg", "rho0_deg", "sigma0_deg"):
        np.testing.assert_array_equal(inputs[3][key], inputs[20][key])
        np.testing.assert_array_equal(np.concatenate([p[key] for p in pieces]), inputs[3][key])
    other = mc.sample_inputs(scenario, replace(CONFIG, seed=4), 0, 20)
    assert not np.array_equal(other["m_true"], inputs[3]["m_true"])

    # the same study in-process (batches of 7) and on batches of 5: the same runs
    results = {}
    for size in (7, 5):
        out = tmp_path / f"b{size}"
        for i, start in enumerate(range(0, 20, size)):
            batch = mc.run_batch(scenario, replace(CONFIG, batch_size=size), str(fmus), start,
                                 min(start + size, 20))
            mc._save_batch(mc.batch_path(out, i), "x", batch)
        mc.write_outputs(scenario, out, [mc.batch_path(out, i)
                                         for i in range(len(range(0, 20, size)))])
        results[size] = _summary(out)
    np.testing.assert_array_equal(results[7], results[5])


def test_study_on_local_cluster_and_resume(fmus: Path, tmp_path: Path, client) -> None:
    scenario = replace(scenario_from_dict(SCENARIO), days=3.0)
    config = replace(CONFIG, batch_size=50)
    out = tmp_path / "study"
    first = mc.run_study(scenario, config, 200, fmus, out, client=client, progress=False)
    assert first.computed_runs == 200
    assert first.computed_batches == [0, 1, 2, 3]
    assert first.runs_per_second > 0
    summary = _summary(out)
    assert summary.shape == (200,)
    np.testing.assert_array_equal(summary["run"], np.arange(200))
    assert np.all(summary["max_residual_arcsec"] >= summary["final_residual_arcsec"])
    assert np.all(summary["final_residual_arcsec"] > 0)
    text = (out / "percentiles.csv").read_text()
    assert text.startswith("time,p50_arcsec,p95_arcsec,p99.7_arcsec\n")
    time, p50, p95, p997 = np.loadtxt(out / "percentiles.csv", delimiter=",", skiprows=1).T
    assert len(time) == scenario.n_steps + 1
    assert time[-1] == pytest.approx(3 * 86400.0)
    assert np.all(p50 <= p95)
    assert np.all(p95 <= p997)
    assert p997[-1] > p50[-1] > 0
    assert (out / "percentiles.png").stat().st_size > 1000

    # resume: nothing to do, then one deleted batch is the only one recomputed
    again = mc.run_study(scenario, config, 200, fmus, out, client=client, progress=False)
    assert again.computed_runs == 0
    mc.batch_path(out, 2).unlink()
    kept = mc.batch_path(out, 1).stat().st_mtime_ns
    resumed = mc.run_study(scenario, config, 200, fmus, out, client=client, progress=False)
    assert resumed.computed_batches == [2]
    assert resumed.computed_runs == 50
    assert mc.batch_path(out, 1).stat().st_mtime_ns == kept
    np.testing.assert_array_equal(_summary(out), summary)

    # another batch size: every per-run result is the same
    rebatched = mc.run_study(scenario, replace(config, batch_size=64), 200, fmus,
                             tmp_path / "rebatched", client=client, progress=False)
    assert rebatched.computed_batches == [0, 1, 2, 3]
    np.testing.assert_array_equal(_summary(tmp_path / "rebatched"), summary)
