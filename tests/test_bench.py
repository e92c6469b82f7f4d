"""The benchmark drivers build and run; they measure, the tests only check what they compute."""

from __future__ import annotations

from ngfmu.bench import fmi_overhead


def test_fmi_overhead_driver_agrees_with_bare_loop():
    rows = fmi_overhead(repeats=1)
    assert [row["step_s"] for row in rows] == [1.0, 60.0, 3600.0]
    for row in rows:
        assert row["max_diff"] == 0.0  # the FMI layer adds no numerical difference
        assert row["steps"] * row["step_s"] == 30 * 86400
        assert row["bare_s"] > 0
        assert row["fmi_s"] > 0


def test_compensator_cost_driver_runs_every_method():
    from ngfmu.bench import compensator_costs

    rows = {int(row["method"]): row for row in compensator_costs(repeats=1)}
    assert sorted(rows) == [1, 2, 3, 4]
    assert rows[4]["max_angle_to_4"] == 0.0
    assert rows[3]["max_angle_to_4"] < 1e-3  # second order tracks the full model
    assert all(row["outputs"] == 720 and row["ns_per_output"] > 0 for row in rows.values())
