"""The independent checker: every rule, on the forces a table gives between its cells.

The forces are those the table-driven strategy applies
(:func:`blendopt.strategies.optimal.apply_table`, through
:meth:`blendopt.lut.LookupTable.evaluate`); the rules are evaluated on them
with :mod:`blendopt.physics` alone (grip at the physical load transfer with
aero, each axle's friction ellipse where the table has a lateral axis; ECE R13H in
the frames the table's rules hold (the regulation's, and the physical one where
declared) with the minimum-rate rule for every k in its range and the table's
stability range, each axle's motor envelope, the
battery's charge limit through the simulator's power model, the fade cap, the
K_b line, non-negative forces and the force balance). It shares no code with
the NLP's CasADi constraints nor with the design's reduction of the rules to
bounds. Violations are in N (the battery's in W divided by the speed).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from blendopt.lut import LookupTable
from blendopt.physics import battery as bat
from blendopt.physics.limits import RegenLimits
from blendopt.physics.vehicle import VehicleModel
from blendopt.strategies.optimal import apply_table
from blendopt.units import KMH_PER_MPS

# rule -> which margin of the back-off cures it
RULES = ("front_grip", "rear_grip", "front_min_rate", "rear_min_rate", "stability", "front_motor", "rear_motor",
         "battery", "fade_cap", "kb_line", "negative", "balance", "undriven_axle")
CURE = {"front_grip": "hi", "front_min_rate": "hi", "rear_grip": "lo", "rear_min_rate": "lo", "stability": "lo",
        "front_motor": "cap_front", "rear_motor": "cap_rear", "battery": "battery"}


@dataclass(frozen=True, slots=True, eq=False)
class CheckResult:
    """Violations at checked points: ``amount_n`` (rules x points) [N], the points (decel [g], speed [m/s], SoC, mu)."""

    amount_n: np.ndarray
    decel_g: np.ndarray
    speed_mps: np.ndarray
    soc: np.ndarray
    mu: np.ndarray
    lateral_g: np.ndarray | None = None  # lateral acceleration [g] of each point (zeros without a lateral axis)

    def __post_init__(self) -> None:
        if self.lateral_g is None:
            object.__setattr__(self, "lateral_g", np.zeros(np.shape(self.decel_g)))

    @property
    def worst_n(self) -> np.ndarray:
        """Largest violation per point [N]."""
        return self.amount_n.max(axis=0)

    def summary(self, thresholds=(1.0, 1e-3)) -> dict:
        """Points checked, violations above each threshold [N], the worst and its rule."""
        worst = self.worst_n
        out = {"points": int(worst.size), "worst_n": float(worst.max(initial=0.0)),
               "worst_rule": RULES[int(np.argmax(self.amount_n.max(axis=1)))] if worst.size and worst.max() > 0 else None}
        for t in thresholds:
            out[f"over_{t:g}_n"] = int((worst > t).sum())
        out["by_rule_over_1e-3_n"] = {r: int((self.amount_n[k] > 1e-3).sum()) for k, r in enumerate(RULES)
                                      if (self.amount_n[k] > 1e-3).any()}
        return out


def table_demand_n(model: VehicleModel, table_meta: dict, decel_g, speed_mps) -> np.ndarray:
    """The total tyre brake force [N] a table's deceleration input [g] asks for at a speed [m/s]: the braking
    rate times m g (``meta['design']['decel_basis'] == 'brake_rate'``), or on a flat road m g z - R(v)."""
    z = np.asarray(decel_g, float)
    if table_meta.get("design", {}).get("decel_basis", "flat_road") == "brake_rate":
        return model.weight_n * np.maximum(z, 0.0)
    return model.brake_force_demand_n(z, np.asarray(speed_mps, float))


def check_forces(problem, table_meta: dict, decel_g, speed_mps, soc, mu, ff, fr, rf, rr, lateral_g=0.0
                 ) -> np.ndarray:
    """Violation of every rule (rules x points) [N] by forces [N] at points (the table's deceleration input [g],
    m/s, -, -; lateral acceleration [g] where the table has that axis)."""
    model = VehicleModel.from_problem(problem)
    reg = problem.regulation
    design = table_meta.get("design", {})
    margin = design.get("stability_margin", "every")
    frames = tuple(design.get("frames", ("regulation", "physical")))
    cap = design.get("fade_cap_n")
    cap = math.inf if cap is None else float(cap)
    z = np.asarray(decel_g, float)
    v = np.asarray(speed_mps, float)
    s = np.asarray(soc, float)
    mu = np.asarray(mu, float)
    demand = table_demand_n(model, table_meta, z, v)
    road = model.road_load_n(v)
    ay = np.abs(np.broadcast_to(np.asarray(lateral_g, float), z.shape)) * model.g
    f1, f2 = ff + rf, fr + rr
    amount = np.zeros((len(RULES), z.size))

    def put(rule, value):
        k = RULES.index(rule)
        amount[k] = np.maximum(amount[k], np.maximum(value, 0.0))

    klo, khi = reg.min_rate_k_range
    c0, c1, k0 = reg.min_rate_intercept, reg.min_rate_slope, reg.min_rate_k_offset
    lo_s, hi_s = reg.stability_decel_range_g
    total = f1 + f2
    # grip at the real load transfer (the friction ellipse beside the lateral force of a steady corner,
    # F_y1 = m a_y b/l and F_y2 = m a_y a/l, written here again)
    gz1, gz2 = model.axle_loads_n((total + road) / model.mass_kg, v)
    fy1 = model.mass_kg * ay * model.b_m / model.l_m
    fy2 = model.mass_kg * ay * model.a_m / model.l_m
    put("front_grip", f1 - np.sqrt(np.maximum((mu * gz1) ** 2 - fy1 * fy1, 0.0)))
    put("rear_grip", f2 - np.sqrt(np.maximum((mu * gz2) ** 2 - fy2 * fy2, 0.0)))
    held = [(frame == "physical", (total + road) / model.mass_kg if frame == "physical" else total / model.mass_kg)
            for frame in frames]
    for physical, decel in held:
        rate = decel / model.g
        if physical:  # the real loads (aero, drag moment) at the car's deceleration
            fz1, fz2 = model.axle_loads_n(decel, v)
        else:  # the regulation's frame: R13H Annex 5 loads at the brakes' rate, written here again
            fz1 = model.weight_n * (model.b_m + rate * model.h_m) / model.l_m
            fz2 = model.weight_n * (model.a_m - rate * model.h_m) / model.l_m
        for rule, force, load in (("front_min_rate", f1, fz1), ("rear_min_rate", f2, fz2)):
            u = force / load
            need = c0 + c1 * (np.minimum(u, khi) - k0)
            bad = (u >= klo) & (rate < need - 1e-12)
            allowed = np.maximum(k0 + (rate - c0) / c1, klo)
            put(rule, np.where(bad, (u - allowed) * load, 0.0))
        active = (rate >= lo_s) & (rate <= hi_s)
        put("stability", np.where(active, total * fz1 / (fz1 + fz2) - f1, 0.0))
    if margin == "every":  # the rear at or below its ideal share with the real loads, at every rate
        put("stability", total * gz1 / (gz1 + gz2) - f1)
    pt = problem.powertrain
    if pt is not None:
        limits = RegenLimits(pt, problem.battery)
        lim_f, lim_r = limits.motor_limits_n(v)
        put("front_motor", rf - lim_f)
        put("rear_motor", rr - lim_r)
        if problem.battery is not None:
            bus = -limits.dc_power_w(rf, rr, v)
            put("battery", (bus - bat.max_charge_power_w(problem.battery, s)) / np.maximum(v, 1.0))
        if "front" not in pt.driven_axles:
            put("undriven_axle", rf)
        if "rear" not in pt.driven_axles:
            put("undriven_axle", rr)
    else:
        put("undriven_axle", rf + rr)
    put("fade_cap", rf + rr - cap)
    if table_meta.get("architecture") == "parallel":
        phi = problem.brakes.front_share
        put("kb_line", np.abs(ff * (1 - phi) - fr * phi))
    put("negative", -np.minimum(np.minimum(ff, fr), np.minimum(rf, rr)))
    put("balance", np.abs(total - demand))
    return amount


def _mesh(values) -> np.ndarray:
    """Every combination of the per-axis ``values`` (C order) as rows of points."""
    grids = np.meshgrid(*values, indexing="ij")
    return np.stack([g.ravel() for g in grids], axis=1)


def check_table(problem, table: LookupTable, points: int = 100_000, seed: int = 0, include_cells: bool = True,
                include_centres: bool = True, box_points: int = 0, edge_axes: tuple[str, ...] = ()) -> CheckResult:
    """Check a table at its cells, the centres of its grid boxes and ``points`` random points.

    ``box_points`` adds that many random points inside every grid box (the
    back-off's rounds use one: uniform points rarely land in the narrow boxes
    of the fade band or the SoC taper's top). ``edge_axes`` adds the midpoint of every grid edge along each
    axis named (at the nodes of the others): where a limit that is convex along that axis binds at both ends
    (the battery's F = P / v along speed), the straight line between two cells is furthest above it there.

    Infeasible cells (and points whose box touches one) are where the
    fallback applies; they are checked like every other point. Points whose
    demand is above grip are not counted (no split is safe there), nor standstill
    points where no split keeps both axles within grip for the standing and the
    rolling car alike. For a
    parallel table, grip is counted as the excess over what friction on the
    K_b line alone (no regen) would give at the point: the hydraulic system
    over-brakes the front near grip by design, and ABS, not the table, handles it.
    """
    axes = table.axes
    lows = np.array([a.values[0] for a in axes])
    highs = np.array([a.values[-1] for a in axes])
    sets = []
    if include_cells:
        sets.append(_mesh([a.values for a in axes]))
    if include_centres:
        mids = [0.5 * (a.values[1:] + a.values[:-1]) for a in axes]
        sets.append(_mesh(mids))
    for name in edge_axes:
        if name not in table.axis_names:
            continue
        k = table.axis_names.index(name)
        vals = [a.values if j != k else 0.5 * (a.values[1:] + a.values[:-1]) for j, a in enumerate(axes)]
        sets.append(_mesh(vals))
    rng = np.random.default_rng(seed)
    if points:
        sets.append(lows + (highs - lows) * rng.random((points, len(axes))))
    if box_points:
        starts = np.meshgrid(*(a.values[:-1] for a in axes), indexing="ij")
        widths = np.meshgrid(*(np.diff(a.values) for a in axes), indexing="ij")
        s0 = np.stack([g.ravel() for g in starts], axis=1)
        w = np.stack([g.ravel() for g in widths], axis=1)
        for _ in range(box_points):
            sets.append(s0 + w * rng.random(s0.shape))
    x = np.concatenate(sets, axis=0)
    names = table.axis_names
    z, v_kmh, s = x[:, 0], x[:, 1], x[:, 2]
    v = v_kmh / KMH_PER_MPS
    robust = "mu" not in names
    mu = np.full(z.size, float(table.meta["design"]["robust_min_mu"])) if robust else x[:, names.index("mu")]
    lat = x[:, names.index("lateral_g")] if "lateral_g" in names else np.zeros(z.size)
    model = VehicleModel.from_problem(problem)
    demand = table_demand_n(model, table.meta, z, v)
    arch = table.meta.get("architecture", "series")
    ff, fr, rf, rr = apply_table(table, arch, problem.brakes.front_share, z, v, s, mu, demand, lateral_g=lat)
    amount = check_forces(problem, table.meta, z, v, s, mu, ff, fr, rf, rr, lat)
    if arch == "parallel":
        # near grip the K_b line alone over-brakes an axle (the front first, by the brakes' design): count only
        # what the table adds to the grip excess of friction on the K_b line without regen
        phi = problem.brakes.front_share
        zero = np.zeros(z.size)
        kb = check_forces(problem, table.meta, z, v, s, mu, phi * demand, (1 - phi) * demand, zero, zero, lat)
        for rule in ("front_grip", "rear_grip"):
            k = RULES.index(rule)
            amount[k] = np.maximum(amount[k] - kb[k], 0.0)
    # where the demand is above grip no split is safe: the fallback's grip excess is the demand's, not the table's
    fz1, fz2 = model.axle_loads_n((demand + model.road_load_n(v)) / model.mass_kg, v)
    fy = model.mass_kg * model.g * np.abs(lat)
    room = (np.sqrt(np.maximum((mu * fz1) ** 2 - (fy * model.b_m / model.l_m) ** 2, 0.0))
            + np.sqrt(np.maximum((mu * fz2) ** 2 - (fy * model.a_m / model.l_m) ** 2, 0.0)))
    beyond = demand > room * (1 - 1e-9)
    # a standstill point stands for the rolling car as well (the table is reached there only by moving cars; the
    # designer holds both): where no split keeps both axles within grip for both the standing car and the car
    # rolling at 0+ (its rolling resistance adds some 0.01 g of load transfer), just below the grip limit, no
    # split is safe either (the fallback's excess was up to 7.4 N over the standing car's front grip there)
    standing = (v <= 0.0) & (np.abs(lat) == 0.0)
    if np.any(standing):
        roll = model.road_load_n(np.full(z.size, 1e-9))
        r1, r2 = model.axle_loads_n((demand + roll) / model.mass_kg, np.zeros(z.size))
        lo = np.maximum(demand - mu * fz2, demand - mu * r2)
        hi = np.minimum(mu * fz1, mu * r1)
        beyond |= standing & (lo > hi + 1e-9 * np.maximum(demand, 1.0))
    amount[:, beyond] = 0.0
    return CheckResult(amount, z, v, s, mu, lat)
