"""Table-driven strategies: ``optimal_series`` and ``optimal_parallel`` read a designed LookupTable.

At each point the strategy interpolates the table (multilinear, clamped,
:meth:`blendopt.lut.LookupTable.evaluate`) at the braking rate the brakes must
give, F/(m g) (tables designed before issue 21: the flat-road deceleration that
asks for the same brake force), the speed, the SoC, (grid tables) the grip and
(tables with that axis) the lateral acceleration:
regen per axle as the table gives it; the friction makes up the demand
exactly, front/rear as the table's friction splits it (series) or on the K_b
line (parallel). Between cells the table is checked by
:mod:`blendopt.design.check`; a regen force the table gives above the demand
(interpolation of a demand that is concave in speed) is scaled down to it.

On a grade the brake force demand differs from the flat-road one at the same
deceleration; the table is queried at the flat-road deceleration of equal
brake force, z_eq = (F + R_flat(v)) / (m g). The axle loads then differ from
the table's by the grade's load shift (m g h sin a / l, 1.1 % of the weight per
5 % of grade for the urban car): an approximation the table's grip and ECE
margins do not cover.

The rules the simulator counts are the problem's rule set (``Problem.rules``),
which the table was designed to (:attr:`OptimalTable.stability_rule` records the
table's own stability range).

Tables come from :func:`table_for`: a given one, or, through the
``blendopt.table_providers`` entry point, one designed on the fly and cached
by the problem's design digest (:mod:`blendopt.design.cache`; this module never
imports the designer).
"""

from __future__ import annotations

import math

import numpy as np

from blendopt.errors import BlendoptError
from blendopt.lut import LookupTable
from blendopt.physics.braking import ece_max_utilisation, ellipse_room_n, regulation_loads_n
from blendopt.physics.limits import RegenLimits
from blendopt.strategies.base import BrakeSplit, OperatingPoint, Strategy, enforce_grip
from blendopt.units import KMH_PER_MPS

PROVIDER_GROUP = "blendopt.table_providers"


def table_for(problem, architecture: str, table: LookupTable | None = None, kind: str | None = "grid",
              where: str = "lookup table") -> LookupTable:
    """The table an optimal strategy runs: ``table`` when given, else the installed provider's.

    The provider (entry point group ``blendopt.table_providers``, name
    ``default``) designs the problem's table on the fly and caches it by the
    problem's design digest (``Problem.design_digest``). Either is held to the problem by
    :func:`check_table` (``kind`` None: a given table of either kind; the provider designs a grid table).
    """
    if table is not None:
        return check_table(problem, architecture, table, kind, where)
    from importlib.metadata import entry_points

    eps = [ep for ep in entry_points(group=PROVIDER_GROUP) if ep.name == "default"]
    if not eps:
        raise BlendoptError(f"optimal_{architecture}: expected a lookup table (--lut FILE), and no table provider "
                            f"is installed to design one (reinstall blendopt: pip install -e .)")
    provider = eps[0].load()
    kind = kind or "grid"
    designed = provider(problem, architecture) if kind == "grid" else provider(problem, architecture, kind)
    return check_table(problem, architecture, designed, kind)


FORCE_BALANCE_REL, FORCE_BALANCE_N = 1e-6, 1e-3  # designed tables meet their demand to ~1e-12 N


def check_table(problem, architecture: str, table: LookupTable, kind: str | None = None,
                where: str = "lookup table") -> LookupTable:
    """Refuse a table that is not the design of ``problem`` (one-line error starting with ``where``).

    On top of what every table read passes (:func:`blendopt.lut.verify_table`): the architecture (and
    ``kind``, when given) in ``meta``; its ``design_digest`` (the sections a design reads,
    :data:`blendopt.params.DESIGN_SECTIONS`) present and the problem's (a table without one, or with null,
    0 or false, is refused: nothing says what it was designed for); the axes ``decel_g``, ``speed_kmh``,
    ``soc`` [, ``mu``] holding the nodes of the problem's ``[design]`` grid in their units (a speed axis in
    m/s labelled km/h does not); no regen on an axle without a motor; and every cell's four forces adding
    up to the demand of its deceleration and speed (m g z where the deceleration axis is the brakes'
    braking rate, :func:`brake_rate_axis`; else max(m g z - road loads, 0)) in the design load state,
    in the designed table and in the fallback, to 1e-6 of it + 1 mN.
    """
    meta = table.meta
    if meta.get("architecture") != architecture:
        raise BlendoptError(f"{where}: designed for architecture {meta.get('architecture')!r}, "
                            f"expected {architecture!r} (optimal_{architecture})")
    if kind is not None and meta.get("kind") != kind:
        raise BlendoptError(f"{where}: meta.kind: expected a {kind} table, got {meta.get('kind')!r}")
    digest = meta.get("design_digest")
    if not isinstance(digest, str) or not digest:
        raise BlendoptError(f"{where}: meta.design_digest: expected the design digest of problem {problem.name!r} "
                            f"({problem.design_digest[:12]}), got {'missing' if 'design_digest' not in meta else _json(digest)}"
                            f"; design it again with blendopt design")
    if digest != problem.design_digest:
        raise BlendoptError(f"{where}: designed for problem {meta.get('problem')!r} with other parameters "
                            f"(design digest {digest[:12]}), not {problem.name!r} "
                            f"({problem.design_digest[:12]}); design it again with blendopt design")
    names = table.axis_names
    if names[:3] != ("decel_g", "speed_kmh", "soc") or names[3:] not in ((), ("mu",), ("lateral_g",),
                                                                          ("mu", "lateral_g")):
        raise BlendoptError(f"{where}: expected axes decel_g, speed_kmh, soc[, mu][, lateral_g], got "
                            f"{', '.join(names)}")
    missing = [o for o in ("regen_front_n", "regen_rear_n", "friction_front_n", "friction_rear_n")
               if o not in table.output_names]
    if missing:
        raise BlendoptError(f"{where}: expected the outputs regen_front_n, regen_rear_n, friction_front_n, "
                            f"friction_rear_n; missing {', '.join(missing)}")
    _check_axes(problem, table, where)
    _check_forces(problem, table, where)
    return table


def _check_axes(problem, table: LookupTable, where: str) -> None:
    """The table's axes hold the problem's ``[design]`` nodes (the designer adds nodes, never drops one).

    A compressed table (``meta["compression"]``, :mod:`blendopt.design.compress`) is designed again on fewer
    nodes and re-certified there: its axes must span the design's (the same first and last node, which is
    what a table in the wrong unit breaks), not hold every node.
    """
    d = problem.design
    if d is None:
        return
    compressed = isinstance(table.meta.get("compression"), dict)
    wanted = {"decel_g": ([0.0, d.decel_max_g], "g"), "speed_kmh": (np.asarray(d.speed_mps) * KMH_PER_MPS, "km/h"),
              "soc": (d.soc, "-"), "mu": (d.mu, "-"),
              "lateral_g": (d.lateral_g if d.lateral_g is not None else [0.0], "g")}
    # a compressed table's breakpoints sit on multiples of 2^-16 (exact in float32 and Q16): within half of that
    tol = 2.0 ** -17 if compressed else 1e-9
    for a in table.axes:
        nodes, unit = wanted[a.name]
        nodes = np.asarray(nodes, float)
        if compressed:  # the span only
            nodes = nodes[[0, -1]]
        near = np.abs(a.values[None, :] - nodes[:, None]) <= tol * np.maximum(1.0, np.abs(nodes[:, None]))
        ends = abs(a.values[0] - nodes[0]) <= tol * max(1.0, abs(nodes[0])) and \
            abs(a.values[-1] - nodes[-1]) <= tol * max(1.0, abs(nodes[-1]))
        if not (near.any(axis=1).all() and ends) or (a.name == "mu" and a.values.size != nodes.size
                                                      and not compressed):
            lost = nodes[~near.any(axis=1)]
            raise BlendoptError(f"{where}: axis {a.name}: expected the problem's [design] nodes "
                                f"{nodes[0]:g} .. {nodes[-1]:g} {unit}"
                                + (f" (missing {', '.join(f'{x:g}' for x in lost[:3])})" if lost.size else "")
                                + f", got {a.values[0]:g} .. {a.values[-1]:g} {a.unit}")


def _check_forces(problem, table: LookupTable, where: str) -> None:
    """No regen where no motor is, and the forces of every cell add up to its demand."""
    from blendopt.physics.vehicle import VehicleModel

    driven = problem.powertrain.driven_axles if problem.powertrain is not None else ()
    for axle in ("front", "rear"):
        if axle in driven:
            continue
        k = table.output_index(f"regen_{axle}_n")
        for name in ("values", "fallback"):
            arr = getattr(table, name)[..., k]
            if np.any(arr != 0.0):
                idx = np.unravel_index(int(np.argmax(arr != 0.0)), arr.shape)
                raise BlendoptError(f"{where}: {name} at {_point(table, idx)}, output regen_{axle}_n: expected 0 "
                                    f"(problem {problem.name!r} has no motor on the {axle} axle), got {arr[idx]:g}")
    model = VehicleModel.from_problem(problem)
    grids = np.meshgrid(table.axes[0].values, table.axes[1].values, indexing="ij")
    if brake_rate_axis(table):  # the braking rate of the brakes, F/(m g) (issue 21's tables)
        demand = model.mass_kg * model.g * np.maximum(grids[0], 0.0)
    else:
        demand = np.maximum(model.mass_kg * model.g * grids[0] - model.road_load_n(grids[1] / KMH_PER_MPS), 0.0)
    demand = demand.reshape(demand.shape + (1,) * (len(table.axes) - 2))
    cols = [table.output_index(o) for o in ("regen_front_n", "regen_rear_n", "friction_front_n", "friction_rear_n")]
    # integer storage (a compressed table, meta["storage"]): each output may sit up to one LSB off its
    # designed value (regen rounded down, friction to nearest), so the sum within one LSB of each
    storage = table.meta.get("storage")
    scales = storage.get("scale") if isinstance(storage, dict) else None
    lsb = 0.0
    if isinstance(scales, list) and len(scales) == len(table.output_names):
        try:
            lsb = float(sum(abs(float(scales[k])) for k in cols))
        except (TypeError, ValueError):
            lsb = 0.0
        lsb = lsb if math.isfinite(lsb) and lsb < 100.0 else 0.0
    for name in ("values", "fallback"):
        total = getattr(table, name)[..., cols].sum(axis=-1)
        off = np.abs(total - demand) > FORCE_BALANCE_REL * demand + FORCE_BALANCE_N + lsb
        if off.any():
            idx = np.unravel_index(int(np.argmax(off)), off.shape)
            want = float(np.broadcast_to(demand, off.shape)[idx])
            raise BlendoptError(f"{where}: {name} at {_point(table, idx)}: expected the four forces to add up to "
                                f"the demand {want:.6g} N (m g z less the road loads of problem {problem.name!r}), "
                                f"got {float(total[idx]):.6g} N")


def _json(value) -> str:
    """A value as JSON writes it (null, false, 0, "..."), cut to 20 characters."""
    import json

    text = json.dumps(value, default=str)
    return text if len(text) <= 20 else text[:17] + "..."


def _point(table: LookupTable, idx) -> str:
    return ", ".join(f"{a.name}={a.values[i]:g}" for a, i in zip(table.axes, idx, strict=True))


def brake_rate_axis(table: LookupTable) -> bool:
    """Whether a table's deceleration input is the brakes' braking rate F/(m g) (issue 21's tables), not the
    demanded deceleration on a flat road (``meta['design']['decel_basis']``)."""
    return table.meta.get("design", {}).get("decel_basis", "flat_road") == "brake_rate"


def apply_table(table: LookupTable, architecture: str, front_share: float, decel_g, speed_mps, soc, mu, demand_n,
                lateral_g=None):
    """The four forces (friction front, friction rear, regen front, regen rear) [N] a table gives.

    Parameters
    ----------
    table : LookupTable
    architecture : {'series', 'parallel'}
    front_share : float
        K_b/(1+K_b) of the friction line [-].
    decel_g : array_like
        Flat-road deceleration the table is queried at [g].
    speed_mps, soc, mu : array_like
        Speed [m/s], SoC [-], grip [-].
    demand_n : array_like
        Total brake force to deliver [N].
    lateral_g : array_like, optional
        Lateral acceleration [g] (read by a table with a ``lateral_g`` axis; none: straight braking).
    """
    lat = 0.0 if lateral_g is None else np.abs(np.asarray(lateral_g, dtype=float))
    z, v, s, m, f, ay = (np.asarray(a, dtype=float)
                         for a in np.broadcast_arrays(decel_g, speed_mps, soc, mu, demand_n, lat))
    cols = [z, v * KMH_PER_MPS, s] + ([m] if "mu" in table.axis_names else []) + (
        [ay] if "lateral_g" in table.axis_names else [])
    out = table.evaluate(np.stack(cols, axis=-1))
    rf = np.maximum(out[..., table.output_index("regen_front_n")], 0.0)
    rr = np.maximum(out[..., table.output_index("regen_rear_n")], 0.0)
    ff = np.maximum(out[..., table.output_index("friction_front_n")], 0.0)
    fr = np.maximum(out[..., table.output_index("friction_rear_n")], 0.0)
    regen = rf + rr
    over = regen > f
    scale = np.where(over, f / np.where(regen > 0, regen, 1.0), 1.0)
    rf, rr = rf * scale, rr * scale
    need = np.maximum(f - rf - rr, 0.0)
    if architecture == "parallel":
        return front_share * need, (1.0 - front_share) * need, rf, rr
    fric = ff + fr
    own = fric > 1e-9 * np.maximum(f, 1.0)
    share = np.where(own, ff / np.where(fric > 0, fric, 1.0), front_share)
    if not np.all(own):  # where the table's friction is nil, the fallback's split (the ideal one) splits the rest
        pts = np.stack(cols, axis=-1)[~own]
        fb = table.evaluate(pts, table="fallback")
        fb_f = fb[..., table.output_index("friction_front_n")]
        fb_t = fb_f + fb[..., table.output_index("friction_rear_n")]
        share = np.array(share, dtype=float)
        share[~own] = np.where(fb_t > 0, fb_f / np.where(fb_t > 0, fb_t, 1.0), front_share)
    return share * need, (1.0 - share) * need, rf, rr


class OptimalTable(Strategy):
    """A strategy that runs a designed lookup table (see the module docstring).

    Parameters
    ----------
    table : LookupTable
        A table of this strategy's architecture (``meta['architecture']``).
    """

    name = "optimal"
    architecture = "series"
    description = "optimal lookup table"

    def __init__(self, model, brakes, capacity=None, driven_axles=("front",), regulation=None, table=None):
        super().__init__(model, brakes, capacity, driven_axles, regulation)
        if table is None:
            raise ValueError(f"{self.name} needs a lookup table")
        self.table = table
        # a table with a lateral-acceleration axis designs the friction ellipse in: the simulator gives it the
        # lap's lateral acceleration (corner_aware), which it reads as that axis
        self.corner_aware = "lateral_g" in table.axis_names
        self.soc_dependent = "soc" in table.axis_names  # (the simulator splits at the SoC of each interval)
        self.stability_rule = str(table.meta.get("design", {}).get("stability_margin", "every"))
        # the simulator counts the stability rule where the table's design applies it
        reg = regulation if regulation is not None else getattr(self, "regulation", None)
        if self.stability_rule == "regulation" and reg is not None:
            self.stability_range_g = tuple(reg.stability_decel_range_g)

    def split(self, decel_g, speed_mps=0.0, soc=0.5, mu=1.0, grade_rad=0.0) -> BrakeSplit:
        """Forces for demanded deceleration(s) [g] at speed [m/s], SoC [-], grip [-] and grade [rad]."""
        point = OperatingPoint.of(decel_g, speed_mps, soc, mu)
        if np.any(point.decel_g < 0) or not np.all(np.isfinite(point.decel_g)):
            raise ValueError("demanded deceleration must be finite and >= 0 [g]")
        demand = self.model.brake_force_demand_n(point.decel_g, point.speed_mps, grade_rad)
        own = self._split(point, demand, None, None)
        return enforce_grip(self.model, own, demand, point.mu, point.speed_mps)

    def split_force(self, demand_n, speed_mps=0.0, soc=0.5, mu=1.0, grade_rad=0.0, capacity=None, loads=None,
                    lateral_mps2=None) -> BrakeSplit:
        """As :meth:`Strategy.split_force`; a table with a lateral axis reads ``lateral_mps2`` [m/s^2] per point."""
        if lateral_mps2 is None or "lateral_g" not in self.table.axis_names:
            return super().split_force(demand_n, speed_mps, soc, mu, grade_rad, capacity, loads)
        point, demand, cap_front, cap_rear, road = self._corner_point(demand_n, speed_mps, soc, mu, grade_rad,
                                                                      capacity, loads)
        own = self._split(point, demand, cap_front, cap_rear, np.abs(lateral_mps2) / self.model.g)
        return enforce_grip(self.model, own, demand, point.mu, point.speed_mps, point.grade_rad, loads)

    def _corner_point(self, demand_n, speed_mps, soc, mu, grade_rad, capacity, loads):
        """(point, demand [N], capacity front, rear [N], road load [N]) as :meth:`Strategy.split_force` builds them."""
        demand = np.asarray(demand_n, dtype=float)
        if np.any(demand < 0) or not np.all(np.isfinite(demand)):
            raise BlendoptError("demand_n: expected finite brake forces >= 0 [N]")
        v = np.asarray(speed_mps, dtype=float)
        grade = np.asarray(grade_rad, dtype=float)
        road = self.model.road_load_n(v, grade) if loads is None else loads.road_n
        point = OperatingPoint.of((demand + road) / self.model.weight_n, v, soc, mu, grade,
                                  demand / self.model.weight_n, loads)
        demand = np.broadcast_to(demand, point.rate.shape).astype(float)
        cap_front, cap_rear = self.capacity(point.speed_mps, point.soc) if capacity is None else capacity
        return point, demand, np.asarray(cap_front, float), np.asarray(cap_rear, float), road

    def flat_decel_g(self, demand_n, speed_mps):
        """Flat-road deceleration [g] whose brake force demand is ``demand_n`` [N] at a speed [m/s]."""
        return (np.asarray(demand_n, float) + self.model.road_load_n(speed_mps)) / self.model.weight_n

    def table_decel_g(self, demand_n, speed_mps, decel_g):
        """The table's deceleration input [g] for a brake force demand [N] at a speed [m/s]: the braking rate
        F/(m g), or (a table from before issue 21) the flat-road deceleration of equal brake force."""
        if brake_rate_axis(self.table):
            return np.asarray(demand_n, float) / self.model.weight_n
        return np.where(demand_n > 0, self.flat_decel_g(demand_n, speed_mps), decel_g)

    def _split(self, point: OperatingPoint, demand_n, cap_front_n, cap_rear_n, lateral_g=None) -> BrakeSplit:
        z = self.table_decel_g(demand_n, point.speed_mps, point.decel_g)
        ff, fr, rf, rr = apply_table(self.table, self.architecture, self.brakes.front_share, z, point.speed_mps,
                                     point.soc, point.mu, demand_n, lateral_g)
        if cap_front_n is not None and cap_rear_n is not None:
            cap_f, cap_r = (np.broadcast_to(np.asarray(c, float), rf.shape) for c in (cap_front_n, cap_rear_n))
            per_axle = self._per_axle(ff, fr, rf, rr, cap_f, cap_r)
            if isinstance(self.capacity, RegenLimits):
                joint = self._fit_limits(point.speed_mps, ff, fr, rf, rr, cap_f, cap_r)
                m_f, m_r = (np.broadcast_to(m, rf.shape) for m in self.capacity.motor_limits_n(point.speed_mps))
                # the simulator's battery pass: the motor limits scaled by one factor (a joint DC-power budget);
                # any other capacities (a derated or disabled axle) are per-axle limits
                prop = _same_factor(cap_f, m_f, cap_r, m_r)
                ff, fr, rf, rr = (np.where(prop, j, q) for j, q in zip(joint, per_axle, strict=True))
            else:
                ff, fr, rf, rr = per_axle
        return BrakeSplit(ff, fr, rf, rr)

    def _to_friction(self, ff, fr, x_f, x_r):
        """Friction taking back regen given up on each axle [N]: parallel on the K_b line, series on its own axle."""
        if self.architecture == "parallel":
            line = self.brakes.front_share
            return ff + line * (x_f + x_r), fr + (1.0 - line) * (x_f + x_r)
        return ff + x_f, fr + x_r

    def _per_axle(self, ff, fr, rf, rr, cap_f, cap_r):
        """Regen clipped to each axle's capacity, the excess to friction (:meth:`_to_friction`)."""
        rf2, rr2 = np.minimum(rf, cap_f), np.minimum(rr, cap_r)
        ff, fr = self._to_friction(ff, fr, rf - rf2, rr - rr2)
        return ff, fr, rf2, rr2

    def _fit_limits(self, v, ff, fr, rf, rr, cap_f, cap_r, iterations: int = 60):
        """The table's split inside a battery-scaled capacity: the battery limits both axles jointly.

        The capacities the simulator's battery pass gives are the motor limits scaled by one factor to the
        battery's charge power (:meth:`RegenLimits.scale_to_battery`): a joint DC-power budget, not per-axle
        limits, so the table's own (certified) front/rear regen ratio may exceed one axle's scaled share while
        its total power fits. Regen is clipped to each axle's motor limit; where the DC power still exceeds
        what the scaled capacities draw, a total Delta is removed by bisection on the (rising) DC power, front
        phi Delta and rear (1 - phi) Delta (phi: the K_b line's front share, parallel; the regen's own front
        share, series), and friction takes it back (:meth:`_to_friction`): each axle's total force, and with
        it grip, ECE R13H and stability, stays the table's. Where one axle's regen runs out first the rest
        comes from the other, and in parallel (friction tied to K_b) force then moves between the axles: the
        smallest deviation the line allows. (Before, regen above each scaled capacity went to the friction
        line: on the SC19 near a full battery that moved up to 30 N to the rear, 33 stability events.)
        """
        v = np.broadcast_to(np.asarray(v, float), rf.shape)
        m_f, m_r = (np.broadcast_to(m, rf.shape) for m in self.capacity.motor_limits_n(v))
        ff, fr, rf, rr = self._per_axle(ff, fr, rf, rr, m_f, m_r)
        p_max = -self.capacity.dc_power_w(np.minimum(cap_f, m_f), np.minimum(cap_r, m_r), v)
        over = -self.capacity.dc_power_w(rf, rr, v) > p_max * (1 + 1e-12) + 1e-9
        if not np.any(over):
            return ff, fr, rf, rr
        tot = rf + rr
        if self.architecture == "parallel":
            phi = np.full_like(rf, self.brakes.front_share)
        else:
            phi = np.where(tot > 0, rf / np.where(tot > 0, tot, 1.0), 0.5)

        def removed(delta):
            x_f = np.minimum(phi * delta, rf)
            x_r = np.minimum(delta - x_f, rr)
            x_f = np.minimum(delta - x_r, rf)  # the rear ran out: the rest from the front
            return x_f, x_r

        lo, hi = np.zeros_like(rf), np.where(over, tot, 0.0)
        for _ in range(iterations):  # the smallest Delta whose DC power fits
            mid = 0.5 * (lo + hi)
            x_f, x_r = removed(mid)
            fits = -self.capacity.dc_power_w(rf - x_f, rr - x_r, v) <= p_max
            hi, lo = np.where(fits, mid, hi), np.where(fits, lo, mid)
        x_f, x_r = removed(np.where(over, hi, 0.0))
        ff, fr = self._to_friction(ff, fr, x_f, x_r)
        return ff, fr, rf - x_f, rr - x_r


def _same_factor(cap_f, m_f, cap_r, m_r, rel: float = 1e-9):
    """Where (cap_f, cap_r) = s (m_f, m_r) with one factor s in [0, 1] (an axle without motors matches any s)."""
    def factor(c, m):
        return np.where(m > 0, c / np.where(m > 0, m, 1.0), np.nan)

    s_f, s_r = factor(cap_f, m_f), factor(cap_r, m_r)
    ok_f = np.where(m_f > 0, (s_f >= -rel) & (s_f <= 1 + rel), cap_f <= rel)
    ok_r = np.where(m_r > 0, (s_r >= -rel) & (s_r <= 1 + rel), cap_r <= rel)
    both = (m_f > 0) & (m_r > 0)
    same = np.where(both, np.abs(np.nan_to_num(s_f) - np.nan_to_num(s_r)) <= rel * np.maximum(1.0, np.nan_to_num(s_f)),
                    True)
    return ok_f & ok_r & same


class OptimalSeries(OptimalTable):
    """Series (brake-by-wire) optimal table: friction front and rear set freely."""

    name = "optimal_series"
    architecture = "series"
    description = "certified optimal table, series (brake-by-wire)"


class OptimalParallel(OptimalTable):
    """Parallel optimal table: friction on the K_b line, regen on top."""

    name = "optimal_parallel"
    architecture = "parallel"
    description = "certified optimal table, parallel (friction on the K_b line)"



CORNER_PASSES = 8  # alternating front/rear regen cuts; each pass sheds what the other axle's last cut added


def rule_band_n(model, regulation, table_meta: dict, demand_n, speed_mps, grade_rad=0.0):
    """(lowest, highest) front axle force [N] the rules a table was designed to allow at a brake force [N].

    ECE R13H in the regulation's frame (Annex 5 loads at the brakes' rate z = F/(m g)): the stability rule on
    its range (front at or above the ideal split) and the minimum-rate rule (each axle's utilisation at most
    k_allowed(z)); in the physical frame as well where the table's rules hold it (``meta['design']['frames']``);
    with stability ``every`` also the real loads' ideal split at every rate. Grip is left to the friction ellipse.
    """
    d = np.asarray(demand_n, float)
    design = table_meta.get("design", {})
    frames = tuple(design.get("frames", ("regulation", "physical")))
    lo, hi = np.zeros_like(d), d.copy()
    z = d / model.weight_n
    decel = (d + model.road_load_n(speed_mps, grade_rad)) / model.mass_kg
    held = [(regulation_loads_n(model, z), z)]
    if "physical" in frames:
        held.append((model.axle_loads_n(decel, speed_mps, grade_rad), decel / model.g))
    if regulation is not None:
        s_lo, s_hi = regulation.stability_decel_range_g
        for (n1, n2), rate in held:
            k = ece_max_utilisation(regulation, rate)
            rule = np.isfinite(k)
            ka = np.where(rule, k, 0.0)
            hi = np.where(rule, np.minimum(hi, ka * n1), hi)
            lo = np.where(rule, np.maximum(lo, d - ka * n2), lo)
            stab = (rate >= s_lo) & (rate <= s_hi)
            lo = np.where(stab, np.maximum(lo, d * n1 / (n1 + n2)), lo)
    if design.get("stability_margin") == "every":
        f1, f2 = model.axle_loads_n(decel, speed_mps, grade_rad)
        lo = np.maximum(lo, d * f1 / (f1 + f2))
    return lo, np.maximum(hi, lo)


class OptimalInWheel(OptimalTable):
    """``optimal``: the certified table of a car with in-wheel motors (the SC19, issue 12).

    The table gives regen per axle; each axle's pair of motors shares it equally
    (left/right symmetric: unequal brake forces left and right would yaw the car
    in straight braking; :mod:`blendopt.design.multi` certifies the four-motor
    allocation under that symmetry). With ``corner_grip`` and a cycle that
    records lateral acceleration, an axle whose longitudinal force would leave
    the friction ellipse beside the lateral force it carries
    (:func:`ellipse_room_n`) first moves regen to the other axle, as far as that
    axle's ellipse, its motors' capacity and the table's rules
    (:func:`rule_band_n`) let it (the total regen, the friction and so the
    battery's power stay); a series table moves friction the same way; only what
    cannot move is given up (parallel tables: the regen given up goes to the
    friction line, so the axle sheds 1 - its friction share of it); where no
    regen is left the ABS/EBD layer takes over as for every strategy. A table
    with a lateral-acceleration axis has the ellipse designed in and reads the
    lateral acceleration instead.
    """

    name = "optimal"
    description = "certified optimal table, four in-wheel motors"

    def __init__(self, model, brakes, capacity=None, driven_axles=("front",), regulation=None, table=None,
                 params=None):
        self.architecture = params.architecture if params is not None else "parallel"
        super().__init__(model, brakes, capacity, driven_axles, regulation, table)
        self.corner_aware = bool(params.corner_grip) if params is not None else False
        valid = table.meta.get("design", {}).get("valid_for_mu_at_least") if "mu" not in table.axis_names else None
        self.min_mu = float(valid) if valid is not None else 0.0  # a robust table holds for mu >= its design grip

    def _split(self, point: OperatingPoint, demand_n, cap_front_n, cap_rear_n, lateral_g=None) -> BrakeSplit:
        below = np.asarray(point.mu, float) < self.min_mu
        if np.any(below):  # a road below the robust table's design grip: no regen (friction on the line)
            cap_front_n = np.where(below, 0.0, np.inf if cap_front_n is None else cap_front_n)
            cap_rear_n = np.where(below, 0.0, np.inf if cap_rear_n is None else cap_rear_n)
        return super()._split(point, demand_n, cap_front_n, cap_rear_n, lateral_g)

    def split_force(self, demand_n, speed_mps=0.0, soc=0.5, mu=1.0, grade_rad=0.0, capacity=None, loads=None,
                    lateral_mps2=None) -> BrakeSplit:
        """As :meth:`Strategy.split_force`; with ``lateral_mps2`` [m/s^2] per point, regen yields to the ellipse."""
        if lateral_mps2 is None or not self.corner_aware:
            return super().split_force(demand_n, speed_mps, soc, mu, grade_rad, capacity, loads)
        if "lateral_g" in self.table.axis_names:  # the ellipse is in the table
            return super().split_force(demand_n, speed_mps, soc, mu, grade_rad, capacity, loads, lateral_mps2)
        # the table's own split (before the ABS/EBD layer), as Strategy.split_force builds it
        point, demand, cap_front, cap_rear, road = self._corner_point(demand_n, speed_mps, soc, mu, grade_rad,
                                                                      capacity, loads)
        base = self._split(point, demand, cap_front, cap_rear)
        room_f, room_r = ellipse_room_n(self.model, point.mu, lateral_mps2, (demand + road) / self.model.mass_kg,
                                        point.speed_mps, point.grade_rad)
        ff, fr = np.array(base.friction_front_n, float), np.array(base.friction_rear_n, float)
        rf, rr = np.array(base.regen_front_n, float), np.array(base.regen_rear_n, float)
        cap_f, cap_r = np.broadcast_to(cap_front, rf.shape), np.broadcast_to(cap_rear, rr.shape)
        if isinstance(self.capacity, RegenLimits):
            # the battery-scaled capacities are a joint DC-power budget (see _fit_limits): regen may move up to the
            # receiving motors' own limit, and the result is fitted into the budget again
            m_f, m_r = (np.broadcast_to(m, rf.shape) for m in self.capacity.motor_limits_n(point.speed_mps))
            ff, fr, rf, rr = self._move_to_room(point, demand, ff, fr, rf, rr, room_f, room_r, m_f, m_r)
            if _same_factor(cap_f, m_f, cap_r, m_r).all():
                ff, fr, rf, rr = self._fit_limits(point.speed_mps, ff, fr, rf, rr, cap_f, cap_r)
            else:
                ff, fr, rf, rr = self._per_axle(ff, fr, rf, rr, cap_f, cap_r)
        else:
            ff, fr, rf, rr = self._move_to_room(point, demand, ff, fr, rf, rr, room_f, room_r, cap_f, cap_r)
        phi = self.brakes.front_share if self.architecture == "parallel" else None
        for _ in range(CORNER_PASSES):  # regen one axle sheds loads the other's friction (parallel): repeat
            changed = False
            for axle in ("front", "rear"):
                fx = ff + rf if axle == "front" else fr + rr
                room = room_f if axle == "front" else room_r
                regen = rf if axle == "front" else rr
                keep = 1.0 - (phi if axle == "front" else 1.0 - phi) if phi is not None else 0.0
                if keep <= 0:  # series: the axle's own friction would take it back; the ABS layer acts
                    continue
                cut = np.minimum(regen, np.maximum(fx - room, 0.0) / keep)
                if not np.any(cut > 1e-9):
                    continue
                changed = True
                if axle == "front":
                    rf = rf - cut
                else:
                    rr = rr - cut
                ff, fr = ff + phi * cut, fr + (1.0 - phi) * cut
            if not changed:
                break
        return enforce_grip(self.model, BrakeSplit(ff, fr, rf, rr), demand, point.mu, point.speed_mps,
                            point.grade_rad, loads)

    def _move_to_room(self, point, demand, ff, fr, rf, rr, room_f, room_r, cap_f, cap_r):
        """Move longitudinal force from an axle outside its friction ellipse to the other axle [N].

        Regen moves first (the total regen stays, and so do the friction and the battery's power), as far as
        the receiving axle's ellipse room, its motors' capacity and the table's rules (:func:`rule_band_n`: the
        front force stays within the band R13H and the stability rule allow) let it; a series table then moves
        friction the same way (its brakes are by wire). Returns the forces (friction front, rear, regen front,
        rear) [N].
        """
        lo, hi = rule_band_n(self.model, self.regulation, self.table.meta, demand, point.speed_mps, point.grade_rad)
        for kind in ("regen", "friction") if self.architecture == "series" else ("regen",):
            for source in ("front", "rear"):
                f1, f2 = ff + rf, fr + rr
                if source == "front":
                    excess = np.maximum(f1 - room_f, 0.0)
                    have = rf if kind == "regen" else ff
                    space = np.maximum(room_r - f2, 0.0)
                    head = np.maximum(cap_r - rr, 0.0) if kind == "regen" else np.inf
                    rule = np.maximum(f1 - lo, 0.0)  # the front may fall to the rules' floor
                else:
                    excess = np.maximum(f2 - room_r, 0.0)
                    have = rr if kind == "regen" else fr
                    space = np.maximum(room_f - f1, 0.0)
                    head = np.maximum(cap_f - rf, 0.0) if kind == "regen" else np.inf
                    rule = np.maximum(hi - f1, 0.0)  # the front may rise to the rules' ceiling
                move = np.minimum(np.minimum(excess, have), np.minimum(np.minimum(space, head), rule))
                if not np.any(move > 1e-9):
                    continue
                sign = 1.0 if source == "front" else -1.0  # + moves front -> rear
                if kind == "regen":
                    rf, rr = rf - sign * move, rr + sign * move
                else:
                    ff, fr = ff - sign * move, fr + sign * move
        return ff, fr, rf, rr
