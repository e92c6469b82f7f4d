"""The ngfmu command line: build, simulate, system, paper, montecarlo, bench, accuracy."""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ngfmu.errors import USAGE_ERROR_EXIT_CODE, UserError
from ngfmu.fmu import build
from ngfmu.fmu.variables import DAY, RAD_TO_ARCSEC

DEFAULT_FMU = build.DEFAULT_DIST / "NGDrift.fmu"


def _simulate(args: argparse.Namespace) -> int:
    from ngfmu.plots.figures import plot_axis_trajectory
    from ngfmu.run.simulation import ParameterError, simulate, write_csv

    if not args.fmu.is_file():
        print(f"error: {args.fmu} not found; run 'ngfmu build' first", file=sys.stderr)
        return 1
    parameters = {name: getattr(args, name) for name in ("m11", "m12", "m21", "m22")}
    parameters.update(latitude=math.radians(args.latitude_deg), rho0=math.radians(args.rho0_deg),
                      sigma0=math.radians(args.sigma0_deg))
    try:
        result = simulate(args.fmu, parameters, stop_time=args.days * DAY,
                          output_interval=args.step_s)
    except ParameterError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    k = np.column_stack([result["k_x"], result["k_y"], result["k_z"]])
    final = result[-1]
    print(f"{args.fmu.name}: {len(result)} samples over {args.days:g} days")
    print(f"  final axis k = ({final['k_x']:.9f}, {final['k_y']:.9f}, {final['k_z']:.9f})")
    print(f"  rho = {math.degrees(final['rho']):.6f} deg, "
          f"sigma = {math.degrees(final['sigma']):.6f} deg")
    print(f"  drift angle = {final['drift_angle'] * RAD_TO_ARCSEC:.3f} arcsec "
          f"({math.degrees(final['drift_angle']):.6f} deg)")
    if args.csv:
        print(f"wrote {write_csv(result, args.csv)}")
    if args.plot:
        print(f"wrote {plot_axis_trajectory(result['time'], k, result['drift_angle'], args.plot)}")
    return 0


def _bench(args: argparse.Namespace) -> int:
    from ngfmu.reports.bench import run

    if not args.fmu.is_file():
        print(f"error: {args.fmu} not found; run 'ngfmu build' first", file=sys.stderr)
        return 1
    print(run(args.fmu, args.json))
    return 0


def _fmus_present(dist: Path) -> bool:
    """Whether both FMUs are in ``dist``; says what to do when not."""
    missing = [n for n in ("NGDrift.fmu", "NGCompensator.fmu") if not (dist / n).is_file()]
    if missing:
        print(f"error: {', '.join(missing)} not in {dist}; run 'ngfmu build' first",
              file=sys.stderr)
    return not missing


def _accuracy(args: argparse.Namespace) -> int:
    from ngfmu.reports.accuracy import run

    if not _fmus_present(args.dist):
        return 1
    print(f"wrote {run(args.dist, args.out)}")
    return 0


def _paper(args: argparse.Namespace) -> int:
    from ngfmu.reports.paper import reproduce

    if not _fmus_present(args.dist):
        return 1
    print(f"wrote {reproduce(args.dist, args.out)}")
    return 0


def parser() -> argparse.ArgumentParser:
    """The argument parser of ``ngfmu``."""
    root = argparse.ArgumentParser(prog="ngfmu", description=__doc__)
    commands = root.add_subparsers(dest="command", required=True)

    b = commands.add_parser("build", help="compile the C sources and package the FMUs")
    build.add_arguments(b)
    b.set_defaults(run=build.run)

    s = commands.add_parser("simulate", help="simulate NGDrift and print, write or plot the drift")
    s.add_argument("--fmu", type=Path, default=DEFAULT_FMU,
                   help="the NGDrift FMU (default: %(default)s)")
    for name in ("m11", "m12", "m21", "m22"):
        s.add_argument(f"--{name}", type=float, default=0.01,
                       help=f"drift coefficient {name} (dimensionless, default %(default)s)")
    s.add_argument("--latitude-deg", type=float, default=45.0, help="site latitude in degrees")
    s.add_argument("--rho0-deg", type=float, default=50.0,
                   help="initial polar distance of the axis from the Earth's axis, degrees")
    s.add_argument("--sigma0-deg", type=float, default=0.0,
                   help="initial azimuth of the axis, degrees")
    s.add_argument("--days", type=float, default=3.0, help="simulated time in days")
    s.add_argument("--step-s", type=float, default=600.0, help="output interval in seconds")
    s.add_argument("--csv", type=Path, help="write all outputs to this CSV file (SI units)")
    s.add_argument("--plot", type=Path, help="write a PNG of the axis trajectory and drift angle")
    s.set_defaults(run=_simulate)

    r = commands.add_parser("bench", help="time NGDrift against the scipy reference")
    r.add_argument("--fmu", type=Path, default=DEFAULT_FMU,
                   help="the NGDrift FMU (default: %(default)s)")
    r.add_argument("--json", type=Path, help="also write the figures as JSON here")
    r.set_defaults(run=_bench)

    a = commands.add_parser("accuracy", help="measure each compensation method against the "
                            "full model and write a Markdown report")
    a.add_argument("--dist", type=Path, default=build.DEFAULT_DIST,
                   help="folder with NGDrift.fmu and NGCompensator.fmu (default: %(default)s)")
    a.add_argument("--out", type=Path, default=Path("docs/accuracy.md"),
                   help="the report (a .json with all figures is written beside it)")
    a.set_defaults(run=_accuracy)

    from ngfmu.run import system

    y = commands.add_parser("system", help="run a gyro + compensator scenario (TOML) on a "
                            "co-simulation engine")
    system.add_arguments(y)
    y.set_defaults(run=system.run)

    f = commands.add_parser("paper", help="reproduce the paper's figures 1-5 and its checks "
                            "from runs of the FMUs")
    f.add_argument("--dist", type=Path, default=build.DEFAULT_DIST,
                   help="folder with NGDrift.fmu and NGCompensator.fmu (default: %(default)s)")
    f.add_argument("--out", type=Path, default=Path("out/paper"),
                   help="folder for fig1.png ... fig5.png and report.md")
    f.set_defaults(run=_paper)

    from ngfmu.run import montecarlo

    c = commands.add_parser("montecarlo", help="Monte Carlo error budget of a scenario on dask")
    montecarlo.add_arguments(c)
    c.set_defaults(run=montecarlo.run)
    return root


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``ngfmu`` command; a :class:`UserError` is one line and exit 2."""
    args = parser().parse_args(argv)
    try:
        return args.run(args)
    except UserError as error:
        print(f"error: {error}", file=sys.stderr)
        return USAGE_ERROR_EXIT_CODE


if __name__ == "__main__":
    sys.exit(main())
