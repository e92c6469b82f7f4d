"""The one source of truth for every FMU's variables.

Both the ``modelDescription.xml`` and the C value-reference table of each FMU are
generated from the :class:`ModelSpec` objects in this module (see
:mod:`ngfmu.fmu.codegen`), so the XML and the binary cannot drift apart.

Value references are assigned in declaration order, unique across all types.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass, field, replace
from typing import Literal

from ngfmu.units import DAY, EARTH_RATE, KNOT, RAD_TO_ARCSEC, RAD_TO_DEG, STANDARD_GRAVITY

VariableType = Literal["Real", "Integer", "Boolean", "Enumeration"]
Causality = Literal["parameter", "input", "output", "local", "independent"]
Variability = Literal["constant", "fixed", "tunable", "discrete", "continuous"]


@dataclass(frozen=True)
class Unit:
    """A unit of the model description with its display units.

    ``display`` maps a display-unit name to its factor: value_display = factor * value.
    """

    name: str
    base: dict[str, int]
    display: dict[str, float] = field(default_factory=dict)


UNITS: tuple[Unit, ...] = (
    Unit("rad", {"rad": 1}, {"deg": RAD_TO_DEG, "arcsec": RAD_TO_ARCSEC}),
    Unit("rad/s", {"rad": 1, "s": -1}, {"deg/h": 3600.0 * RAD_TO_DEG}),
    Unit("s", {"s": 1}, {"h": 1.0 / 3600.0, "d": 1.0 / DAY}),
    Unit("1/s", {"s": -1}),
    Unit("m", {"m": 1}, {"km": 1e-3}),
    Unit("m/s", {"m": 1, "s": -1}, {"kn": 1.0 / KNOT, "km/h": 3.6}),
    Unit("m/s2", {"m": 1, "s": -2}),
)


@dataclass(frozen=True)
class EnumerationType:
    """An FMI Enumeration type: items in value order, values 0, 1, 2, ..."""

    name: str
    description: str
    items: tuple[tuple[str, str], ...]
    """(name, description) of each item; its value is its position."""

    def value(self, item: str) -> int:
        """The value of the item called ``item``."""
        names = [name for name, _ in self.items]
        if item not in names:
            raise KeyError(f"{self.name} has no item {item!r}; items: {', '.join(names)}")
        return names.index(item)


@dataclass(frozen=True)
class Variable:
    """One scalar variable of an FMU.

    ``minimum``/``maximum`` are inclusive and written to the XML; ``positive`` adds the
    exclusive bound ``value > 0`` that the XML cannot express (it is stated in the
    description and enforced by the C setter).
    """

    name: str
    type: VariableType
    causality: Causality
    variability: Variability
    description: str
    start: float | int | bool | None = None
    unit: str | None = None
    display_unit: str | None = None
    minimum: float | int | None = None
    maximum: float | int | None = None
    positive: bool = False
    declared_type: EnumerationType | None = None
    depends_on: tuple[str, ...] | None = None
    """For outputs: the inputs and continuous states it depends on directly (None: not
    stated, i.e. all)."""
    derivative_of: str | None = None
    """For a state derivative (causality local): the name of its continuous state."""

    @property
    def initial(self) -> str | None:
        """The FMI ``initial`` attribute implied by causality."""
        if self.causality in ("output", "local"):
            return "calculated"
        if self.causality == "parameter":
            return "exact"
        return None

    @property
    def settable(self) -> bool:
        """Whether fmi2SetXXX may ever address this variable."""
        return self.causality in ("parameter", "input")


@dataclass(frozen=True)
class ModelSpec:
    """An FMU: identifier, description and its variables in value-reference order."""

    identifier: str
    description: str
    variables: tuple[Variable, ...]
    sources: tuple[str, ...]
    """C sources of the model glue and the math core, relative to ``fmu_src``."""
    enumerations: tuple[EnumerationType, ...] = ()
    default_stop_time: float = 3 * DAY
    default_step_size: float = 600.0
    default_tolerance: float = 1e-12
    version: str = "0.1.0"
    max_input_derivative_order: int = 0
    """Highest order of fmi2SetRealInputDerivatives the FMU uses (0: none; > 0 writes
    canInterpolateInputs="true")."""
    model_exchange: str | None = None
    """Why the FMU is Co-Simulation only (None: it has continuous states and also declares
    Model Exchange); stated in the XML's description."""
    parts: tuple[ModelSpec, ...] = ()
    """For a composite FMU: the models it is made of, stepped in this order."""
    links: tuple[tuple[str, str, str, str], ...] = ()
    """For a composite FMU: (part, output, part, input) connections, Real to Real."""
    max_output_derivative_order: int = 0
    """Highest order of fmi2GetRealOutputDerivatives (0: not provided); the C model
    declares which outputs have them."""

    def value_reference(self, name: str) -> int:
        """The value reference of the variable called ``name``."""
        for vr, var in enumerate(self.variables):
            if var.name == name:
                return vr
        raise KeyError(f"{self.identifier} has no variable {name!r}")

    def variable(self, name: str) -> Variable:
        """The variable called ``name``."""
        return self.variables[self.value_reference(name)]

    @property
    def derivatives(self) -> tuple[Variable, ...]:
        """The state derivatives in value-reference order."""
        return tuple(var for var in self.variables if var.derivative_of is not None)

    @property
    def states(self) -> tuple[Variable, ...]:
        """The continuous states, in the order of :attr:`derivatives` (the state vector)."""
        return tuple(self.variable(var.derivative_of) for var in self.derivatives
                     if var.derivative_of is not None)

    @property
    def has_model_exchange(self) -> bool:
        """Whether the FMU declares the Model Exchange interface beside Co-Simulation."""
        return self.model_exchange is None

    @property
    def guid(self) -> str:
        """A GUID derived from everything an importer relies on: same spec, same GUID."""
        text = repr((self.identifier, self.version, self.variables))
        digest = hashlib.sha256(text.encode()).hexdigest()
        return "{" + "-".join((digest[:8], digest[8:12], digest[12:16], digest[16:20],
                               digest[20:32])) + "}"


def _angle(name: str, description: str, start: float, lo: float | None, hi: float | None,
           display: str = "deg") -> Variable:
    return Variable(name, "Real", "parameter", "fixed", description, start=start,
                    unit="rad", display_unit=display, minimum=lo, maximum=hi)


COEFFICIENT_BOUND = 1.0
"""Largest |m_ij| accepted: ten times the paper's largest case; real gyros have ~1e-2."""


def _coefficient(name: str, description: str) -> Variable:
    return Variable(name, "Real", "parameter", "fixed",
                    f"{description} (dimensionless, torque / (I*Omega*U))", start=0.01,
                    minimum=-COEFFICIENT_BOUND, maximum=COEFFICIENT_BOUND)


def _estimate(v: Variable) -> Variable:
    return Variable(v.name, v.type, v.causality, v.variability,
                    "Estimate of the " + v.description[0].lower() + v.description[1:],
                    start=v.start, minimum=v.minimum, maximum=v.maximum)


def _output(name: str, description: str, unit: str | None = None,
            display_unit: str | None = None, depends_on: tuple[str, ...] = ()) -> Variable:
    return Variable(name, "Real", "output", "continuous", description,
                    unit=unit, display_unit=display_unit, depends_on=depends_on)


TIME = Variable("time", "Real", "independent", "continuous",
                "Simulation time", unit="s")

DRIFT_COEFFICIENTS = (
    _coefficient("m11", "Conservative drift coefficient of sin(gamma): axial mass unbalance"),
    _coefficient("m12", "Conservative drift coefficient of sin(2 gamma): rotor ellipticity"),
    _coefficient("m21", "Non-conservative drift coefficient of sin(gamma)"),
    _coefficient("m22", "Non-conservative drift coefficient of sin(2 gamma)"),
)

HARMONIC_COEFFICIENTS = tuple(
    Variable(f"m{i}{j}", "Real", "parameter", "fixed",
             f"{kind} drift coefficient of sin({j} gamma), sign (-1)^(j+1) as harmonics.md "
             "(dimensionless, torque / (I*Omega*U))", start=0.0,
             minimum=-COEFFICIENT_BOUND, maximum=COEFFICIENT_BOUND)
    for i, kind in ((1, "Conservative"), (2, "Non-conservative")) for j in range(3, 7))
"""m13 ... m16 and m23 ... m26 (harmonics.md), default 0. They come after every other
variable so that the value references of the two-harmonic model stay as they were."""

HARMONICS = 6
"""Harmonics of the torque in gamma that the FMUs take: m_i1 ... m_i6."""

ALL_COEFFICIENTS = ("m11", "m12", "m21", "m22", *(v.name for v in HARMONIC_COEFFICIENTS))
"""Every drift coefficient of the FMUs, in value-reference order."""

SITE_AND_AXIS = (
    _angle("latitude", "Geographic latitude of the gyro site, in [-pi/2, pi/2]",
           math.radians(45.0), -math.pi / 2, math.pi / 2),
    _angle("rho0", "Initial polar distance of the rotor axis from the Earth's axis, in [0, pi]",
           math.radians(50.0), 0.0, math.pi),
    _angle("sigma0", "Initial azimuth of the rotor axis from the local meridian plane "
           "(the xi1 axis) at the start time", 0.0, None, None),
    Variable("earth_rate", "Real", "parameter", "fixed",
             "Rotation rate of the Earth, U (> 0, at most 0.01 rad/s)", start=EARTH_RATE,
             unit="rad/s", display_unit="deg/h", maximum=1e-2, positive=True),
)

TOLERANCE = Variable(
    "tolerance", "Real", "parameter", "fixed",
    "Integrator tolerance when fmi2SetupExperiment defines none (dimensionless): DOP853's "
    "relative and absolute tolerance; the full model on a fixed base (Taylor series) takes "
    "it as the truncation each step may leave on the unit axis",
    start=1e-12, minimum=1e-15, maximum=1e-3)

_STATES = ("k_x", "k_y", "k_z")
AXIS_OUTPUTS = (
    _output("k_x", "Rotor axis, component along xi1 (inertial frame, unit vector; "
            "a continuous state in Model Exchange)", depends_on=("k_x",)),
    _output("k_y", "Rotor axis, component along xi2 (inertial frame, unit vector; "
            "a continuous state in Model Exchange)", depends_on=("k_y",)),
    _output("k_z", "Rotor axis, component along xi3 = Earth's axis (unit vector; "
            "a continuous state in Model Exchange)", depends_on=("k_z",)),
    _output("mu", "cos(rho) of the rotor axis (dimensionless)", depends_on=_STATES),
    _output("rho", "Polar distance of the rotor axis from the Earth's axis", "rad", "deg",
            depends_on=_STATES),
    _output("sigma", "Azimuth of the rotor axis in the equatorial plane from xi1, "
            "continuous (unwrapped); held while the axis is at a pole", "rad", "deg",
            depends_on=_STATES),
    _output("drift_angle", "Great-circle angle between the rotor axis and its initial "
            "direction", "rad", "arcsec", depends_on=_STATES),
)

AXIS_DERIVATIVES = tuple(
    Variable(f"der({name})", "Real", "local", "continuous",
             f"Time derivative of {name}: earth_rate * m(k, up(tau)), the pole-regular "
             "drift field", unit="1/s", derivative_of=name)
    for name in _STATES)

PICKOFF_NOISE_BOUND = 0.01
"""Largest pick-off noise and resolution accepted (rad, about 0.6 deg): the readings are
small-angle perturbations of the axis (calibration.md)."""

COEFFICIENT_NOISE_BOUND = 0.1
"""Largest standard deviation of the random drift of a coefficient (dimensionless)."""

MIN_NOISE_PERIOD = 1.0
"""Shortest update interval of the random drift (s): each update restarts the integrator."""

NOISE_PARAMETERS = (
    Variable("pickoff_noise", "Real", "parameter", "fixed",
             "Standard deviation of each of the two pick-off reading angles (about e_rho and "
             "e_sigma of the axis), in [0, 0.01]; 0: noise-free readings", start=0.0,
             unit="rad", display_unit="arcsec", minimum=0.0, maximum=PICKOFF_NOISE_BOUND),
    Variable("pickoff_period", "Real", "parameter", "fixed",
             "Pick-off reading period T_p: readings at start + n T_p, held between them; 0: a "
             "reading at every communication point (>= 0)", start=0.0, unit="s",
             display_unit="h", minimum=0.0),
    Variable("pickoff_resolution", "Real", "parameter", "fixed",
             "Quantisation step of the reading's polar distance and azimuth, in [0, 0.01]; "
             "0: none", start=0.0, unit="rad", display_unit="arcsec", minimum=0.0,
             maximum=PICKOFF_NOISE_BOUND),
    Variable("seed", "Integer", "parameter", "fixed",
             "Seed of the counter-based generator of the pick-off noise and the random drift, "
             "in [0, 2147483647]", start=0, minimum=0, maximum=2**31 - 1),
    Variable("coefficient_noise", "Real", "parameter", "fixed",
             "Standard deviation of the Gauss-Markov perturbation of each drift coefficient "
             "m_ij, in [0, 0.1] (dimensionless); 0: none", start=0.0, minimum=0.0,
             maximum=COEFFICIENT_NOISE_BOUND),
    Variable("coefficient_correlation_time", "Real", "parameter", "fixed",
             "Correlation time tau_c of the random drift of the coefficients (> 0)",
             start=86400.0, unit="s", display_unit="h", positive=True),
    Variable("coefficient_noise_period", "Real", "parameter", "fixed",
             "Interval T_m of the exact updates of the random drift (>= 1 s); the integrator "
             "restarts at each update", start=600.0, unit="s", display_unit="h",
             minimum=MIN_NOISE_PERIOD),
)
"""The sensor and the random drift (calibration.md). They come after the harmonics, so the
value references of the earlier variables stay as they were; the defaults leave every
result as it was, bit for bit."""

READINGS = tuple(
    _output(f"k_meas_{axis}", f"Pick-off reading of the rotor axis, component along xi{i + 1} "
            "(unit vector): the latest reading at or before the communication point; equal "
            "to k_" + axis + " with the default noise parameters", depends_on=_STATES)
    for i, axis in enumerate("xyz"))
"""NGDrift's readings of the axis."""
BASE = EnumerationType(
    "Base", "What carries the gyro (moving-base.md)",
    (
        ("fixed", "A site fixed to the rotating Earth at the latitude: the vertical is up(tau)"),
        ("moving", "A vehicle: the vertical is the direction of the specific force f_x, f_y, "
                   "f_z, the torque scales with (|f|/g_ref)^force_exponent"),
    ),
)

_DEFAULT_LATITUDE = math.radians(45.0)
_START_FORCE = (STANDARD_GRAVITY * math.cos(_DEFAULT_LATITUDE), 0.0,
                STANDARD_GRAVITY * math.sin(_DEFAULT_LATITUDE))
"""The start of the specific-force inputs: g_ref along the vertical of the default site
(45 degrees) at the start time, where xi1 lies in the meridian plane."""

FORCE_INPUTS = tuple(
    Variable(f"f_{axis}", "Real", "input", "continuous",
             f"Specific force on the rotor, component along xi{i + 1} (inertial frame; used "
             "only when base = moving; start: g_ref along the vertical of a site at 45 degrees "
             "at the start time). Held over a communication step unless "
             "fmi2SetRealInputDerivatives (orders 1, 2) gives its derivatives at the step's "
             "start; a zero, infinite or NaN force is refused at fmi2DoStep",
             start=start, unit="m/s2")
    for i, (axis, start) in enumerate(zip("xyz", _START_FORCE, strict=True)))
"""f_x, f_y, f_z: what NGVehicle computes (moving-base.md, "Specific force")."""

MOVING_BASE = (
    Variable("base", "Enumeration", "parameter", "fixed",
             "What carries the gyro: 0 fixed (a site at the latitude, the model of the paper), "
             "1 moving (the vertical along the specific-force inputs f_x, f_y, f_z)",
             start=BASE.value("fixed"), minimum=0, maximum=len(BASE.items) - 1,
             declared_type=BASE),
    Variable("g_ref", "Real", "parameter", "fixed",
             "Specific force at which the drift coefficients are stated (> 0, at most "
             "1000 m/s2); the torque scales with (|f|/g_ref)^force_exponent on a moving base",
             start=STANDARD_GRAVITY, unit="m/s2", maximum=1000.0, positive=True),
    Variable("force_exponent", "Real", "parameter", "fixed",
             "Exponent p of the scale (|f|/g_ref)^p of the torque on a moving base, in [0, 4] "
             "(1: torques proportional to the suspension's load, as for mass unbalance; "
             "dimensionless)", start=1.0, minimum=0.0, maximum=4.0),
    *FORCE_INPUTS,
)
"""The moving base of NGDrift (moving-base.md). After every other variable, so the value
references of the fixed-base model stay as they were."""

NGDRIFT = ModelSpec(
    identifier="NGDrift",
    description="Drift of the rotor axis of a non-contact gyroscope fixed to the rotating "
    "Earth (base = fixed) or carried by a vehicle (base = moving: the vertical along the "
    "specific force) under the suspension torque (m11, m12 conservative; m21, m22 "
    "non-conservative)",
    variables=(TIME, *DRIFT_COEFFICIENTS, *SITE_AND_AXIS, TOLERANCE, *AXIS_OUTPUTS,
               *AXIS_DERIVATIVES, *HARMONIC_COEFFICIENTS, *NOISE_PARAMETERS, *READINGS,
               *MOVING_BASE),
    sources=("models/NGDrift/ngdrift.c", "models/NGDrift/ngdrift_me.c",
             "models/NGDrift/ngdrift_noise.c", "core/noise.c", "core/drift_propagator.c",
             "core/drift_taylor.c", "core/drift_field.c", "core/drift_jacobian.c", "core/dop853.c"),
    enumerations=(BASE,),
    max_input_derivative_order=2,
)

COMPENSATION_METHOD = EnumerationType(
    "CompensationMethod", "How the compensator predicts the drifted axis",
    (
        ("none", "The axis is assumed fixed in the inertial frame"),
        ("first", "First approximation (3.1), in closed form"),
        ("improved", "The paper's improved first approximation (3.1)+(3.2)+(3.4)"),
        ("second", "Second-order averaging with first- and second-order periodic terms, "
                   "pole-regular vector form"),
        ("numerical", "Numerical propagation of the full model (as NGDrift)"),
    ),
)

_INITIAL_AXIS = (math.sin(math.radians(50.0)), 0.0, math.cos(math.radians(50.0)))
MEASURED_AXIS = tuple(
    Variable(f"k_meas_{axis}", "Real", "input", "continuous",
             f"Measured rotor axis, component along xi{i + 1} (inertial frame); "
             "normalised before use", start=start)
    for i, (axis, start) in enumerate(zip("xyz", _INITIAL_AXIS, strict=True)))
_MEASURED_NAMES = tuple(v.name for v in MEASURED_AXIS)

COMPENSATOR_BASE = Variable(
    "base", "Enumeration", "parameter", "fixed",
    "What carries the gyro: 0 fixed (a site at the latitude), 1 moving (a vehicle: numerical "
    "integrates the full model along the measured f_x, f_y, f_z, held over each step or the "
    "quadratic of their input derivatives; first, "
    "improved and second average over the turn of the vertical of nav_latitude, "
    "nav_longitude, tilted by the Coriolis and transport terms of the position's rates, with "
    "the coefficients times r s (r = U/(U + lambda'), s the torque's scale), and neglect the "
    "waves' rectified drift, the second-order effect of the slowly changing latitude and "
    "the height; they take m11 ... m22 only)",
    start=BASE.value("fixed"), minimum=0, maximum=len(BASE.items) - 1, declared_type=BASE)

COMPENSATOR_MOVING_BASE = (
    COMPENSATOR_BASE,
    *MOVING_BASE[1:3],
    *(Variable(f"f_{axis}", "Real", "input", "continuous",
               f"Specific force measured by the navigation system, component along xi{i + 1} "
               "(inertial frame; used only when base = moving: the vertical of numerical, "
               "and the torque's scale (|f|/g_ref)^force_exponent of every method). Held over "
               "a communication step, or for numerical the quadratic of its derivatives of "
               "orders 1 and 2 (fmi2SetRealInputDerivatives); a zero force is refused at "
               "fmi2DoStep",
               start=start, unit="m/s2")
      for i, (axis, start) in enumerate(zip("xyz", _START_FORCE, strict=True))),
    Variable("nav_latitude", "Real", "input", "continuous",
             "Geodetic latitude of the vehicle from the navigation system, in [-pi/2, pi/2] "
             "(used only when base = moving, by first, improved and second)",
             start=_DEFAULT_LATITUDE, unit="rad", display_unit="deg",
             minimum=-math.pi / 2, maximum=math.pi / 2),
    Variable("nav_longitude", "Real", "input", "continuous",
             "Longitude of the vehicle from the navigation system, continuous (unwrapped; "
             "used only when base = moving, by first, improved and second): the vertical's "
             "phase in xi is earth_rate t + nav_longitude - its value at the start time",
             start=0.0, unit="rad", display_unit="deg"),
)
"""NGCompensator on a moving base (moving-base.md): the parameters of NGDrift's moving base,
the navigation system's specific force and position. After every other variable."""

NGCOMPENSATOR = ModelSpec(
    identifier="NGCompensator",
    description="Onboard drift compensator of a non-contact gyroscope: predicts the drifted "
    "rotor axis from estimated drift coefficients and the initial axis, and compares it "
    "with the measured axis; at a fixed site or (base = moving) on a vehicle, from the "
    "navigation system's specific force and position",
    variables=(
        TIME,
        *(_estimate(v) for v in DRIFT_COEFFICIENTS),
        *SITE_AND_AXIS,
        TOLERANCE,
        Variable("method", "Enumeration", "parameter", "fixed",
                 "Prediction method: 0 none, 1 first, 2 improved, 3 second, 4 numerical",
                 start=COMPENSATION_METHOD.value("second"), minimum=0,
                 maximum=len(COMPENSATION_METHOD.items) - 1, declared_type=COMPENSATION_METHOD),
        *MEASURED_AXIS,
        _output("k_hat_x", "Predicted rotor axis, component along xi1 (unit vector)"),
        _output("k_hat_y", "Predicted rotor axis, component along xi2 (unit vector)"),
        _output("k_hat_z", "Predicted rotor axis, component along xi3 (unit vector)"),
        _output("rho_hat", "Predicted polar distance of the axis from the Earth's axis",
                "rad", "deg"),
        _output("sigma_hat", "Predicted azimuth of the axis, continuous (unwrapped)",
                "rad", "deg"),
        _output("residual", "Great-circle angle between the measured axis and the predicted "
                "axis at the instant of the measurement (the communication point at which "
                "the inputs were set)", "rad", "arcsec", depends_on=_MEASURED_NAMES),
        Variable("regime", "Integer", "output", "discrete",
                 "Regime of (3.1): 1 to the north pole, 2 to the south pole, 3 to mu_star, "
                 "4 away from mu_star to a pole, 0 on a boundary |f1mu| = |f2mu|; with higher "
                 "harmonics (harmonics.md) the same codes for the equilibrium of F the axis "
                 "tends to from its start, 5 a multiple root of F (semi-stable), 0 a "
                 "multiple root at a pole",
                 depends_on=()),
        Variable("mu_star", "Real", "output", "discrete",
                 "The equilibrium mu* = f1mu/f2mu of (3.1) in regimes 3 (stable) and 4 "
                 "(unstable); in the other regimes, which have none, the limit of cos(rho) "
                 "of (3.1) as time goes on (+1 or -1: the pole the axis tends to)",
                 depends_on=()),
        *(_estimate(v) for v in HARMONIC_COEFFICIENTS),
        *COMPENSATOR_MOVING_BASE,
    ),
    sources=("models/NGCompensator/ngcompensator.c", "core/first_approximation.c",
             "core/moving_compensation.c",
             "core/harmonic_first.c", "core/harmonic_terms.c", "core/harmonic_second.c",
             "core/second_approximation.c",
             "core/second_order_terms.c",
             "core/drift_propagator.c", "core/drift_taylor.c", "core/drift_field.c",
             "core/dop853.c"),
    enumerations=(COMPENSATION_METHOD, BASE),
    model_exchange="Co-Simulation only: the closed-form methods (none, first, improved) have "
    "no continuous states, and the states of second and numerical would change with the "
    "method parameter, so one fixed state vector cannot describe all methods",
    max_input_derivative_order=2,
)

AXIS = ("k_x", "k_y", "k_z")
"""NGDrift's outputs of the rotor axis, in the inertial frame."""

PREDICTION = ("k_hat_x", "k_hat_y", "k_hat_z")
"""NGCompensator's outputs of the predicted axis."""

LINKS = tuple((f"k_meas_{a}", f"k_meas_{a}") for a in "xyz")
"""The coupled system's connections: NGDrift's readings to NGCompensator's measured axis."""

READING = tuple(f"k_meas_{a}" for a in "xyz")
"""NGDrift's outputs of the pick-off readings."""


def part_variable_name(part: ModelSpec, var: Variable) -> str:
    """The name of ``part``'s variable ``var`` in a composite FMU, e.g. ``NGDrift.m11``."""
    return f"{part.identifier}.{var.name}"


def composite_spec(identifier: str, description: str, glue: str,
                   parts: tuple[ModelSpec, ...],
                   links: tuple[tuple[str, str, str, str], ...],
                   passed: tuple[tuple[str, str], ...] = ()) -> ModelSpec:
    """A composite FMU whose variables are derived from its parts' tables.

    Every variable of every part but ``time`` and the inputs that a link feeds appears
    under the name ``<Part>.<name>`` with its type, unit, bounds and enumeration. The
    inputs ``passed`` ((part, input) pairs) are inputs of the composite, passed to their
    part before it steps (held over the step: a composite takes no input derivatives); no
    output depends on one directly. Every other input must be fed by a link. ``glue`` is the C
    source that steps the parts (relative to ``fmu_src``); the parts' math core sources
    are compiled once.
    """
    linked = {(to_part, to_input) for _, _, to_part, to_input in links}
    for from_part, output, to_part, to_input in links:
        specs = {p.identifier: p for p in parts}
        if (specs[from_part].variable(output).causality != "output"
                or specs[to_part].variable(to_input).causality != "input"):
            raise ValueError(f"link {from_part}.{output} -> {to_part}.{to_input} is not "
                             "output -> input")
    variables = [TIME]
    for part in parts:
        for var in part.variables:
            if (var.causality == "independent" or (part.identifier, var.name) in linked
                    or var.derivative_of is not None):
                continue  # time, inputs fed inside, and a part's Model Exchange derivatives
            if var.causality == "input" and (part.identifier, var.name) not in passed:
                raise ValueError(f"{part.identifier}.{var.name} is an input no link feeds")
            depends_on = () if var.causality == "output" else None
            variables.append(replace(var, name=part_variable_name(part, var),
                                     depends_on=depends_on))
    core = (source for part in parts for source in part.sources
            if not source.startswith("models/"))
    enumerations = {e.name: e for part in parts for e in part.enumerations}
    return ModelSpec(identifier=identifier, description=description, variables=tuple(variables),
                     sources=(glue, *dict.fromkeys(core)),
                     enumerations=tuple(enumerations.values()), parts=parts, links=links,
                     model_exchange="Co-Simulation only: its parts step together, and the "
                     "compensator's states change with its method")


NGSYSTEM = composite_spec(
    "NGSystem",
    "The gyro (NGDrift) and its onboard drift compensator (NGCompensator) in one FMU: "
    "each step advances the gyro, feeds its pick-off readings k_meas to the compensator's "
    "measured axis k_meas, then advances the compensator (Gauss-Seidel, no delay); the inputs "
    "NGDrift.f_x, NGDrift.f_y, NGDrift.f_z go to the gyro (base = moving), held over each step",
    "models/NGSystem/ngsystem.c",
    (NGDRIFT, NGCOMPENSATOR),
    tuple(("NGDrift", k, "NGCompensator", k_meas) for k, k_meas in LINKS),
    (*(("NGDrift", v.name) for v in FORCE_INPUTS),
     *(("NGCompensator", name) for name in ("f_x", "f_y", "f_z", "nav_latitude",
                                             "nav_longitude"))),
)



def _vehicle_parameter(name: str, description: str, start: float, unit: str,
                       display_unit: str | None = None, minimum: float | None = None,
                       maximum: float | None = None, positive: bool = False) -> Variable:
    return Variable(name, "Real", "parameter", "fixed", description, start=start, unit=unit,
                    display_unit=display_unit, minimum=minimum, maximum=maximum,
                    positive=positive)


VEHICLE_LEGS = 8
"""Legs of NGVehicle's route: leg1_* ... leg8_*."""

VEHICLE_SEA_AXES = ("surge", "sway", "heave")
VEHICLE_SINUSOIDS = 3
"""Sinusoids per axis of the sea (or airframe) motion: surge1_* ... heave3_*."""

MAX_LEG_DURATION = 1e7
"""Longest leg of NGVehicle, s (116 days)."""

_SEA_DIRECTION = {"surge": "along the heading", "sway": "to starboard", "heave": "down"}

VEHICLE_LEG_PARAMETERS = tuple(
    var for i in range(1, VEHICLE_LEGS + 1) for var in (
        _vehicle_parameter(f"leg{i}_heading", f"True heading of leg {i} (from north towards "
                           "east)", 0.0, "rad", "deg"),
        _vehicle_parameter(f"leg{i}_speed", f"Speed over ground on leg {i} (>= 0)", 0.0, "m/s",
                           "kn", minimum=0.0, maximum=1000.0),
        _vehicle_parameter(f"leg{i}_duration", f"Duration of leg {i}, its manoeuvre included; "
                           "0 ends the route (the later legs are ignored); a leg after the "
                           "first lasts at least manoeuvre_time", 0.0, "s", "h", minimum=0.0,
                           maximum=MAX_LEG_DURATION)))

VEHICLE_SEA_PARAMETERS = tuple(
    var for axis in VEHICLE_SEA_AXES for j in range(1, VEHICLE_SINUSOIDS + 1) for var in (
        _vehicle_parameter(f"{axis}{j}_amplitude", f"Amplitude of sinusoid {j} of the {axis} "
                           f"displacement ({_SEA_DIRECTION[axis]}), A in A sin(2 pi t/T + "
                           "phase)", 0.0, "m", minimum=0.0, maximum=100.0),
        _vehicle_parameter(f"{axis}{j}_period", f"Period T of sinusoid {j} of the {axis} "
                           "displacement (> 0 when its amplitude is not 0)", 10.0, "s",
                           minimum=0.0, maximum=1e6),
        _vehicle_parameter(f"{axis}{j}_phase", f"Phase of sinusoid {j} of the {axis} "
                           "displacement at the start time", 0.0, "rad", "deg")))

NGVEHICLE = ModelSpec(
    identifier="NGVehicle",
    description="A ship or aircraft on the rotating WGS-84 Earth (moving-base.md): loxodrome "
    "legs at constant height joined by linear manoeuvres in heading and speed, sinusoidal "
    "surge, sway and heave; outputs the specific force in the inertial frame xi (with its "
    "first and second time derivatives through fmi2GetRealOutputDerivatives) and the route",
    variables=(
        TIME,
        _vehicle_parameter("latitude0", "Geodetic latitude of the start point, in [-pi/2, pi/2]",
                           math.radians(45.0), "rad", "deg", -math.pi / 2, math.pi / 2),
        _vehicle_parameter("longitude0", "Longitude of the start point; at the start time xi1 "
                           "lies in its meridian plane", 0.0, "rad", "deg"),
        _vehicle_parameter("height0", "Height of the route above the WGS-84 ellipsoid",
                           0.0, "m", minimum=-1e4, maximum=1e5),
        *VEHICLE_LEG_PARAMETERS,
        _vehicle_parameter("manoeuvre_time", "Length of each change of heading (the shorter "
                           "way; 180 deg to starboard) and speed, linear in time from the start "
                           "of a leg, and of the stop after the last leg (> 0)", 120.0, "s",
                           maximum=3600.0, positive=True),
        *VEHICLE_SEA_PARAMETERS,
        SITE_AND_AXIS[3],
        _output("f_x", "Specific force (what an ideal accelerometer reads), component along "
                "xi1 of the inertial frame", "m/s2", depends_on=()),
        _output("f_y", "Specific force, component along xi2 of the inertial frame", "m/s2",
                depends_on=()),
        _output("f_z", "Specific force, component along xi3 = the Earth's axis", "m/s2",
                depends_on=()),
        _output("latitude", "Geodetic latitude of the route point (the vehicle without its "
                "sea motion)", "rad", "deg", depends_on=()),
        _output("longitude", "Longitude of the route point, continuous (unwrapped)", "rad",
                "deg", depends_on=()),
        _output("height", "Height of the route point above the ellipsoid", "m", depends_on=()),
        _output("v_north", "Velocity of the route point over ground, north", "m/s", "kn",
                depends_on=()),
        _output("v_east", "Velocity of the route point over ground, east", "m/s", "kn",
                depends_on=()),
        _output("v_down", "Velocity of the route point, down (0: the route keeps its height)",
                "m/s", "kn", depends_on=()),
        _output("heading", "True heading of the route, in [0, 2 pi)", "rad", "deg",
                depends_on=()),
    ),
    sources=("models/NGVehicle/ngvehicle.c", "core/vehicle_route.c", "core/taylor_jet.c",
             "core/dop853.c"),
    default_stop_time=DAY,
    default_step_size=60.0,
    model_exchange="Co-Simulation only: the route is integrated inside the FMU from one "
    "breakpoint of heading or speed to the next, and it has no continuous states of its own",
    max_output_derivative_order=2,
)

MODELS: dict[str, ModelSpec] = {spec.identifier: spec
                                for spec in (NGDRIFT, NGCOMPENSATOR, NGSYSTEM, NGVEHICLE)}
