"""Running the FMUs: single runs, scenarios, coupled-system engines and Monte Carlo.

- :mod:`~ngfmu.run.driver`: a lean FMI 2.0 driver (one instance reused via fmi2Reset).
- :mod:`~ngfmu.run.simulation`: runs through ``fmpy.simulate_fmu``; CSV output.
- :mod:`~ngfmu.run.scenario`: scenario TOML files, checked key by key.
- :mod:`~ngfmu.run.system`: the gyro + compensator chain on the ssp, container and
  driver engines (a new engine goes here).
- :mod:`~ngfmu.run.montecarlo`: seeded Monte Carlo error budgets on dask.distributed.

Imports from ngfmu: :mod:`ngfmu.fmu`, :mod:`ngfmu.models`, :mod:`ngfmu.plots` and
:mod:`ngfmu.units`; never the reports.
"""
