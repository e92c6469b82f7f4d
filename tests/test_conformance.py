"""Third-party checkers find nothing wrong with the FMUs."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from fmpy.validation import validate_fmu

from ngfmu.fmu.variables import MODELS


@pytest.mark.parametrize("model", sorted(MODELS))
def test_fmpy_validate_reports_nothing(fmu_dir, model):
    assert validate_fmu(str(fmu_dir / f"{model}.fmu")) == []


@pytest.mark.parametrize("model", sorted(MODELS))
def test_fmutool_check_passes(fmu_dir, model):
    fmutool = shutil.which("fmutool") or str(Path(sys.executable).parent / "fmutool")
    result = subprocess.run([fmutool, "-input", str(fmu_dir / f"{model}.fmu"), "-check"],
                            capture_output=True, text=True, timeout=120, check=False)
    output = result.stdout + result.stderr
    assert result.returncode == 0, output
    assert "seems to be compliant with FMI-2.0" in output, output
    assert "No semantic error" in output, output
    assert "ERROR" not in output, output
    assert "WARNING" not in output.upper().replace("WARNINGS", ""), output
