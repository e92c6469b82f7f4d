"""Reports made from runs of the FMUs: documents, tables and benchmarks.

- :mod:`~ngfmu.reports.paper`: the paper's figures 1-5 and ``report.md``.
- :mod:`~ngfmu.reports.accuracy`: the accuracy table of every compensation method.
- :mod:`~ngfmu.reports.bench`: speed measured side by side (FMU against scipy, the FMI
  layer's overhead, the compensator's cost).

A new report goes here. Imports from ngfmu: any lower layer (:mod:`ngfmu.run`,
:mod:`ngfmu.plots`, :mod:`ngfmu.models`, :mod:`ngfmu.fmu`, :mod:`ngfmu.units`);
only the command line imports a report.
"""
