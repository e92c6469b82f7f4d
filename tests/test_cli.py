"""The ``ngfmu`` command line as a user runs it."""

from __future__ import annotations

import numpy as np

from ngfmu.cli import main
from ngfmu.fmu.variables import DAY


def test_simulate_writes_csv_and_plot(ngdrift_fmu, tmp_path, capsys):
    csv, png = tmp_path / "drift.csv", tmp_path / "drift.png"
    code = main(["simulate", "--fmu", str(ngdrift_fmu), "--days", "2", "--step-s", "3600",
                 "--csv", str(csv), "--plot", str(png)])
    assert code == 0
    assert "drift angle" in capsys.readouterr().out
    data = np.genfromtxt(csv, delimiter=",", names=True)
    assert data.dtype.names == ("time", "k_x", "k_y", "k_z", "mu", "rho", "sigma", "drift_angle")
    assert data["time"][-1] == 2 * DAY
    assert len(data) == 49
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert png.stat().st_size > 20_000


def test_simulate_rejects_bad_latitude_naming_it(ngdrift_fmu, capsys):
    code = main(["simulate", "--fmu", str(ngdrift_fmu), "--latitude-deg", "95"])
    assert code == 2
    err = capsys.readouterr().err
    assert "latitude" in err
    assert "valid range" in err


def test_simulate_without_fmu_says_build_first(tmp_path, capsys):
    assert main(["simulate", "--fmu", str(tmp_path / "missing.fmu")]) == 1
    assert "ngfmu build" in capsys.readouterr().err


def test_build_command_writes_fmu(tmp_path, capsys):
    assert main(["build", "--dist", str(tmp_path), "--model", "NGDrift"]) == 0
    assert (tmp_path / "NGDrift.fmu").is_file()
    assert "wrote" in capsys.readouterr().out


def test_montecarlo_command_writes_the_budget(fmu_dir, tmp_path, capsys):
    from pathlib import Path

    example = Path(__file__).resolve().parent.parent / "examples" / "montecarlo.toml"
    study = tmp_path / "study.toml"
    study.write_text(example.read_text().replace("days = 30.0", "days = 2.0")
                     .replace("batch_size = 500", "batch_size = 20"))
    code = main(["montecarlo", str(study), "--runs", "40", "--out", str(tmp_path / "mc"),
                 "--dist", str(fmu_dir), "--workers", "1", "--quiet"])
    assert code == 0
    assert "runs/s" in capsys.readouterr().out
    percentiles = np.genfromtxt(tmp_path / "mc" / "percentiles.csv", delimiter=",", names=True)
    assert len(percentiles) == 49
    assert (percentiles["p50_arcsec"] <= percentiles["p95_arcsec"]).all()
    assert len(np.genfromtxt(tmp_path / "mc" / "summary.csv", delimiter=",", names=True)) == 40
