# ruff: noqa: RUF001, RUF002  (the figures use Greek letters and primes on purpose)
"""Views of the rotor axis on the unit sphere, and angle units scaled to the data.

* :class:`OrthographicView` and :func:`draw_graticule`: the orthographic view of the
  paper's figures (x towards increasing sigma, y towards the north celestial pole).
* :func:`draw_track_view`: that view centred on the track and zoomed onto it, with a
  graticule spaced to the zoom (degrees down to seconds of arc) and axes in angle units.
* :func:`draw_sigma_rho`: the track in (sigma, rho), sigma wrapped to (-180, 180] when the
  track turns round the pole, or a polar view when the track comes within
  :data:`POLAR_VIEW_DEG` of a pole.
* :func:`angle_unit`, :func:`time_unit`: arc-seconds, arc-minutes or degrees; hours, days
  or years, whichever suits the largest value.

Angles are in rad in the arguments.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import matplotlib

matplotlib.use("Agg")

import matplotlib.axis
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure
from matplotlib.ticker import FuncFormatter, MaxNLocator

from ngfmu.units import DAY, RAD_TO_ARCSEC, RAD_TO_DEG

POLAR_VIEW_DEG = 10.0
"""A track that comes this close (degrees) to a pole is drawn in a polar view."""


@dataclass(frozen=True)
class AngleUnit:
    """A display unit of angles: value_shown = factor * value_rad."""

    symbol: str
    factor: float
    name: str


ARCSEC = AngleUnit("″", RAD_TO_ARCSEC, "arcsec")
ARCMIN = AngleUnit("′", RAD_TO_ARCSEC / 60.0, "arcmin")
DEGREE = AngleUnit("°", RAD_TO_DEG, "deg")


def angle_unit(largest: float) -> AngleUnit:
    """The unit to show angles up to ``largest`` (rad): ″ below 2′, ′ below 2°, else °."""
    largest = abs(float(largest)) if math.isfinite(largest) else 0.0
    if largest < 2.0 / ARCMIN.factor:
        return ARCSEC
    if largest < 2.0 / DEGREE.factor:
        return ARCMIN
    return DEGREE


def time_unit(longest: float) -> tuple[float, str]:
    """(seconds per unit, name) to show times up to ``longest`` (s): hours below 2 days,
    years above 1000 days, days between."""
    if longest < 2 * DAY:
        return 3600.0, "hours"
    if longest > 1000 * DAY:
        return 365.25 * DAY, "years"
    return DAY, "days"


def sphere_point(rho: np.ndarray, sigma: np.ndarray) -> np.ndarray:
    """Unit vectors at polar distance ``rho`` and azimuth ``sigma`` (rad)."""
    return np.stack([np.sin(rho) * np.cos(sigma), np.sin(rho) * np.sin(sigma), np.cos(rho)],
                    axis=-1)


def rho_sigma(k: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Polar distance from the Earth's axis and continuous azimuth (rad) of the (n, 3) k."""
    rho = np.arctan2(np.hypot(k[:, 0], k[:, 1]), k[:, 2])
    return rho, np.unwrap(np.arctan2(k[:, 1], k[:, 0]))


@dataclass(frozen=True)
class OrthographicView:
    """Orthographic view centred on the unit vector ``centre``: x along increasing sigma
    (east), y towards the north celestial pole, depth along ``centre``."""

    centre: np.ndarray

    @property
    def east(self) -> np.ndarray:
        e = np.cross([0.0, 0.0, 1.0], self.centre)
        norm = np.linalg.norm(e)
        # at a pole every direction is east of it: take the one of sigma = 90 deg
        return e / norm if norm > 1e-12 else np.array([0.0, 1.0, 0.0])

    @property
    def north(self) -> np.ndarray:
        return np.cross(self.centre, self.east)

    def project(self, k: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(x, y, visible) of the points k (n, 3)."""
        return k @ self.east, k @ self.north, k @ self.centre >= 0.0

    def project_visible(self, k: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(x, y) of the points k (n, 3), NaN on the far hemisphere."""
        x, y, visible = self.project(k)
        return np.where(visible, x, np.nan), np.where(visible, y, np.nan)


def format_angle(deg: float, step_deg: float) -> str:
    """``deg`` as degrees, or degrees and minutes (and seconds), to the precision of
    ``step_deg``."""
    if step_deg >= 1.0 - 1e-9:
        return f"{deg:g}°"
    sign = "-" if deg < 0 else ""
    arcsec = round(abs(deg) * 3600.0, 3)
    d, rest = divmod(arcsec, 3600.0)
    m, s = divmod(rest, 60.0)
    if step_deg >= 1 / 60 - 1e-12:
        return f"{sign}{d:.0f}°{m:02.0f}′"
    return f"{sign}{d:.0f}°{m:02.0f}′{s:02.0f}″"


def _inside(ax: plt.Axes, x: float, y: float) -> bool:
    """Whether (x, y) is within the limits of ``ax`` (text far outside them cannot even
    be rasterised, clipped or not)."""
    (x0, x1), (y0, y1) = sorted(ax.get_xlim()), sorted(ax.get_ylim())
    return x0 <= x <= x1 and y0 <= y <= y1


def format_step(step_deg: float) -> str:
    """A grid spacing in °, ′ or ″."""
    if step_deg >= 1.0 - 1e-9:
        return f"{step_deg:g}°"
    if step_deg >= 1 / 60 - 1e-12:
        return f"{step_deg * 60:.3g}′"
    return f"{step_deg * 3600:.3g}″"


def draw_graticule(ax: plt.Axes, view: OrthographicView, sigma_centre: float,
                   rho_step_deg: float = 10.0, sigma_step_deg: float = 30.0,
                   window: tuple[float, float] | None = None) -> None:
    """Meridians every ``sigma_step_deg``, parallels every ``rho_step_deg`` (labelled where
    they cross the meridian ``sigma_centre``, rad), the limb and the north pole.

    ``window`` = (rho_centre, half_width), rad: draw only the lines near it, finely
    sampled, and labels only inside the axes' limits, which must be set (for zoomed
    views); None: the whole sphere, as in the paper's figures.
    """
    ax.add_patch(plt.Circle((0, 0), 1.0, fill=False, color="0.5", lw=0.8))
    if window is None:
        rho_range, sigma_range = (0.0, math.pi), (0.0, 2 * math.pi)
        meridian_points, parallel_points = 361, 721
    else:
        rho_c, half = window
        reach = 3.0 * half
        rho_range = (max(0.0, rho_c - reach), min(math.pi, rho_c + reach))
        spread = reach / max(math.sin(rho_c), 1e-9)
        sigma_range = ((0.0, 2 * math.pi) if spread >= math.pi
                       else (sigma_centre - spread, sigma_centre + spread))
        meridian_points = parallel_points = 401
    t = np.linspace(*rho_range, meridian_points)
    first = math.ceil(math.degrees(sigma_range[0]) / sigma_step_deg - 1e-9)
    last = math.floor(math.degrees(sigma_range[1]) / sigma_step_deg + 1e-9)
    for i in range(first, min(last, first + round(360 / sigma_step_deg) - 1) + 1):
        meridian = sphere_point(t, np.full_like(t, math.radians(i * sigma_step_deg)))
        x, y = view.project_visible(meridian)
        ax.plot(x, y, color="0.8", lw=0.6, zorder=1)
    s = np.linspace(*sigma_range, parallel_points)
    first = max(1, math.ceil(math.degrees(rho_range[0]) / rho_step_deg - 1e-9))
    last = math.floor(math.degrees(rho_range[1]) / rho_step_deg + 1e-9)
    for i in range(first, last + 1):
        rho_deg = i * rho_step_deg
        if rho_deg >= 180.0 - 1e-9:
            break
        x, y = view.project_visible(sphere_point(np.full_like(s, math.radians(rho_deg)), s))
        ax.plot(x, y, color="0.8", lw=0.6, zorder=1)
        xl, yl, vl = view.project(sphere_point(np.array([math.radians(rho_deg)]),
                                               np.array([sigma_centre])))
        if vl[0] and (window is None or _inside(ax, xl[0], yl[0])):
            ax.text(xl[0], yl[0], f"ρ={format_angle(rho_deg, rho_step_deg)}", fontsize=6,
                    color="0.45", ha="left", va="bottom", zorder=1, clip_on=True)
    xp, yp, vp = view.project(np.array([[0.0, 0.0, 1.0]]))
    if vp[0] and (window is None or _inside(ax, xp[0], yp[0])):
        ax.plot(xp, yp, marker="+", color="0.3", ms=8, clip_on=True)
        ax.text(xp[0], yp[0], " N pole (ξ3)", fontsize=7, color="0.3", va="bottom",
                clip_on=True)


NICE_STEPS_DEG = (30.0, 10.0, 5.0, 2.0, 1.0, 0.5, 0.25, 10 / 60, 5 / 60, 2 / 60, 1 / 60,
                  30 / 3600, 10 / 3600, 5 / 3600, 2 / 3600, 1 / 3600)


def _nice_step(span_deg: float, lines: int = 4) -> float:
    """The largest nice spacing (deg) with at least ``lines`` lines across ``span_deg``."""
    for step in NICE_STEPS_DEG:
        if span_deg / step >= lines:
            return step
    return NICE_STEPS_DEG[-1]


@dataclass(frozen=True)
class Track:
    """One curve on the sphere: (n, 3) unit axes and how to draw them."""

    k: np.ndarray
    label: str
    colour: str = "C0"
    style: str = "-"


def view_centre(tracks: Sequence[Track]) -> np.ndarray:
    """The direction of the mean of all points (the start when the mean is too short)."""
    points = np.concatenate([t.k for t in tracks])
    mean = points.mean(axis=0)
    norm = np.linalg.norm(mean)
    return mean / norm if norm > 0.3 else points[0] / np.linalg.norm(points[0])


def _angle_ticks(axis: matplotlib.axis.Axis, low: float, high: float, unit: AngleUnit) -> None:
    """Ticks of an orthographic coordinate (a sine) at round angles in ``unit``."""
    lo, hi = (math.asin(max(-1.0, min(1.0, v))) * unit.factor for v in (low, high))
    angles = [a for a in MaxNLocator(6).tick_values(lo, hi) if lo <= a <= hi]
    axis.set_ticks([math.sin(a / unit.factor) for a in angles])
    axis.set_ticklabels([f"{a:.6g}" for a in angles])


def draw_track_view(ax: plt.Axes, tracks: Sequence[Track]) -> None:
    """The orthographic view centred on ``tracks`` and zoomed onto them.

    The graticule spacing follows the zoom; the axes show the angle from the centre of
    the view (east and north) in the unit that suits the zoom.
    """
    view = OrthographicView(view_centre(tracks))
    xs, ys = [], []
    for track in tracks:
        x, y = view.project_visible(track.k)
        xs.append(x)
        ys.append(y)
        ax.plot(x, y, track.style, color=track.colour, lw=1.2, label=track.label, zorder=3)
    start = tracks[0].k[0]
    end = tracks[0].k[-1]
    for point, colour, label in ((start, "C2", "start"), (end, "C3", "end")):
        x, y, visible = view.project(point[None, :])
        if visible[0]:
            ax.plot(x, y, "o", color=colour, ms=5, zorder=4, label=label)
    x = np.concatenate(xs)
    y = np.concatenate(ys)
    x, y = x[np.isfinite(x)], y[np.isfinite(y)]
    cx, cy = (x.min() + x.max()) / 2, (y.min() + y.max()) / 2
    half = min(1.05, max(1e-7, 0.6 * max(x.max() - x.min(), y.max() - y.min())))
    ax.set_xlim(cx - half, cx + half)
    ax.set_ylim(cy - half, cy + half)
    ax.set_aspect("equal")
    angle = math.asin(min(1.0, half))
    rho_c = math.acos(float(np.clip(view.centre[2], -1.0, 1.0)))
    sigma_c = math.atan2(view.centre[1], view.centre[0])
    rho_step = _nice_step(math.degrees(2 * angle))
    sigma_step = min(30.0, _nice_step(math.degrees(2 * angle) / max(math.sin(rho_c), 1e-9)))
    window = None if half >= 1.0 else (rho_c, angle)
    draw_graticule(ax, view, sigma_c, rho_step, sigma_step, window)
    unit = angle_unit(angle)
    _angle_ticks(ax.xaxis, cx - half, cx + half, unit)
    _angle_ticks(ax.yaxis, cy - half, cy + half, unit)
    ax.set_xlabel(f"east of the view centre, towards increasing σ ({unit.symbol})")
    ax.set_ylabel(f"north of the view centre, towards the pole ξ3 ({unit.symbol})")
    ax.set_title("Orthographic view centred on the track\n"
                 f"(centre ρ = {math.degrees(rho_c):.4g}°, σ = {math.degrees(sigma_c):.4g}°; "
                 f"grid: ρ every {format_step(rho_step)}, σ every {format_step(sigma_step)})",
                 fontsize=10)
    ax.legend(fontsize="small", loc="best")


def _break_wraps(sigma_deg: np.ndarray, rho_deg: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """sigma wrapped to [-180, 180), both with NaN where the curve crosses the seam."""
    wrapped = (sigma_deg + 180.0) % 360.0 - 180.0
    jumps = np.nonzero(np.abs(np.diff(wrapped)) > 180.0)[0] + 1
    return np.insert(wrapped, jumps, np.nan), np.insert(rho_deg, jumps, np.nan)


def draw_sigma_rho(fig: Figure, slot: tuple[int, int, int],
                   tracks: Sequence[Track]) -> plt.Axes:
    """The tracks in (sigma, rho) at subplot ``slot``: polar around the pole when they
    come within :data:`POLAR_VIEW_DEG` of it; else sigma wrapped (when it turns more
    than once round) and, for small tracks, offsets from the start in ″ or ′."""
    rs = [rho_sigma(t.k) for t in tracks]
    rho_all = np.concatenate([r for r, _ in rs])
    near_pole = math.degrees(min(rho_all.min(), math.pi - rho_all.max())) < POLAR_VIEW_DEG
    if near_pole:
        north = math.degrees(rho_all.min()) < 180.0 - math.degrees(rho_all.max())
        ax = fig.add_subplot(*slot, projection="polar")
        for track, (rho, sigma) in zip(tracks, rs, strict=True):
            r = rho if north else math.pi - rho
            ax.plot(sigma, np.degrees(r), track.style, color=track.colour, label=track.label)
        r0 = rs[0][0] if north else math.pi - rs[0][0]
        ax.plot(rs[0][1][0], math.degrees(r0[0]), "o", color="C2", ms=5, label="start")
        ax.plot(rs[0][1][-1], math.degrees(r0[-1]), "o", color="C3", ms=5, label="end")
        ax.set_rlim(0, None)
        ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}°"))
        pole = "north" if north else "south"
        ax.set_title(f"Around the {pole} pole: azimuth σ (angle), "
                     f"{'ρ' if north else '180° − ρ'} (radius)", fontsize=10, pad=12)
        ax.legend(fontsize="small", loc="lower left", bbox_to_anchor=(0.95, 0.0))
        return ax
    ax = fig.add_subplot(*slot)
    sigma_all = np.concatenate([s for _, s in rs])
    turns = sigma_all.max() - sigma_all.min() > 2 * math.pi
    span = max(np.ptp(rho_all), 0.0 if turns else np.ptp(sigma_all))
    rho0, sigma0 = rs[0][0][0], rs[0][1][0]
    shift = 2 * math.pi * round(sigma0 / (2 * math.pi))
    small = not turns and span < 2.0 / DEGREE.factor
    unit = angle_unit(span) if small else DEGREE
    for track, (rho, sigma) in zip(tracks, rs, strict=True):
        if small:
            x, y = (sigma - sigma0) * unit.factor, (rho - rho0) * unit.factor
        elif turns:
            x, y = _break_wraps(np.degrees(sigma), np.degrees(rho))
        else:
            x, y = np.degrees(sigma - shift), np.degrees(rho)
        ax.plot(x, y, track.style, color=track.colour, label=track.label)
    first = rs[0]
    for i, colour, label in ((0, "C2", "start"), (-1, "C3", "end")):
        sig, rho = first[1][i], first[0][i]
        if small:
            point = ((sig - sigma0) * unit.factor, (rho - rho0) * unit.factor)
        elif turns:
            point = ((math.degrees(sig) + 180.0) % 360.0 - 180.0, math.degrees(rho))
        else:
            point = (math.degrees(sig - shift), math.degrees(rho))
        ax.plot(*point, "o", color=colour, ms=5, label=label)
    ax.invert_yaxis()
    if small:
        ax.set_xlabel(f"σ − σ0 ({unit.symbol}), σ0 = {math.degrees(sigma0 - shift):.6g}°")
        ax.set_ylabel(f"ρ − ρ0 ({unit.symbol}), ρ0 = {math.degrees(rho0):.6g}°")
    else:
        ax.set_xlabel("azimuth σ (°" + (", wrapped to [−180°, 180°))" if turns else ")"))
        ax.set_ylabel("polar distance ρ from the Earth's axis (°)")
    ax.grid(True, alpha=0.4)
    ax.legend(fontsize="small", loc="best")
    ax.set_title("Track in (σ, ρ), pole up", fontsize=10)
    return ax
