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
With the car's real capacity (:class:`~blendopt.physics.limits.RegenLimits`:
the motors' envelope and the battery's charge power at the interval's SoC),
regen above it goes back to friction, and friction the table leaves where
the motors and the battery could take it (linear interpolation across a bend
of the optimum between nodes) becomes regen on the same axle
(:meth:`OptimalTable._top_up`): each axle's total force, which the rules act
on, is always the table's.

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
                # the room the battery leaves, where the capacities are its scaling of the motor limits (a joint
                # DC budget); per-axle limits of another kind (a derated axle, "unlimited" for the pedal's line)
                # say nothing of the battery: no top-up there
                p_max = np.where(prop, -self.capacity.dc_power_w(np.minimum(cap_f, m_f), np.minimum(cap_r, m_r),
                                                                 np.broadcast_to(point.speed_mps, rf.shape)), 0.0)
                ff, fr, rf, rr = self._top_up(point.speed_mps, ff, fr, rf, rr, np.where(prop, m_f, 0.0),
                                              np.where(prop, m_r, 0.0), p_max)
            else:
                ff, fr, rf, rr = per_axle
        return BrakeSplit(ff, fr, rf, rr)

    def _top_up(self, v, ff, fr, rf, rr, lim_f, lim_r, p_max, iterations: int = 50):
        """Friction the table leaves where the motors and the battery could take it, turned into regen [N].

        A table interpolates linearly between its nodes; where the optimum bends between them (regen limited
        by the demand at one speed node and by the battery's charge power or the motors at the next: a
        hyperbola F v = P in the (deceleration, speed) plane that no tensor grid follows; a charge limit
        between two SoC nodes) the interpolated regen falls short of what the car could store, and the
        friction makes up the rest. At run time the capacity is known exactly, so that friction becomes
        regen on the same axle: each axle's total force, and with it grip, ECE R13H, the stability rule and
        the friction ellipse, stays the table's (parallel: both axles' friction falls along the K_b line, so
        both axles need regen room; series: each axle on its own). The move is the largest (one factor on
        both axles' room) that keeps each axle's regen within ``lim_f``/``lim_r`` [N], the total within the
        table's fade cap and the DC power within ``p_max`` [W] (bisection on the rising DC power), and it is
        kept only where it stores more (the caller gives ``lim`` and ``p_max`` 0 where its capacities are
        not the battery's scaling of the motor limits: no top-up there). Tables whose regen surfaces were
        smoothed or rate-limited for the pedal (``meta['smoothing']``, ``meta['blending_rate']``) are left as
        designed. Returns (friction front, rear, regen front, rear) [N] in the shape of ``rf``.
        """
        meta = self.table.meta
        if meta.get("smoothing") or meta.get("blending_rate"):  # regen surfaces shaped for the pedal: kept as designed
            return ff, fr, rf, rr
        shape = np.shape(rf)
        ff, fr, rf, rr, v, lim_f, lim_r, p_max = (np.atleast_1d(np.broadcast_to(np.asarray(x, float), shape))
                                                  for x in (ff, fr, rf, rr, v, lim_f, lim_r, p_max))
        head_f, head_r = np.maximum(lim_f - rf, 0.0), np.maximum(lim_r - rr, 0.0)
        ff0, fr0 = np.maximum(ff, 0.0), np.maximum(fr, 0.0)
        if self.architecture == "parallel":
            phi = self.brakes.front_share
            big = np.full(rf.shape, np.inf)
            d = np.minimum(np.minimum(ff0 / phi if phi > 0 else big, fr0 / (1.0 - phi) if phi < 1 else big),
                           np.minimum(head_f / phi if phi > 0 else big, head_r / (1.0 - phi) if phi < 1 else big))
            a_f, a_r = phi * d, (1.0 - phi) * d
        else:
            a_f, a_r = np.minimum(ff0, head_f), np.minimum(fr0, head_r)
        fade = meta.get("design", {}).get("fade_cap_n")
        if fade is not None:
            room = np.maximum(float(fade) - rf - rr, 0.0)
            k = np.where(a_f + a_r > room, room / np.where(a_f + a_r > 0, a_f + a_r, 1.0), 1.0)
            a_f, a_r = a_f * k, a_r * k
        todo = ((a_f + a_r) > 1e-6) & (p_max > 0.0)
        if not np.any(todo):
            return tuple(x.reshape(shape) for x in (ff, fr, rf, rr))
        t = np.zeros(rf.shape)
        i = todo
        vi, rfi, rri, afi, ari, pmi = v[i], rf[i], rr[i], a_f[i], a_r[i], p_max[i]
        stored0 = -self.capacity.dc_power_w(rfi, rri, vi)
        full = -self.capacity.dc_power_w(rfi + afi, rri + ari, vi) <= pmi
        lo = np.where(full, 1.0, 0.0)
        if not np.all(full):  # the largest move whose DC power fits the budget
            lo = _fitting_end(lambda m: -self.capacity.dc_power_w(rfi + m * afi, rri + m * ari, vi) <= pmi,
                              lo, np.ones(vi.shape), iterations)
        stored = -self.capacity.dc_power_w(rfi + lo * afi, rri + lo * ari, vi)
        t[i] = np.where(stored > stored0, lo, 0.0)
        out = (np.maximum(ff - t * a_f, 0.0), np.maximum(fr - t * a_r, 0.0), rf + t * a_f, rr + t * a_r)
        return tuple(x.reshape(shape) for x in out)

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
            every = delta >= tot  # all of it (exactly: (rf + rr) - rf need not round to rr)
            return np.where(every, rf, x_f), np.where(every, rr, x_r)

        def fits(delta):
            x_f, x_r = removed(delta)
            return -self.capacity.dc_power_w(rf - x_f, rr - x_r, v) <= p_max

        hi = _fitting_end(fits, np.where(over, tot, 0.0), np.zeros_like(rf), iterations)  # the smallest Delta that fits
        hi = np.where(over & (p_max <= 0.0), tot, hi)  # no budget at all: every newton goes, not all but ~1e-13 N
        x_f, x_r = removed(np.where(over, hi, 0.0))
        ff, fr = self._to_friction(ff, fr, x_f, x_r)
        return ff, fr, rf - x_f, rr - x_r


def _fitting_end(fits, fit, other, iterations: int):
    """Bisection of a monotone predicate per element: from ``fit`` (where ``fits`` holds) and ``other`` (where it
    does not, or equal to ``fit``), the point nearest the switch on the side that fits."""
    for _ in range(iterations):
        mid = 0.5 * (fit + other)
        ok = fits(mid)
        fit, other = np.where(ok, mid, fit), np.where(ok, other, mid)
    return fit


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
