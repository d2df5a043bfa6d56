"""Parameter dataclasses: every number a problem defines, in SI units.

Each class is ``@dataclass(frozen=True, slots=True, kw_only=True)``. A physical
field carries its unit and its plausible range in the field metadata
(:func:`quantity`); ``__post_init__`` rejects a value outside that range (or not
a finite number) with a :class:`~blendopt.errors.ParameterError` naming the
field, the range and the unit. The problem reader (:mod:`blendopt.problem`)
applies the same ranges in the units the user wrote, so a user sees the key
and unit of the file, and a Python user who builds a dataclass directly sees
the field name and the SI unit.

This module holds data and validation only: the physics that uses these
parameters is in :mod:`blendopt.physics`.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import MISSING, dataclass, field, fields, is_dataclass
from typing import Any

import numpy as np

from blendopt.errors import ParameterError

_PARAM = dict(frozen=True, slots=True, kw_only=True)


def _read_only(x: np.ndarray) -> np.ndarray:
    """A read-only copy of a parameter array (a parameter is never changed in place: the digest and the
    simulator's caches rely on it; the caller's own array stays writable)."""
    out = np.array(x, dtype=float)
    out.setflags(write=False)
    return out


def _set_read_only_state(obj, state) -> None:
    """A parameter dataclass' pickled state restored with its arrays read-only (see :func:`_read_only`)."""
    for f, value in zip(fields(obj), state, strict=True):
        object.__setattr__(obj, f.name, _read_only(value) if isinstance(value, np.ndarray) else value)


def exact_least_squares(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The least-squares solution of ``a x = b``, computed exactly and rounded once.

    The normal equations ``a^T a x = a^T b`` are formed and solved in rational
    arithmetic (:class:`fractions.Fraction` of the floats as given), so the result is
    the exact minimiser of the squared residual of the data as stored, rounded to
    the nearest double. Unlike ``np.linalg.lstsq`` (LAPACK through the BLAS
    kernel the CPU selects) it gives the same bits on every machine, BLAS kernel
    and thread count: a derived parameter, hence a problem's digest, never depends
    on the machine. Meant for the small fits of parameter derivation (a few rows,
    a few columns); ``a`` must have full column rank.

    Parameters
    ----------
    a : numpy.ndarray
        Design matrix, shape (m, n), m >= n [-].
    b : numpy.ndarray
        Observations, shape (m,) [-].

    Returns
    -------
    numpy.ndarray
        The solution, shape (n,) [-].
    """
    from fractions import Fraction

    rows = [[Fraction(float(v)) for v in row] for row in np.asarray(a, dtype=float)]
    obs = [Fraction(float(v)) for v in np.asarray(b, dtype=float)]
    n = len(rows[0])
    # augmented normal equations [a^T a | a^T b], exact
    m = [[sum((r[i] * r[j] for r in rows), Fraction(0)) for j in range(n)]
         + [sum((r[i] * y for r, y in zip(rows, obs, strict=True)), Fraction(0))] for i in range(n)]
    for c in range(n):  # Gauss-Jordan elimination, exact: pivoting only avoids zero pivots
        p = next((r for r in range(c, n) if m[r][c] != 0), None)
        if p is None:
            raise ValueError("exact_least_squares: the design matrix is rank deficient")
        m[c], m[p] = m[p], m[c]
        for r in range(n):
            if r != c and m[r][c] != 0:
                f = m[r][c] / m[c][c]
                m[r] = [x - f * y for x, y in zip(m[r], m[c], strict=True)]
    return np.array([float(m[i][n] / m[i][i]) for i in range(n)])


# ---------------------------------------------------------------------------
# Field metadata and validation
# ---------------------------------------------------------------------------


def quantity(unit: str, lo: float, hi: float, *, lo_open: bool = False, hi_open: bool = False,
             integer: bool = False, doc: str = "", default: Any = MISSING) -> Any:
    """A dataclass field for a physical number with its unit and plausible range.

    Parameters
    ----------
    unit : str
        SI unit of the field, as printed in messages ("-" for dimensionless).
    lo, hi : float
        Plausible range; a value outside it is rejected.
    lo_open, hi_open : bool
        Whether the bounds themselves are excluded.
    integer : bool
        The value must be a whole number.
    doc : str
        One line describing the field.
    default : optional
        Only for optional limits (e.g. a pack power limit); physical fields have none.
    """
    return field(default=default, metadata={"unit": unit, "range": (lo, hi), "open": (lo_open, hi_open),
                           "integer": integer, "doc": doc})


def describe_range(lo: float, hi: float, lo_open: bool, hi_open: bool, unit: str, integer: bool = False) -> str:
    """Human text of a range: ``a number in (0, 5e4] [kg]``."""
    what = "a whole number" if integer else "a number"
    return f"{what} in {'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'} [{unit}]"


def in_range(value: Any, lo: float, hi: float, lo_open: bool, hi_open: bool, integer: bool = False) -> bool:
    """True when ``value`` is a finite number (whole if ``integer``) inside the range."""
    if isinstance(value, bool):
        return False
    if integer:
        if not isinstance(value, (int, np.integer)):
            return False
    elif not isinstance(value, (int, float, np.integer, np.floating)):
        return False
    v = float(value)
    if not math.isfinite(v):
        return False
    if v < lo or v > hi:
        return False
    return not ((lo_open and v == lo) or (hi_open and v == hi))


def _validate_quantities(obj: Any) -> None:
    for f in fields(obj):
        meta = f.metadata
        if "range" not in meta:
            continue
        value = getattr(obj, f.name)
        if f.default is not MISSING and value == f.default:
            continue  # an optional limit left at its documented default (e.g. no pack power limit)
        lo, hi = meta["range"]
        lo_open, hi_open = meta["open"]
        if not in_range(value, lo, hi, lo_open, hi_open, meta["integer"]):
            raise ParameterError(f.name, describe_range(lo, hi, lo_open, hi_open, meta["unit"], meta["integer"]), value)


def field_unit(cls: type, name: str) -> str:
    """SI unit of field ``name`` of a parameter class ("" when it has none)."""
    for f in fields(cls):
        if f.name == name:
            return f.metadata.get("unit", "")
    raise KeyError(name)


def _range_pair(key: str, value: Any, unit: str, lo: float = -math.inf, hi: float = math.inf) -> None:
    ok = (
        isinstance(value, tuple)
        and len(value) == 2
        and all(in_range(v, lo, hi, False, False) for v in value)
        and value[0] < value[1]
    )
    if not ok:
        raise ParameterError(key, f"[low, high] with {lo:g} <= low < high <= {hi:g} [{unit}]", value)


# ---------------------------------------------------------------------------
# Vehicle
# ---------------------------------------------------------------------------


@dataclass(**_PARAM)
class LoadState:
    """One load state of the vehicle (thesis Table 1.1: laden / unladen).

    ``cg_to_front_axle_m`` is the thesis' ``a``; ``b = wheelbase - a``.
    """

    # plausible road vehicles (issue 26.7, 19.3): ECE R13H's M1/N1 cars and vans (the heaviest M1 in production
    # ~4.1 t) down to a Formula Student car with its driver (~250 kg); CG, wheelbase, track and wheel between a
    # FS car's and a large van's
    mass_kg: float = quantity("kg", 100.0, 5000.0, doc="vehicle mass in this load state")
    cg_to_front_axle_m: float = quantity("m", 0.1, 5.0, doc="CG behind the front axle (a)")
    cg_height_m: float = quantity("m", 0.1, 2.5, doc="CG height above the ground (h)")

    def __post_init__(self) -> None:
        _validate_quantities(self)


@dataclass(**_PARAM)
class Aero:
    """Aerodynamics: drag and lift (downforce positive), eqs. 1.2-1.4 and 5.2-5.3.

    ``downforce_area_m2`` is C_z A, positive pushing the car down (negative is
    lift); ``downforce_front_share`` the share of it on the front axle;
    ``drag_height_m`` the height at which drag acts (its pitching moment moves
    load to the rear).
    """

    drag_coefficient: float = quantity("-", 0.0, 3.0, doc="C_x")
    frontal_area_m2: float = quantity("m^2", 0.3, 10.0, doc="frontal area S")
    downforce_area_m2: float = quantity("m^2", -10.0, 10.0, doc="C_z S, positive = downforce")
    downforce_front_share: float = quantity("-", 0.0, 1.0, doc="share of the downforce on the front axle")
    drag_height_m: float = quantity("m", 0.0, 3.0, doc="height at which drag acts")

    def __post_init__(self) -> None:
        _validate_quantities(self)


@dataclass(**_PARAM)
class RollingResistance:
    """Rolling resistance coefficient f = f0 + K V^2 (thesis eqs. 3.2-3.3)."""

    f0: float = quantity("-", 0.0, 0.2, hi_open=True, doc="constant coefficient f0")
    k_s2pm2: float = quantity("s^2/m^2", 0.0, 1e-3, doc="speed coefficient K")

    def __post_init__(self) -> None:
        _validate_quantities(self)


@dataclass(**_PARAM)
class Environment:
    """Gravity and air density."""

    gravity_mps2: float = quantity("m/s^2", 1.0, 30.0, doc="gravitational acceleration")
    air_density_kgpm3: float = quantity("kg/m^3", 0.3, 2.0, doc="air density rho")

    def __post_init__(self) -> None:
        _validate_quantities(self)


@dataclass(**_PARAM)
class Vehicle:
    """Rigid two-axle vehicle (thesis section 1.1) with one or more load states."""

    wheelbase_m: float = quantity("m", 1.0, 5.0, doc="wheelbase l")
    track_m: float = quantity("m", 0.8, 2.6, doc="track width")
    wheel_radius_m: float = quantity("m", 0.15, 0.6, doc="dynamic rolling radius")
    load_states: dict[str, LoadState]
    design_load_state: str
    aero: Aero
    rolling_resistance: RollingResistance

    def __post_init__(self) -> None:
        _validate_quantities(self)
        if not self.load_states:
            raise ParameterError("load_states", "at least one load state table", self.load_states)
        for name, state in self.load_states.items():
            a = state.cg_to_front_axle_m
            if not 0.0 < a < self.wheelbase_m:
                raise ParameterError(
                    f"load_states.{name}.cg_to_front_axle_m",
                    f"a CG position strictly inside the wheelbase, 0 < a < {self.wheelbase_m:g} [m]",
                    a,
                )
        if self.design_load_state not in self.load_states:
            raise ParameterError("design_load_state", f"one of {', '.join(self.load_states)}", self.design_load_state)

    @property
    def design(self) -> LoadState:
        """The load state used by strategies and simulations."""
        return self.load_states[self.design_load_state]


# ---------------------------------------------------------------------------
# Friction brakes and regulation
# ---------------------------------------------------------------------------


@dataclass(**_PARAM)
class FrictionBrakes:
    """Disc brakes with a fixed front/rear distribution (thesis eqs. 1.9-1.10, 3.4).

    ``front_share`` is K_b/(1+K_b), the front axle's share of the friction
    force. The front brake's torque per line pressure follows eq. 3.4:
    T = p * pad_friction * piston_area * effective_radius * pads * efficiency
    per caliper, two calipers per axle.
    """

    front_share: float | None = quantity("-", 0.0, 1.0, lo_open=True, hi_open=True, default=None,
                                         doc="front share of friction force")
    pad_friction: float = quantity("-", 0.0, 1.5, lo_open=True, doc="pad friction coefficient")
    actuation_efficiency: float = quantity("-", 0.0, 1.0, lo_open=True, doc="caliper efficiency")
    front_piston_area_m2: float = quantity("m^2", 1e-4, 0.02, doc="front piston area per caliper")
    front_effective_radius_m: float = quantity("m", 0.03, 0.4, doc="front pad centroid radius")
    pads_per_caliper: int = quantity("-", 1, 8, integer=True, doc="pads per caliper")
    max_line_pressure_pa: float = quantity("Pa", 0.0, 4e7, lo_open=True, doc="largest line pressure")
    distribution_note: str = ""
    ideal_crossing_decel_g: float | None = quantity("g", 0.0, 2.0, lo_open=True, hi_open=True, default=None,
                                                    doc="deceleration where the line meets the ideal curve")
    crossing_load_state: str | None = None

    def __post_init__(self) -> None:
        _validate_quantities(self)
        if (self.ideal_crossing_decel_g is None) != (self.crossing_load_state is None):
            raise ParameterError("crossing_load_state", "given together with ideal_crossing_decel_g",
                                 self.crossing_load_state)
        if self.front_share is None and self.ideal_crossing_decel_g is None:
            raise ParameterError("front_share", "a front share in (0, 1), or ideal_crossing_decel_g and "
                                 "crossing_load_state", None)

    def for_vehicle(self, vehicle: Vehicle) -> FrictionBrakes:
        """These brakes with what they derive from ``vehicle`` (the front share of a crossing point).

        Where the distribution is given as the deceleration at which the K_b line
        meets the ideal curve of a load state (``ideal_crossing_decel_g``, the
        input as written), the front share follows from the vehicle by eq. 1.10:
        K_b = (b + h z*)/(a - h z*), front share K_b/(1 + K_b) = (b + h z*)/l. It is
        derived again for every vehicle the brakes are put on (a variant with another
        CG gets its own line), never kept from an earlier one. A given front share
        is returned unchanged.

        Parameters
        ----------
        vehicle : Vehicle
            The vehicle the brakes are on [-].

        Returns
        -------
        FrictionBrakes
            With ``front_share`` and ``distribution_note`` derived [-].
        """
        if self.ideal_crossing_decel_g is None:
            return self
        z = self.ideal_crossing_decel_g
        name = self.crossing_load_state
        if name not in vehicle.load_states:
            raise ParameterError("crossing_load_state", f"one of {', '.join(vehicle.load_states)}", name)
        state = vehicle.load_states[name]
        share = (vehicle.wheelbase_m - state.cg_to_front_axle_m + state.cg_height_m * z) / vehicle.wheelbase_m
        if not 0.0 < share < 1.0:
            raise ParameterError("ideal_crossing_decel_g", "a deceleration whose ideal front share lies in "
                                 f"(0, 1); eq. 1.10 gives {share:.3f} [g]", z)
        note = f"eq. 1.10: the line meets the ideal curve of '{name}' at {z:g} g"
        if share == self.front_share and note == self.distribution_note:
            return self
        return FrictionBrakes(**{**{f.name: getattr(self, f.name) for f in fields(self)}, "front_share": share,
                                 "distribution_note": note})

    @property
    def kb(self) -> float:
        """K_b = M_b1/M_b2 (eq. 1.9) [-]."""
        if self.front_share is None:
            raise ParameterError("front_share", "derived from the vehicle first (FrictionBrakes.for_vehicle)", None)
        return self.front_share / (1.0 - self.front_share)

    def front_torque_per_pa(self) -> float:
        """Front-axle brake torque per unit line pressure [N m/Pa] (eq. 3.4, two calipers)."""
        return (2.0 * self.pad_friction * self.front_piston_area_m2 * self.front_effective_radius_m
                * self.pads_per_caliper * self.actuation_efficiency)


@dataclass(**_PARAM)
class EceR13H:
    """ECE R13H Annex 5 braking-distribution requirements (thesis section 1.5).

    Stability: for braking rates z in ``stability_decel_range_g`` the rear
    adhesion utilisation shall not lie above the front one. Minimum braking
    rate: for adhesion k in ``min_rate_k_range``,
    z >= min_rate_intercept + min_rate_slope * (k - min_rate_k_offset)
    (eq. 1.13; editions of the regulation differ in the coefficients).
    """

    stability_decel_range_g: tuple[float, float]
    min_rate_k_range: tuple[float, float]
    min_rate_intercept: float = quantity("g", 0.0, 1.0, doc="c0 of eq. 1.13")
    min_rate_slope: float = quantity("-", 0.0, 5.0, lo_open=True, doc="c1 of eq. 1.13")
    min_rate_k_offset: float = quantity("-", 0.0, 1.0, doc="k0 of eq. 1.13")

    def __post_init__(self) -> None:
        _validate_quantities(self)
        _range_pair("stability_decel_range_g", self.stability_decel_range_g, "g", 0.0, 2.0)
        _range_pair("min_rate_k_range", self.min_rate_k_range, "-", 0.0, 2.0)


# ---------------------------------------------------------------------------
# Heuristic strategies
# ---------------------------------------------------------------------------


@dataclass(**_PARAM)
class ParallelParams:
    """The thesis' reference parallel system (section 2.6.1.3, Figs. 2.20-2.22).

    Regenerative braking alone up to ``regen_only_below_g``; above it the
    hydraulic line (on the K_b split) grows with the pedal by
    ``friction_gain`` m g per g of extra demanded deceleration and regen
    supplies the rest, up to the force-fade cap ``fade_cap_n``; regen is held at
    the cap up to ``regen_hold_until_g`` and ramped to zero at
    ``regen_zero_at_g``.
    """

    regen_only_below_g: float = quantity("g", 0.0, 2.0, lo_open=True, doc="regen alone below")
    friction_gain: float = quantity("-", 0.0, 1.0, doc="hydraulic force per g of pedal, in m g")
    fade_cap_n: float = quantity("N", 0.0, 1e6, lo_open=True, doc="force-fade cap of regen")
    regen_hold_until_g: float = quantity("g", 0.0, 2.0, lo_open=True, doc="regen held at the cap up to")
    regen_zero_at_g: float = quantity("g", 0.0, 2.0, lo_open=True, doc="regen ramped to zero at")

    def __post_init__(self) -> None:
        _validate_quantities(self)
        if not self.regen_only_below_g < self.regen_hold_until_g < self.regen_zero_at_g:
            raise ParameterError("regen_hold_until_g",
                                 "regen_only_below_g < regen_hold_until_g < regen_zero_at_g [g]",
                                 (self.regen_only_below_g, self.regen_hold_until_g, self.regen_zero_at_g))


@dataclass(**_PARAM)
class BasicParallelParams:
    """Parallel without regen maximisation (section 2.6.1.2, Fig. 4.4): regen is a fixed
    ``regen_share`` of the demand, with the same fade cap and ramp-out as the reference."""

    regen_share: float = quantity("-", 0.0, 1.0, lo_open=True, hi_open=True, doc="regen share of the demand")
    fade_cap_n: float = quantity("N", 0.0, 1e6, lo_open=True, doc="force-fade cap of regen")
    regen_hold_until_g: float = quantity("g", 0.0, 2.0, lo_open=True, doc="regen held at the cap up to")
    regen_zero_at_g: float = quantity("g", 0.0, 2.0, lo_open=True, doc="regen ramped to zero at")

    def __post_init__(self) -> None:
        _validate_quantities(self)
        if not self.regen_hold_until_g < self.regen_zero_at_g:
            raise ParameterError("regen_zero_at_g", "a deceleration above regen_hold_until_g [g]", self.regen_zero_at_g)


@dataclass(**_PARAM)
class SeriesFwdParams:
    """Series with the driven axle braking alone below ``regen_only_below_g`` (section 2.6.2.1).

    The hand-over to the ideal curve is blended linearly over ``blend_band_g``
    above the threshold, so that a demand rippling around the threshold does not
    flip the split (0 = the thesis' hard switch).
    """

    regen_only_below_g: float = quantity("g", 0.0, 2.0, lo_open=True, doc="driven axle alone below")
    blend_band_g: float = quantity("g", 0.0, 0.5, default=0.0, doc="width of the hand-over to the ideal curve")

    def __post_init__(self) -> None:
        _validate_quantities(self)


# ---------------------------------------------------------------------------
# Simulation
# ---------------------------------------------------------------------------


@dataclass(**_PARAM)
class SimulationParams:
    """Drive-cycle simulation settings (thesis chapters 3-4)."""

    initial_soc: float = quantity("-", 0.0, 1.0, doc="state of charge at the start")
    road_grip: float = quantity("-", 0.0, 3.0, lo_open=True, doc="tyre-road friction coefficient mu")
    auxiliary_power_w: float = quantity("W", 0.0, 1e5, doc="constant auxiliary load on the battery")
    forward_step_s: float = quantity("s", 1e-3, 10.0, doc="time step of forward mode")
    driver_kp_per_s: float = quantity("1/s", 0.0, 100.0, lo_open=True, doc="driver proportional gain")
    driver_ki_per_s2: float = quantity("1/s^2", 0.0, 100.0, doc="driver integral gain")

    def __post_init__(self) -> None:
        _validate_quantities(self)


# ---------------------------------------------------------------------------
# Actuator dynamics ([actuators], issue 25)
# ---------------------------------------------------------------------------


@dataclass(**_PARAM)
class ActuatorParams:
    """How fast the brakes, the motors and the driver follow a change (``[actuators]``, issue 25).

    The friction brakes of each axle: a dead time, then a first-order lag toward
    the command, the pressure's build-up at most ``pressure_rate_*`` (release
    follows the lag alone); the line pressure turns into force by eq. 3.4 (front)
    and by the K_b split at a common pressure (rear). Each motor's torque follows
    its command at a slew limit, ``regen_torque_rise_time_s`` from zero to its
    regen peak torque (a trip or a derate removes torque at once: those are
    limits, not commands). A parallel system's driver makes up a lost
    deceleration through the pedal ``driver_reaction_time_s`` late, at
    ``driver_compensation_rate_g_per_s``; a brake-by-wire controller learns of a
    changed regen capacity ``fault_detection_s`` late. :meth:`instant` is the
    quasi-static model every drive-cycle KPI uses (a problem without
    ``[actuators]``).
    """

    friction_dead_time_s: float = quantity("s", 0.0, 1.0, doc="friction brakes: dead time from command to pressure")
    friction_time_constant_s: float = quantity("s", 0.0, 2.0, doc="friction brakes: first-order lag time constant")
    pressure_rate_front_pa_per_s: float = quantity("Pa/s", 0.0, 1e12, lo_open=True, default=math.inf,
                                                   doc="front line pressure build-up rate limit (inf: none)")
    pressure_rate_rear_pa_per_s: float = quantity("Pa/s", 0.0, 1e12, lo_open=True, default=math.inf,
                                                  doc="rear line pressure build-up rate limit (inf: none)")
    regen_torque_rise_time_s: float = quantity("s", 0.0, 10.0, doc="motor torque slew: zero to regen peak torque")
    driver_reaction_time_s: float = quantity("s", 0.0, 5.0, doc="parallel driver: reaction to a lost deceleration")
    driver_compensation_rate_g_per_s: float = quantity("g/s", 0.0, 1e3, lo_open=True, default=math.inf,
                                                       doc="parallel driver: pedal rate of the compensation (inf: none)")
    fault_detection_s: float = quantity("s", 0.0, 1.0, doc="brake-by-wire controller: latency of a regen change")

    def __post_init__(self) -> None:
        _validate_quantities(self)

    @classmethod
    def instant(cls) -> ActuatorParams:
        """Every actuator and the driver follow at once (no dead time, lag or rate limit) [-]."""
        return cls(friction_dead_time_s=0.0, friction_time_constant_s=0.0, regen_torque_rise_time_s=0.0,
                   driver_reaction_time_s=0.0, fault_detection_s=0.0)


# ---------------------------------------------------------------------------
# Motors, drive units, powertrain
# ---------------------------------------------------------------------------


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class EfficiencyMap:
    """Motor+inverter efficiency on a grid of (speed [rpm], signed torque [N m]).

    ``eta[i, j]`` is the efficiency at ``speed_rpm[i]``, ``torque_nm[j]``;
    regeneration is negative torque. Both axes strictly increasing; at least two
    points each. How it is evaluated (bilinear, and what happens past the
    measured range) is :func:`blendopt.physics.powertrain.efficiency`.
    ``measured_torque_nm`` is the torque range the data covers; past it the
    map's value is an extrapolation (see ``beyond``).

    ``scale_from_corner`` = (peak torque [N m], base speed [rpm]) of the machine
    the data was measured on: the map is then an input to be scaled to the corner
    of the motor that uses it (torque axis x T_peak / T_src, speed axis x n_base /
    n_src, efficiencies unchanged), which :class:`Motor` does (``Motor.eta_map``).
    ``None``: the map is used as it stands.
    """

    speed_rpm: np.ndarray
    torque_nm: np.ndarray
    eta: np.ndarray
    note: str = ""
    beyond: str = "edge"
    measured_torque_nm: tuple[float, float] | None = None
    scale_from_corner: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        for name in ("speed_rpm", "torque_nm"):
            axis = np.asarray(getattr(self, name), dtype=float)
            if axis.ndim != 1 or axis.size < 2 or not np.all(np.isfinite(axis)) or np.any(np.diff(axis) <= 0):
                raise ParameterError(name, "a strictly increasing axis of at least 2 finite values", axis.size)
            object.__setattr__(self, name, _read_only(axis))
        eta = np.asarray(self.eta, dtype=float)
        if eta.shape != (self.speed_rpm.size, self.torque_nm.size):
            raise ParameterError("eta", f"a {self.speed_rpm.size} x {self.torque_nm.size} speed x torque grid", eta.shape)
        if not np.all(np.isfinite(eta)) or not np.all((eta > 0) & (eta <= 1)):
            raise ParameterError("eta", "efficiencies 0 < eta <= 1 [-]", float(np.nanmin(eta)))
        object.__setattr__(self, "eta", _read_only(eta))
        if self.beyond not in ("edge", "cap", "extend"):
            raise ParameterError("beyond", "'edge', 'cap' or 'extend'", self.beyond)
        if self.measured_torque_nm is None:
            object.__setattr__(self, "measured_torque_nm", (float(self.torque_nm[0]), float(self.torque_nm[-1])))
        if self.scale_from_corner is not None:
            corner = tuple(self.scale_from_corner)
            if len(corner) != 2 or not all(in_range(v, 0.0, math.inf, True, False) for v in corner):
                raise ParameterError("scale_from_corner", "(peak torque [N m], base speed [rpm]), both > 0",
                                     self.scale_from_corner)
            object.__setattr__(self, "scale_from_corner", (float(corner[0]), float(corner[1])))

    def scaled_to(self, peak_torque_nm: float, base_speed_rpm: float) -> EfficiencyMap:
        """The map scaled to a motor's corner (``scale_from_corner``: the source machine's), or itself.

        Torque axis x ``peak_torque_nm`` / T_src, speed axis x ``base_speed_rpm`` /
        n_src, efficiencies unchanged (similar machines: the same efficiency at the
        same share of their torque and speed envelopes).

        Parameters
        ----------
        peak_torque_nm : float
            Peak torque of the motor that uses the map [N m].
        base_speed_rpm : float
            Its base speed (peak power / peak torque) [rpm].

        Returns
        -------
        EfficiencyMap
            The scaled map, with ``scale_from_corner`` None [-].
        """
        if self.scale_from_corner is None:
            return self
        src_t, src_n = self.scale_from_corner
        ts, ns = peak_torque_nm / src_t, base_speed_rpm / src_n
        note = (f"{self.note} scaled: torque x {ts:.4f} (peak {src_t:g} -> {peak_torque_nm:g} N m), "
                f"speed x {ns:.4f} (base {src_n:.0f} -> {base_speed_rpm:.0f} rpm); efficiencies unchanged")
        return EfficiencyMap(speed_rpm=self.speed_rpm * ns, torque_nm=self.torque_nm * ts, eta=self.eta, note=note,
                             beyond=self.beyond)

    def __setstate__(self, state) -> None:
        # unpickled arrays come back writable: read-only copies again (the dataclass' getstate order)
        _set_read_only_state(self, state)

    def extended(self, torque_min_nm: float, fit_points: int = 5, eta_floor: float = 0.3) -> EfficiencyMap:
        """The map extended in regeneration down to ``torque_min_nm`` [N m] by a loss model fitted at its edge.

        At each measured speed the losses of the ``fit_points`` most negative
        torque nodes, P_loss = (1 - eta) |T| omega, are fitted by least squares
        with P_loss = c0 + c1 |T| + c2 T^2 (iron and friction losses constant
        in torque, inverter conduction ~ current ~ |T|, copper ~ T^2), c2 >= 0;
        new columns at the map's own torque step carry eta = 1 - P_loss/(|T|
        omega), never above the edge value nor below ``eta_floor``. At zero
        speed (no power, no information) the edge value is kept.
        """
        t = self.torque_nm
        if torque_min_nm >= t[0]:
            return self
        step = float(t[1] - t[0])
        n_new = int(np.ceil((t[0] - torque_min_nm) / step - 1e-9))
        if n_new <= 0:  # already extended to within rounding of torque_min_nm (a copy of an extended map)
            return self
        new_t = t[0] - step * np.arange(n_new, 0, -1)
        k = min(fit_points, int(np.sum(t < 0)))
        tt = np.abs(t[:k])
        cols = np.empty((self.speed_rpm.size, n_new))
        for i, rpm in enumerate(self.speed_rpm):
            omega = rpm * 2.0 * math.pi / 60.0
            edge = self.eta[i, 0]
            if omega <= 0 or k < 3:
                cols[i] = edge
                continue
            loss = (1.0 - self.eta[i, :k]) * tt * omega
            a = np.column_stack([np.ones(k), tt, tt * tt])
            coef = exact_least_squares(a, loss)
            if coef[2] < 0:  # refit without the quadratic term's wrong sign: copper losses grow with T^2
                coef = np.append(exact_least_squares(a[:, :2], loss), 0.0)
            tn = np.abs(new_t)
            eta_new = 1.0 - (coef[0] + coef[1] * tn + coef[2] * tn * tn) / (tn * omega)
            cols[i] = np.clip(eta_new, eta_floor, edge)
        note = (f"{self.note}; regen extended from {t[0]:.0f} to {new_t[0]:.0f} N m by a loss model "
                f"c0 + c1|T| + c2 T^2 fitted per speed on the {k} most negative measured torques")
        return EfficiencyMap(speed_rpm=self.speed_rpm, torque_nm=np.concatenate([new_t, t]),
                             eta=np.concatenate([cols, self.eta], axis=1), note=note, beyond="extend",
                             measured_torque_nm=self.measured_torque_nm)

    @classmethod
    def constant(cls, eta: float) -> EfficiencyMap:
        """A flat map (closed-form checks, or a motor without data)."""
        if not in_range(eta, 0.0, 1.0, True, False):
            raise ParameterError("constant", "an efficiency in (0, 1] [-]", eta)
        return cls(speed_rpm=np.array([0.0, 1e6]), torque_nm=np.array([-1e6, 1e6]),
                   eta=np.full((2, 2), float(eta)), note=f"constant {eta:g}")


@dataclass(**_PARAM)
class Motor:
    """One electric machine (section 3.3): envelope, regen fade and efficiency map.

    Traction: ``peak_torque_nm`` up to the base speed P/T, then constant power,
    zero at ``max_speed_rpm``. Regeneration: ``regen_peak_torque_nm`` and
    ``regen_peak_power_w`` the same way, ramped linearly to zero from
    ``regen_fade_start_rpm`` down to ``regen_cutoff_rpm``.
    """

    name: str
    peak_torque_nm: float = quantity("N m", 0.0, 2e4, lo_open=True, doc="peak traction torque")
    peak_power_w: float = quantity("W", 0.0, 2e6, lo_open=True, doc="peak traction power")
    max_speed_rpm: float = quantity("rpm", 0.0, 1e5, lo_open=True, doc="speed limit")
    regen_peak_torque_nm: float = quantity("N m", 0.0, 2e4, lo_open=True, doc="peak regen torque magnitude")
    regen_peak_power_w: float = quantity("W", 0.0, 2e6, lo_open=True, doc="peak regen power magnitude")
    regen_cutoff_rpm: float = quantity("rpm", 0.0, 1e5, doc="no regen below this speed")
    regen_fade_start_rpm: float = quantity("rpm", 0.0, 1e5, doc="regen fades to zero below this speed")
    efficiency: EfficiencyMap
    eta_map: EfficiencyMap = field(init=False, repr=False, compare=False, default=None)

    def __post_init__(self) -> None:
        """Validate, then derive ``eta_map`` from the inputs (never kept from an earlier motor).

        ``efficiency`` is the map as given (as measured, with the corner it is to be
        scaled from, and what to do beyond its torque range); ``eta_map`` is the map
        the physics evaluates: ``efficiency`` scaled to this motor's corner
        (:meth:`EfficiencyMap.scaled_to`), then, with ``beyond = "extend"``, extended in
        regeneration to ``-regen_peak_torque_nm`` (:meth:`EfficiencyMap.extended`). A
        variant with another torque or power (``dataclasses.replace``) gets its map
        scaled and extended anew.
        """
        _validate_quantities(self)
        if not self.regen_cutoff_rpm <= self.regen_fade_start_rpm < self.max_speed_rpm:
            raise ParameterError("regen_fade_start_rpm",
                                 "regen_cutoff_rpm <= regen_fade_start_rpm < max_speed_rpm [rpm]",
                                 (self.regen_cutoff_rpm, self.regen_fade_start_rpm, self.max_speed_rpm))
        emap = self.efficiency.scaled_to(self.peak_torque_nm, self.base_speed_rpm)
        if emap.beyond == "extend" and -self.regen_peak_torque_nm < emap.torque_nm[0]:
            emap = emap.extended(-self.regen_peak_torque_nm)
        object.__setattr__(self, "eta_map", emap)

    def map_coverage_warnings(self) -> list[str]:
        """Where the envelope leaves the measured map and the map's edge value is used (beyond = 'edge')."""
        lo, hi = self.eta_map.measured_torque_nm
        out = []
        if self.eta_map.beyond == "edge" and -self.regen_peak_torque_nm < lo:
            out.append(f"motors.{self.name}: the regen envelope reaches {-self.regen_peak_torque_nm:g} N m, the "
                       f"efficiency map only {lo:g} N m; beyond it the edge value is used (set efficiency_map.beyond "
                       f"= \"extend\" or \"cap\")")
        if self.peak_torque_nm > hi + 1e-9:
            out.append(f"motors.{self.name}: the traction envelope reaches {self.peak_torque_nm:g} N m, the "
                       f"efficiency map only {hi:g} N m; beyond it the edge value is used")
        return out

    @property
    def base_speed_rpm(self) -> float:
        """Corner of the traction envelope: peak power / peak torque [rpm]."""
        return self.peak_power_w / self.peak_torque_nm * 60.0 / (2.0 * math.pi)

    @property
    def regen_base_speed_rpm(self) -> float:
        """Corner of the regen envelope: regen power / regen torque [rpm]."""
        return self.regen_peak_power_w / self.regen_peak_torque_nm * 60.0 / (2.0 * math.pi)


@dataclass(**_PARAM)
class DriveUnit:
    """``count`` identical motors on one axle, each through ``gear_ratio``."""

    axle: str
    motor: Motor
    count: int = quantity("-", 1, 8, integer=True, doc="motors of this unit on the axle")
    gear_ratio: float = quantity("-", 0.1, 100.0, doc="motor speed / wheel speed")
    transmission_efficiency: float = quantity("-", 0.0, 1.0, lo_open=True, doc="gear + differential")

    def __post_init__(self) -> None:
        _validate_quantities(self)
        if self.axle not in ("front", "rear"):
            raise ParameterError("axle", "'front' or 'rear'", self.axle)


@dataclass(**_PARAM)
class Powertrain:
    """All drive units of a vehicle."""

    units: tuple[DriveUnit, ...]
    wheel_radius_m: float = quantity("m", 0.15, 0.6, doc="dynamic rolling radius")

    def __post_init__(self) -> None:
        _validate_quantities(self)
        if not self.units:
            raise ParameterError("drive_units", "at least one drive unit", self.units)

    def axle_units(self, axle: str) -> tuple[DriveUnit, ...]:
        """Drive units on ``axle`` ('front' or 'rear')."""
        return tuple(u for u in self.units if u.axle == axle)

    @property
    def driven_axles(self) -> tuple[str, ...]:
        """Axles with at least one motor."""
        return tuple(a for a in ("front", "rear") if self.axle_units(a))


# ---------------------------------------------------------------------------
# Battery
# ---------------------------------------------------------------------------


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class OcvCurve:
    """Cell open-circuit voltage [V] against SoC (0..1), strictly increasing SoC."""

    soc: np.ndarray
    ocv_v: np.ndarray
    note: str = ""

    def __post_init__(self) -> None:
        soc = np.asarray(self.soc, dtype=float)
        ocv = np.asarray(self.ocv_v, dtype=float)
        if soc.ndim != 1 or soc.size < 2 or soc.shape != ocv.shape:
            raise ParameterError("ocv", "at least two (SoC, OCV) rows", soc.size)
        if not (np.all(np.isfinite(soc)) and np.all(np.isfinite(ocv))) or np.any(np.diff(soc) <= 0):
            raise ParameterError("ocv", "finite values with strictly increasing SoC", soc.size)
        if soc[0] < -1e-9 or soc[-1] > 1 + 1e-9:
            raise ParameterError("ocv", "SoC within 0..1", (float(soc[0]), float(soc[-1])))
        if np.any(ocv <= 0) or np.any(ocv > 10):
            raise ParameterError("ocv", "cell voltages in (0, 10] [V]", float(ocv.max()))
        object.__setattr__(self, "soc", _read_only(soc))
        object.__setattr__(self, "ocv_v", _read_only(ocv))

    def __setstate__(self, state) -> None:
        # unpickled arrays come back writable: read-only copies again (the dataclass' getstate order)
        _set_read_only_state(self, state)


@dataclass(**_PARAM)
class Battery:
    """Battery pack of ``cells_series`` x ``cells_parallel`` identical cells, R-int model.

    SoC window: regen tapers linearly from ``regen_full_below_soc`` to zero at
    ``regen_max_soc``; no discharge below ``discharge_min_soc`` (section 2.2.1).
    """

    cells_series: int = quantity("-", 1, 2000, integer=True, doc="cells in series")
    cells_parallel: int = quantity("-", 1, 1000, integer=True, doc="cells in parallel")
    cell_capacity_ah: float = quantity("Ah", 0.0, 2000.0, lo_open=True, doc="cell capacity")
    cell_nominal_voltage_v: float = quantity("V", 0.0, 10.0, lo_open=True, doc="cell nominal voltage")
    cell_resistance_ohm: float = quantity("ohm", 0.0, 1.0, lo_open=True, doc="cell DC internal resistance")
    cell_max_voltage_v: float = quantity("V", 0.0, 10.0, lo_open=True, doc="cell charge cut-off voltage")
    cell_min_voltage_v: float = quantity("V", 0.0, 10.0, lo_open=True, doc="cell discharge cut-off voltage")
    cell_max_charge_current_a: float = quantity("A", 0.0, 1e4, lo_open=True, doc="cell charge current limit")
    cell_max_discharge_current_a: float = quantity("A", 0.0, 1e4, lo_open=True, doc="cell discharge current limit")
    ocv: OcvCurve
    regen_full_below_soc: float = quantity("-", 0.0, 1.0, doc="regen tapers above this SoC")
    regen_max_soc: float = quantity("-", 0.0, 1.0, doc="no regen above this SoC")
    discharge_min_soc: float = quantity("-", 0.0, 1.0, doc="no discharge below this SoC")
    pack_max_charge_power_w: float = quantity("W", 0.0, math.inf, lo_open=True, default=math.inf,
                                              doc="pack charge power limit (inf: cell limits only)")
    pack_max_discharge_power_w: float = quantity("W", 0.0, math.inf, lo_open=True, default=math.inf,
                                                 doc="pack discharge power limit (inf: cell limits only)")

    def __post_init__(self) -> None:
        _validate_quantities(self)
        if not self.cell_min_voltage_v < self.cell_max_voltage_v:
            raise ParameterError("cell_max_voltage_v", "above cell_min_voltage_v [V]", self.cell_max_voltage_v)
        if not self.discharge_min_soc < self.regen_full_below_soc <= self.regen_max_soc:
            raise ParameterError("regen_full_below_soc",
                                 "discharge_min_soc < regen_full_below_soc <= regen_max_soc [-]",
                                 (self.discharge_min_soc, self.regen_full_below_soc, self.regen_max_soc))

    @property
    def capacity_ah(self) -> float:
        """Pack capacity [Ah]."""
        return self.cell_capacity_ah * self.cells_parallel

    @property
    def capacity_as(self) -> float:
        """Pack capacity [A s]."""
        return self.capacity_ah * 3600.0

    @property
    def resistance_ohm(self) -> float:
        """Pack internal resistance [ohm]."""
        return self.cell_resistance_ohm * self.cells_series / self.cells_parallel

    @property
    def nominal_energy_kwh(self) -> float:
        """Pack nominal energy [kWh]."""
        return self.capacity_ah * self.cell_nominal_voltage_v * self.cells_series / 1000.0

    @property
    def max_charge_current_a(self) -> float:
        """Pack charge current limit [A]."""
        return self.cell_max_charge_current_a * self.cells_parallel

    @property
    def max_discharge_current_a(self) -> float:
        """Pack discharge current limit [A]."""
        return self.cell_max_discharge_current_a * self.cells_parallel


# ---------------------------------------------------------------------------
# Formula Student (issue 12): pedal strategies of the SC19 car and the lap simulation
# ---------------------------------------------------------------------------


@dataclass(**_PARAM)
class AccelPedalParams:
    """Single-pedal regeneration on the accelerator (thesis section 5.4.1, Figs. 5.13-5.15).

    Torques follow the thesis' Table 5.4 convention: the sum over all motors,
    converted to tyre force by gear ratio / wheel radius. ``regen_travel_pct``
    of the travel commands regen (most at its top end), the next
    ``coast_travel_pct`` coasting, the rest drive. Below 7 km/h the bands shift
    to lower travel by ``shift_pct_per_kmh`` per km/h of speed (Fig. 5.14).
    ``aero_correction`` scales the regen torque with the normal load, so that the
    same travel uses the same share of the tyres' grip at any speed (Figs. 5.20-5.21).
    """

    max_regen_torque_nm: float = quantity("N m", 0.0, 1e4, lo_open=True, doc="regen torque at the top of the band")
    regen_front_share: float = quantity("-", 0.0, 1.0, doc="front share of the regen force")
    regen_travel_pct: float = quantity("%", 0.0, 100.0, lo_open=True, doc="travel allotted to regen")
    coast_travel_pct: float = quantity("%", 0.0, 100.0, doc="travel allotted to coasting")
    shift_pct_per_kmh: float = quantity("%/(km/h)", 0.0, 100.0, lo_open=True, doc="low-speed band shift")
    aero_correction: bool

    def __post_init__(self) -> None:
        _validate_quantities(self)
        if self.regen_travel_pct + self.coast_travel_pct >= 100.0:
            raise ParameterError("coast_travel_pct", "regen_travel_pct + coast_travel_pct < 100 [%]",
                                 (self.regen_travel_pct, self.coast_travel_pct))


@dataclass(**_PARAM)
class OptimalStrategyParams:
    """The ``optimal`` strategy of a car with in-wheel motors (issue 12, ``[strategies.optimal]``).

    ``architecture``: the designed table it runs (``parallel``: friction on the
    hydraulic K_b line, regen on top; ``series``: brake-by-wire).
    ``kind``: ``grid`` (a grip axis) or ``robust`` (no grip axis, valid on every
    road with at least ``[design] robust_min_mu``; below it the strategy does not
    regenerate). ``corner_grip``: an axle whose longitudinal force would leave its
    friction ellipse beside the lateral force it carries in a corner (thesis
    section 1.6.3) gives up regen, where the cycle records a lateral acceleration;
    false ignores it.
    """

    architecture: str
    kind: str
    corner_grip: bool


@dataclass(**_PARAM)
class BrakePedalParams:
    """Brake-pedal regeneration through the pedal-rod strain gauge, on top of the accelerator
    strategy (thesis sections 5.2.2, 5.4.2, 5.5; Figs. 5.5, 5.16-5.19).

    Regen grows with the pedal force along ``regen_decel_g`` at the forces
    ``pedal_force_n`` (piecewise linear, in the deceleration-equivalent of the
    total motor torque) up to ``max_regen_torque_nm``; the hydraulic line starts
    at the force where regen reaches its maximum (the pedal's spring preload)
    and then adds ``friction_gain_g_per_n`` of deceleration per newton.
    """

    max_regen_torque_nm: float = quantity("N m", 0.0, 1e4, lo_open=True, doc="largest regen torque (all motors)")
    regen_front_share: float = quantity("-", 0.0, 1.0, doc="front share of the regen force")
    friction_gain_g_per_n: float = quantity("g/N", 0.0, 1.0, lo_open=True, doc="hydraulic line above the preload")
    pedal_force_n: tuple[float, ...]
    regen_decel_g: tuple[float, ...]
    accelerator: AccelPedalParams
    aero_correction: bool

    def __post_init__(self) -> None:
        _validate_quantities(self)
        f = np.asarray(self.pedal_force_n, dtype=float)
        z = np.asarray(self.regen_decel_g, dtype=float)
        if (f.ndim != 1 or f.size < 2 or f.shape != z.shape or not (np.all(np.isfinite(f)) and np.all(np.isfinite(z)))
                or f[0] != 0.0 or z[0] != 0.0 or np.any(np.diff(f) <= 0) or np.any(np.diff(z) <= 0)):
            raise ParameterError("pedal_force_n", "at least two (force, deceleration) points from (0, 0), both "
                                 "strictly increasing", (tuple(f), tuple(z)))
        if self.max_regen_torque_nm <= self.accelerator.max_regen_torque_nm:
            raise ParameterError("max_regen_torque_nm", "above the accelerator's max_regen_torque_nm [N m]",
                                 self.max_regen_torque_nm)


@dataclass(**_PARAM)
class LapSimParams:
    """Quasi-steady lap simulation of a race (the FSAE endurance drive cycle, section 5.6.1).

    The driver uses ``driver_factor`` of the tyres' grip (the problem's
    ``road_grip``) in every direction; the race is ``race_distance_m`` on
    ``track`` (a built-in track name or a CSV file), from a standing start to a
    stop at the finish.
    """

    driver_factor: float = quantity("-", 0.0, 1.0, lo_open=True, doc="share of the grip the driver uses")
    race_distance_m: float = quantity("m", 10.0, 1e6, doc="race distance")
    track: str


# ---------------------------------------------------------------------------
# Optimal tables ([design], issue 10)
# ---------------------------------------------------------------------------


def _axis_tuple(name: str, values: Any, unit: str, lo: float, hi: float) -> tuple[float, ...]:
    """A strictly increasing tuple of finite numbers within [lo, hi] (an axis of a design grid)."""
    try:
        out = tuple(float(v) for v in values)
    except (TypeError, ValueError):
        raise ParameterError(name, f"a list of numbers [{unit}]", values) from None
    if not out or not all(in_range(v, lo, hi, False, False) for v in out) or any(b <= a for a, b in zip(out, out[1:], strict=False)):
        raise ParameterError(name, f"a strictly increasing list of numbers in [{lo:g}, {hi:g}] [{unit}]", values)
    return out


STABILITY_MARGINS = ("regulation", "every")


@dataclass(**_PARAM)
class DesignParams:
    """Grids and options of the optimal lookup tables (``[design]``, :mod:`blendopt.design`).

    The deceleration axis runs from 0 to ``decel_max_g`` in steps of
    ``decel_step_g`` (the demanded deceleration on a flat road); the speed,
    SoC and grip axes are listed. The table builder adds the points where a
    rule switches (the stability range's lower end, each motor's regen cut-off
    and fade start, the battery's SoC taper) so that interpolation never
    straddles a switch it could represent exactly.

    ``stability_margin``, ``fade_cap_n`` and ``series_fade_cap`` are the older
    spelling of the problem's rule set (:class:`BrakeRules`, ``[rules]``: the
    stability range, the force-fade cap and whether it binds the series
    architecture); the reader puts them into ``Problem.rules`` and keeps them here
    as written (None where the file leaves them to ``[rules]``). Code reads
    ``problem.rules``. ``robust_min_mu`` is the lowest grip
    the robust table (no grip axis) is valid for. ``drivability_weight_w_per_n2``
    > 0 smooths the series tables' regen surfaces after certification
    (:func:`blendopt.design.smooth.smooth_table`; parallel tables are not smoothed).
    ``blending_jerk_mps3`` limits the series tables' friction steps to what the
    brakes' pressure build-up follows at that pedal jerk
    (:func:`blendopt.design.blending.rate_limit_table`, issue 25).
    """

    decel_step_g: float = quantity("g", 0.0, 0.5, lo_open=True, doc="deceleration axis step")
    decel_max_g: float = quantity("g", 0.0, 3.0, lo_open=True, doc="deceleration axis end (grip limit)")
    speed_mps: tuple[float, ...]
    soc: tuple[float, ...]
    mu: tuple[float, ...]
    robust_min_mu: float = quantity("-", 0.0, 3.0, lo_open=True, doc="lowest grip of the robust table")
    stability_margin: str | None = None  # older spelling of BrakeRules.stability (None: as [rules] says)
    fade_cap_n: float | None = quantity("N", 0.0, 1e6, lo_open=True, default=None,
                                        doc="older spelling of BrakeRules.fade_cap_n (None: as [rules] says)")
    series_fade_cap: bool | None = None  # older spelling of BrakeRules.fade_cap_series
    lateral_g: tuple[float, ...] | None = None  # an optional lateral-acceleration axis [g] (friction ellipse)
    gap_tol_w: float = quantity("W", 0.0, 1e4, lo_open=True, default=1.0, doc="certificate gap tolerance")
    gap_tol_rel: float = quantity("-", 0.0, 0.1, default=1e-3, doc="relative certificate gap tolerance")
    backoff: bool = True
    check_points: int = quantity("-", 0, 10_000_000, integer=True, default=100_000,
                                 doc="random off-grid points the checker evaluates")
    drivability_weight_w_per_n2: float = quantity(
        "W/N^2", 0.0, 1e6, default=0.0,
        doc="drivability smoothing: weight of the squared regen steps between neighbouring cells (series tables)")
    blending_jerk_mps3: float | None = quantity(
        "m/s^3", 0.0, 1000.0, lo_open=True, default=None,
        doc="blending-rate limit: the pedal jerk series tables are designed for, so that the friction brakes "
            "can build up every step between cells ([actuators] pressure rates; None: no limit)")

    def __post_init__(self) -> None:
        _validate_quantities(self)
        object.__setattr__(self, "speed_mps", _axis_tuple("speed_mps", self.speed_mps, "m/s", 0.0, 200.0))
        object.__setattr__(self, "soc", _axis_tuple("soc", self.soc, "-", 0.0, 1.0))
        object.__setattr__(self, "mu", _axis_tuple("mu", self.mu, "-", 1e-3, 3.0))
        if self.stability_margin is not None and self.stability_margin not in STABILITY_MARGINS:
            raise ParameterError("stability_margin", f"one of {', '.join(STABILITY_MARGINS)}", self.stability_margin)
        for name in ("series_fade_cap", "backoff"):
            value = getattr(self, name)
            if not isinstance(value, bool) and not (name == "series_fade_cap" and value is None):
                raise ParameterError(name, "true or false", value)
        if self.lateral_g is not None:
            lat = _axis_tuple("lateral_g", self.lateral_g, "g", 0.0, 5.0)
            if len(lat) < 2 or lat[0] != 0.0:
                raise ParameterError("lateral_g", "a strictly increasing list of at least 2 lateral accelerations "
                                     "from 0 [g]", self.lateral_g)
            object.__setattr__(self, "lateral_g", lat)
        if self.robust_min_mu > self.mu[-1]:
            raise ParameterError("robust_min_mu", f"a grip at most the highest grid grip {self.mu[-1]:g} [-]",
                                 self.robust_min_mu)


# ---------------------------------------------------------------------------
# The rules the brakes are held to ([rules], issue 21)
# ---------------------------------------------------------------------------

RULE_STABILITY = ("regulation", "every")


@dataclass(**_PARAM)
class BrakeRules:
    """The rules a problem's brakes are held to (``[rules]``): one declaration for every reader.

    The optimal tables' designer (:mod:`blendopt.design`), their checkers, the
    simulator's violation counts and the cycle bound all read this one value, so a
    table, its simulated run and its bound keep the same rules. Always held: grip
    on each axle (the real loads at the car's deceleration) and ECE R13H Annex 5
    in the regulation's frame (axle loads static + z h P/l without aero, at the
    brakes' braking rate z = F/(m g)): its stability rule (rear utilisation not
    above the front's) and its minimum-rate rule (eq. 1.13 for every k in its range).

    Optional rules:

    * ``r13h_physical_frame``: R13H also in the physical frame (the real axle
      loads, with aero and the drag moment, at the car's deceleration with the
      road loads, (F + R)/(m g)): a table valid in both frames is valid whichever
      convention a test counts (the designer held both before issue 21);
    * ``stability``: ``"regulation"``: the rear-not-above-front rule on R13H's
      range of braking rates only (``[regulation] stability_decel_range_g``, in each
      frame R13H is held in); ``"every"``: also at every braking rate with the real
      axle loads (the rear at or below its ideal share, as the series heuristics
      keep it);
    * ``fade_cap_n``: a cap on the total regen force [N] (the deceleration the
      driver loses when regen drops out; inf: none), binding the series
      architecture too unless ``fade_cap_series`` is false (the parallel one always).

    ``[design] stability_margin``, ``fade_cap_n`` and ``series_fade_cap`` are the
    older spelling of ``stability``, ``fade_cap_n`` and ``fade_cap_series``.
    """

    r13h_physical_frame: bool = False
    stability: str = "regulation"
    fade_cap_n: float = quantity("N", 0.0, 1e6, lo_open=True, default=math.inf,
                                 doc="cap on the total regen force (inf: none)")
    fade_cap_series: bool = True

    def __post_init__(self) -> None:
        _validate_quantities(self)
        for name in ("r13h_physical_frame", "fade_cap_series"):
            if not isinstance(getattr(self, name), bool):
                raise ParameterError(name, "true or false", getattr(self, name))
        if self.stability not in RULE_STABILITY:
            raise ParameterError("stability", f"one of {', '.join(RULE_STABILITY)}", self.stability)

    @property
    def frames(self) -> tuple[str, ...]:
        """The frames R13H is held in: ``("regulation",)`` or ``("regulation", "physical")`` [-]."""
        return ("regulation", "physical") if self.r13h_physical_frame else ("regulation",)

    def fade_cap_for(self, architecture: str) -> float:
        """The cap on total regen [N] an architecture (``series``/``parallel``) keeps (inf: none)."""
        if architecture == "series" and not self.fade_cap_series:
            return math.inf
        return float(self.fade_cap_n)

    def replace(self, **changes: Any) -> BrakeRules:
        """These rules with some changed (``rules.replace(r13h_physical_frame=True)``) [-]."""
        from dataclasses import replace

        return replace(self, **changes)

    def as_dict(self) -> dict:
        """The rules as plain values (``fade_cap_n`` None where there is no cap) [-]."""
        return {"r13h_frames": list(self.frames), "stability": self.stability,
                "fade_cap_n": None if math.isinf(self.fade_cap_n) else float(self.fade_cap_n),
                "fade_cap_series": self.fade_cap_series}


def legacy_rules(design: DesignParams | None, strategies: dict | None = None) -> BrakeRules:
    """The rule set of a problem that declares none (``[design]``'s older keys, else the defaults).

    The fade cap: ``[design] fade_cap_n``, else the parallel strategy's cap (what the cycle bound used
    before), else none.
    """
    stability = getattr(design, "stability_margin", None) or "regulation"
    cap = getattr(design, "fade_cap_n", None)
    if cap is None and strategies and "parallel" in strategies:
        cap = getattr(strategies["parallel"], "fade_cap_n", None)
    series = getattr(design, "series_fade_cap", None)
    return BrakeRules(stability=stability, fade_cap_n=math.inf if cap is None else float(cap),
                      fade_cap_series=True if series is None else bool(series))


def _check_rules_agree(design: DesignParams | None, rules: BrakeRules) -> None:
    """The older ``[design]`` keys a design gives must say what the rule set says (one declaration)."""
    if design is None:
        return
    pairs = (("stability_margin", getattr(design, "stability_margin", None), rules.stability),
             ("fade_cap_n", getattr(design, "fade_cap_n", None),
              None if math.isinf(rules.fade_cap_n) else rules.fade_cap_n),
             ("series_fade_cap", getattr(design, "series_fade_cap", None), rules.fade_cap_series))
    for name, given, ruled in pairs:
        if given is not None and given != ruled:
            raise ParameterError(f"design.{name}", f"the rule set's value {ruled!r} (Problem.rules declares the "
                                 f"rules; change them with dataclasses.replace(problem, rules=...))", given)


# ---------------------------------------------------------------------------
# The whole problem
# ---------------------------------------------------------------------------


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class Problem:
    """Everything one problem file defines (SI units).

    Built by :func:`blendopt.problem.load_problem`; ``resolved`` maps every file
    key to the value used and its unit (``blendopt problem show``: as the file
    gave them, also in a problem changed afterwards with ``dataclasses.replace``),
    ``digest`` is the SHA-256 of its parameters (:func:`parameter_digest`,
    computed on construction, so a changed problem gets its own: the provenance
    tables and exports record) and ``design_digest`` the same over the sections a
    table's design reads (:data:`DESIGN_SECTIONS`: what tables are cached and
    checked by).
    """

    name: str
    description: str
    source_file: str
    environment: Environment
    vehicle: Vehicle
    brakes: FrictionBrakes
    regulation: EceR13H
    strategies: dict[str, Any] = field(default_factory=dict)
    powertrain: Powertrain | None = None
    battery: Battery | None = None
    simulation: SimulationParams | None = None
    design: DesignParams | None = None
    cycles: tuple[str, ...] = ()
    resolved: dict[str, Any] = field(default_factory=dict)
    digest: str = field(init=False, default="")  # parameter_digest(self), set on construction
    warnings: tuple[str, ...] = ()
    lapsim: LapSimParams | None = None  # Formula Student (issue 12): [lapsim]
    design_digest: str = field(init=False, default="")  # parameter_digest(self, DESIGN_SECTIONS)
    rules: BrakeRules | None = None  # the rules the brakes are held to ([rules]); None: from [design]'s older keys
    document: str | None = None  # the problem file as read (JSON, extends applied): what blendopt.vary edits
    data_dirs: tuple[str, ...] = ()  # folders the file's data files were looked up in
    document_digest: str | None = None  # the digest the document gives (None: this problem's own)
    actuators: ActuatorParams | None = None  # issue 25: [actuators] (None: instant, the quasi-static model)

    def __post_init__(self) -> None:
        # what the parameters derive from each other, derived here again (a problem changed with
        # dataclasses.replace never keeps a stale value): the brakes' crossing point on this vehicle,
        # the drive units' wheel radius from the vehicle's
        brakes = self.brakes.for_vehicle(self.vehicle)
        if brakes is not self.brakes:
            object.__setattr__(self, "brakes", brakes)
        pt = self.powertrain
        if pt is not None and pt.wheel_radius_m != self.vehicle.wheel_radius_m:
            object.__setattr__(self, "powertrain", Powertrain(units=pt.units,
                                                              wheel_radius_m=self.vehicle.wheel_radius_m))
        rules = self.rules if self.rules is not None else legacy_rules(self.design, self.strategies)
        _check_rules_agree(self.design, rules)
        object.__setattr__(self, "rules", rules)
        object.__setattr__(self, "digest", parameter_digest(self))
        object.__setattr__(self, "design_digest", parameter_digest(self, DESIGN_SECTIONS))
        if self.document_digest is None:
            object.__setattr__(self, "document_digest", self.digest)
        elif self.document_digest != self.digest:
            # changed in Python away from its file: the file's keys no longer describe it
            object.__setattr__(self, "document", None)
            object.__setattr__(self, "resolved", {})
            object.__setattr__(self, "document_digest", self.digest)

    @property
    def from_document(self) -> bool:
        """Whether the problem is what its problem file (and variant keys) say: ``resolved`` and
        :func:`blendopt.vary` describe it (False after a change made with ``dataclasses.replace``)."""
        return self.document is not None


# the fields of a Problem that are not parameters: they change no design, run or table
_NOT_PARAMETERS = frozenset({"name", "description", "source_file", "cycles", "resolved", "digest", "warnings",
                             "design_digest", "document", "data_dirs", "document_digest"})
# the sections an optimal table's design reads (blendopt.design): its identity, which the table cache and the
# check of a given table use (a table stands for another start SoC, driver or strategy parameter)
DESIGN_SECTIONS = ("environment", "vehicle", "brakes", "regulation", "powertrain", "battery", "design", "rules")
_LABELS = frozenset({"name", "note", "distribution_note"})  # fields that only label (a motor's name, a file's)
# sections added after digests were first written: left out of the digest while absent, so a problem without
# them keeps the digest it had (issue 25: [actuators])
_OPTIONAL_SECTIONS = frozenset({"actuators"})


# Optional fields added to a parameter class after the digest's v1, left out of it while unset (None): a problem
# that does not use them keeps its digest, its cached tables and its committed results.
_ADDED_OPTIONAL = {"DesignParams": ("blending_jerk_mps3",)}


def parameter_digest(problem: Problem, sections: tuple[str, ...] | None = None) -> str:
    """SHA-256 (hex) of a problem's parameters (``digest``), or of the ``sections`` named (``design_digest``).

    Every field of every parameter dataclass the problem holds (vehicle, brakes, regulation, strategies,
    powertrain with its motors' maps, battery with its OCV table, simulation, design, lap simulation):
    numbers by value (an int as the float it equals, floats by their bits), arrays by dtype, shape and
    bytes, nested classes by name and field. Not what only labels (the problem's name, description, file,
    cycle list, resolved keys and warnings; a motor's name, a data file's note): two problems with the same
    numbers share a digest, and any changed number gives another one (a sweep's variants built with
    ``dataclasses.replace`` each get their own). Parameters are not changed in place (their arrays are
    read-only): a changed problem is a new one.

    Parameters
    ----------
    problem : Problem
        The problem [-].
    sections : tuple of str, optional
        Fields of the problem to hash (default: every parameter field).

    Returns
    -------
    str
        64 hexadecimal digits.
    """
    if sections is None:
        sections = tuple(f.name for f in fields(problem) if f.name not in _NOT_PARAMETERS
                         and not (f.name in _OPTIONAL_SECTIONS and getattr(problem, f.name) is None))
    h = hashlib.sha256(b"blendopt.parameters.v1;")
    _feed(h, {name: getattr(problem, name) for name in sections})
    return h.hexdigest()


def _feed(h, x) -> None:
    """One value into a digest, canonically (type-tagged, lengths and nesting delimited)."""
    if x is None:
        h.update(b"none;")
    elif isinstance(x, (bool, np.bool_)):
        h.update(b"bool:%d;" % bool(x))
    elif isinstance(x, (int, float, np.integer, np.floating)):
        h.update(f"real:{float(x).hex()};".encode())  # (0 and 0.0 are the same parameter)
    elif isinstance(x, str):
        h.update(b"str:%d:" % len(x) + x.encode() + b";")
    elif isinstance(x, np.ndarray):
        a = np.ascontiguousarray(x)
        h.update(f"array:{a.dtype.str}:{a.shape};".encode())
        h.update(a.tobytes())
    elif isinstance(x, (tuple, list)):
        h.update(b"seq:%d(" % len(x))
        for v in x:
            _feed(h, v)
        h.update(b")")
    elif isinstance(x, dict):
        h.update(b"map:%d{" % len(x))
        for k in sorted(x, key=str):
            _feed(h, k)
            _feed(h, x[k])
        h.update(b"}")
    elif is_dataclass(x) and not isinstance(x, type):
        h.update(f"{type(x).__module__}.{type(x).__qualname__}{{".encode())
        for f in fields(x):
            if f.name in _ADDED_OPTIONAL.get(type(x).__name__, ()) and getattr(x, f.name) is None:
                continue  # an optional field added after v1, unset: the problem's digest stays what it was
            if f.name not in _LABELS:
                h.update(f.name.encode() + b"=")
                _feed(h, getattr(x, f.name))
        h.update(b"}")
    elif hasattr(x, "__dict__") and not callable(x):  # a plain attribute object (types.SimpleNamespace)
        h.update(f"{type(x).__module__}.{type(x).__qualname__}".encode())
        _feed(h, vars(x))
    else:
        raise TypeError(f"parameter_digest: a {type(x).__name__} is not a parameter value")
