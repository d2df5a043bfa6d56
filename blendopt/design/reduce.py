"""An operating point reduced to the bounds the rules put on its brake forces (numpy).

At an operating point p = (demanded deceleration, speed, SoC, grip) the total
tyre brake force is fixed by the force balance, F = m g z - R(v) (flat road,
road loads included), so the braking rate the brakes produce,
z_b = F/(m g) (R13H Annex 5), and the axle loads are fixed too: every rule on
the axles becomes a bound on the front force F1 (the rear carries F - F1):

* grip on each axle, F1 <= mu F_z1 and F - F1 <= mu F_z2 (load transfer at the
  vehicle's deceleration with the road loads, and aero);
* ECE R13H minimum braking rate (eq. 1.13) for every adhesion k in its range:
  each axle's utilisation at most max(k0 + (z - c0)/c1, k_lo) while z is below
  c0 + c1 (k_hi - k0);
* ECE R13H stability, rear utilisation not above front (F1 >= the ideal split),
  on the regulation's range of z and, with ``stability_margin = "every"``, with
  the real loads at every rate (the ideal curve the series heuristics keep).

The rules are the problem's rule set (:class:`blendopt.params.BrakeRules`, read
into :class:`DesignSpec`): ECE R13H always in the regulation's frame (R13H Annex 5:
axle loads static + z h P/l, no aero, at the brakes' braking rate z_b = F/(m g),
as the simulator counts it, :func:`blendopt.physics.braking.regulation_loads_n`) and,
where the rules say so, also in the physical one (the real loads with aero and the
drag moment at the vehicle's deceleration with the road loads, (F + R)/m; the rates
differ by R/(m g), 0.01-0.05 g). Grip is a physical limit and is evaluated at the
physical load transfer only (as the simulator counts it); with a lateral
acceleration a_y it is each axle's friction ellipse, sqrt((mu F_z)^2 - F_y^2) with
F_y1 = m a_y b/l, F_y2 = m a_y a/l (thesis section 1.6.3). The stability rule
applies, in each frame held, where that frame's rate lies in its range (or everywhere).

The table's deceleration axis is the brakes' braking rate z_b = F/(m g)
(``decel_axis = "brake_rate"``): R13H's switches (its stability range, the
minimum-rate rule's kinks and end) sit at fixed z_b, so nodes placed on them
keep them exact. Tables designed before issue 21 used the demanded deceleration
on a flat road, z = (F + R(v))/(m g) (``"flat_road"``), still read.

Regen is bounded per drive unit by its motors' envelope with the low-speed
fade, in total by the force-fade cap, and in DC power by the battery's charge
limit at the SoC. Everything here is computed with :mod:`blendopt.physics`;
the NLP (:mod:`blendopt.design.nlp`) states the same rules independently in
CasADi, and the checker (:mod:`blendopt.design.check`) evaluates them on the
finished forces.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from blendopt.errors import BlendoptError
from blendopt.params import DriveUnit, EceR13H
from blendopt.physics import battery as bat
from blendopt.physics import powertrain as ptm
from blendopt.physics.braking import regulation_loads_n
from blendopt.physics.vehicle import VehicleModel

ARCHITECTURES = ("series", "parallel")
KINDS = ("grid", "robust")
FRAMES = ("regulation", "physical")
DECEL_AXES = ("brake_rate", "flat_road")


@dataclass(frozen=True, slots=True)
class DesignSpec:
    """What a table is designed for: architecture, stability margin, fade cap, table kind.

    ``fade_cap_n`` is ``inf`` where the cap is lifted (series with
    ``series_fade_cap = false``). ``kind`` is ``"grid"`` (a grip axis) or
    ``"robust"`` (no grip axis; designed at ``robust_min_mu``).
    """

    architecture: str
    stability_margin: str = "regulation"
    fade_cap_n: float = math.inf
    kind: str = "grid"
    robust_min_mu: float = 0.3
    gap_tol_w: float = 1.0
    gap_tol_rel: float = 1e-3
    frames: tuple[str, ...] = FRAMES  # the frames R13H is held in (a spec from an old table's meta: both)
    decel_axis: str = "flat_road"  # the deceleration input: 'brake_rate' F/(m g) (issue 21) or 'flat_road'
    lateral: bool = False  # a lateral-acceleration axis: grip as each axle's friction ellipse

    def __post_init__(self) -> None:
        if self.architecture not in ARCHITECTURES:
            raise BlendoptError(f"architecture: expected one of {', '.join(ARCHITECTURES)}, got {self.architecture!r}")
        if self.kind not in KINDS:
            raise BlendoptError(f"table kind: expected one of {', '.join(KINDS)}, got {self.kind!r}")
        if self.stability_margin not in ("regulation", "every"):
            raise BlendoptError(f"stability_margin: expected regulation or every, got {self.stability_margin!r}")
        frames = tuple(self.frames)
        if (not frames or frames[0] != "regulation" or any(f not in FRAMES for f in frames)
                or len(set(frames)) != len(frames)):
            raise BlendoptError(f"frames: expected ('regulation',) or ('regulation', 'physical'), got {self.frames!r}")
        object.__setattr__(self, "frames", frames)
        if self.decel_axis not in DECEL_AXES:
            raise BlendoptError(f"decel_axis: expected one of {', '.join(DECEL_AXES)}, got {self.decel_axis!r}")

    @classmethod
    def from_problem(cls, problem, architecture: str, kind: str = "grid", **overrides) -> DesignSpec:
        """The spec of ``problem``'s ``[design]`` and rule set (``problem.rules``) for an architecture.

        ``overrides`` replace fields; ``series_fade_cap=False`` lifts the cap of a series table and
        ``physical_frame=True`` holds R13H in the physical frame too (the rule set changed for this spec).
        """
        d = problem.design
        if d is None:
            raise BlendoptError(f"{problem.source_file}: design: missing ([design] is needed to design tables)")
        rules = problem.rules
        changes = {}
        if "series_fade_cap" in overrides:
            changes["fade_cap_series"] = bool(overrides.pop("series_fade_cap"))
        if "physical_frame" in overrides:
            changes["r13h_physical_frame"] = bool(overrides.pop("physical_frame"))
        if changes:
            rules = rules.replace(**changes)
        values = dict(architecture=architecture, stability_margin=rules.stability,
                      fade_cap_n=rules.fade_cap_for(architecture), kind=kind, robust_min_mu=d.robust_min_mu,
                      gap_tol_w=d.gap_tol_w, gap_tol_rel=d.gap_tol_rel, frames=rules.frames,
                      decel_axis="brake_rate", lateral=d.lateral_g is not None)
        values.update(overrides)
        return cls(**values)

    @classmethod
    def from_meta(cls, meta: dict) -> DesignSpec:
        """The spec a finished table's ``meta`` records (a table from before issue 21: R13H in both
        frames, the flat-road deceleration axis)."""
        d = meta.get("design", {})
        cap = d.get("fade_cap_n")
        return cls(architecture=meta["architecture"], stability_margin=d.get("stability_margin", "every"),
                   fade_cap_n=math.inf if cap is None else float(cap), kind=meta.get("kind", "grid"),
                   robust_min_mu=float(d.get("robust_min_mu", 0.3)), gap_tol_w=float(d.get("gap_tol_w", 1.0)),
                   gap_tol_rel=float(d.get("gap_tol_rel", 1e-3)), frames=tuple(d.get("frames", FRAMES)),
                   decel_axis=d.get("decel_basis", "flat_road"), lateral=bool(d.get("lateral", False)))

    def as_dict(self) -> dict:
        """The spec as plain values (``fade_cap_n`` None where lifted, ``decel_basis`` the deceleration axis)."""
        out = asdict(self)
        out["fade_cap_n"] = None if math.isinf(self.fade_cap_n) else self.fade_cap_n
        out["frames"] = list(self.frames)
        out["decel_basis"] = out.pop("decel_axis")
        return out


@dataclass(frozen=True, slots=True)
class UnitInfo:
    """A drive unit as the design sees it: its axle and the torque nodes of its map as tyre forces.

    ``kappa_m`` is the motor torque per regen tyre force, r eta_t / (i n) [m]
    (each of the unit's ``count`` motors takes an equal share); a regen tyre
    force r gives each motor the torque -kappa r.
    """

    index: int
    axle: str
    unit: DriveUnit
    kappa_m: float
    breaks_n: np.ndarray  # regen tyre forces [N] where the motor torque crosses a map torque node (>= 0, ascending)


def unit_infos(problem) -> tuple[UnitInfo, ...]:
    """The problem's drive units in file order (empty without a powertrain)."""
    pt = problem.powertrain
    if pt is None:
        return ()
    out = []
    for i, u in enumerate(pt.units):
        kappa = pt.wheel_radius_m * u.transmission_efficiency / (u.gear_ratio * u.count)
        t = u.motor.eta_map.torque_nm
        breaks = np.unique(np.concatenate([[0.0], -t[t < 0] / kappa]))
        out.append(UnitInfo(i, u.axle, u, kappa, breaks))
    return tuple(out)


def unit_power_w(problem, info: UnitInfo, regen_n, speed_mps):
    """DC power [W] a unit sends to the bus for a regen tyre force [N] (>= 0) at a speed [m/s]."""
    return -ptm.unit_electrical_power_w(info.unit, -np.asarray(regen_n, dtype=float), speed_mps,
                                        problem.powertrain.wheel_radius_m)


def stored_power_w(battery, soc, bus_power_w):
    """Chemical power stored in the battery [W] for a charging power at its terminals [W] (>= 0).

    E I with the charge current from P = (E + R I) I (R-int model, section 3.2);
    equal to the terminal power without a battery model.
    """
    p = np.maximum(np.asarray(bus_power_w, dtype=float), 0.0)
    if battery is None:
        return p
    return -bat.ocv_v(battery, soc) * bat.current_for_power_a(battery, soc, -p)


def min_rate_k_cap(reg: EceR13H, z):
    """Largest adhesion utilisation [-] either axle may use at braking rate z [g] (eq. 1.13, all k in range).

    k0 + (z - c0)/c1, at least (a hair below) the range's lower end, while z is
    below c0 + c1 (k_hi - k0); +inf from there (eq. 1.13 asks nothing of a utilisation above k_hi, and at
    z_top every utilisation up to k_hi meets it).
    """
    z = np.asarray(z, dtype=float)
    klo, khi = reg.min_rate_k_range
    k = reg.min_rate_k_offset + (z - reg.min_rate_intercept) / reg.min_rate_slope
    z_top = reg.min_rate_intercept + reg.min_rate_slope * (khi - reg.min_rate_k_offset)
    return np.where(z < z_top, np.maximum(k, klo * (1.0 - 1e-9)), np.inf)


def stability_active(reg: EceR13H, margin: str, z):
    """Where the rear-not-above-front rule applies at braking rate z [g]: its range (``margin`` 'regulation'),
    or everywhere ('every')."""
    z = np.asarray(z, dtype=float)
    if margin == "every":
        return np.ones(z.shape, dtype=bool)
    lo, hi = reg.stability_decel_range_g
    return (z >= lo) & (z <= hi)


@dataclass(frozen=True, slots=True)
class Tightening:
    """Per-point margins the back-off adds to the bounds (all >= 0).

    ``lo_n``/``hi_n`` raise the lowest / lower the highest admissible front
    force [N], ``cap_n`` (units x points) lowers each unit's motor limit [N],
    ``battery_w`` the battery's charge limit [W].
    """

    lo_n: np.ndarray
    hi_n: np.ndarray
    cap_n: np.ndarray
    battery_w: np.ndarray

    @classmethod
    def zeros(cls, n: int, units: int) -> Tightening:
        """No margin at ``n`` points."""
        return cls(np.zeros(n), np.zeros(n), np.zeros((units, n)), np.zeros(n))

    def take(self, idx) -> Tightening:
        """The margins of a subset of points."""
        return Tightening(self.lo_n[idx], self.hi_n[idx], self.cap_n[:, idx], self.battery_w[idx])


def tightening_from_meta(meta: dict, n: int, units: int) -> Tightening:
    """The back-off margins recorded in a table's meta (zeros where none)."""
    t = Tightening.zeros(n, units)
    rec = meta.get("backoff_margins")
    if not rec or not rec.get("cells"):
        return t
    idx = np.asarray(rec["cells"], dtype=int)
    t.lo_n[idx] = rec["lo_n"]
    t.hi_n[idx] = rec["hi_n"]
    t.battery_w[idx] = rec["battery_w"]
    if units:
        t.cap_n[:, idx] = np.asarray(rec["cap_n"], dtype=float).reshape(units, -1)
    return t


@dataclass(frozen=True, slots=True, eq=False)
class Reduced:
    """Operating points reduced to bounds (arrays of one shape (N,), ``cap_n`` (U, N)).

    Attributes
    ----------
    decel_g, speed_mps, soc, mu : ndarray
        The points [g, m/s, -, -].
    demand_n : ndarray
        Total tyre brake force the point needs, m g z - R(v) >= 0 [N].
    z_brake_g, z_vehicle_g : ndarray
        Braking rate of the brakes F/(m g) and the vehicle's deceleration (F + R)/(m g) [g].
    f1_lo_n, f1_hi_n : ndarray
        Admissible front force range from grip, ECE R13H and stability, tightened [N].
    f1_target_n : ndarray
        The ideal front force (the larger of the two load conventions) [N]: the friction
        split's secondary target.
    axles_feasible : ndarray of bool
        Whether some front/rear split meets every rule (lo <= hi before tightening).
    cap_n : ndarray (U, N)
        Motor-limited regen tyre force per drive unit, tightened [N].
    fade_cap_n : ndarray
        Cap on the total regen force [N] (inf where lifted).
    battery_w : ndarray
        DC power the battery accepts, tightened [W] (inf without a battery).
    front_share : float
        Front share of the friction line K_b/(1+K_b) (parallel architecture).
    architecture : str
        'series' or 'parallel'.
    clash_pinned : ndarray of bool, optional
        Points whose front force the clash of two back-off margins pinned nearest the reference (the K_b
        line's share, or the ideal split) within the gap between them: f1_lo_n = f1_hi_n there.
    """

    decel_g: np.ndarray
    speed_mps: np.ndarray
    soc: np.ndarray
    mu: np.ndarray
    demand_n: np.ndarray
    z_brake_g: np.ndarray
    z_vehicle_g: np.ndarray
    f1_lo_n: np.ndarray
    f1_hi_n: np.ndarray
    f1_target_n: np.ndarray
    axles_feasible: np.ndarray
    cap_n: np.ndarray
    fade_cap_n: np.ndarray
    battery_w: np.ndarray
    front_share: float
    architecture: str
    clash_pinned: np.ndarray | None = None  # per point: the front force pinned where two margins clash (no NLP there)

    @property
    def size(self) -> int:
        """Number of points."""
        return int(self.demand_n.size)


def point_demand(problem, spec: DesignSpec, decel_g, speed_mps, model: VehicleModel | None = None):
    """(brake force demand [N], braking rate z_b [g], vehicle deceleration z_v [g], road load [N]) at points.

    ``decel_g`` is the table's deceleration input [g]: the brakes' braking rate z_b = F/(m g)
    (``spec.decel_axis == "brake_rate"``, kept exactly) or the demanded deceleration on a flat road
    (``"flat_road"``: F = max(m g z - R(v), 0)); ``speed_mps`` [m/s].
    """
    model = model if model is not None else VehicleModel.from_problem(problem)
    z = np.asarray(decel_g, dtype=float)
    v = np.asarray(speed_mps, dtype=float)
    mass, g = model.mass_kg, model.g
    road = model.road_load_n(v)
    if spec.decel_axis == "brake_rate":
        z_b = np.maximum(z, 0.0)
        demand = mass * g * z_b
    else:
        demand = np.maximum(mass * g * z - road, 0.0)
        z_b = demand / (mass * g)
    return demand, z_b, (demand + road) / (mass * g), road


def lateral_forces_n(model: VehicleModel, lateral_g):
    """(front, rear) lateral tyre force [N] of a steady corner at lateral acceleration [g] (section 1.6.3):
    F_y1 = m a_y b/l, F_y2 = m a_y a/l."""
    fy = model.mass_kg * model.g * np.abs(np.asarray(lateral_g, dtype=float))
    return fy * model.b_m / model.l_m, fy * model.a_m / model.l_m


def reduce_points(problem, spec: DesignSpec, decel_g, speed_mps, soc, mu,
                  tightening: Tightening | None = None, lateral_g=0.0) -> Reduced:
    """Bounds of every rule at operating points (see the module docstring).

    Parameters
    ----------
    problem : Problem
    spec : DesignSpec
    decel_g : array_like
        The table's deceleration input [g]: the brakes' braking rate F/(m g) (``spec.decel_axis``
        ``"brake_rate"``) or the demanded deceleration on a flat road (``"flat_road"``).
    speed_mps : array_like
        Speed [m/s].
    soc : array_like
        State of charge [-].
    mu : array_like
        Road grip [-].
    tightening : Tightening, optional
        Back-off margins (none by default).
    lateral_g : array_like
        Lateral acceleration [g] (grip is then each axle's friction ellipse; 0: straight braking).
    """
    z, v, s, m_, ay = (np.asarray(a, dtype=float).ravel()
                       for a in np.broadcast_arrays(decel_g, speed_mps, soc, mu, lateral_g))
    n = z.size
    model = VehicleModel.from_problem(problem)
    reg = problem.regulation
    infos = unit_infos(problem)
    tight = tightening if tightening is not None else Tightening.zeros(n, len(infos))
    g = model.g
    demand, z_b, z_v, _ = point_demand(problem, spec, z, v, model)
    hi = demand.copy()
    lo = np.zeros(n)
    target = np.zeros(n)
    # the physical frame's rate; at standstill also the rolling car's (the rolling resistance acts only while
    # the car moves, so the load transfer at a braking rate steps as it starts to roll): a standstill cell meets
    # the rules of both, so that interpolating it toward a rolling neighbour keeps them
    z_vs = [z_v]
    standing = v <= 0.0
    if np.any(standing):
        rolling = np.where(standing, (demand + model.road_load_n(np.full(n, 1e-9))) / (model.mass_kg * g), z_v)
        if np.any(rolling != z_v):
            z_vs.append(rolling)
    fy1, fy2 = lateral_forces_n(model, ay)
    grip_hi, grip_lo = demand.copy(), np.zeros(n)
    for z_p in z_vs:
        # grip: the tyres see the real load transfer (deceleration with the road loads); in a corner each axle's
        # friction ellipse leaves sqrt((mu F_z)^2 - F_y^2) for braking
        fz1, fz2 = model.axle_loads_n(z_p * g, v)
        room1 = np.sqrt(np.maximum((m_ * fz1) ** 2 - fy1 * fy1, 0.0))
        room2 = np.sqrt(np.maximum((m_ * fz2) ** 2 - fy2 * fy2, 0.0))
        grip_hi = np.minimum(grip_hi, np.where(fy1 > 0, room1, m_ * fz1))
        grip_lo = np.maximum(grip_lo, demand - np.where(fy2 > 0, room2, m_ * fz2))
    held = [(False, z_b)] + [(True, z_p) for z_p in z_vs if "physical" in spec.frames]
    for physical, rate in held:
        # the regulation's frame: R13H Annex 5 loads (static + z h P/l, no aero) at the brakes' rate, as the
        # simulator counts it; the physical frame (where the rules hold it): the real loads (aero, drag moment)
        # at the car's deceleration
        fz1, fz2 = model.axle_loads_n(rate * g, v) if physical else regulation_loads_n(model, rate)
        k = min_rate_k_cap(reg, rate)
        hi = np.minimum(hi, np.where(np.isfinite(k), k * fz1, np.inf))
        lo = np.maximum(lo, np.where(np.isfinite(k), demand - k * fz2, -np.inf))
        ideal = demand * fz1 / (fz1 + fz2)
        lo = np.where(stability_active(reg, "regulation", rate), np.maximum(lo, ideal), lo)
        target = np.maximum(target, ideal)
    if spec.stability_margin == "every":  # the rear at or below its ideal share with the real loads, every rate
        for z_p in z_vs:
            p1, p2 = model.axle_loads_n(z_p * g, v)
            lo = np.maximum(lo, demand * p1 / (p1 + p2))
    if "physical" not in spec.frames:  # the friction split's preference (not a rule): the front locks first in both
        p1, p2 = model.axle_loads_n(z_vs[-1] * g, v)  # (at standstill: the rolling car's, as the fallback)
        target = np.maximum(target, demand * p1 / (p1 + p2))
    rules_lo, rules_hi = lo, hi  # the rules besides grip
    lo, hi = np.maximum(rules_lo, grip_lo), np.minimum(rules_hi, grip_hi)
    feasible = lo <= hi + 1e-9 * np.maximum(demand, 1.0)
    hi_t = np.maximum(hi - tight.hi_n, np.minimum(lo, hi))
    lo_t = np.minimum(lo + tight.lo_n, hi_t)
    # both margins at once leaving no band: the back-off cures the front's grip on one side of a box and the
    # rear's on the other (next to the grip edge, where a parallel car's K_b line meets the ideal split), each
    # cure pushing the cell toward the other's violation. Between the two cures' demands (floor lo + margin,
    # ceiling hi - margin) every front force breaks both a little; the cell goes to the one nearest the
    # reference the edge bands measure departures from (friction on the K_b line, or the ideal split: at the
    # reference, interpolation toward an infeasible neighbour's fallback adds no grip excess). It stays within the rules
    # besides grip, and within grip as the checker counts it: for a parallel table each axle may carry what
    # friction on the K_b line alone puts there, so the cell leaves the grip band only as far as the cures
    # themselves asked. The NLP does not solve such a cell again (its margins leave it no point)
    clash = (tight.hi_n > 0) & (tight.lo_n > 0) & (lo + tight.lo_n > hi - tight.hi_n) & feasible
    if np.any(clash):
        if spec.architecture == "parallel":
            kb = problem.brakes.front_share * demand
            ref = kb
            low = np.maximum(rules_lo, np.minimum(grip_lo, kb))
            high = np.minimum(rules_hi, np.maximum(grip_hi, kb))
        else:
            ref, low, high = target, lo, hi
        # (low <= high: the gap's floor hi - margin is below hi <= high, its ceiling lo + margin above lo >= low,
        # and the clash puts the floor below the ceiling)
        low = np.maximum(low, hi - tight.hi_n)
        high = np.minimum(high, lo + tight.lo_n)
        pin = np.clip(ref, low, np.maximum(low, high))
        hi_t = np.where(clash, pin, hi_t)
        lo_t = np.where(clash, pin, lo_t)
    caps = np.zeros((len(infos), n))
    for info in infos:
        lim = ptm.unit_regen_force_limit_n(info.unit, v, problem.powertrain.wheel_radius_m)
        caps[info.index] = np.maximum(lim - tight.cap_n[info.index], 0.0)
    if problem.battery is not None:
        p_max = np.maximum(bat.max_charge_power_w(problem.battery, s) - tight.battery_w, 0.0)
    else:
        p_max = np.full(n, np.inf)
    return Reduced(decel_g=z, speed_mps=v, soc=s, mu=m_, demand_n=demand, z_brake_g=z_b, z_vehicle_g=z_v,
                   f1_lo_n=lo_t, f1_hi_n=hi_t, f1_target_n=target, axles_feasible=feasible, cap_n=caps,
                   fade_cap_n=np.full(n, spec.fade_cap_n), battery_w=p_max,
                   front_share=problem.brakes.front_share, architecture=spec.architecture,
                   clash_pinned=clash)


def ideal_fallback_n(problem, decel_g, speed_mps, spec: DesignSpec | None = None):
    """The safe fallback at points: no regen, friction on the ideal split (front, rear) [N].

    The ideal split at the vehicle's deceleration with the road loads (the real
    load transfer, so the front locks first); at standstill the rolling car's
    (the limit as the speed falls to zero: the table is interpolated toward it
    only by moving cars). ``decel_g`` [g] is the table's deceleration input of
    ``spec`` (:func:`point_demand`; without a spec the demanded deceleration on
    a flat road), ``speed_mps`` [m/s].
    """
    model = VehicleModel.from_problem(problem)
    z, v = (np.asarray(a, dtype=float).ravel() for a in np.broadcast_arrays(decel_g, speed_mps))
    spec = spec if spec is not None else DesignSpec(architecture="series")
    demand, _, z_v, _ = point_demand(problem, spec, z, v, model)
    if spec.decel_axis == "brake_rate" and np.any(v <= 0.0):
        z_v = np.where(v <= 0.0, (demand + model.road_load_n(np.full(z.size, 1e-9))) / (model.mass_kg * model.g), z_v)
    fz1, fz2 = model.axle_loads_n(z_v * model.g, v)
    front = demand * fz1 / (fz1 + fz2)
    return front, demand - front
