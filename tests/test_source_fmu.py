"""The sources/ folder rebuilds the binary with fmpy's compile route."""

from __future__ import annotations

import shutil
import zipfile

import numpy as np
import pytest
from fmpy.build import build_platform_binary

from ngfmu.fmu.variables import DAY
from ngfmu.run.driver import FmuInstance

PARAMETERS = {
    "NGDrift": {"m11": 0.02, "m22": -0.03, "rho0": 0.4},
    # a composite: its parts' glue in sources/<Part>/, listed with their folder
    "NGSystem": {"NGDrift.m11": 0.02, "NGDrift.m22": -0.03, "NGCompensator.m11": 0.019,
                 "NGCompensator.method": 4},
}


@pytest.mark.skipif(shutil.which("cmake") is None, reason="fmpy compiles source FMUs with cmake")
@pytest.mark.parametrize("model", sorted(PARAMETERS))
def test_source_fmu_rebuilds_and_gives_same_results(fmu_dir, tmp_path, model):
    fmu = fmu_dir / f"{model}.fmu"
    unzipped = tmp_path / model
    with zipfile.ZipFile(fmu) as archive:
        archive.extractall(unzipped)
    shutil.rmtree(unzipped / "binaries")
    (tmp_path / "cmake").mkdir()
    build_platform_binary(unzipped.resolve(), build_dir=tmp_path / "cmake")
    rebuilt = tmp_path / "rebuilt.fmu"
    shutil.make_archive(str(rebuilt.with_suffix("")), "zip", unzipped)
    rebuilt.with_suffix(".zip").rename(rebuilt)
    parameters = PARAMETERS[model]
    results = []
    for path in (fmu, rebuilt):
        with FmuInstance(path) as inst:
            r = inst.run(parameters, stop_time=30 * DAY, output_interval=DAY)
        results.append(np.column_stack([r[name] for name in r.dtype.names]))
    np.testing.assert_allclose(results[1], results[0], rtol=0, atol=1e-12)
