"""Print accuracy tables of the numpy methods vs the full model (slow); rerun when a method changes.

It writes no file and takes minutes (``--quick``, one fifteenth of the grid, about 35 s);
docs/accuracy.md, the same grid run on the FMUs, comes from ``ngfmu accuracy``.

For every case the full vector model dk/dtau = m(k, tau) (model.md section 2) is
integrated with DOP853 (rtol 1e-12, atol 1e-14) and compared with the predicted axis of

* method 1: first approximation (3.1), closed form;
* method 2: the paper's improved first approximation (3.1) + (3.2) + (3.4);
* method 3: second-order averaging + U1 + U2 (pole-regular vector form);
* method 3a: the same averaged solution, output with U1 only (for comparison with
  second-order.md);
* with ``--chart`` also 3c / 3ac: the same second-order scheme in the (mu, sigma) chart,
  x = xi + u1 (+ u2) with the zero-mean u1, u2 of tools/derive_averaging.py and
  x0 = xi0 + u1(xi0, 0) + u2(xi0, 0) (singular at the poles, for comparison).

The error is the maximum great-circle angle (arcsec) over [0, T] for the horizons T = 1,
3, 30 days (tau = U t, U = 7.292115e-5 rad/s, t = days * 86400 s), sampled every
``--step`` minutes. The grid is phi in {-60, -30, 0, 30, 60} deg, rho0 in {30, 50, 80} deg,
sigma0 = 0, m in {0.003, 0.01, 0.03} with all four coefficients equal and each alone; the
tables print the median over (phi, rho0). Error-order fits (slope of log error against
log m) and the near-pole cases follow.

Usage: python tools/accuracy_table.py [--jobs N] [--step MIN] [--quick]
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from ngfmu.models import compensation as cm

EARTH_RATE = 7.292115e-5
ARCSEC = 180.0 / math.pi * 3600.0
HORIZONS = (1.0, 3.0, 30.0)
LATITUDES = (-60.0, -30.0, 0.0, 30.0, 60.0)
RHO0S = (30.0, 50.0, 80.0)
MAGNITUDES = (0.003, 0.01, 0.03)
COMBOS = ("all", "m11", "m12", "m21", "m22")
METHODS = ["1", "2", "3", "3a"]
_CHART: dict = {}


def _chart_functions():
    """Lambdified zero-mean chart periodic terms u1, u2 (functions of mu, nu, theta)."""
    if not _CHART:
        import sympy as sp

        sys.path.insert(0, str(Path(__file__).resolve().parent))
        import derive_averaging as da

        fo, so = da.first_order(), da.second_order()
        args = [da.M11, da.M12, da.M21, da.M22, da.S, da.C, da.MU, da.NU, da.E]
        for name, pair in (("u1", fo["u1"]), ("u2", so["u2"])):
            _CHART[name] = [sp.lambdify(args, da.evaluate(f).subs(da.G, 1), "numpy")
                            for f in pair]
    return _CHART


def chart_second_order(p: cm.CompensatorParameters, tau: np.ndarray,
                       include_u2: bool) -> np.ndarray:
    """Second-order scheme in the (mu, sigma) chart (zero-mean u1, u2); axis (n, 3)."""
    fns = _chart_functions()
    pv = (p.m11, p.m12, p.m21, p.m22, math.sin(p.latitude), math.cos(p.latitude))

    def periodic(mu, sig, t, with_u2=include_u2):
        mu, sig, t = np.broadcast_arrays(np.asarray(mu, float), np.asarray(sig, float),
                                         np.asarray(t, float))
        nu = np.sqrt(1 - mu * mu)
        e = np.exp(1j * (t - sig))
        out = [np.real(f(*pv, mu, nu, e)) for f in fns["u1"]]
        if with_u2:
            out = [a + np.real(f(*pv, mu, nu, e)) for a, f in zip(out, fns["u2"], strict=True)]
        return out

    x0 = np.array([math.cos(p.rho0), p.sigma0])
    xi = x0.copy()
    for _ in range(200):  # x0 = xi0 + u1(xi0, 0) + u2(xi0, 0) in both variants
        du, dv = periodic(xi[0], xi[1], 0.0, True)
        new = x0 - np.array([float(du), float(dv)])
        if np.max(np.abs(new - xi)) < 1e-15:
            xi = new
            break
        xi = new
    mu_b, _nu_b, psi = cm._integrate_averaged(p, xi[0], math.sqrt(1 - xi[0] ** 2), tau, 1e-13)
    sig_b = xi[1] + psi
    du, dv = periodic(mu_b, sig_b, tau)
    mu = np.clip(mu_b + du, -1, 1)
    sig = sig_b + dv
    nu = np.sqrt(1 - mu * mu)
    return np.stack([nu * np.cos(sig), nu * np.sin(sig), mu], axis=-1)


def full_model(p: cm.CompensatorParameters, tau: np.ndarray) -> np.ndarray:
    """Tight DOP853 integration of dk/dtau = m(k, tau); returns k at tau, shape (n, 3)."""
    up_c, up_s = math.cos(p.latitude), math.sin(p.latitude)
    m11, m12, m21, m22 = p.m11, p.m12, p.m21, p.m22

    def rhs(t: float, k: np.ndarray) -> np.ndarray:
        up = np.array([up_c * math.cos(t), up_c * math.sin(t), up_s])
        c = k @ up
        return (m11 - 2 * m12 * c) * np.cross(up, k) + (m21 - 2 * m22 * c) * (up - k * c)

    s = math.sin(p.rho0)
    k0 = [s * math.cos(p.sigma0), s * math.sin(p.sigma0), math.cos(p.rho0)]
    sol = solve_ivp(rhs, (0.0, float(tau[-1])), k0, method="DOP853", t_eval=tau,
                    rtol=1e-12, atol=1e-14)
    if not sol.success:
        raise RuntimeError(sol.message)
    return sol.y.T


def angle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Great-circle angle between unit vectors, rad."""
    return np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1), np.sum(a * b, axis=-1))


def params(combo: str, m: float, phi_deg: float, rho_deg: float) -> cm.CompensatorParameters:
    coef = {name: (m if combo in ("all", name) else 0.0) for name in COMBOS[1:]}
    return cm.CompensatorParameters(**coef, latitude=math.radians(phi_deg),
                                    rho0=math.radians(rho_deg), sigma0=0.0)


def errors(p: cm.CompensatorParameters, days: float, step_min: float,
           horizons: tuple[float, ...] = HORIZONS,
           keep: dict | None = None) -> dict[str, list[float]]:
    """Max great-circle error (arcsec) of each method over [0, T] for each horizon T
    (the reference trajectory is stored in ``keep`` if given)."""
    n = round(days * 24 * 60 / step_min)
    t = np.linspace(0.0, days * 86400.0, n + 1)
    tau = EARTH_RATE * t
    ref = full_model(p, tau)
    if keep is not None:
        keep["tau"], keep["ref"] = tau, ref
    preds = {
        "1": cm.first_approximation(p, tau).axis,
        "2": cm.improved_first_approximation(p, tau).axis,
        "3": cm.second_order_approximation(p, tau).axis,
        "3a": cm.second_order_approximation(p, tau, include_u2=False).axis,
    }
    if "3c" in METHODS:
        preds["3c"] = chart_second_order(p, tau, True)
        preds["3ac"] = chart_second_order(p, tau, False)
    out = {}
    for name, k in preds.items():
        e = angle(k, ref) * ARCSEC
        out[name] = [float(np.max(e[t <= h * 86400.0 + 1e-6])) for h in horizons]
    return out


def _grid_task(args: tuple[str, float, float, float, float, bool]) -> tuple[tuple, dict]:
    combo, m, phi, rho, step, chart = args
    if chart and "3c" not in METHODS:
        METHODS.extend(["3c", "3ac"])
    return (combo, m, phi, rho), errors(params(combo, m, phi, rho), max(HORIZONS), step)


def fit_slope(x: list[float], y: list[float]) -> float:
    """Least-squares slope of log y against log x."""
    return float(np.polyfit(np.log(x), np.log(y), 1)[0])


def print_tables(results: dict[tuple, dict], mags: tuple[float, ...]) -> None:
    for combo in COMBOS:
        for m in mags:
            rows = [v for (c, mm, _phi, _rho), v in results.items() if c == combo and mm == m]
            if not rows:
                continue
            print(f"\n{combo} = {m}: median (max, min) over phi x rho0 of max error [arcsec]")
            print(f"  {'method':7s}" + "".join(f"{f'{h:g} d':>26s}" for h in HORIZONS))
            for meth in METHODS:
                cells = []
                for j in range(len(HORIZONS)):
                    vals = np.array([r[meth][j] for r in rows])
                    cells.append(f"{np.median(vals):10.3g} ({vals.max():6.3g},{vals.min():6.3g})")
                print(f"  {meth:7s}" + "".join(f"{c:>26s}" for c in cells))
    print("\nError-order fits: slope of log(median error) vs log(m) (all four equal)")
    print(f"  {'method':7s}" + "".join(f"{f'{h:g} d':>10s}" for h in HORIZONS))
    for meth in METHODS:
        cells = []
        for j in range(len(HORIZONS)):
            med = [np.median([v[meth][j] for (c, mm, _a, _b), v in results.items()
                              if c == "all" and mm == m]) for m in mags]
            cells.append(f"{fit_slope(list(mags), med):10.2f}" if len(mags) > 1 else "")
        print(f"  {meth:7s}" + "".join(cells))
    print("\nGrowth with the horizon (all four = 0.01): median error 30 d / 3 d and 3 d / 1 d")
    for meth in METHODS:
        med = [np.median([v[meth][j] for (c, mm, _a, _b), v in results.items()
                          if c == "all" and mm == 0.01]) for j in range(len(HORIZONS))]
        print(f"  {meth:7s} {med[2] / med[1]:8.2f} {med[1] / med[0]:8.2f}")


def near_pole_cases() -> list[tuple[str, cm.CompensatorParameters, float]]:
    """Axis at or near a celestial pole, and (3.1) driving it to a pole."""
    cases = []
    for phi in (-60.0, -30.0, 0.0, 45.0, 60.0):
        cases.append((f"start at the north pole rho0=0, all=0.01, phi={phi:g}, 3 d",
                      params("all", 0.01, phi, 0.0), 3.0))
    for phi in (-45.0, 45.0):
        cases.append((f"rho0=1 deg, all=0.01, phi={phi:g}, 3 d",
                      params("all", 0.01, phi, 1.0), 3.0))
        cases.append((f"rho0=179 deg, all=0.01, phi={phi:g}, 3 d",
                      params("all", 0.01, phi, 179.0), 3.0))
    # (3.1) drives the axis to a pole (regimes 1, 2): it ends on the daily cone
    for combo, m, phi, rho in (("m21", 0.03, 60.0, 50.0), ("m21", 0.03, -60.0, 130.0),
                               ("m21", 0.03, 30.0, 20.0), ("all", 0.03, 40.0, 10.0),
                               ("all", 0.03, -40.0, 170.0)):
        cases.append((f"settling at a pole: {combo}={m:g}, phi={phi:g}, rho0={rho:g}, 30 d",
                      params(combo, m, phi, rho), 30.0))
    return cases


def _pole_task(args: tuple[str, cm.CompensatorParameters, float, float]) -> tuple[str, dict]:
    label, p, days, step = args
    METHODS[:] = METHODS[:4]  # the chart form is singular at the poles
    hs = tuple(h for h in HORIZONS if h <= days)
    keep: dict = {}
    out = errors(p, days, step, hs, keep)
    # distance of the true axis from the nearer pole over the last day, cone estimate
    tau, ref = keep["tau"], keep["ref"]
    last_day = tau >= tau[-1] - 2 * math.pi
    rho_end = np.degrees(np.arccos(np.clip(np.abs(ref[last_day, 2]), -1, 1)))
    s = math.sin(p.latitude)
    sgn = 1.0 if ref[-1, 2] > 0 else -1.0
    cone = math.cos(p.latitude) * math.hypot(p.m11 - sgn * 2 * p.m12 * s,
                                             p.m21 - sgn * 2 * p.m22 * s)
    out["info"] = [float(rho_end.min()), float(rho_end.max()), math.degrees(cone),
                   float(cm.regime(p))]
    return label, out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--step", type=float, default=10.0, help="sampling step, minutes")
    ap.add_argument("--quick", action="store_true", help="only all four equal, m = 0.01")
    ap.add_argument("--chart", action="store_true",
                    help="also the (mu, sigma) chart form of the second-order scheme")
    args = ap.parse_args(argv)
    if args.chart:
        METHODS.extend(["3c", "3ac"])
    t0 = time.time()
    combos = ("all",) if args.quick else COMBOS
    mags = (0.01,) if args.quick else MAGNITUDES
    tasks = [(c, m, phi, rho, args.step, args.chart) for c in combos for m in mags
             for phi in LATITUDES for rho in RHO0S]
    with ProcessPoolExecutor(max_workers=args.jobs) as ex:
        results = dict(ex.map(_grid_task, tasks))
        pole = list(ex.map(_pole_task, [(*c, args.step) for c in near_pole_cases()]))
    print("all four = 0.01, per case: max error [arcsec] at 1 d, 3 d, 30 d")
    for (c, m, phi, rho), v in sorted(results.items()):
        if c == "all" and m == 0.01:
            print(f"  phi={phi:5g} rho0={rho:3g}  " + "  ".join(
                f"m{k}: " + " ".join(f"{x:8.3g}" for x in v[k]) for k in METHODS))
    print_tables(results, mags)
    METHODS[:] = METHODS[:4]
    print("\nNear-pole cases (method 2 is undefined, nan, on the pole: its v terms ~ 1/nu)"
          ": max error [arcsec] per horizon; true axis polar distance from"
          " the nearer pole over the last day [deg] (min, max); cone estimate [deg]; regime")
    for label, v in pole:
        info = v.pop("info")
        print(f"  {label}")
        print("     " + "  ".join(f"m{k}: " + " ".join(f"{x:9.3g}" for x in v[k])
                                  for k in METHODS))
        print(f"     rho_end in [{info[0]:.4f}, {info[1]:.4f}] deg, cone {info[2]:.4f} deg, "
              f"regime {int(info[3])}")
    print(f"\n({time.time() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
