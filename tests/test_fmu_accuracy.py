"""NGDrift against the independent scipy reference and the exact m11-only solution."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ngfmu.fmu.variables import DAY, RAD_TO_ARCSEC
from ngfmu.models.reference import (
    DriftParameters,
    axis_angles,
    exact_m11_only,
    great_circle_angle,
    simulate_vector,
)
from ngfmu.run.driver import FmuInstance

LIMIT_ARCSEC = 1e-3
DEG = math.pi / 180

CASES = {
    "default": dict(m11=0.01, m12=0.01, m21=0.01, m22=0.01, latitude=45 * DEG, rho0=50 * DEG),
    "paper-fig5": dict(m11=0.1, m12=0.1, m21=0.1, m22=0.1, latitude=30 * DEG, rho0=30 * DEG),
    "mixed-signs": dict(m11=-0.02, m12=0.03, m21=-0.01, m22=0.02, latitude=-35 * DEG,
                        rho0=100 * DEG, sigma0=2.0),
    "north-pole-axis": dict(m11=0.01, m12=-0.01, m21=0.02, m22=0.01, latitude=55 * DEG, rho0=0.0),
    "south-pole-axis": dict(m11=0.01, m12=0.01, m21=-0.02, m22=0.01, latitude=-20 * DEG,
                            rho0=math.pi),
    "site-north-pole": dict(m11=0.03, m12=0.01, m21=0.01, m22=-0.02, latitude=math.pi / 2,
                            rho0=60 * DEG),
    "site-south-pole": dict(m11=0.01, m12=0.02, m21=0.03, m22=0.01, latitude=-math.pi / 2,
                            rho0=20 * DEG),
    "equator": dict(m11=0.01, m12=0.01, m21=0.01, m22=0.01, latitude=0.0, rho0=90 * DEG),
    "settles-at-pole": dict(m11=0.0, m12=0.0, m21=0.1, m22=0.0, latitude=60 * DEG,
                            rho0=50 * DEG),
    "to-mu-star": dict(m11=0.0, m12=0.0, m21=0.01, m22=0.05, latitude=50 * DEG,
                       rho0=80 * DEG),
}


def fmu_run(fmu, parameters, days, step):
    with FmuInstance(fmu) as inst:
        return inst.run(parameters, stop_time=days * DAY, output_interval=step)


def axis(result):
    return np.column_stack([result["k_x"], result["k_y"], result["k_z"]])


@pytest.mark.parametrize("case", sorted(CASES))
def test_fmu_matches_scipy_reference_over_30_days(ngdrift_fmu, case):
    parameters = CASES[case]
    result = fmu_run(ngdrift_fmu, parameters, 30, 3600.0)
    reference = simulate_vector(DriftParameters(**parameters), result["time"])
    error = great_circle_angle(axis(result), reference) * RAD_TO_ARCSEC
    assert error.max() <= LIMIT_ARCSEC, f"{case}: max error {error.max():.2e} arcsec"
    mu, rho, sigma = axis_angles(reference)
    assert np.abs(result["mu"] - mu).max() < 1e-8
    assert np.abs(result["rho"] - rho).max() < 1e-8
    k0 = DriftParameters(**parameters).initial_axis()
    drift = great_circle_angle(reference, np.broadcast_to(k0, reference.shape))
    assert np.abs(result["drift_angle"] - drift).max() < 1e-8
    if np.hypot(reference[:, 0], reference[:, 1]).min() > 1e-3:
        # away from the poles sigma is defined throughout and continuous
        assert np.abs(result["sigma"] - sigma - (result["sigma"][0] - sigma[0])).max() < 1e-8
        assert result["sigma"][0] == pytest.approx(parameters.get("sigma0", 0.0), abs=1e-15)


@pytest.mark.parametrize("latitude_deg", [-90, -45, 0, 30, 90])
@pytest.mark.parametrize("rho0_deg", [0, 50, 180])
def test_fmu_matches_exact_m11_only_solution(ngdrift_fmu, latitude_deg, rho0_deg):
    parameters = dict(m11=0.05, m12=0.0, m21=0.0, m22=0.0, latitude=latitude_deg * DEG,
                      rho0=rho0_deg * DEG, sigma0=0.3)
    result = fmu_run(ngdrift_fmu, parameters, 30, 6 * 3600.0)
    exact = exact_m11_only(DriftParameters(**parameters), result["time"])
    error = great_circle_angle(axis(result), exact) * RAD_TO_ARCSEC
    assert error.max() <= LIMIT_ARCSEC, f"max error {error.max():.2e} arcsec"


def test_axis_stays_unit_and_sigma_is_continuous(ngdrift_fmu):
    result = fmu_run(ngdrift_fmu, CASES["mixed-signs"], 30, 600.0)
    assert np.linalg.norm(axis(result), axis=1) == pytest.approx(1.0, abs=1e-14)
    assert np.abs(np.diff(result["sigma"])).max() < 0.1
