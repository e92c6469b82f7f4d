"""Shared fixtures: the FMUs are built once per test session from the working tree."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from filelock import FileLock

from ngfmu.fmu.build import build_all


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A folder with every FMU of the project, freshly built (without the win64 and
    darwin64 cross-builds when NGFMU_TEST_CROSS=0, as tools/mutate.py runs the tests;
    only the comma-separated models of NGFMU_TEST_MODELS when it is set, as tools/mutate.py
    does for a selection that needs no others).

    Under pytest-xdist the workers share one build: the first to come builds it under a
    file lock in the run's common temporary folder, the others wait and reuse it."""
    models = os.environ.get("NGFMU_TEST_MODELS")

    def build(dist: Path) -> None:
        build_all(dist, models=models.split(",") if models else None,
                  cross=os.environ.get("NGFMU_TEST_CROSS", "1") != "0")

    if not os.environ.get("PYTEST_XDIST_WORKER"):
        dist = tmp_path_factory.mktemp("dist")
        build(dist)
        return dist
    shared = tmp_path_factory.getbasetemp().parent / "dist"
    with FileLock(str(shared) + ".lock"):
        done = shared / ".built"
        if not done.is_file():
            shared.mkdir(exist_ok=True)
            build(shared)
            done.touch()
    return shared


@pytest.fixture(scope="session")
def ngdrift_fmu(fmu_dir: Path) -> Path:
    """The NGDrift FMU built for this session."""
    return fmu_dir / "NGDrift.fmu"
