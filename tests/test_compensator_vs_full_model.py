"""Every NGCompensator method against the full model, NGDrift, on unequal mixed-sign
coefficients at several latitudes and initial axes.

The twin tests (test_compensator_fmu.py, test_second_approximation_c.py) compare the C with
ngfmu.models.compensation, which shares its derivation; an error made in both (a wrong
O(m^2) term of the averaged rates, a swapped pair of coefficients) passes them, and it
passes every comparison with the full model on a case whose four coefficients are equal
(``3 m11 m22 + m12 m21`` and ``m11 m22 + 3 m12 m21`` are then the same number). Here the
truth is NGDrift, itself checked against scipy and the exact m11-only solution
(test_fmu_accuracy.py), on cases where every product of two coefficients differs:

* the error of each method over 30 days is within a limit measured on each case
  (:data:`MEASURED_30_DAYS`, 1.25 times the measured value plus 0.5 arcsec);
* for the coefficients epsilon * (m11, m12, m21, m22) the error over one day scales as
  epsilon^n, n = 1, 2, 3 for the first, the improved and the second approximation (over a
  span tau = O(1) the error is the first term a method leaves out: the O(m) periodic
  terms for the first, the O(m^2) rates and periodic terms for the improved, the O(m^3)
  ones for the second): a shared O(m^2) error of the averaged rates or of U2 shows as
  order 2 instead of 3. Measured on these cases between epsilon = 1/4 and 1/2:
  0.989-1.010, 1.977-2.038, 2.981-3.030 (between 1/2 and 1 the slopes of the improved
  method drift further, to 2.066); the window is 1.5 times the largest deviation.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from ngfmu.fmu.variables import DAY, RAD_TO_ARCSEC
from ngfmu.models.reference import great_circle_angle
from ngfmu.run.driver import FmuInstance

DEG = math.pi / 180
AXIS = ["k_x", "k_y", "k_z"]
HAT = ["k_hat_x", "k_hat_y", "k_hat_z"]
#: NGCompensator's method number, which is also the order of its error in the coefficients.
METHODS = {"first": 1, "improved": 2, "second": 3}

#: (m11, m12, m21, m22): unequal, mixed signs, every pairwise product distinct (so that a
#: swapped pair of products or coefficients changes the result). Size ~0.01 (the default
#: gyro), where the error orders are clean over one day.
SETS = {
    "A": (0.011, -0.006, 0.008, -0.013),
    "B": (-0.012, 0.005, 0.009, 0.006),
    "C": (0.007, 0.010, -0.012, -0.005),
}
LATITUDES_DEG = (-50, 20, 65)
#: (rho0 deg, sigma0 rad): northern, near-equatorial and southern initial axes.
AXES = ((35, 0.3), (70, 2.0), (125, -1.2))
CASES = [f"{s}{lat:+d}/{rho0}" for s, lat, (rho0, _) in
         itertools.product(SETS, LATITUDES_DEG, AXES)]

#: Max great-circle error (arcsec) over 30 days (hourly samples), first / improved / second,
#: measured on each case (NGDrift and NGCompensator at their default tolerance 1e-12).
MEASURED_30_DAYS: dict[str, tuple[float, float, float]] = {
    "A-50/35": (2677, 1422, 15.4),
    "A-50/70": (10790, 8303, 89.2),
    "A-50/125": (6806, 5723, 43.7),
    "A+20/35": (15188, 8911, 89.6),
    "A+20/70": (7026, 6956, 32.0),
    "A+20/125": (5985, 1407, 16.0),
    "A+65/35": (5718, 6646, 15.3),
    "A+65/70": (3937, 9570, 34.8),
    "A+65/125": (3029, 1739, 21.6),
    "B-50/35": (7976, 4410, 30.1),
    "B-50/70": (3545, 2678, 12.9),
    "B-50/125": (4702, 3851, 28.1),
    "B+20/35": (6113, 3351, 31.4),
    "B+20/70": (6166, 5239, 50.5),
    "B+20/125": (11508, 10197, 23.5),
    "B+65/35": (3198, 1907, 34.1),
    "B+65/70": (3183, 2743, 17.3),
    "B+65/125": (3553, 2172, 13.5),
    "C-50/35": (6713, 6179, 14.1),
    "C-50/70": (5735, 4853, 31.2),
    "C-50/125": (6512, 6024, 46.3),
    "C+20/35": (5215, 4938, 22.9),
    "C+20/70": (7767, 3235, 15.8),
    "C+20/125": (7155, 3254, 79.0),
    "C+65/35": (8178, 6471, 20.7),
    "C+65/70": (4613, 3773, 24.9),
    "C+65/125": (3547, 4353, 15.2),
}

ORDER_WINDOW = 0.06
ORDER_EPSILONS = (0.25, 0.5)
ORDER_DAYS = 1.0
ORDER_STEP = 600.0


def parameters(case: str, epsilon: float = 1.0) -> dict[str, float]:
    """NGDrift / NGCompensator parameters of ``case`` with the coefficients scaled by epsilon."""
    name, rest = case[0], case[1:]
    latitude_deg, rho0_deg = (int(x) for x in rest.split("/"))
    sigma0 = dict(AXES)[rho0_deg]
    coefficients = {n: epsilon * v for n, v in zip(("m11", "m12", "m21", "m22"), SETS[name],
                                                    strict=True)}
    return {**coefficients, "latitude": latitude_deg * DEG, "rho0": rho0_deg * DEG,
            "sigma0": sigma0}


@pytest.fixture(scope="module")
def instances(fmu_dir):
    with FmuInstance(fmu_dir / "NGDrift.fmu") as drift, \
            FmuInstance(fmu_dir / "NGCompensator.fmu") as compensator:
        yield drift, compensator


def errors(instances, case: str, method: str, epsilon: float, days: float,
           step: float) -> np.ndarray:
    """Great-circle angle (rad) between the method's prediction and NGDrift at each sample."""
    drift, compensator = instances
    p = parameters(case, epsilon)
    truth = drift.run(p, stop_time=days * DAY, output_interval=step, outputs=AXIS)
    prediction = compensator.run({**p, "method": METHODS[method]}, stop_time=days * DAY,
                                 output_interval=step, outputs=HAT)
    return great_circle_angle(np.column_stack([prediction[n] for n in HAT]),
                              np.column_stack([truth[n] for n in AXIS]))


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("case", CASES)
def test_error_over_30_days_as_measured(instances, case, method):
    measured = MEASURED_30_DAYS[case][METHODS[method] - 1]
    error = errors(instances, case, method, 1.0, 30.0, 3600.0).max() * RAD_TO_ARCSEC
    assert error <= 1.25 * measured + 0.5, f"{case} {method}: {error:.1f} arcsec"


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("case", CASES)
def test_error_order_in_the_coefficients(instances, case, method):
    small, large = (errors(instances, case, method, e, ORDER_DAYS, ORDER_STEP).max()
                    for e in ORDER_EPSILONS)
    order = math.log(large / small) / math.log(ORDER_EPSILONS[1] / ORDER_EPSILONS[0])
    assert order == pytest.approx(METHODS[method], abs=ORDER_WINDOW), f"{case} {method}"
