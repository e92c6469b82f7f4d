"""The benchmark drivers build and run; they measure, the tests only check what they compute."""

from __future__ import annotations

from ngfmu.fmu.variables import RAD_TO_ARCSEC
from ngfmu.reports.bench import fmi_overhead

#: rad: the largest angle of methods 1, 2, 3 to the full model over the benchmark's 30 days
#: (all four coefficients 0.01, latitude 45 deg, rho0 50 deg), as measured.
MEASURED_ANGLE_TO_4 = {1: 1.01e-2, 2: 5.69e-3, 3: 5.32e-5}


def test_fmi_overhead_driver_agrees_with_bare_loop():
    rows = fmi_overhead(repeats=1)
    assert [row["step_s"] for row in rows] == [1.0, 60.0, 3600.0]
    for row in rows:
        assert row["max_diff"] == 0.0  # the FMI layer adds no numerical difference
        assert row["steps"] * row["step_s"] == 30 * 86400
        assert row["bare_s"] > 0
        assert row["fmi_s"] > 0


def test_compensator_cost_driver_runs_every_method():
    from ngfmu.reports.bench import compensator_costs

    rows = {int(row["method"]): row for row in compensator_costs(repeats=1)}
    assert sorted(rows) == [1, 2, 3, 4]
    assert rows[4]["max_angle_to_4"] == 0.0
    for method, measured in MEASURED_ANGLE_TO_4.items():  # each tracks the full model
        assert rows[method]["max_angle_to_4"] <= 1.25 * measured + 0.5 / RAD_TO_ARCSEC
    assert all(row["outputs"] == 720 and row["ns_per_output"] > 0 for row in rows.values())


def test_compensator_numpy_costs_cover_methods_1_to_3():
    from ngfmu.reports.bench import compensator_numpy_costs

    rows = compensator_numpy_costs(repeats=1)
    assert [int(row["method"]) for row in rows] == [1, 2, 3]
    assert all(row["outputs"] == 720 and row["ns_per_output"] > 0 for row in rows)


def test_fmpy_vs_driver_runs_both(ngdrift_fmu):
    from ngfmu.reports.bench import fmpy_vs_driver, format_table

    row = fmpy_vs_driver(ngdrift_fmu, days=2.0, repeats=1)
    assert row["outputs"] == 49
    assert row["fmpy_s"] > 0
    assert row["driver_s"] > 0
    assert row["ratio"] > 0
    assert row["max_diff"] < 1e-9  # the same FMU, the same run
    table = format_table({"benchmark": "b", "speedup": 1.0,
                          "fmu": {"name": "f", "tolerance": 1e-9, "error_arcsec": 0.0,
                                  "seconds": 1.0},
                          "scipy": {"name": "s", "tolerance": 1e-9, "error_arcsec": 0.0,
                                    "seconds": 1.0},
                          "compensator_costs": [{"method": 1.0, "ns_per_output": 10.0,
                                                 "init_us": 1.0}],
                          "compensator_numpy_costs": [{"method": 1.0, "ns_per_output": 20.0}],
                          "fmpy_vs_driver": row})
    assert "numpy/C" in table
    assert "2.00" in table
    assert "fmpy.simulate_fmu" in table


def test_c_peers_meet_every_target_and_the_fmu_path_is_the_propagator():
    from ngfmu.reports.bench import PEER_METHODS, c_peers, format_peers

    result = c_peers(repeats=1)
    rows = result["rows"]
    targets = sorted({row["target"] for row in rows}, reverse=True)
    assert targets == [1e-3, 1e-5, 1e-7]
    methods = {row["method"] for row in rows}
    expected = set(PEER_METHODS)
    for name, prefix in (("gsl", "gsl_"), ("cvode", "cvode_")):
        if name in result["skipped"]:
            expected -= {m for m in expected if m.startswith(prefix)}
    assert methods == expected
    # the reference is checked by an independent integrator when GSL is there
    if "gsl" not in result["skipped"]:
        assert result["reference_check"] < 1e-8
    for target in targets:
        here = {row["method"]: row for row in rows if row["target"] == target}
        for row in here.values():
            if not row.get("missed"):
                assert row["error"] <= target
                assert row["us"] > 0
        # the FMU calls the propagator: the same tolerance, the same error to the digit; the
        # propagator's Taylor integrator calls no drift_rhs (the floor counts the others)
        for key in ("tol", "error"):
            assert here["fmu_k"][key] == here["propagator"][key]
        assert here["propagator"]["rhs"] == 0
        assert here["dop853"]["rhs"] > 0
        floor = result["floors"][target]
        assert floor["rhs"] == min(row["rhs"] for row in here.values()
                                   if not row.get("missed") and row["rhs"] > 0)
    table = format_peers(result)
    assert "accuracy target 1e-05 arcsec" in table
    assert "floor" in table
    # what the field costs with six harmonics and on a moving base, beside the plain one
    assert result["rhs6_ns"] > 0
    assert result["rhs_moving_ns"] > 0
    assert "six harmonics on a moving base" in table
