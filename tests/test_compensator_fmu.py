"""NGCompensator: each method through the FMU against its independent numpy twin and the
full model; residual, regime, poles, errors."""

from __future__ import annotations

import math

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException

from ngfmu.fmu.variables import COMPENSATION_METHOD, DAY, RAD_TO_ARCSEC
from ngfmu.models import compensation
from ngfmu.models.reference import DriftParameters, great_circle_angle
from ngfmu.run.driver import FmuInstance

DEG = math.pi / 180
HAT = ["k_hat_x", "k_hat_y", "k_hat_z"]
METHODS = {name: value for value, (name, _) in enumerate(COMPENSATION_METHOD.items)}

CASES = {
    "default": dict(m11=0.01, m12=0.01, m21=0.01, m22=0.01, latitude=45 * DEG, rho0=50 * DEG,
                    sigma0=0.0),
    "paper-fig5": dict(m11=0.1, m12=0.1, m21=0.1, m22=0.1, latitude=30 * DEG, rho0=30 * DEG,
                       sigma0=0.0),
    "mixed": dict(m11=-0.02, m12=0.03, m21=-0.01, m22=0.02, latitude=-35 * DEG, rho0=100 * DEG,
                  sigma0=2.0),
    "to-mu-star": dict(m11=0.0, m12=0.01, m21=0.01, m22=0.05, latitude=50 * DEG, rho0=80 * DEG,
                       sigma0=0.5),
    "settles-north": dict(m11=0.01, m12=0.0, m21=0.05, m22=0.0, latitude=60 * DEG,
                          rho0=50 * DEG, sigma0=0.0),
    "starts-at-pole": dict(m11=0.01, m12=0.01, m21=0.01, m22=-0.01, latitude=20 * DEG,
                           rho0=0.0, sigma0=0.0),
    "leaves-the-pole": dict(m11=0.01, m12=-0.01, m21=-0.02, m22=0.005, latitude=30 * DEG,
                            rho0=3 * DEG, sigma0=1.0),
}
#: (case, method, number, limit rad) of the twin comparison. The improved method is left out
#: at "starts-at-pole": (3.2) divides by nu-bar, which stays 0 there, so the prediction is
#: undefined at every time (the FMU's finite answer and its one log message there are
#: tested below); "leaves-the-pole" compares it 3 deg from the pole instead, where 1/nu-bar
#: is 19.
TWIN_CASES = [(case, method, number, limit) for case in sorted(CASES)
              for method, number, limit in (("first", 1, 1e-11), ("improved", 2, 1e-11),
                                            ("second", 3, 1e-9))
              if (case, method) != ("starts-at-pole", "improved")]


@pytest.fixture(scope="module")
def compensator(fmu_dir):
    with FmuInstance(fmu_dir / "NGCompensator.fmu") as inst:
        yield inst


@pytest.fixture(scope="module")
def drift(fmu_dir):
    with FmuInstance(fmu_dir / "NGDrift.fmu") as inst:
        yield inst


def axis(result, names):
    return np.column_stack([result[n] for n in names])


def predict(compensator, parameters, method, days=30.0, step=3600.0):
    result = compensator.run({**parameters, "method": METHODS[method]}, stop_time=days * DAY,
                             output_interval=step)
    return result, axis(result, HAT)


@pytest.mark.parametrize(("case", "method", "number", "limit"), TWIN_CASES)
def test_fmu_method_equals_numpy_twin(compensator, case, method, number, limit):
    parameters = CASES[case]
    result, k_hat = predict(compensator, parameters, method)
    tau = 7.292115e-5 * result["time"]
    twin = compensation.predict_axis(compensation.CompensatorParameters(**parameters), tau,
                                     number)
    compared = np.isfinite(twin).all(axis=1)
    if method == "improved":
        # (3.2) divides by nu-bar: near a pole it amplifies rounding (the C closed form is
        # checked there against 50-digit arithmetic in test_first_approximation_c.py)
        compared &= np.hypot(twin[:, 0], twin[:, 1]) > 1e-3
    assert compared.sum() > 24
    assert great_circle_angle(k_hat[compared], twin[compared]).max() <= limit
    assert np.isfinite(k_hat).all()
    assert np.linalg.norm(k_hat, axis=1) == pytest.approx(1.0, abs=1e-14)


@pytest.mark.parametrize("case", sorted(CASES))
def test_numerical_method_is_ngdrift(compensator, drift, case):
    parameters = CASES[case]
    _, k_hat = predict(compensator, parameters, "numerical")
    truth = drift.run(parameters, stop_time=30 * DAY, output_interval=3600.0)
    assert k_hat.tobytes() == axis(truth, ["k_x", "k_y", "k_z"]).tobytes()


def test_method_none_holds_the_initial_axis(compensator):
    result, k_hat = predict(compensator, CASES["mixed"], "none", days=3)
    k0 = DriftParameters(**CASES["mixed"]).initial_axis()
    assert np.abs(k_hat - k0).max() == 0.0
    assert np.all(result["sigma_hat"] == 2.0)


@pytest.mark.parametrize("case", sorted(CASES))
def test_regime_and_mu_star(compensator, case):
    parameters = CASES[case]
    result, _ = predict(compensator, parameters, "first", days=1)
    p = compensation.CompensatorParameters(**parameters)
    assert set(result["regime"]) == {compensation.regime(p)}
    star = compensation.mu_star(p)
    expected = star if star is not None else compensation.limit_mu(p)
    assert result["mu_star"] == pytest.approx(expected, abs=1e-15)


def test_residual_compares_measurement_and_prediction_at_the_same_instant(compensator, drift):
    parameters = CASES["default"]
    truth = drift.run(parameters, stop_time=2 * DAY, output_interval=3600.0)
    k_true = axis(truth, ["k_x", "k_y", "k_z"])
    s = compensator.slave
    s.reset()
    s.setReal(compensator.value_references(list(parameters)), list(parameters.values()))
    s.setInteger(compensator.value_references(["method"]), [METHODS["first"]])
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.exitInitializationMode()
    meas = compensator.value_references(["k_meas_x", "k_meas_y", "k_meas_z"])
    out = compensator.value_references([*HAT, "residual"])
    expected, got = [], []
    for i, t in enumerate(truth["time"][:-1]):
        s.setReal(meas, list(k_true[i]))
        values = s.getReal(out)
        got.append(values[3])
        expected.append(great_circle_angle(np.array([k_true[i]]), np.array([values[:3]]))[0])
        s.doStep(t, 3600.0)
    s.terminate()
    np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-15)
    assert max(got) * RAD_TO_ARCSEC > 100  # method 1 visibly misses the true axis


def test_improved_method_at_the_pole_is_finite_and_says_so_once(fmu_dir):
    parameters = {**CASES["starts-at-pole"], "method": METHODS["improved"]}
    with FmuInstance(fmu_dir / "NGCompensator.fmu", logging_on=True) as inst:
        result = inst.run(parameters, stop_time=3 * DAY, output_interval=3600.0)
        notes = [r for r in inst.log if "singular" in r.message]
    assert np.isfinite(axis(result, HAT)).all()
    assert len(notes) == 1
    assert notes[0].category == "logModel"


@pytest.mark.parametrize("value", [-1, 5, 100])
def test_unknown_method_is_rejected_naming_the_range(compensator, value):
    compensator.slave.reset()
    with pytest.raises(FMICallException):
        compensator.slave.setInteger(compensator.value_references(["method"]), [value])
    assert f"method = {value} is out of range; valid range [0, 4]" in compensator.log[-1].message
    compensator.slave.reset()


@pytest.mark.parametrize("method", ["second", "numerical"])
def test_state_restore_is_bit_exact(compensator, method):
    s = compensator.slave
    s.reset()
    s.setInteger(compensator.value_references(["method"]), [METHODS[method]])
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.exitInitializationMode()
    vrs = compensator.value_references([*HAT, "sigma_hat"])
    for i in range(24):
        s.doStep(i * 3600.0, 3600.0)
    state = s.deSerializeFMUstate(s.serializeFMUstate(s.getFMUstate()))
    runs = []
    for _ in range(2):
        s.setFMUstate(state)
        rows = []
        for i in range(24, 72):
            s.doStep(i * 3600.0, 3600.0)
            rows.append(s.getReal(vrs))
        runs.append(np.array(rows))
    s.freeFMUstate(state)
    assert runs[0].tobytes() == runs[1].tobytes()


def test_second_azimuth_read_late_is_the_unwrapped_azimuth(compensator):
    """second computes sigma_hat only when it is read and counts the turns at every step:
    read after days of steps that read k_hat alone, it is the bits of a run that read it at
    every step, and both are the unwrapped atan2 of k_hat (the predicted axis starts near
    the pole, so it turns about xi3)."""
    s = compensator.slave
    hat = compensator.value_references(HAT)
    sigma = compensator.value_references(["sigma_hat"])

    def run(read_every_step: bool) -> tuple[np.ndarray, list[float]]:
        s.reset()
        s.setInteger(compensator.value_references(["method"]), [METHODS["second"]])
        s.setReal(compensator.value_references(["rho0", "sigma0", "m21", "m22"]),
                  [0.02, 2.5, 0.03, -0.01])
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        s.exitInitializationMode()
        axes, sigmas = [], []
        for i in range(240):
            s.doStep(i * 1800.0, 1800.0)
            axes.append(s.getReal(hat))
            if read_every_step or i == 239:
                sigmas += s.getReal(sigma)
        return np.array(axes), sigmas

    axes, every = run(True)
    _, late = run(False)
    assert late[-1] == every[-1]
    unwrapped = np.unwrap(np.concatenate([[2.5], np.arctan2(axes[:, 1], axes[:, 0])]))[1:]
    assert abs(unwrapped[-1] - unwrapped[0]) > 2 * math.pi  # the azimuth turned
    assert np.abs(np.array(every) - unwrapped).max() < 1e-9


def _grid_errors(compensator, drift, method, m, days=(1, 3, 30)):
    """Max great-circle error (arcsec) per horizon over the latitude x rho0 grid."""
    errors = {d: [] for d in days}
    for latitude in (-60, -30, 0, 30, 60):
        for rho0 in (30, 50, 80):
            parameters = dict(m11=m, m12=m, m21=m, m22=m, latitude=latitude * DEG,
                              rho0=rho0 * DEG, sigma0=0.0)
            truth = drift.run(parameters, stop_time=max(days) * DAY, output_interval=600.0)
            _, k_hat = predict(compensator, parameters, method, max(days), 600.0)
            error = great_circle_angle(k_hat, axis(truth, ["k_x", "k_y", "k_z"]))
            for d in days:
                errors[d].append(error[truth["time"] <= d * DAY].max() * RAD_TO_ARCSEC)
    return {d: float(np.median(e)) for d, e in errors.items()}


def test_second_order_meets_the_accuracy_targets(compensator, drift):
    medians = _grid_errors(compensator, drift, "second", 0.01)
    assert medians[1] <= 3.0
    assert medians[3] <= 6.0
    assert medians[30] <= 30.0


def test_improved_first_approximation_as_reported(compensator, drift):
    """second-order.md: about 280, 780, 3700 arcsec at 1, 3, 30 days."""
    medians = _grid_errors(compensator, drift, "improved", 0.01)
    assert medians[1] == pytest.approx(280, rel=0.15)
    assert medians[3] == pytest.approx(780, rel=0.15)
    assert medians[30] == pytest.approx(3700, rel=0.15)


@pytest.mark.parametrize(("method", "order"), [("first", 1), ("improved", 2), ("second", 3)])
def test_error_orders(compensator, drift, method, order):
    small = _grid_errors(compensator, drift, method, 0.003, days=(1,))[1]
    large = _grid_errors(compensator, drift, method, 0.01, days=(1,))[1]
    measured = math.log(large / small) / math.log(0.01 / 0.003)
    # measured 1.01, 1.98, 3.04; a wrong O(m^2) term of method 3 gives 2 (mixed-sign cases:
    # test_compensator_vs_full_model.py)
    assert measured == pytest.approx(order, abs=0.1)


@pytest.mark.parametrize("expected", [1, 2, 3, 4])
def test_the_four_regimes_against_long_runs_of_the_full_model(compensator, drift, expected):
    """The paper's section 3 table: where (3.1) sends the axis, the full model goes too."""
    from ngfmu.reports.paper import REGIME_CASES

    parameters = REGIME_CASES[expected]
    result, _ = predict(compensator, parameters, "first", days=1)
    assert set(result["regime"]) == {expected}
    mu_star = float(result["mu_star"][0])
    truth = drift.run(parameters, stop_time=30 * DAY, output_interval=DAY, outputs=["rho"])
    rho = np.degrees(truth["rho"])
    mu0 = math.cos(parameters["rho0"])
    target = {1: 0.0, 2: 180.0, 3: math.degrees(math.acos(mu_star)),
              4: 0.0 if mu0 > mu_star else 180.0}[expected]
    # the axis approaches the target (up to the daily cone of a few degrees at a pole)
    assert abs(rho[-1] - target) < 5.0
    assert abs(rho[-1] - target) < 0.25 * abs(rho[0] - target)
