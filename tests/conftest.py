"""Shared fixtures: the FMUs are built once per test session from the working tree."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from ngfmu.fmu.build import build_all


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A folder with every FMU of the project, freshly built (without the win64 and
    darwin64 cross-builds when NGFMU_TEST_CROSS=0, as tools/mutate.py runs the tests;
    only the comma-separated models of NGFMU_TEST_MODELS when it is set, as tools/mutate.py
    does for a selection that needs no others)."""
    dist = tmp_path_factory.mktemp("dist")
    models = os.environ.get("NGFMU_TEST_MODELS")
    build_all(dist, models=models.split(",") if models else None,
              cross=os.environ.get("NGFMU_TEST_CROSS", "1") != "0")
    return dist


@pytest.fixture(scope="session")
def ngdrift_fmu(fmu_dir: Path) -> Path:
    """The NGDrift FMU built for this session."""
    return fmu_dir / "NGDrift.fmu"
