"""The system on a moving base: NGVehicle -> NGDrift -> NGCompensator on every engine, and
a recorded trajectory in place of NGVehicle."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
import zipfile
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from ngfmu.cli import main
from ngfmu.fmu.container import container_description
from ngfmu.fmu.variables import DAY, PREDICTION, RAD_TO_ARCSEC
from ngfmu.models.vehicle import Route, normal_gravity
from ngfmu.reports import moving
from ngfmu.run import system
from ngfmu.run.driver import FmuInstance
from ngfmu.run.scenario import ScenarioError, Track, load_scenario, scenario_from_dict
from ngfmu.run.trajectory import TrackSource

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"

ROUTE = {"vehicle": {"latitude_deg": -20.0, "longitude_deg": 170.0, "manoeuvre_s": 300.0,
                     "leg": [{"heading_deg": 75.0, "speed_kn": 25.0, "hours": 1.0},
                             {"heading_deg": 200.0, "speed_kn": 15.0, "hours": 2.0}]},
         "run": {"days": 0.125, "step_s": 10.0}}
"""A short route: a leg, a turn of 125 deg over 300 s, a second leg, the stop."""


def _record(scenario, fmu_dir: Path) -> np.ndarray:
    """NGVehicle's route point (time, latitude, longitude, height), f, f', f'' and heading at
    every communication point of ``scenario``."""
    rows = []
    with FmuInstance(fmu_dir / "NGVehicle.fmu") as fmu:
        source = system._RouteSource(fmu, scenario)
        times = scenario.times
        for i, t in enumerate(times):
            force, _, track = source.sample(t, 2)
            height = fmu.slave.getReal(fmu.value_references(["height"]))[0]
            rows.append((t, track[0], track[1], height, *force.ravel(), track[2]))
            if i + 1 < len(times):
                source.advance(t, times[i + 1] - t)
    return np.array(rows)


def test_a_recorded_track_gives_the_specific_force_of_ngvehicle(fmu_dir):
    """Record NGVehicle's route every 10 s, feed it back as a trajectory: the splined track's
    f, f', f'' (ngfmu.models.vehicle, from positions only) agree with NGVehicle's exact ones
    away from the manoeuvres (where the route's acceleration has a kink the quintic spline
    rounds off), and the heading from the splined velocity with NGVehicle's."""
    scenario = scenario_from_dict(ROUTE)
    rows = _record(scenario, fmu_dir)
    track = Track(Path("recorded.csv"), rows[:, 0], np.degrees(rows[:, 1]),
                  np.degrees(rows[:, 2]), rows[:, 3])
    source = TrackSource(replace(scenario, vehicle=replace(scenario.vehicle, track=track)))
    worst = np.zeros(3)
    worst_heading = 0.0
    for row in rows[::7]:
        t = row[0]
        force, nav, (latitude, longitude, heading) = source.sample(t, 2)
        assert nav == [latitude, longitude]
        assert latitude == pytest.approx(row[1], abs=1e-12)
        assert longitude == pytest.approx(row[2], abs=1e-12)
        exact = row[4:13].reshape(3, 3)
        error = np.linalg.norm(force - exact, axis=1) / np.linalg.norm(exact[0])
        if 4000.0 < t < 7000.0:  # on the second leg, away from its manoeuvre
            worst = np.maximum(worst, error)
            worst_heading = max(worst_heading, abs(heading - row[13]))
        assert error[0] < 3e-4  # at the manoeuvres (observed 1.5e-4)
    assert worst[0] < 1e-8  # observed 1.1e-9
    assert worst[1] < 1e-8  # observed 4.9e-10 (per s)
    assert worst[2] < 1e-8  # observed 2.4e-10 (per s^2)
    assert worst_heading < 1e-6
    assert source.sample(0.0, 0)[0].shape == (1, 3)


def test_moving_base_links_and_columns():
    moving = load_scenario(EXAMPLES / "ship.toml")
    fixed = scenario_from_dict({})
    assert system.result_columns(fixed) == system.COLUMNS
    assert system.result_columns(moving) == (*system.COLUMNS, "latitude", "longitude", "heading")
    assert system.system_links(fixed) == tuple(
        ("NGDrift", f"k_meas_{a}", "NGCompensator", f"k_meas_{a}") for a in "xyz")
    links = set(system.system_links(moving))
    assert links == {*system.system_links(fixed),
                     *(("NGVehicle", f"f_{a}", "NGDrift", f"f_{a}") for a in "xyz"),
                     *(("NGVehicle", f"f_{a}", "NGCompensator", f"f_{a}") for a in "xyz"),
                     ("NGVehicle", "latitude", "NGCompensator", "nav_latitude"),
                     ("NGVehicle", "longitude", "NGCompensator", "nav_longitude")}
    assert [spec.identifier for spec in system.container_parts(moving)] == [
        "NGDrift", "NGCompensator", "NGVehicle"]
    assert [spec.identifier for spec in system.container_parts(fixed)] == [
        "NGDrift", "NGCompensator"]
    start = system.container_start_values(moving)
    assert start["NGVehicle.leg2_heading"] == pytest.approx(math.radians(90.0), rel=1e-15)
    assert start["NGVehicle.heave1_period"] == 9.0


def test_container_description_of_the_moving_system():
    moving = load_scenario(EXAMPLES / "ship.toml")
    description = container_description(600.0, system.container_parts(moving),
                                        system.system_links(moving))
    assert description["fmu"] == ["NGDrift.fmu", "NGCompensator.fmu", "NGVehicle.fmu"]
    assert ["NGVehicle.fmu", "f_x", "NGDrift.fmu", "f_x"] in description["link"]
    assert ["NGVehicle.fmu", "longitude", "NGCompensator.fmu", "nav_longitude"] in \
        description["link"]
    assert len(description["link"]) == 11
    assert ["NGVehicle.fmu", "heading", "NGVehicle.heading"] in description["output"]
    # the fixed-base container is today's
    assert container_description(600.0) == container_description(
        600.0, system.container_parts(scenario_from_dict({})),
        system.system_links(scenario_from_dict({})))


def _ssd(path: Path) -> ET.Element:
    with zipfile.ZipFile(path) as archive:
        return ET.fromstring(archive.read("SystemStructure.ssd"))


def test_ssp_of_the_moving_system_wires_three_components(fmu_dir, tmp_path):
    ns = {"ssd": system.SSD_NS}
    moving = load_scenario(EXAMPLES / "ship.toml")
    root = _ssd(system.write_ssp(moving, fmu_dir, tmp_path / "moving.ssp"))
    components = root.findall(".//ssd:Component", ns)
    assert [c.get("name") for c in components] == ["NGVehicle", "NGDrift", "NGCompensator"]
    connections = {(c.get("startElement"), c.get("startConnector"), c.get("endElement"),
                    c.get("endConnector")) for c in root.findall(".//ssd:Connection", ns)}
    assert connections == set(system.system_links(moving))
    # every input connector is connected (fmpy's master sets each input connector)
    for component in components:
        inputs = {c.get("name") for c in component.findall(".//ssd:Connector", ns)
                  if c.get("kind") == "input"}
        assert inputs == {end for _, _, model, end in connections
                          if model == component.get("name")}
    with zipfile.ZipFile(tmp_path / "moving.ssp") as archive:
        assert "resources/NGVehicle.fmu" in archive.namelist()


@pytest.mark.parametrize(("engine", "message"), [
    ("coupled", "[run] engine = 'coupled' runs the gyro on a fixed base only; a [vehicle] "
     "runs on engine = driver | ssp | container"),
    ("osp", "[run] engine = 'osp' runs the gyro on a fixed base only"),
])
def test_engines_without_a_vehicle_refuse_a_moving_scenario(engine, message):
    scenario = replace(load_scenario(EXAMPLES / "aircraft.toml"), engine=engine)
    with pytest.raises(ScenarioError) as error:
        system.check_engine(scenario)
    assert message in str(error.value)


def test_a_recorded_trajectory_runs_on_the_driver_only(tmp_path):
    rows = ["time,latitude_deg,longitude_deg,height_m"]
    rows += [f"{60 * i},{45 + 1e-4 * i},{-3e-4 * i},0" for i in range(12)]
    (tmp_path / "track.csv").write_text("\n".join(rows) + "\n")
    (tmp_path / "s.toml").write_text("[vehicle]\ntrajectory = 'track.csv'\n"
                                     "[run]\ndays = 0.005\nstep_s = 60\nengine = 'ssp'\n")
    scenario = load_scenario(tmp_path / "s.toml")
    with pytest.raises(ScenarioError, match=r"a recorded \[vehicle\] trajectory feeds the FMUs "
                       "from Python; it runs on engine = 'driver'"):
        system.check_engine(scenario)
    system.check_engine(replace(scenario, engine="driver"))


# --------------------------------------------------------------------------- runs

SHIP = load_scenario(EXAMPLES / "ship.toml")
SHORT_SHIP = replace(SHIP, days=864.0 / DAY, step_s=1.0)
"""The ship in its sea for 864 s at 1 s steps."""


@pytest.fixture(scope="module")
def ship_runs(fmu_dir) -> dict[str, np.ndarray]:
    runs = {engine: system.run_engine(replace(SHORT_SHIP, engine=engine), fmu_dir)
            for engine in system.MOVING_ENGINES if engine != "driver"}
    runs["held"] = system.run_driver(SHORT_SHIP, fmu_dir, input_derivatives=0)
    runs["driver"] = system.run_driver(SHORT_SHIP, fmu_dir)
    runs["fine"] = system.run_driver(replace(SHORT_SHIP, step_s=0.125), fmu_dir)
    return runs


@pytest.mark.parametrize("engine", ["ssp", "container"])
def test_engines_run_the_ship_as_the_driver_with_held_inputs(ship_runs, engine):
    """ssp and container pass no derivatives: over each step NGDrift and NGCompensator see
    NGVehicle's outputs of the start of the step, as the driver with held inputs."""
    result, held = ship_runs[engine], ship_runs["held"]
    assert result.dtype.names == system.MOVING_COLUMNS
    np.testing.assert_array_equal(result["time"], held["time"])
    for name in system.MOVING_COLUMNS:
        difference = np.max(np.abs(result[name] - held[name]))
        assert difference <= 1e-14, (engine, name, difference)


def test_input_derivatives_bring_the_drift_to_the_continuous_force(ship_runs):
    """At 1 s steps in a 9-13 s sea, f held over each step leaves NGDrift 0.019 arcsec
    from the run at 0.125 s after 864 s; its first and second derivatives bring it to
    2.7e-4 arcsec."""
    def error(run: np.ndarray) -> float:
        fine = ship_runs["fine"][::8]
        np.testing.assert_array_equal(fine["time"], run["time"])
        return float(np.max(system.great_circle_angle(
            np.column_stack([run[n] for n in system.AXIS]),
            np.column_stack([fine[n] for n in system.AXIS])))) * RAD_TO_ARCSEC

    held, derivatives = error(ship_runs["held"]), error(ship_runs["driver"])
    assert held > 5e-3
    assert derivatives < held / 30


def test_numerical_gets_the_input_derivatives_on_the_driver_only(fmu_dir):
    """The driver passes f's derivatives to NGCompensator too: its numerical is then NGDrift
    fed the same (residual 0), where a held f would lag NGDrift's quadratic one. ssp and
    container pass none: their numerical is the driver's with held inputs."""
    numerical = replace(SHORT_SHIP, method="numerical")
    driven = system.run_driver(numerical, fmu_dir)
    held = system.run_driver(numerical, fmu_dir, input_derivatives=0)
    assert float(np.max(driven["residual"])) * RAD_TO_ARCSEC < 1e-9
    lag = np.max(system.great_circle_angle(
        np.column_stack([driven[n] for n in system.AXIS]),
        np.column_stack([held[n] for n in PREDICTION]))) * RAD_TO_ARCSEC
    assert lag > 5e-3, lag
    for engine in ("ssp", "container"):
        result = system.run_engine(replace(numerical, engine=engine), fmu_dir)
        for name in PREDICTION:
            assert np.max(np.abs(result[name] - held[name])) <= 1e-14, (engine, name)


def test_the_result_carries_the_route_of_the_twin(ship_runs):
    """latitude, longitude and heading in the result are NGVehicle's route point, as the
    independent twin (ngfmu.models.vehicle.Route) integrates it."""
    result = ship_runs["driver"]
    route = Route(SHORT_SHIP.vehicle.model())
    for row in result[::20]:
        latitude, longitude = route.position(float(row["time"]))
        assert row["latitude"] == pytest.approx(latitude, abs=1e-10)
        assert row["longitude"] == pytest.approx(longitude, abs=1e-10)
        assert row["heading"] == pytest.approx(route.heading(float(row["time"])) % (2 * math.pi),
                                               abs=1e-12)
    assert result["latitude"][-1] > result["latitude"][0]  # north-east, at 20 kn


def test_a_vehicle_at_rest_reproduces_the_fixed_base(fmu_dir):
    """At rest at height 0 with g_ref = gamma(phi, 0), the moving base is the fixed base:
    with second-order input derivatives at 10 s steps, to 1e-6 arcsec over a day."""
    latitude = 37.5
    moving = scenario_from_dict({
        "vehicle": {"latitude_deg": latitude, "longitude_deg": -122.0},
        "gyro": {"m11": 0.012, "m12": -0.007, "m21": 0.009, "m22": 0.011,
                 "g_ref": normal_gravity(math.radians(latitude), 0.0)},
        "compensator": {"method": "numerical"},
        "run": {"days": 1.0, "step_s": 10.0}})
    fixed = replace(moving, vehicle=None, g_ref=None)
    on_the_move = system.run_driver(moving, fmu_dir)
    at_the_site = system.run_driver(replace(fixed, step_s=600.0), fmu_dir)
    k = np.column_stack([on_the_move[n] for n in system.AXIS])[::60]
    k_fixed = np.column_stack([at_the_site[n] for n in system.AXIS])
    np.testing.assert_array_equal(on_the_move["time"][::60], at_the_site["time"])
    assert np.max(system.great_circle_angle(k, k_fixed)) * RAD_TO_ARCSEC < 1e-6
    assert np.all(on_the_move["latitude"] == pytest.approx(math.radians(latitude), abs=1e-15))


def test_a_recorded_trajectory_drives_the_gyro_as_ngvehicle(fmu_dir, tmp_path):
    """NGVehicle's route, recorded every 10 s into a CSV, splined and fed through the
    driver: the gyro's axis as with NGVehicle itself."""
    route = scenario_from_dict({
        "vehicle": {"latitude_deg": 52.0, "longitude_deg": 4.0,
                    "leg": [{"heading_deg": 250.0, "speed_kn": 22.0, "hours": 3.0}]},
        "run": {"days": 0.1, "step_s": 10.0}})
    rows = _record(route, fmu_dir)
    lines = ["time_s,latitude_deg,longitude_deg,height_m"]
    lines += [",".join(repr(float(x)) for x in (r[0], math.degrees(r[1]), math.degrees(r[2]), r[3]))
              for r in rows]
    (tmp_path / "voyage.csv").write_text("\n".join(lines) + "\n")
    (tmp_path / "voyage.toml").write_text("[vehicle]\ntrajectory = 'voyage.csv'\n"
                                          "[run]\ndays = 0.1\nstep_s = 10.0\n")
    recorded = system.run_driver(load_scenario(tmp_path / "voyage.toml"), fmu_dir)
    driven = system.run_driver(route, fmu_dir)
    for name in ("latitude", "longitude", "heading"):
        np.testing.assert_allclose(recorded[name], driven[name], rtol=0, atol=1e-9)
    k = np.column_stack([recorded[n] for n in system.AXIS])
    k_route = np.column_stack([driven[n] for n in system.AXIS])
    assert np.max(system.great_circle_angle(k, k_route)) * RAD_TO_ARCSEC < 1e-6


def test_system_command_writes_the_vehicle_columns(fmu_dir, tmp_path, capsys):
    text = (EXAMPLES / "aircraft.toml").read_text().replace("days = 0.25", "days = 0.02")
    (tmp_path / "aircraft.toml").write_text(text)
    assert main(["system", str(tmp_path / "aircraft.toml"), "--dist", str(fmu_dir),
                 "--out", str(tmp_path / "out"), "--quiet"]) == 0
    assert "aircraft: engine driver" in capsys.readouterr().out
    csv = (tmp_path / "out" / "results.csv").read_text().splitlines()
    assert csv[0] == ("time_s,k_x,k_y,k_z,k_hat_x,k_hat_y,k_hat_z,residual_rad,latitude_rad,"
                      "longitude_rad,heading_rad")
    last = [float(x) for x in csv[-1].split(",")]
    assert last[0] == 0.02 * DAY
    assert last[-1] == pytest.approx(math.radians(100.0), abs=1e-12)  # still on leg 1
    assert last[-2] > math.radians(8.57 + 3.0)  # 400 km east of Frankfurt


def test_the_step_measurement_shows_the_orders(fmu_dir):
    """ngfmu step's measurement on 1800 s of the ship's sea: the error of NGDrift falls at
    about the first order of the step with f held, the third with second derivatives."""
    with_derivatives, held, own = moving.needed_step(
        SHIP, fmu_dir, days=1800.0 / DAY, reference_step_s=0.25, steps_s=(0.5, 2.0, 4.0, 10.0),
        held_steps_s=(2.0, 4.0, 10.0))
    assert with_derivatives.order > 2.5
    assert 0.7 < held.order < 1.5
    # the reference's check run at twice its step is the 0.5 s measurement, not run again
    assert with_derivatives.errors_arcsec[0] == own
    assert own < min(with_derivatives.errors_arcsec[1:]) / 4
    assert held.steps_s == (2.0, 4.0, 10.0)
    assert list(held.errors_arcsec) == sorted(held.errors_arcsec)
    assert with_derivatives.estimated_s > held.estimated_s
    table = moving.step_table([with_derivatives, held])
    assert table[2].startswith("| 0.5 | ")
    assert table[2].endswith(" | \u2013 | \u2013 |")  # not measured with f held
    assert len(table) == 2 + 4


def test_step_command_refuses_a_fixed_base(fmu_dir, tmp_path, capsys):
    (tmp_path / "fixed.toml").write_text("[site]\nlatitude_deg = 10\n")
    assert main(["step", str(tmp_path / "fixed.toml"), "--dist", str(fmu_dir)]) == 2
    assert "no [vehicle]" in capsys.readouterr().err


def test_the_moving_check_measures_each_method_on_the_move(fmu_dir, tmp_path):
    """The paper's check on 432 s of each example: the cases and their methods, with the
    fixed base's errors those of a separate fixed-base run, the full model as a method
    (numerical) close to NGDrift on the move at short steps and exact on the fixed base,
    and the first approximation the worst."""
    cases = moving.moving_check(fmu_dir, tmp_path, days=432.0 / DAY)
    assert [c.label for c in cases["ship"]] == [
        "ship in its sea, first 0.12 h", "ship, calm sea, first 0.12 h",
        "fixed base, first 0.12 h", "ship, calm sea, 0.12 h",
        "fixed base at the ship's start, 0.12 h"]
    for png in ("fig7.png", "fig8.png"):
        assert (tmp_path / png).stat().st_size > 30_000
    for runs in cases.values():
        for case in runs:
            assert list(case.errors) == list(moving.MOVING_METHODS)
            first = case.worst_arcsec("first")
            assert all(first > case.worst_arcsec(m) for m in ("improved", "second"))
            if not case.scenario.moving:
                assert case.worst_arcsec("numerical") == 0.0
            elif case.scenario.step_s <= moving.SEA_STEP_S:
                # NGCompensator holds f over the step (no input derivatives), NGDrift
                # does not: at 0.5 s they stay close; at 60 s they part (README)
                assert case.worst_arcsec("numerical") < 0.05
    fixed = cases["ship"][-1]
    alone = system.run_driver(replace(fixed.scenario, method="second"), fmu_dir)
    np.testing.assert_array_equal(alone["residual"], fixed.errors["second"])
    lines = moving.report_lines(cases)
    assert lines[0].startswith("## On a moving base")
    assert any(line.startswith("| aircraft | ") for line in lines)
