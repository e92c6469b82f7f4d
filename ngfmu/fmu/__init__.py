"""The FMU toolchain: everything that makes an ``.fmu`` from the C sources.

- :mod:`~ngfmu.fmu.variables`: the one table of every FMU's variables.
- :mod:`~ngfmu.fmu.codegen`: ``modelDescription.xml`` and the C value-reference table,
  both generated from that table.
- :mod:`~ngfmu.fmu.build`: compiling (with fmpy's FMI headers) and packaging.
- :mod:`~ngfmu.fmu.platforms`: cross-compiling for win64 and darwin64, inspecting binaries.
- :mod:`~ngfmu.fmu.container`: the coupled ``NGSystem.fmu`` made by fmucontainer, the
  alternative to the native one (``NGSYSTEM`` in the variables table).

A new FMU goes here (its variables) and in ``fmu_src/models/``. Imports from ngfmu: only
:mod:`ngfmu.units` (and the package version); nothing that runs or reports.
"""
