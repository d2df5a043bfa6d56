"""Parameter dataclasses (SI units, frozen, no silent defaults for physical fields).

Field names are the keys of the problem file (``problems/*.toml``), so an error
raised here names the key the user has to fix. Every ``__post_init__`` rejects
impossible values with a :class:`~blendopt.errors.ParameterError` naming the
field, the expected range and the unit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from blendopt.errors import ParameterError

_PARAM = dict(frozen=True, slots=True, kw_only=True)


def _finite(key: str, value: float, expected: str) -> None:
    if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value):
        raise ParameterError(key, expected, value)


def _positive(key: str, value: float, unit: str) -> None:
    _finite(key, value, f"a number > 0 [{unit}]")
    if value <= 0:
        raise ParameterError(key, f"a number > 0 [{unit}]", value)


def _nonneg(key: str, value: float, unit: str) -> None:
    _finite(key, value, f"a number >= 0 [{unit}]")
    if value < 0:
        raise ParameterError(key, f"a number >= 0 [{unit}]", value)


def _open_unit(key: str, value: float) -> None:
    _finite(key, value, "a share strictly between 0 and 1 [-]")
    if not 0.0 < value < 1.0:
        raise ParameterError(key, "a share strictly between 0 and 1 [-]", value)


def _closed_unit(key: str, value: float) -> None:
    _finite(key, value, "a share between 0 and 1 [-]")
    if not 0.0 <= value <= 1.0:
        raise ParameterError(key, "a share between 0 and 1 [-]", value)


def _efficiency(key: str, value: float) -> None:
    _finite(key, value, "an efficiency 0 < eta <= 1 [-]")
    if not 0.0 < value <= 1.0:
        raise ParameterError(key, "an efficiency 0 < eta <= 1 [-]", value)


def _range(key: str, value: tuple[float, float], unit: str, lo: float = -math.inf) -> None:
    ok = (
        isinstance(value, tuple)
        and len(value) == 2
        and all(isinstance(v, (int, float)) and math.isfinite(v) for v in value)
        and lo <= value[0] < value[1]
    )
    if not ok:
        raise ParameterError(key, f"[low, high] with {lo if lo > -math.inf else ''}<= low < high [{unit}]", value)


# ---------------------------------------------------------------------------
# Vehicle
# ---------------------------------------------------------------------------


@dataclass(**_PARAM)
class LoadState:
    """One load state of the vehicle (thesis Table 1.1: laden / unladen).

    ``cg_to_front_axle_m`` is the thesis' ``a``; ``b = wheelbase - a``.
    """

    mass_kg: float
    cg_to_front_axle_m: float
    cg_height_m: float

    def __post_init__(self) -> None:
        _positive("mass_kg", self.mass_kg, "kg")
        _finite("cg_to_front_axle_m", self.cg_to_front_axle_m, "a number [m]")
        _positive("cg_height_m", self.cg_height_m, "m")


@dataclass(**_PARAM)
class Aero:
    """Aerodynamics: drag and lift (downforce positive), eqs. 1.2-1.4 and 5.2-5.3.

    ``downforce_area_m2`` is C_z*A with positive values pushing the car down
    (a negative value is lift); ``downforce_front_share`` the share of it on the
    front axle; ``drag_height_m`` the height at which drag acts (its pitching
    moment shifts load to the rear).
    """

    drag_coefficient: float
    frontal_area_m2: float
    downforce_area_m2: float
    downforce_front_share: float
    drag_height_m: float

    def __post_init__(self) -> None:
        _nonneg("drag_coefficient", self.drag_coefficient, "-")
        _positive("frontal_area_m2", self.frontal_area_m2, "m^2")
        _finite("downforce_area_m2", self.downforce_area_m2, "a number [m^2] (positive = downforce)")
        _closed_unit("downforce_front_share", self.downforce_front_share)
        _nonneg("drag_height_m", self.drag_height_m, "m")


@dataclass(**_PARAM)
class RollingResistance:
    """Rolling resistance coefficient f = f0 + k V^2 (thesis eqs. 3.2-3.3)."""

    f0: float
    k_s2pm2: float

    def __post_init__(self) -> None:
        _nonneg("f0", self.f0, "-")
        _nonneg("k_s2pm2", self.k_s2pm2, "s^2/m^2")
        if self.f0 >= 0.2:
            raise ParameterError("f0", "a rolling resistance coefficient below 0.2 [-]", self.f0)


@dataclass(**_PARAM)
class Environment:
    """Gravity and air density."""

    gravity_mps2: float
    air_density_kgpm3: float

    def __post_init__(self) -> None:
        _positive("gravity_mps2", self.gravity_mps2, "m/s^2")
        _positive("air_density_kgpm3", self.air_density_kgpm3, "kg/m^3")


@dataclass(**_PARAM)
class Vehicle:
    """Rigid two-axle vehicle (thesis section 1.1) with several load states."""

    wheelbase_m: float
    track_m: float
    wheel_radius_m: float
    load_states: dict[str, LoadState]
    design_load_state: str
    aero: Aero
    rolling_resistance: RollingResistance

    def __post_init__(self) -> None:
        _positive("wheelbase_m", self.wheelbase_m, "m")
        _positive("track_m", self.track_m, "m")
        _positive("wheel_radius_m", self.wheel_radius_m, "m")
        if not self.load_states:
            raise ParameterError("load_states", "at least one load state table", self.load_states)
        for name, state in self.load_states.items():
            a = state.cg_to_front_axle_m
            if not 0.0 < a < self.wheelbase_m:
                raise ParameterError(
                    f"load_states.{name}.cg_to_front_axle_m",
                    f"a CG position strictly inside the wheelbase, 0 < a < {self.wheelbase_m} [m]",
                    a,
                )
        if self.design_load_state not in self.load_states:
            raise ParameterError(
                "design_load_state", f"one of {sorted(self.load_states)}", self.design_load_state
            )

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

    ``front_share`` is K_b/(1+K_b), the front axle's share of the friction force.
    The front brake's torque per line pressure follows eq. 3.4:
    T = p * pad_friction * piston_area * effective_radius * pads * efficiency,
    per caliper, two calipers per axle. The rear hardware is the one that gives
    ``front_share`` at equal line pressure.
    """

    front_share: float
    pad_friction: float
    actuation_efficiency: float
    front_piston_area_m2: float
    front_effective_radius_m: float
    pads_per_caliper: int
    max_line_pressure_pa: float
    distribution_note: str = ""

    def __post_init__(self) -> None:
        _open_unit("front_share", self.front_share)
        _positive("pad_friction", self.pad_friction, "-")
        _efficiency("actuation_efficiency", self.actuation_efficiency)
        _positive("front_piston_area_m2", self.front_piston_area_m2, "m^2")
        _positive("front_effective_radius_m", self.front_effective_radius_m, "m")
        if not isinstance(self.pads_per_caliper, int) or self.pads_per_caliper < 1:
            raise ParameterError("pads_per_caliper", "a whole number >= 1", self.pads_per_caliper)
        _positive("max_line_pressure_pa", self.max_line_pressure_pa, "Pa")

    @property
    def kb(self) -> float:
        """K_b = M_b1/M_b2 (eq. 1.9)."""
        return self.front_share / (1.0 - self.front_share)

    def front_torque_per_pa(self) -> float:
        """Front-axle brake torque per unit line pressure [N m/Pa] (eq. 3.4, two calipers)."""
        return (
            2.0
            * self.pad_friction
            * self.front_piston_area_m2
            * self.front_effective_radius_m
            * self.pads_per_caliper
            * self.actuation_efficiency
        )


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
    min_rate_intercept: float
    min_rate_slope: float
    min_rate_k_offset: float

    def __post_init__(self) -> None:
        _range("stability_decel_range_g", self.stability_decel_range_g, "g", lo=0.0)
        _range("min_rate_k_range", self.min_rate_k_range, "-", lo=0.0)
        _nonneg("min_rate_intercept", self.min_rate_intercept, "g")
        _positive("min_rate_slope", self.min_rate_slope, "-")
        _nonneg("min_rate_k_offset", self.min_rate_k_offset, "-")


# ---------------------------------------------------------------------------
# Strategies
# ---------------------------------------------------------------------------


@dataclass(**_PARAM)
class ParallelParams:
    """The thesis' reference parallel system (section 2.6.1.3, Figs. 2.20-2.22).

    Regenerative braking alone (front axle) up to ``regen_only_below_g``; above
    it the hydraulic line (on the K_b split) grows with the pedal by
    ``friction_gain`` times m*g per g of extra demanded deceleration and regen
    supplies the rest, up to the force-fade cap ``fade_cap_n``; regen is held at
    the cap up to ``regen_hold_until_g`` and ramped to zero at ``regen_zero_at_g``.
    """

    regen_only_below_g: float
    friction_gain: float
    fade_cap_n: float
    regen_hold_until_g: float
    regen_zero_at_g: float

    def __post_init__(self) -> None:
        _positive("regen_only_below_g", self.regen_only_below_g, "g")
        _closed_unit("friction_gain", self.friction_gain)
        _positive("fade_cap_n", self.fade_cap_n, "N")
        _positive("regen_hold_until_g", self.regen_hold_until_g, "g")
        _positive("regen_zero_at_g", self.regen_zero_at_g, "g")
        if not self.regen_only_below_g < self.regen_hold_until_g < self.regen_zero_at_g:
            raise ParameterError(
                "regen_hold_until_g",
                "regen_only_below_g < regen_hold_until_g < regen_zero_at_g [g]",
                (self.regen_only_below_g, self.regen_hold_until_g, self.regen_zero_at_g),
            )


@dataclass(**_PARAM)
class BasicParallelParams:
    """Parallel without regen maximisation (section 2.6.1.2, Fig. 4.4): regen is a fixed
    ``regen_share`` of the demand, with the same fade cap and ramp-out as the reference."""

    regen_share: float
    fade_cap_n: float
    regen_hold_until_g: float
    regen_zero_at_g: float

    def __post_init__(self) -> None:
        _open_unit("regen_share", self.regen_share)
        _positive("fade_cap_n", self.fade_cap_n, "N")
        _positive("regen_hold_until_g", self.regen_hold_until_g, "g")
        if not self.regen_hold_until_g < self.regen_zero_at_g:
            raise ParameterError("regen_zero_at_g", "a deceleration above regen_hold_until_g [g]", self.regen_zero_at_g)


@dataclass(**_PARAM)
class SeriesFwdParams:
    """Series with the driven axle braking alone below ``regen_only_below_g`` (section 2.6.2.1)."""

    regen_only_below_g: float

    def __post_init__(self) -> None:
        _positive("regen_only_below_g", self.regen_only_below_g, "g")


@dataclass(**_PARAM)
class SimulationParams:
    """Drive-cycle simulation settings (chapter 3-4)."""

    initial_soc: float
    road_grip: float
    auxiliary_power_w: float
    forward_step_s: float
    driver_kp_per_s: float
    driver_ki_per_s2: float

    def __post_init__(self) -> None:
        _closed_unit("initial_soc", self.initial_soc)
        _positive("road_grip", self.road_grip, "-")
        _nonneg("auxiliary_power_w", self.auxiliary_power_w, "W")
        _positive("forward_step_s", self.forward_step_s, "s")
        _positive("driver_kp_per_s", self.driver_kp_per_s, "1/s")
        _nonneg("driver_ki_per_s2", self.driver_ki_per_s2, "1/s^2")


# ---------------------------------------------------------------------------
# The whole problem
# ---------------------------------------------------------------------------


@dataclass(**_PARAM)
class Problem:
    """Everything one problem file defines."""

    name: str
    description: str
    source_file: str
    environment: Environment
    vehicle: Vehicle
    brakes: FrictionBrakes
    regulation: EceR13H
    strategies: dict[str, Any] = field(default_factory=dict)
    powertrain: Any = None
    battery: Any = None
    simulation: Any = None
    cycles: tuple[str, ...] = ()
