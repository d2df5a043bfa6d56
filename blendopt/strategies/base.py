"""The interface every blending strategy implements.

A strategy maps an operating point (demanded deceleration, speed, SoC, grip;
scalars or arrays that broadcast) to four tyre forces: friction and
regenerative, front and rear. Forces are positive when braking, in N.

What the motors can take at that point comes from a :class:`RegenCapacity`
(the powertrain and battery limits); without one, regen is unlimited, which is
the design view of the thesis' figures in section 2.6.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from blendopt.errors import BlendoptError
from blendopt.params import FrictionBrakes
from blendopt.physics.limits import DesignCapacity, RegenCapacity
from blendopt.physics.vehicle import VehicleModel
from blendopt.strategies.loops import PedalMap


@dataclass(frozen=True, slots=True)
class BrakeSplit:
    """Tyre brake forces of one or many operating points [N]."""

    friction_front_n: np.ndarray
    friction_rear_n: np.ndarray
    regen_front_n: np.ndarray
    regen_rear_n: np.ndarray
    grip_limited: np.ndarray | None = None  # where the strategy's own split exceeded grip (ABS/EBD acted)
    unmet_n: np.ndarray | None = None  # demand grip could not give (beyond mu times the normal load) [N]

    @property
    def front_n(self) -> np.ndarray:
        """Front axle brake force, friction + regen [N]."""
        return self.friction_front_n + self.regen_front_n

    @property
    def rear_n(self) -> np.ndarray:
        """Rear axle brake force, friction + regen [N]."""
        return self.friction_rear_n + self.regen_rear_n

    @property
    def regen_n(self) -> np.ndarray:
        """Regenerative brake force, both axles [N]."""
        return self.regen_front_n + self.regen_rear_n

    @property
    def friction_n(self) -> np.ndarray:
        """Friction brake force, both axles [N]."""
        return self.friction_front_n + self.friction_rear_n

    @property
    def total_n(self) -> np.ndarray:
        """Total brake force at the tyres [N]."""
        return self.front_n + self.rear_n

    def as_dict(self) -> dict[str, float | list[float]]:
        """Plain numbers (scalars for a single point) with the JSON key names."""
        out = {}
        for key in ("friction_front_n", "friction_rear_n", "regen_front_n", "regen_rear_n"):
            value = np.asarray(getattr(self, key), dtype=float)
            out[key] = float(value) if value.ndim == 0 else value.tolist()
        return out


def unlimited_capacity(speed_mps, soc):
    """No motor or battery limit on either axle [N] (design view of an all-wheel-drive car)."""
    shape = np.broadcast(np.asarray(speed_mps), np.asarray(soc)).shape
    return np.full(shape, np.inf), np.full(shape, np.inf)


def grip_capacity_n(model: VehicleModel, mu, speed_mps, grade_rad=0.0):
    """Largest total tyre brake force grip allows [N] at a speed [m/s] and grade [rad].

    With both axles at their limit the total is mu (F_z1 + F_z2) = mu (W cos a +
    downforce), whatever the deceleration; it is less where the rear axle would
    lift off first (then the front alone, at the deceleration that unloads the
    rear).
    """
    mu = np.asarray(mu, dtype=float)
    v = np.asarray(speed_mps, dtype=float)
    fz1_0, fz2_0 = model.axle_loads_n(0.0, v, grade_rad)
    total = mu * (fz1_0 + fz2_0)
    # F_z2 = fz2_0 - (m h / l) d: the rear unloads at d_lift; the force there is m d_lift - road load
    d_lift = fz2_0 / (model.mass_kg * model.h_m / model.l_m)
    lift_limit = model.mass_kg * d_lift - model.road_load_n(v, grade_rad)
    return np.maximum(np.minimum(total, np.maximum(lift_limit, 0.0)), 0.0)


@dataclass(frozen=True, slots=True)
class BrakingLoads:
    """What braking points need whatever the strategy splits (:func:`braking_loads`), computed once.

    The simulator evaluates every strategy on the same braking points of a cycle;
    these arrays [N, m/s^2, -] are the same for all of them and for every SoC.
    """

    road_n: np.ndarray  # road load at the points' speed and grade [N]
    decel_mps2: np.ndarray  # deceleration the demanded force produces with the road loads [m/s^2]
    front_load_n: np.ndarray  # axle normal loads at that deceleration [N]
    rear_load_n: np.ndarray
    ideal_share: np.ndarray  # front share of the ideal split at that deceleration [-] (eq. 1.8)
    met_n: np.ndarray  # demand grip can give (:func:`grip_capacity_n`) [N]
    unmet_n: np.ndarray  # demand beyond it [N]
    front_grip_n: np.ndarray  # mu F_z of each axle at the deceleration of the met demand [N], >= 0
    rear_grip_n: np.ndarray
    rate: np.ndarray | None = None  # braking rate the brakes must produce, z = demand / (m g) [-]
    mu: np.ndarray | None = None  # grip at each point [-]


def braking_loads(model: VehicleModel, demand_n, mu, speed_mps, grade_rad=0.0) -> BrakingLoads:
    """:class:`BrakingLoads` of demanded tyre brake forces [N] at grips [-], speeds [m/s] and grades [rad].

    The same formulas as :func:`enforce_grip` and
    :func:`blendopt.physics.braking.ideal_split_n` evaluate at those points.
    """
    demand = np.asarray(demand_n, dtype=float)
    mu = np.asarray(mu, dtype=float)
    road = model.road_load_n(speed_mps, grade_rad)
    d = (demand + road) / model.mass_kg
    fz1, fz2 = model.axle_loads_n(d, speed_mps, grade_rad)
    cap = grip_capacity_n(model, mu, speed_mps, grade_rad)
    met = np.minimum(demand, cap)
    unmet = demand - met
    if np.array_equal(met, demand):
        gz1, gz2 = fz1, fz2
    else:
        gz1, gz2 = model.axle_loads_n(model.decel_from_brake_force(met, speed_mps, grade_rad), speed_mps, grade_rad)
    shape = np.shape(met)  # the points' (demand, grip, speed and grade broadcast)
    return BrakingLoads(road, d, fz1, fz2, fz1 / (fz1 + fz2), met, unmet, np.maximum(mu * gz1, 0.0),
                        np.maximum(mu * gz2, 0.0), np.ascontiguousarray(np.broadcast_to(demand / model.weight_n, shape)),
                        np.ascontiguousarray(np.broadcast_to(mu, shape), dtype=float))


def enforce_grip(model: VehicleModel, split: BrakeSplit, demand_n, mu, speed_mps, grade_rad=0.0,
                 loads: BrakingLoads | None = None) -> BrakeSplit:
    """ABS/EBD: each axle within mu F_z; the excess goes to the other axle; a shortfall is reported.

    A strategy's own split can exceed grip (a fixed K_b line over-brakes the
    front below its crossing point on a low-grip road). Wheel-slip control then
    holds that axle at its grip limit and the other axle takes the rest within
    its own; regen is switched off on an axle under ABS, as production blending
    controllers do. A demand beyond what grip allows in total
    (:func:`grip_capacity_n`) is met up to that, both axles at their limit at the
    deceleration it produces, and the shortfall is ``unmet_n``. No force is ever
    negative.

    Parameters
    ----------
    split : BrakeSplit
        The strategy's own forces [N], summing to ``demand_n``.
    demand_n : array_like
        Demanded tyre brake force [N].
    mu : array_like
        Road grip [-].
    speed_mps, grade_rad : array_like
        Speed [m/s] and grade [rad].
    loads : BrakingLoads, optional
        :func:`braking_loads` of these points, when already computed.
    """
    demand = np.asarray(demand_n, dtype=float)
    if loads is None:
        cap = grip_capacity_n(model, mu, speed_mps, grade_rad)
        met = np.minimum(demand, cap)
        unmet = demand - met
        d = model.decel_from_brake_force(met, speed_mps, grade_rad)
        fz1, fz2 = model.axle_loads_n(d, speed_mps, grade_rad)
        lim1 = np.maximum(mu * fz1, 0.0)
        lim2 = np.maximum(mu * fz2, 0.0)
    else:
        met, unmet, lim1, lim2 = loads.met_n, loads.unmet_n, loads.front_grip_n, loads.rear_grip_n
    f1, f2 = split.front_n, split.rear_n
    tol = 1e-9 * np.maximum(demand, 1.0)
    short = unmet > tol
    over1 = (f1 > lim1 + tol) | short
    over2 = (f2 > lim2 + tol) | short
    if not (np.any(over1) or np.any(over2)):
        zero = np.zeros(np.shape(demand))
        return BrakeSplit(split.friction_front_n, split.friction_rear_n, split.regen_front_n, split.regen_rear_n,
                          np.zeros(np.shape(demand), dtype=bool), zero)
    # within total grip: cap the over-braked axle and move the excess to the other one (it fits: lim1 + lim2 >= met)
    new1 = np.minimum(f1, lim1)
    new2 = np.minimum(f2, lim2)
    new1, new2 = new1 + np.minimum(f2 - new2, lim1 - new1), new2 + np.minimum(f1 - new1, lim2 - new2)
    # beyond total grip: both axles at their limit
    new1 = np.where(short, lim1 * np.where(lim1 + lim2 > 0, met / np.where(lim1 + lim2 > 0, lim1 + lim2, 1.0), 0.0), new1)
    new2 = np.where(short, met - new1, new2)
    new1, new2 = np.maximum(new1, 0.0), np.maximum(new2, 0.0)
    regen1 = np.where(over1, 0.0, np.minimum(split.regen_front_n, new1))
    regen2 = np.where(over2, 0.0, np.minimum(split.regen_rear_n, new2))
    return BrakeSplit(new1 - regen1, new2 - regen2, regen1, regen2, over1 | over2, unmet)


def _full(x, shape) -> np.ndarray:
    """``x`` [-] as a float array of ``shape`` (a scalar filled; an array of that shape as it is)."""
    a = np.asarray(x, dtype=float)
    return a if a.shape == shape else np.full(shape, a)


@dataclass(frozen=True, slots=True)
class OperatingPoint:
    """Broadcast operating-point arrays."""

    decel_g: np.ndarray
    speed_mps: np.ndarray
    soc: np.ndarray
    mu: np.ndarray
    grade_rad: np.ndarray
    rate: np.ndarray  # braking rate the brakes must produce, z = demand / (m g) [-]
    loads: BrakingLoads | None = None  # strategy-independent loads of these points (the simulator's)

    @classmethod
    def of(cls, decel_g, speed_mps=0.0, soc=0.5, mu=1.0, grade_rad=0.0, rate=None, loads=None) -> OperatingPoint:
        """Broadcast vehicle deceleration [g], speed [m/s], SoC [-], grip [-], grade [rad] and
        braking rate [-] to one shape (``rate`` defaults to ``decel_g``); ``loads``: the points'
        :class:`BrakingLoads` when known."""
        rate = decel_g if rate is None else rate
        arrays = np.broadcast_arrays(
            *(np.asarray(x, dtype=float) for x in (decel_g, speed_mps, soc, mu, grade_rad, rate))
        )
        return cls(*(np.array(a) for a in arrays), loads)


class Strategy(ABC):
    """A brake-blending strategy.

    Parameters
    ----------
    model : VehicleModel
        Vehicle in its load state.
    brakes : FrictionBrakes
        Friction hardware (its fixed K_b split is used by parallel systems).
    capacity : RegenCapacity, optional
        Motor and battery limits per axle; unlimited when omitted.

    What the simulator, the study and the figures read of a strategy is declared here, with its default:
    :attr:`name`, :attr:`architecture`, :attr:`description`, :attr:`pedal_compensation`,
    :attr:`corner_aware`, :attr:`soc_dependent`, :attr:`stability_range_g` and :attr:`split_loop` (the catalogue's side, its label,
    colour, parameters and bound, is its :mod:`~blendopt.strategies.registry` entry).
    """

    name: ClassVar[str]
    architecture: ClassVar[str]  # "friction", "parallel" or "series"
    description: ClassVar[str] = ""
    # the driver adds pedal where regen falls short of the blending map (a parallel system's hydraulic line
    # follows the pedal): :meth:`pedal_compensation_g` gives it
    pedal_compensation: ClassVar[bool] = False
    # its own split as a loop of blendopt.strategies.loops (the compiled backend runs it at the simulator's
    # braking points; tests check it against ``_split``): read only for the class that sets it, a subclass
    # falls back to its numpy ``_split`` unless it names its own; its parameters: :meth:`split_numbers`
    split_loop: ClassVar[str | None] = None
    corner_aware: bool = False  # :meth:`split_force` takes ``lateral_mps2`` (the friction ellipse) into account
    # the split reads the SoC itself (a table with a SoC axis), not only through the regen capacity the battery
    # scales: the simulator then splits every braking interval at the SoC before it (else at the start SoC, and
    # again at its own SoC only where the charge limit scales the capacity)
    soc_dependent: bool = False
    stability_range_g: tuple[float, float] | None = None  # braking rates [g] where its stability flag counts

    def __init__(
        self,
        model: VehicleModel,
        brakes: FrictionBrakes,
        capacity: RegenCapacity | None = None,
        driven_axles: tuple[str, ...] = ("front",),
        regulation=None,
    ):
        self.model = model
        self.brakes = brakes
        self.driven_axles = tuple(driven_axles)
        self.capacity = capacity or DesignCapacity(self.driven_axles)
        self.regulation = regulation

    @classmethod
    def declared(cls) -> dict:
        """The class's declared properties (what :func:`blendopt.strategies.registry.describe` lists)."""
        own = cls.__dict__.get("split_loop")
        return {"architecture": getattr(cls, "architecture", None), "pedal_compensation": cls.pedal_compensation,
                "corner_aware": cls.corner_aware, "soc_dependent": cls.soc_dependent, "stability_range_g": cls.stability_range_g, "split_loop": own,
                "description": cls.description}

    def split(self, decel_g, speed_mps=0.0, soc=0.5, mu=1.0, grade_rad=0.0) -> BrakeSplit:
        """Forces [N] for a demanded vehicle deceleration [g] at a speed [m/s], SoC [-], grip [-] and grade [rad].

        The brakes supply the deceleration less what the road loads (drag,
        rolling resistance, grade) give: F = m g z - R(v, grade), at least zero.
        A negative ``decel_g`` (accelerating down a slope) is allowed.
        """
        z = np.asarray(decel_g, dtype=float)
        if not np.all(np.isfinite(z)):
            raise BlendoptError("decel_g: expected finite demanded decelerations [g]")
        demand = self.model.brake_force_demand_n(z, speed_mps, grade_rad)
        return self.split_force(demand, speed_mps, soc, mu, grade_rad)

    def split_force(self, demand_n, speed_mps=0.0, soc=0.5, mu=1.0, grade_rad=0.0, capacity=None,
                    loads: BrakingLoads | None = None) -> BrakeSplit:
        """Forces [N] for a demanded total tyre brake force [N] at a speed [m/s], SoC [-], grip [-], grade [rad].

        The simulator's entry point (it knows the force the motion needs). The
        strategy's own split (:meth:`_split`) sees the braking rate the brakes
        must produce, z = F/(m g), and the regen capacity per axle; the ABS/EBD
        layer (:func:`enforce_grip`) then keeps every axle within grip.
        ``capacity`` = (front, rear) regen capacity arrays [N] replaces the
        strategy's own capacity model at these points (the simulator evaluates
        the SoC-independent motor limits once). ``loads`` = :func:`braking_loads` of
        the same points and grip, when the caller has them (the same numbers, computed once).
        """
        demand = np.asarray(demand_n, dtype=float)
        # finite and >= 0 (the smallest is >= 0 and the sum finite; NaN fails both); the simulator's points
        # (``loads`` given) come from a validated cycle's wheel force, max(-F, 0)
        if loads is None and demand.size and not (demand.min() >= 0 and np.isfinite(demand.sum())):
            raise BlendoptError("demand_n: expected finite brake forces >= 0 [N]")
        weight = self.model.weight_n
        rate = demand / weight
        v = np.asarray(speed_mps, dtype=float)
        grade = np.asarray(grade_rad, dtype=float)
        shape = demand.shape
        road = self.model.road_load_n(v, grade) if loads is None else loads.road_n
        decel = (demand + road) / weight
        if loads is not None and v.shape == shape and grade.shape == shape and decel.shape == shape:
            # the simulator's points: every array already has the points' shape (no broadcast or copies)
            point = OperatingPoint(decel, v, _full(soc, shape), _full(mu, shape), grade, rate, loads)
        else:
            point = OperatingPoint.of(decel, v, soc, mu, grade, rate, loads)
            demand = np.broadcast_to(demand, point.rate.shape).astype(float)
        cap_front, cap_rear = self.capacity(point.speed_mps, point.soc) if capacity is None else capacity
        own = self._split(point, demand, np.asarray(cap_front, float), np.asarray(cap_rear, float))
        return enforce_grip(self.model, own, demand, point.mu, point.speed_mps, point.grade_rad, loads)

    def pedal_compensation_g(self, decel_g, friction_n):
        """Extra pedal [g] the driver adds at pedal rate ``decel_g`` [g] so the brakes give ``friction_n`` [N] of
        friction: none for a strategy without :attr:`pedal_compensation`."""
        return np.zeros(np.broadcast(np.asarray(decel_g), np.asarray(friction_n)).shape)

    def pedal_map(self) -> PedalMap | None:
        """The blending map :meth:`pedal_compensation_g` inverts, for its compiled loop
        (:func:`blendopt.strategies.loops.pedal_compensation`); None where there is none to compile."""
        return None

    def split_numbers(self):
        """The parameters (a named tuple of :mod:`blendopt.strategies.loops`) of :attr:`split_loop`."""
        raise NotImplementedError(f"{type(self).__name__} names no split loop")

    def compiled_split(self):
        """(:attr:`split_loop`, :meth:`split_numbers`, pedal map or None) for the compiled backend, or None when
        this class has no loop of its own split (a subclass without one, or one that changes
        :meth:`split_force`), or a pedal compensation without a map to compile."""
        loop = type(self).__dict__.get("split_loop")
        if loop is None or type(self).split_force is not Strategy.split_force:
            return None
        pedal = None
        if self.pedal_compensation:
            pedal = self.pedal_map()
            if pedal is None:
                return None
        return loop, self.split_numbers(), pedal

    @abstractmethod
    def _split(self, point: OperatingPoint, demand_n, cap_front_n, cap_rear_n) -> BrakeSplit:
        """Split the tyre force ``demand_n`` [N] given the regen capacities per axle [N]."""

    def kb_friction(self, friction_n) -> tuple[np.ndarray, np.ndarray]:
        """Friction on the fixed hydraulic line (eq. 1.9)."""
        share = self.brakes.front_share
        return friction_n * share, friction_n * (1.0 - share)
