"""Figures of simulation results, drawn with matplotlib (the Agg backend) into files.

- :mod:`~ngfmu.plots.figures`: the axis track of a run, the coupled system's axes and
  residual.

Imports from ngfmu: :mod:`ngfmu.units` and the variable names of :mod:`ngfmu.fmu`;
nothing that runs FMUs, so any runner or report may draw with it.
"""
