"""Bounded results of long runs: chunked CSV, the decimated copy for plots, the plots."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ngfmu.plots import figures, sphere
from ngfmu.run.stream import CsvWriter, Decimator, column_name
from ngfmu.units import DAY


def _rows(n: int) -> np.ndarray:
    rows = np.empty(n, dtype=[("time", float), ("value", float)])
    rows["time"] = np.arange(n, dtype=float)
    rows["value"] = np.sin(np.arange(n) * 0.37) * (1 + np.arange(n) % 7)
    return rows


@pytest.mark.parametrize(("total", "chunk"), [(100_003, 997), (5, 2), (4000, 4000)])
def test_decimator_keeps_ends_and_extremes_within_its_bound(total, chunk):
    rows = _rows(total)
    decimator = Decimator(total, key="value", buckets=500)
    for start in range(0, total, chunk):
        decimator.add(rows[start : start + chunk])
    kept = decimator.result()
    assert len(kept) <= 3 * 500 + 3
    assert np.all(np.diff(kept["time"]) > 0)
    assert kept["time"][0] == 0
    assert kept["time"][-1] == total - 1
    assert rows["value"].max() in kept["value"]
    assert rows["value"].min() in kept["value"]
    # the envelope of every bucket survives: each bucket's extremes are kept
    stride = decimator.stride
    for b in range(0, total, stride * 37):
        bucket = rows["value"][b : b + stride]
        assert bucket.max() in kept["value"]
        assert bucket.min() in kept["value"]
    if total <= 500:
        np.testing.assert_array_equal(kept, rows)


def test_csv_writer_headers_carry_units_and_values_round_trip(tmp_path):
    rows = _rows(1001)
    with CsvWriter(tmp_path / "x.csv", ("time", "value"), {"time": "s", "value": "rad"}) as w:
        w.write(rows[:400])
        w.write(rows[400:])
    assert (tmp_path / "x.csv").read_text().splitlines()[0] == "time_s,value_rad"
    back = np.genfromtxt(tmp_path / "x.csv", delimiter=",", names=True)
    np.testing.assert_array_equal(back["value_rad"], rows["value"])
    assert column_name("mu", "1") == "mu"
    assert column_name("rate", "rad/s") == "rate_rad_per_s"


def test_angle_and_time_units_follow_the_data():
    assert sphere.angle_unit(math.radians(1 / 3600)).name == "arcsec"
    assert sphere.angle_unit(math.radians(10 / 60)).name == "arcmin"
    assert sphere.angle_unit(math.radians(4.0)).name == "deg"
    assert sphere.time_unit(DAY)[1] == "hours"
    assert sphere.time_unit(30 * DAY)[1] == "days"
    assert sphere.time_unit(36500 * DAY)[1] == "years"


def _track(rho: np.ndarray, sigma: np.ndarray) -> np.ndarray:
    return sphere.sphere_point(rho, sigma)


@pytest.mark.parametrize("case", ["tiny", "pole", "many_turns"])
def test_trajectory_plot_of_hard_tracks(tmp_path, case):
    t = np.linspace(0.0, 1.0, 2000)
    if case == "tiny":  # one arc-second of drift
        k = _track(math.radians(50) + 2e-6 * t, 3e-6 * t)
    elif case == "pole":  # spirals into the north pole
        k = _track(math.radians(50) * (1 - t) + 1e-4, 40 * t)
    else:  # turns round the pole 3000 times at rho = 40 deg
        k = _track(np.full_like(t, math.radians(40)), 2 * math.pi * 3000 * t)
    drift = np.arccos(np.clip(k @ k[0], -1, 1))
    path = figures.plot_axis_trajectory(t * 100 * DAY, k, drift, tmp_path / "p.png", case)
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_sigma_is_wrapped_with_breaks_at_the_seam():
    sigma = np.radians(np.array([170.0, 179.0, 181.0, 190.0, 539.0, 541.0]))
    x, y = sphere._break_wraps(np.degrees(sigma), np.arange(6.0))
    assert np.nanmax(x) < 180
    assert np.nanmin(x) >= -180
    assert np.isnan(x).sum() == 3
    assert np.isnan(y).sum() == 3
