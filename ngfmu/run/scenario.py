"""A gyro + compensator scenario read from a TOML file.

Tables and keys (every key is optional; the default is given in brackets)::

    [gyro]          # true drift coefficients of the gyro (NGDrift), dimensionless, |m| <= 1
    m11 = 0.01      # [0.01]  likewise m12, m21, m22
    m13 = 0.0       # [0.0]   higher harmonics (harmonics.md): m13 ... m16, m23 ... m26

    [compensator]   # the compensator's estimates (NGCompensator), |m| <= 1
    m11 = 0.01      # [the [gyro] value of the same coefficient: a perfectly calibrated compensator]
    method = "second"   # ["second"]  one of none | first | improved | second | numerical

    [site]
    latitude_deg = 45.0 # [45.0]  in [-90, 90]

    [axis]          # initial rotor axis, shared by the gyro and the compensator
    rho0_deg = 50.0     # [50.0]  polar distance from the Earth's axis, in [0, 180]
    sigma0_deg = 0.0    # [0.0]   azimuth from the local meridian plane, any finite value

    [run]
    days = 3.0      # [3.0]   simulated time, > 0
    step_s = 600.0  # [600.0] communication step in seconds, > 0 and at most the run length;
                    #         it need not divide the run: the last step is then shorter
                    #         and the run ends exactly at `days`
    engine = "ssp"  # ["ssp"] one of ssp | coupled | osp | container | driver
                    #         (see ngfmu.run.system)

    [noise]         # the gyro's pick-off readings and random drift (calibration.md); without
                    # this table the compensator reads the noise-free axis
    pickoff_noise_arcsec = 1.0      # [0.0]   std of each reading angle, in [0, 2062.6]
    pickoff_period_s = 600.0        # [0.0]   readings at n * T_p, held between them; 0: at
                                    #         every communication point; else >= 0.001
    pickoff_resolution_arcsec = 0.0 # [0.0]   quantisation of the readings, 0: none
    seed = 1                        # [0]     integer in [0, 2147483647]
    coefficient_noise = 0.0         # [0.0]   std of the Gauss-Markov drift of each m_ij
    coefficient_correlation_time_s = 86400.0  # [86400.0] > 0
    coefficient_noise_period_s = 600.0        # [600.0]   update interval, >= 1

A moving base (moving-base.md): a ``[vehicle]`` table puts the gyro on a vehicle
(NGVehicle -> NGDrift -> NGCompensator, both with ``base = moving``)::

    [vehicle]           # without it: the fixed base at [site], as before
    latitude_deg = 45.0     # [45.0]  start point, inside (-90, 90); [site] is then refused
    longitude_deg = 0.0     # [0.0]   in [-180, 360]
    height_m = 0.0          # [0.0]   in [-1e4, 1e5]
    manoeuvre_s = 120.0     # [120.0] length of each change of heading and speed, (0, 3600]
    [[vehicle.leg]]         # up to 8 legs, in order; none: the vehicle stays at rest
    heading_deg = 90.0      # true heading, any finite value
    speed_kn = 20.0         # speed over ground, in [0, 1943.8] (1000 m/s)
    hours = 24.0            # duration, > 0 (its manoeuvre included: after the first leg
                            # at least manoeuvre_s)
    [vehicle.sea]           # body displacements, each a list of up to 3 sinusoids
                            # (amplitude_m in [0, 100], period_s in (0, 1e6], phase_deg [0])
    heave = [{amplitude_m = 1.5, period_s = 9.0, phase_deg = 0.0}]   # also surge, sway

or, for a recorded voyage or flight, ``trajectory = "track.csv"`` alone in ``[vehicle]``
(relative to the scenario file; see :func:`read_track`). ``[gyro]`` then also takes
NGDrift's ``g_ref`` (m/s^2) and ``force_exponent`` (the FMU's defaults when left out).

An empty file (no table at all) is refused: it is nearly always the wrong file. A file
without ``[gyro]``, ``[site]`` or ``[axis]``, or without some of their keys, runs on the
defaults above, and :attr:`Scenario.defaults` lists them (``ngfmu system`` prints them as
one ``note:`` line) so that a forgotten table is seen.

Unknown tables or keys, wrong types and out-of-range values raise :class:`ScenarioError`
with a message naming the table and key, e.g. ``[site] latitude_deg = 95: must be in
[-90, 90]``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

try:
    import tomllib
except ModuleNotFoundError:  # Python < 3.11
    import tomli as tomllib  # type: ignore[no-redef]

from ngfmu.errors import UserError
from ngfmu.fmu.variables import (
    COEFFICIENT_BOUND,
    COEFFICIENT_NOISE_BOUND,
    COMPENSATION_METHOD,
    DAY,
    MIN_NOISE_PERIOD,
    NGCOMPENSATOR,
    NGDRIFT,
    PICKOFF_NOISE_BOUND,
    RAD_TO_ARCSEC,
    ModelSpec,
)
from ngfmu.units import KNOT

if TYPE_CHECKING:
    from ngfmu.models import vehicle as vehicle_model

METHODS: tuple[str, ...] = tuple(name for name, _ in COMPENSATION_METHOD.items)
"""The compensation methods, in the order of their enumeration values 0..4."""

ENGINES: tuple[str, ...] = ("ssp", "coupled", "osp", "container", "driver")
"""The co-simulation engines of :mod:`ngfmu.run.system`."""

COEFFICIENTS: tuple[str, ...] = ("m11", "m12", "m21", "m22")
"""The two-harmonic drift coefficients (default 0.01)."""

HARMONICS: tuple[str, ...] = tuple(f"m{i}{j}" for i in (1, 2) for j in range(3, 7))
"""The higher harmonics m13 ... m16, m23 ... m26 of harmonics.md (default 0)."""

ALL_COEFFICIENTS: tuple[str, ...] = (*COEFFICIENTS, *HARMONICS)


def _default_coefficients() -> dict[str, float]:
    return {m: (0.01 if m in COEFFICIENTS else 0.0) for m in ALL_COEFFICIENTS}


class ScenarioError(UserError, ValueError):
    """A scenario file that cannot be read or has a bad table, key or value."""


@dataclass(frozen=True)
class Scenario:
    """One gyro + compensator run. Angles in degrees, time in days and seconds."""

    gyro: dict[str, float] = field(default_factory=_default_coefficients)
    """True drift coefficients m11, m12, m21, m22 (and m13 ... m26) of NGDrift."""
    compensator: dict[str, float] = field(default_factory=_default_coefficients)
    """The compensator's estimates of m11, m12, m21, m22 (and m13 ... m26)."""
    method: str = "second"
    latitude_deg: float = 45.0
    rho0_deg: float = 50.0
    sigma0_deg: float = 0.0
    days: float = 3.0
    step_s: float = 600.0
    engine: str = "ssp"
    name: str = "scenario"
    """The file stem of the scenario (used in plot titles)."""
    noise: dict[str, float] | None = None
    """NGDrift's noise parameters (pickoff_noise, pickoff_period, ... in SI units, seed an
    integer) from the ``[noise]`` table; None without it (the noise-free readings)."""
    defaults: tuple[str, ...] = field(default=(), compare=False)
    """The physical keys the file left out, with the default used (``[site] latitude_deg
    = 45``); ``[compensator]`` and ``[run]`` defaults are not listed."""
    vehicle: Vehicle | None = None
    """The moving base (``[vehicle]``); None: the gyro stands at the site, as before."""
    g_ref: float | None = None
    """``[gyro] g_ref`` (m/s^2, moving base only): the specific force at which the
    coefficients are stated; None: NGDrift's default."""
    force_exponent: float | None = None
    """``[gyro] force_exponent`` (moving base only); None: NGDrift's default."""

    @property
    def moving(self) -> bool:
        """Whether the gyro rides a vehicle (NGDrift and NGCompensator with base = moving)."""
        return self.vehicle is not None

    @property
    def stop_time(self) -> float:
        """The requested run length in seconds."""
        return self.days * DAY

    @property
    def n_steps(self) -> int:
        """Number of communication steps; the last one is shorter when step_s does not
        divide the run."""
        return max(1, math.ceil(self.stop_time / self.step_s - 1e-9))

    def time_points(self, first: int = 0, stop: int | None = None) -> list[float]:
        """The communication points ``first`` .. ``stop - 1`` (s): i * step_s, and
        stop_time for the last one, i = n_steps."""
        stop = self.n_steps + 1 if stop is None else min(stop, self.n_steps + 1)
        return [i * self.step_s if i < self.n_steps else self.stop_time
                for i in range(first, stop)]

    @property
    def times(self) -> list[float]:
        """All the communication points (s), from 0 to exactly stop_time."""
        return self.time_points()

    @property
    def last_step_s(self) -> float:
        """The length of the last step (s): step_s, or the remainder of the run."""
        return self.stop_time - (self.n_steps - 1) * self.step_s

    @property
    def method_value(self) -> int:
        """The enumeration value (0..4) of :attr:`method`."""
        return METHODS.index(self.method)

    def site_and_axis(self) -> dict[str, float]:
        """latitude, rho0, sigma0 in radians, as the FMUs take them."""
        return {"latitude": math.radians(self.latitude_deg), "rho0": math.radians(self.rho0_deg),
                "sigma0": math.radians(self.sigma0_deg)}

    def drift_parameters(self) -> dict[str, float]:
        """The start values of NGDrift's parameters (SI units; with ``[noise]`` its sensor
        and random drift; on a moving base also ``base`` as its enumeration value, and g_ref,
        force_exponent when given)."""
        return {**self.gyro, **self.site_and_axis(), **(self.noise or {}),
                **self._base_parameters(NGDRIFT)}

    def compensator_parameters(self) -> dict[str, float]:
        """The start values of NGCompensator's parameters (SI units; method as 0..4; on a
        moving base ``base``, and g_ref, force_exponent when given and the FMU has them)."""
        return {**self.compensator, **self.site_and_axis(), "method": self.method_value,
                **self._base_parameters(NGCOMPENSATOR)}

    def _base_parameters(self, spec: ModelSpec) -> dict[str, float]:
        if self.vehicle is None:
            return {}
        values: dict[str, float] = {"base": base_value(spec, "moving")}
        names = {v.name for v in spec.variables}
        for name in ("g_ref", "force_exponent"):
            if getattr(self, name) is not None and name in names:
                values[name] = getattr(self, name)
        return values

    def vehicle_parameters(self) -> dict[str, float]:
        """The start values of NGVehicle's parameters (SI units); empty without a route."""
        if self.vehicle is None or self.vehicle.track is not None:
            return {}
        return self.vehicle.parameters()


def base_value(spec: ModelSpec, name: str) -> int:
    """The value of ``name`` (``fixed`` or ``moving``) in the ``base`` enumeration of
    ``spec`` (NGDrift, NGCompensator)."""
    declared = spec.variable("base").declared_type
    return [item for item, _ in declared.items].index(name)


# --------------------------------------------------------------------------- [vehicle]

MAX_LEGS = 8
"""NGVehicle's legs: leg1 ... leg8."""

MAX_WAVES = 3
"""NGVehicle's sinusoids per body axis: surge1 ... surge3, likewise sway and heave."""

SEA_AXES: tuple[str, ...] = ("surge", "sway", "heave")
"""The body axes of the sea (or airframe) motion: along the heading, to starboard, down."""

TRACK_COLUMNS: tuple[str, ...] = ("time", "latitude_deg", "longitude_deg", "height_m")
"""The columns of a recorded trajectory file (``time_s`` is read as ``time``)."""

MIN_TRACK_ROWS = 6
"""Fewest rows of a recorded trajectory (a quintic spline needs six points)."""

HEIGHT_RANGE_M = (-1.0e4, 1.0e5)
"""The heights (m) a scenario accepts: normal gravity's height series is for the near Earth."""

MAX_SPEED_KN = 1000.0 / KNOT
"""NGVehicle's fastest leg, 1000 m/s, in knots."""

MAX_LEG_HOURS = 1e7 / 3600.0
"""NGVehicle's longest leg, 1e7 s, in hours."""

MAX_MANOEUVRE_S = 3600.0
"""NGVehicle's longest manoeuvre (s)."""

MAX_AMPLITUDE_M = 100.0
"""NGVehicle's largest amplitude of a sinusoid of the sea motion (m)."""

MAX_PERIOD_S = 1e6
"""NGVehicle's longest period of a sinusoid of the sea motion (s)."""


@dataclass(frozen=True)
class Leg:
    """One leg of a route: a loxodrome at a true heading and speed over ground."""

    heading_deg: float
    speed_kn: float
    hours: float


@dataclass(frozen=True)
class Wave:
    """One sinusoid of a body displacement: amplitude (m) * sin(2 pi t / period + phase)."""

    amplitude_m: float
    period_s: float
    phase_deg: float = 0.0


@dataclass(frozen=True, eq=False)
class Track:
    """A recorded trajectory: time (s from the start of the run), geodetic latitude and
    longitude (deg, longitude unwrapped: no jump of 360 deg) and height (m)."""

    path: Path
    time_s: np.ndarray
    latitude_deg: np.ndarray
    longitude_deg: np.ndarray
    height_m: np.ndarray

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Track) and self.path == other.path and all(
            np.array_equal(getattr(self, n), getattr(other, n))
            for n in ("time_s", "latitude_deg", "longitude_deg", "height_m"))

    def __hash__(self) -> int:
        return hash(self.path)


@dataclass(frozen=True)
class Vehicle:
    """The vehicle that carries the gyro: a route of legs with sea motion (NGVehicle), or a
    recorded :class:`Track`. Angles in degrees, speeds in knots, lengths in m."""

    latitude_deg: float = 45.0
    longitude_deg: float = 0.0
    height_m: float = 0.0
    legs: tuple[Leg, ...] = ()
    """The route; none: the vehicle stays at its start point."""
    manoeuvre_s: float = 120.0
    """Length (s) of each change of heading and speed between legs."""
    surge: tuple[Wave, ...] = ()
    sway: tuple[Wave, ...] = ()
    heave: tuple[Wave, ...] = ()
    track: Track | None = None
    """A recorded trajectory in place of the route (then legs and sea are empty)."""

    @property
    def has_sea(self) -> bool:
        """Whether any sea (or airframe) motion is given."""
        return bool(self.surge or self.sway or self.heave)

    def calm(self) -> Vehicle:
        """The same route without the sea motion."""
        return replace(self, surge=(), sway=(), heave=())

    def model(self) -> vehicle_model.Vehicle:
        """The route and sea motion in SI units (rad, m/s, s, m), as
        :class:`ngfmu.models.vehicle.Vehicle`, the independent twin of NGVehicle."""
        # imported here: the twin needs scipy's integrators, which the many users of a
        # scenario that never build its model (the Monte Carlo workers) need not load
        from ngfmu.models import vehicle as vehicle_model

        if self.track is not None:
            raise ValueError("a recorded trajectory has no NGVehicle route")
        sea = {axis: tuple(vehicle_model.Sinusoid(w.amplitude_m, w.period_s,
                                                  math.radians(w.phase_deg))
                           for w in getattr(self, axis)) for axis in SEA_AXES}
        return vehicle_model.Vehicle(
            latitude0=math.radians(self.latitude_deg), longitude0=math.radians(self.longitude_deg),
            height0=self.height_m, manoeuvre_time=self.manoeuvre_s,
            legs=tuple(vehicle_model.Leg(math.radians(leg.heading_deg), leg.speed_kn * KNOT,
                                         leg.hours * 3600.0) for leg in self.legs),
            **sea)

    def parameters(self) -> dict[str, float]:
        """The start values of NGVehicle's parameters (SI units: rad, m, m/s, s)."""
        return self.model().start_values()


_VEHICLE_KEYS = ("latitude_deg", "longitude_deg", "height_m", "leg", "manoeuvre_s", "sea",
                 "trajectory")
_ROUTE_KEYS = ("latitude_deg", "longitude_deg", "height_m", "leg", "manoeuvre_s", "sea")
_LEG_KEYS = ("heading_deg", "speed_kn", "hours")
_WAVE_KEYS = ("amplitude_m", "period_s", "phase_deg")


def _keys(where: str, content: Any, keys: tuple[str, ...], required: tuple[str, ...] = ()
          ) -> dict[str, Any]:
    if not isinstance(content, dict):
        raise ScenarioError(f"{where} must be a table, not {content!r}")
    for key in content:
        if key not in keys:
            raise ScenarioError(f"{where} unknown key {key!r}; keys: " + ", ".join(keys))
    for key in required:
        if key not in content:
            raise ScenarioError(f"{where} {key} is missing; give " + ", ".join(required))
    return content


def _legs(content: Any, manoeuvre_s: float) -> tuple[Leg, ...]:
    if not isinstance(content, list):
        raise ScenarioError("[vehicle] leg must be an array of tables ([[vehicle.leg]]), "
                            f"not {content!r}")
    if len(content) > MAX_LEGS:
        raise ScenarioError(f"[[vehicle.leg]]: {len(content)} legs, at most {MAX_LEGS} "
                            f"(NGVehicle's leg1 ... leg{MAX_LEGS})")
    legs = []
    for n, leg in enumerate(content, start=1):
        where = f"[[vehicle.leg]] {n}:"
        leg = _keys(where, leg, _LEG_KEYS, required=_LEG_KEYS)
        hours = _in_range(where, "hours", leg["hours"], 0, MAX_LEG_HOURS)
        if hours <= 0:
            raise ScenarioError(f"{where} hours = {leg['hours']!r}: must be > 0")
        if n > 1 and hours * 3600.0 < manoeuvre_s:
            raise ScenarioError(f"{where} hours = {leg['hours']!r}: a leg after the first "
                                f"lasts at least its manoeuvre ([vehicle] manoeuvre_s = "
                                f"{manoeuvre_s:g} s)")
        legs.append(Leg(heading_deg=_number(where, "heading_deg", leg["heading_deg"]),
                        speed_kn=_in_range(where, "speed_kn", leg["speed_kn"], 0, MAX_SPEED_KN),
                        hours=hours))
    return tuple(legs)


def _waves(axis: str, content: Any) -> tuple[Wave, ...]:
    if isinstance(content, dict):
        content = [content]
    if not isinstance(content, list):
        raise ScenarioError(f"[vehicle.sea] {axis} must be a list of "
                            f"{{amplitude_m, period_s, phase_deg}}, not {content!r}")
    if len(content) > MAX_WAVES:
        raise ScenarioError(f"[vehicle.sea] {axis}: {len(content)} sinusoids, at most "
                            f"{MAX_WAVES} (NGVehicle's {axis}1 ... {axis}{MAX_WAVES})")
    waves = []
    for n, wave in enumerate(content, start=1):
        where = f"[vehicle.sea] {axis} {n}:"
        wave = _keys(where, wave, _WAVE_KEYS, required=("amplitude_m", "period_s"))
        period = _in_range(where, "period_s", wave["period_s"], 0, MAX_PERIOD_S)
        if period <= 0:
            raise ScenarioError(f"{where} period_s = {wave['period_s']!r}: must be > 0")
        waves.append(Wave(amplitude_m=_in_range(where, "amplitude_m", wave["amplitude_m"], 0,
                                                MAX_AMPLITUDE_M),
                          period_s=period,
                          phase_deg=_number(where, "phase_deg", wave.get("phase_deg", 0.0))))
    return tuple(waves)


def read_track(path: str | Path, key: str = "[vehicle] trajectory") -> Track:
    """Read a recorded trajectory CSV (header ``time`` or ``time_s``, ``latitude_deg``,
    ``longitude_deg``, ``height_m``, in any order; further columns are ignored).

    Times in s, strictly increasing, from 0; latitudes inside (-90, 90) deg; the
    longitude is unwrapped (a crossing of the 180th meridian is no jump). At least
    :data:`MIN_TRACK_ROWS` rows. Raises :class:`ScenarioError` naming ``key``, the file
    and the row or column.
    """
    path = Path(path)
    where = f"{key} = {str(path)!r}"
    try:
        with path.open(encoding="utf-8") as file:
            header = [h.strip() for h in file.readline().strip().split(",")]
            body = file.read()
    except OSError as error:
        raise ScenarioError(f"{where}: cannot read it: {error.strerror or error}") from error
    names = ["time" if h == "time_s" else h for h in header]
    missing = [c for c in TRACK_COLUMNS if c not in names]
    if missing:
        raise ScenarioError(f"{where}: no column {', '.join(missing)} in the header "
                            f"({', '.join(header) or 'empty'}); columns: "
                            + ", ".join(TRACK_COLUMNS))
    rows = [line for line in body.splitlines() if line.strip()]
    columns: dict[str, list[float]] = {c: [] for c in TRACK_COLUMNS}
    for number, line in enumerate(rows, start=2):
        cells = [c.strip() for c in line.split(",")]
        if len(cells) != len(names):
            raise ScenarioError(f"{where}: line {number} has {len(cells)} values, the header "
                                f"{len(names)}")
        for column in TRACK_COLUMNS:
            cell = cells[names.index(column)]
            try:
                value = float(cell)
            except ValueError:
                value = math.nan
            if not math.isfinite(value):
                raise ScenarioError(f"{where}: line {number}, {column} = {cell!r}: must be a "
                                    "finite number")
            columns[column].append(value)
    if len(rows) < MIN_TRACK_ROWS:
        raise ScenarioError(f"{where}: {len(rows)} rows, at least {MIN_TRACK_ROWS} needed "
                            "(the track is splined)")
    time = np.array(columns["time"])
    latitude = np.array(columns["latitude_deg"])
    if time[0] != 0:
        raise ScenarioError(f"{where}: line 2, time = {time[0]:g}: the first time must be 0 "
                            "(the start of the run)")
    steps = np.diff(time)
    if np.any(steps <= 0):
        bad = int(np.argmax(steps <= 0)) + 3
        raise ScenarioError(f"{where}: line {bad}, time = {time[bad - 2]:g}: times must "
                            "increase strictly")
    outside = np.abs(latitude) >= 90
    if np.any(outside):
        bad = int(np.argmax(outside))
        raise ScenarioError(f"{where}: line {bad + 2}, latitude_deg = {latitude[bad]:g}: "
                            "must be inside (-90, 90) (a route through a pole is refused)")
    height = np.array(columns["height_m"])
    low, high = HEIGHT_RANGE_M
    outside = (height < low) | (height > high)
    if np.any(outside):
        bad = int(np.argmax(outside))
        raise ScenarioError(f"{where}: line {bad + 2}, height_m = {height[bad]:g}: must be "
                            f"in [{low:g}, {high:g}]")
    longitude = np.degrees(np.unwrap(np.radians(columns["longitude_deg"])))
    return Track(path=path, time_s=time, latitude_deg=latitude, longitude_deg=longitude,
                 height_m=height)


def vehicle_from_dict(content: Any, base_dir: Path | None = None) -> Vehicle:
    """Check a ``[vehicle]`` table and build the :class:`Vehicle`; a ``trajectory`` path is
    relative to ``base_dir`` (the scenario file's folder)."""
    content = _keys("[vehicle]", content, _VEHICLE_KEYS)
    if "trajectory" in content:
        others = [k for k in _ROUTE_KEYS if k in content]
        if others:
            raise ScenarioError(f"[vehicle] trajectory and {', '.join(others)}: a recorded "
                                "trajectory replaces the route and the sea; give one or "
                                "the other")
        name = content["trajectory"]
        if not isinstance(name, str) or not name:
            raise ScenarioError(f"[vehicle] trajectory = {name!r}: must be the name of a CSV "
                                "file")
        path = Path(name) if base_dir is None else base_dir / name
        track = read_track(path)
        return Vehicle(latitude_deg=float(track.latitude_deg[0]),
                       longitude_deg=float(track.longitude_deg[0]),
                       height_m=float(track.height_m[0]), track=track)
    sea = _keys("[vehicle.sea]", content.get("sea", {}), SEA_AXES)
    low, high = HEIGHT_RANGE_M
    latitude = _number("vehicle", "latitude_deg", content.get("latitude_deg", 45.0))
    if not -90 < latitude < 90:
        raise ScenarioError(f"[vehicle] latitude_deg = {content['latitude_deg']!r}: must be "
                            "inside (-90, 90)")
    manoeuvre = _in_range("vehicle", "manoeuvre_s", content.get("manoeuvre_s", 120.0), 0,
                          MAX_MANOEUVRE_S)
    if manoeuvre <= 0:
        raise ScenarioError(f"[vehicle] manoeuvre_s = {content['manoeuvre_s']!r}: must be > 0")
    return Vehicle(
        latitude_deg=latitude,
        longitude_deg=_in_range("vehicle", "longitude_deg", content.get("longitude_deg", 0.0),
                                -180, 360),
        height_m=_in_range("vehicle", "height_m", content.get("height_m", 0.0), low, high),
        legs=_legs(content.get("leg", []), manoeuvre),
        manoeuvre_s=manoeuvre,
        **{axis: _waves(axis, sea.get(axis, [])) for axis in SEA_AXES})


FORCE_KEYS: tuple[str, ...] = ("g_ref", "force_exponent")
"""``[gyro]`` keys of the moving base: NGDrift's g_ref (m/s^2, in (0, 1000]) and
force_exponent (in [0, 4])."""


_SCHEMA: dict[str, tuple[str, ...]] = {
    "gyro": (*ALL_COEFFICIENTS, *FORCE_KEYS),
    "compensator": (*ALL_COEFFICIENTS, "method"),
    "site": ("latitude_deg",),
    "axis": ("rho0_deg", "sigma0_deg"),
    "run": ("days", "step_s", "engine"),
    "noise": ("pickoff_noise_arcsec", "pickoff_period_s", "pickoff_resolution_arcsec", "seed",
              "coefficient_noise", "coefficient_correlation_time_s",
              "coefficient_noise_period_s"),
    "vehicle": _VEHICLE_KEYS,
}

MIN_PICKOFF_PERIOD_S = 1e-3
"""The shortest non-zero pick-off period NGDrift takes (s)."""


def _where(table: str) -> str:
    """``[table]`` for a table name; a prefix already in brackets (``[[vehicle.leg]] 2:``)
    as it is."""
    return table if table.startswith("[") else f"[{table}]"


def _number(table: str, key: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ScenarioError(f"{_where(table)} {key} = {value!r}: must be a number")
    number = float(value)
    if not math.isfinite(number):
        raise ScenarioError(f"{_where(table)} {key} = {value!r}: must be finite")
    return number


def _in_range(table: str, key: str, value: Any, low: float, high: float) -> float:
    number = _number(table, key, value)
    if not low <= number <= high:
        raise ScenarioError(f"{_where(table)} {key} = {value!r}: must be in "
                            f"[{low:g}, {high:g}]")
    return number


def _positive(table: str, key: str, value: Any) -> float:
    number = _number(table, key, value)
    if number <= 0:
        raise ScenarioError(f"{_where(table)} {key} = {value!r}: must be > 0")
    return number


def _choice(table: str, key: str, value: Any, choices: tuple[str, ...]) -> str:
    if value not in choices:
        raise ScenarioError(f"[{table}] {key} = {value!r}: must be one of {' | '.join(choices)}")
    return value


def _seed(table: str, key: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= 2**31 - 1:
        raise ScenarioError(f"[{table}] {key} = {value!r}: must be an integer in "
                            f"[0, {2**31 - 1}]")
    return value


def noise_from_table(table: dict[str, Any], name: str = "noise") -> dict[str, float]:
    """NGDrift's noise parameters (SI units) from a ``[noise]`` table in scenario units;
    errors name the table ``name`` and the key."""
    bound = PICKOFF_NOISE_BOUND * RAD_TO_ARCSEC

    def get(key: str, default: Any) -> Any:
        return table.get(key, default)

    period = _in_range(name, "pickoff_period_s", get("pickoff_period_s", 0.0), 0, math.inf)
    if 0 < period < MIN_PICKOFF_PERIOD_S:
        raise ScenarioError(f"[{name}] pickoff_period_s = {period!r}: must be 0 or at least "
                            f"{MIN_PICKOFF_PERIOD_S:g}")
    return {
        "pickoff_noise": _in_range(name, "pickoff_noise_arcsec",
                                   get("pickoff_noise_arcsec", 0.0), 0, bound) / RAD_TO_ARCSEC,
        "pickoff_period": period,
        "pickoff_resolution": _in_range(name, "pickoff_resolution_arcsec",
                                        get("pickoff_resolution_arcsec", 0.0), 0, bound)
        / RAD_TO_ARCSEC,
        "seed": _seed(name, "seed", get("seed", 0)),
        "coefficient_noise": _in_range(name, "coefficient_noise", get("coefficient_noise", 0.0),
                                       0, COEFFICIENT_NOISE_BOUND),
        "coefficient_correlation_time": _positive(
            name, "coefficient_correlation_time_s", get("coefficient_correlation_time_s", DAY)),
        "coefficient_noise_period": _in_range(
            name, "coefficient_noise_period_s", get("coefficient_noise_period_s", 600.0),
            MIN_NOISE_PERIOD, math.inf),
    }


OTHER_TABLES = ("montecarlo",)
"""Tables that other readers check (ngfmu.run.montecarlo); a single run ignores them."""


_LISTED_DEFAULTS = ("gyro", "site", "axis")
"""Tables whose missing keys :attr:`Scenario.defaults` lists."""


def _defaults_used(data: dict[str, Any], scenario: Scenario) -> tuple[str, ...]:
    vehicle = scenario.vehicle
    values = {"gyro": scenario.gyro,
              "site": {"latitude_deg": scenario.latitude_deg},
              "axis": {"rho0_deg": scenario.rho0_deg, "sigma0_deg": scenario.sigma0_deg},
              "vehicle": {} if vehicle is None else {
                  "latitude_deg": vehicle.latitude_deg, "longitude_deg": vehicle.longitude_deg,
                  "height_m": vehicle.height_m}}
    # on a moving base the vehicle gives the latitude; a recorded track gives all three
    tables = ("gyro", "axis") if vehicle is not None else _LISTED_DEFAULTS
    if vehicle is not None and vehicle.track is None:
        tables = (*tables, "vehicle")
    used = []
    for table in tables:
        # the higher harmonics default to 0, the model without them: not worth a note;
        # g_ref, force_exponent are the FMUs' own defaults
        keys = _SCHEMA[table] if table != "vehicle" else tuple(values["vehicle"])
        missing = [k for k in keys if k not in data.get(table, {})
                   and k not in HARMONICS and k not in FORCE_KEYS]
        if missing:
            used.append(f"[{table}] " + ", ".join(f"{k} = {values[table][k]:g}"
                                                 for k in missing))
    return tuple(used)


def scenario_from_dict(data: dict[str, Any], name: str = "scenario",
                       base_dir: Path | None = None) -> Scenario:
    """Check the tables of a parsed TOML document and build the :class:`Scenario`;
    ``base_dir`` is the folder a ``[vehicle] trajectory`` is relative to."""
    for table, content in data.items():
        if table in OTHER_TABLES:
            continue
        if table not in _SCHEMA:
            raise ScenarioError(f"unknown table [{table}]; tables: "
                                + ", ".join(f"[{t}]" for t in _SCHEMA))
        if not isinstance(content, dict):
            raise ScenarioError(f"[{table}] must be a table, not {content!r}")
        for key in content:
            if key not in _SCHEMA[table]:
                raise ScenarioError(f"[{table}] unknown key {key!r}; keys: "
                                    + ", ".join(_SCHEMA[table]))

    def get(table: str, key: str, default: Any) -> Any:
        return data.get(table, {}).get(key, default)

    bound = COEFFICIENT_BOUND
    defaults = _default_coefficients()
    gyro = {m: _in_range("gyro", m, get("gyro", m, defaults[m]), -bound, bound)
            for m in ALL_COEFFICIENTS}
    compensator = {m: _in_range("compensator", m, get("compensator", m, gyro[m]), -bound, bound)
                   for m in ALL_COEFFICIENTS}
    days = _positive("run", "days", get("run", "days", 3.0))
    step_s = _positive("run", "step_s", get("run", "step_s", 600.0))
    if step_s > days * DAY:
        raise ScenarioError(f"[run] step_s = {step_s:g}: must be at most the run length "
                            f"days * 86400 = {days * DAY:g} s")
    scenario = Scenario(
        gyro=gyro, compensator=compensator,
        method=_choice("compensator", "method", get("compensator", "method", "second"), METHODS),
        latitude_deg=_in_range("site", "latitude_deg", get("site", "latitude_deg", 45.0), -90, 90),
        rho0_deg=_in_range("axis", "rho0_deg", get("axis", "rho0_deg", 50.0), 0, 180),
        sigma0_deg=_number("axis", "sigma0_deg", get("axis", "sigma0_deg", 0.0)),
        days=days, step_s=step_s,
        engine=_choice("run", "engine", get("run", "engine", "ssp"), ENGINES),
        name=name,
        noise=noise_from_table(data["noise"]) if "noise" in data else None,
    )
    if "vehicle" in data:
        scenario = _on_vehicle(data, scenario, base_dir)
    else:
        for key in FORCE_KEYS:
            if key in data.get("gyro", {}):
                raise ScenarioError(f"[gyro] {key}: only on a moving base (give [vehicle])")
    return replace(scenario, defaults=_defaults_used(data, scenario))


def _on_vehicle(data: dict[str, Any], scenario: Scenario, base_dir: Path | None) -> Scenario:
    """``scenario`` on the vehicle of ``data``'s ``[vehicle]`` table."""
    if "site" in data:
        raise ScenarioError("[site] and [vehicle]: on a moving base the vehicle gives the "
                            "position ([vehicle] latitude_deg, longitude_deg, height_m, or "
                            "its trajectory); leave out [site]")
    vehicle = vehicle_from_dict(data["vehicle"], base_dir)
    if vehicle.track is not None and vehicle.track.time_s[-1] < scenario.stop_time:
        raise ScenarioError(
            f"[vehicle] trajectory = {str(vehicle.track.path)!r} ends at "
            f"{vehicle.track.time_s[-1]:g} s, before the end of the run (days * 86400 = "
            f"{scenario.stop_time:g} s)")
    gyro = data.get("gyro", {})
    g_ref = _in_range("gyro", "g_ref", gyro["g_ref"], 0, 1000) if "g_ref" in gyro else None
    if g_ref is not None and g_ref <= 0:
        raise ScenarioError(f"[gyro] g_ref = {gyro['g_ref']!r}: must be > 0")
    exponent = (_in_range("gyro", "force_exponent", gyro["force_exponent"], 0, 4)
                if "force_exponent" in gyro else None)
    return replace(scenario, vehicle=vehicle, latitude_deg=vehicle.latitude_deg,
                   g_ref=g_ref, force_exponent=exponent)


def read_toml(path: str | Path) -> dict[str, Any]:
    """The tables of the TOML file at ``path``; raises :class:`ScenarioError`."""
    path = Path(path)
    try:
        with path.open("rb") as file:
            return tomllib.load(file)
    except OSError as error:
        raise ScenarioError(f"cannot read {path}: {error.strerror or error}") from error
    except tomllib.TOMLDecodeError as error:
        raise ScenarioError(f"{path}: not valid TOML: {error}") from error


def load_scenario(path: str | Path) -> Scenario:
    """Read and check the TOML scenario at ``path``; raises :class:`ScenarioError`.

    An empty file (no table) is refused.
    """
    data = read_toml(path)
    if not data:
        raise ScenarioError(f"{path}: the scenario is empty; give at least [gyro] (the "
                            "true drift coefficients) and [site] (see examples/)")
    return scenario_from_dict(data, name=Path(path).stem, base_dir=Path(path).parent)
