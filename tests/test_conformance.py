"""Third-party checkers find nothing wrong with the FMUs."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from fmpy.validation import validate_fmu

from ngfmu.fmu.variables import MODELS

EDITIONS = {"2.0": "", "3.0": "fmi3/"}
"""Where each FMI edition of an FMU is, relative to the dist folder."""


@pytest.mark.parametrize("edition", sorted(EDITIONS))
@pytest.mark.parametrize("model", sorted(MODELS))
def test_fmpy_validate_reports_nothing(fmu_dir, model, edition):
    assert validate_fmu(str(fmu_dir / f"{EDITIONS[edition]}{model}.fmu")) == []


@pytest.mark.parametrize("edition", sorted(EDITIONS))
@pytest.mark.parametrize("model", sorted(MODELS))
def test_fmutool_check_passes(fmu_dir, model, edition):
    fmutool = shutil.which("fmutool") or str(Path(sys.executable).parent / "fmutool")
    fmu = fmu_dir / f"{EDITIONS[edition]}{model}.fmu"
    result = subprocess.run([fmutool, "-input", str(fmu), "-check"],
                            capture_output=True, text=True, timeout=120, check=False)
    output = result.stdout + result.stderr
    assert result.returncode == 0, output
    assert f"seems to be compliant with FMI-{edition}" in output, output
    assert "No semantic error" in output, output
    assert "ERROR" not in output, output
    assert "WARNING" not in output.upper().replace("WARNINGS", ""), output
