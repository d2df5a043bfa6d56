"""The optimal table's margins and its back-off: from a designed grid to one the checker finds no violation in.

The initial margins (:func:`grip_edge_tightening`: a uniform margin inside the band of the axle rules, a
share below the battery's charge limit, the ideal split next to infeasible cells, the motor envelope's
chord), and the back-off (:func:`back_off`): the independent checker (:mod:`~blendopt.design.check`)
evaluates the table between its cells, and the cells around every violation get the margin it calls for
and are solved again, round after round, until fresh random points find none. Used by
:func:`blendopt.design.grid.design_table`.
"""

from __future__ import annotations

import numpy as np

from blendopt.design.certify import axle_units
from blendopt.design.grid import PointSolutions, grid_points, solve_points, table_from_solutions
from blendopt.design.reduce import (
    DesignSpec,
    Tightening,
    reduce_points,
    stability_active,
    unit_infos,
)
from blendopt.physics import powertrain as ptm
from blendopt.units import KMH_PER_MPS

BACKOFF_TOL_N = 0.5  # the back-off cures every checked point that breaks a rule by more than this [N] (target: 1 N)
BACKOFF_ROUNDS = 30
FINAL_SEED = 1_000_003  # the final check draws points the back-off never saw


RULE_MARGIN_N = 1.0  # every cell keeps its front force this far inside the band of the axle rules [N]
# every cell keeps its DC power this share below the battery's charge limit: where the battery binds the regen
# force ~ P/(v eta) is convex in speed and a straight line between two speed nodes lies above it (measured on
# urban_fwd: up to 4 N x speed, 0.2-0.4 % of the limit, at a few of 290,000 checked points)
BATTERY_MARGIN_REL = 0.01
# ... and at least this much [W]: in the SoC taper the limit is convex in SoC and falls to zero, so a relative
# margin alone vanishes where the chord's excess does not (measured: 2-4 N x speed at 3 of 290,000 points)
BATTERY_MARGIN_W = 150.0


def grip_edge_tightening(problem, spec: DesignSpec, axes, margin_n: float = RULE_MARGIN_N
                         ) -> tuple[Tightening, np.ndarray]:
    """The design's initial margins: a uniform margin on the axle rules, the ideal split next to infeasible cells.

    Every feasible cell keeps its front force ``margin_n`` inside the band of
    grip, ECE R13H and stability (where the band is wide enough): the ideal
    curve and the grip limits bend with speed and deceleration, so a straight
    line between cells on a bound would cross it by a fraction of a newton,
    which the simulator counts as a violation. Near the grip limit only the
    ideal split keeps both axles within grip, and an infeasible cell holds the
    fallback (the ideal split, no regen): interpolating it with a neighbour's
    regen-optimal split leaves the band grip allows at points between them (up
    to a few hundred newtons on the urban car). So every feasible cell that
    shares a grid box with an infeasible one is pinned to the ideal split (plus
    the margin toward the front, clipped into its band). Regen there is what the
    ideal front leaves room for. In a parallel table the cells next to one the
    architecture cannot serve (the K_b line alone already at an axle's limit)
    get no regen: friction on the K_b line alone there, as in the infeasible
    cell, so interpolation adds nothing to the hydraulic system's own grip
    excess. The battery's limit is lowered by :data:`BATTERY_MARGIN_REL` everywhere, each motor's
    limit by its chord margin (:func:`motor_chord_margin_n`).
    Returns the margins and the pinned cells (C order).
    """
    from scipy.ndimage import binary_dilation

    z, v, s, mu = grid_points(axes, spec)
    shape = tuple(a.values.size for a in axes)
    red = reduce_points(problem, spec, z, v, s, mu)
    infeasible = ~red.axles_feasible.reshape(shape)
    parallel = spec.architecture == "parallel"
    if parallel:
        # a parallel car's infeasible cells run the K_b line alone; next to them, regen off as well (the K_b line
        # alone near grip is the hydraulic system's own behaviour; regen on top of it is what the table adds)
        from blendopt.design.certify import certify_points

        infeasible = ~certify_points(problem, red).feasible.reshape(shape)
    cube = np.ones((3,) * len(shape), bool)
    near = binary_dilation(infeasible, structure=cube).ravel()
    edge = near & red.axles_feasible & ~infeasible.ravel()
    unit_edge = {}
    if parallel:
        # a unit's regen adds force to its own axle only (friction on the K_b line drops on both axles), so only
        # the units on an axle the K_b line alone over-brakes at an infeasible neighbour are pinned; a rear motor
        # next to cells where only the front is over its limit keeps its regen (it unloads the front)
        over = _kb_line_over_axles(problem, spec, red)
        for info in unit_infos(problem):
            mine = over[info.axle] | ~(over["front"] | over["rear"])  # no axle named: pin every unit
            mask = binary_dilation(infeasible & mine.reshape(shape), structure=cube).ravel()
            unit_edge[info.index] = mask & red.axles_feasible & ~infeasible.ravel()
        edge = np.zeros_like(edge)
        for m in unit_edge.values():
            edge |= m
    lo, hi = red.f1_lo_n, red.f1_hi_n
    target = np.clip(red.f1_target_n + margin_n, lo, hi)
    width = np.maximum(hi - lo, 0.0)
    m = np.minimum(margin_n, 0.5 * width)
    # only where a rule sets the bound: F1 <= F and F1 >= 0 are the force balance, no curved limit
    m_hi = np.where(hi < red.demand_n - 1e-9, m, 0.0)
    m_lo = np.where(lo > 1e-9, m, 0.0)
    tight = Tightening.zeros(z.size, len(unit_infos(problem)))
    if parallel:
        tight.lo_n[:] = m_lo
        tight.hi_n[:] = m_hi
        for i, m in unit_edge.items():
            tight.cap_n[i, m] = 1e9  # no regen from this unit: its axle's friction on the K_b line alone
        if spec.stability_margin != "every":
            # the rear-not-above-front rule holds only on R13H's range of braking rate: a cell outside it that shares
            # a grid box with one inside keeps the front at or above the ideal split too, else interpolating its
            # rear-heavy split breaks the rule inside the range (SC19 robust table: up to 17.7 N at 0.89 g)
            reg = problem.regulation
            act = [stability_active(reg, spec.stability_margin, r) for r in (red.z_brake_g, red.z_vehicle_g)]
            near_act = binary_dilation((act[0] | act[1]).reshape(shape), structure=cube).ravel()
            border = near_act & ~(act[0] & act[1]) & red.axles_feasible
            floor = np.minimum(red.f1_target_n + margin_n, hi) - lo
            tight.lo_n[:] = np.where(border, np.maximum(tight.lo_n, floor), tight.lo_n)
    else:
        tight.lo_n[:] = np.where(edge, target - lo, m_lo)
        tight.hi_n[:] = np.where(edge, hi - target, m_hi)
    if problem.battery is not None:
        p_max = np.where(np.isfinite(red.battery_w), red.battery_w, 0.0)
        tight.battery_w[:] = np.minimum(np.maximum(BATTERY_MARGIN_REL * p_max, BATTERY_MARGIN_W), p_max)
    speed_shape = tuple(a.values.size if k == 1 else 1 for k, a in enumerate(axes))
    for info in unit_infos(problem):
        m_v = motor_chord_margin_n(problem, info, axes[1].values / KMH_PER_MPS)
        tight.cap_n[info.index] += np.broadcast_to(m_v.reshape(speed_shape), shape).ravel()
    return tight, edge


def _kb_line_over_axles(problem, spec: DesignSpec, red) -> dict:
    """Per point, whether friction on the K_b line alone (no regen) breaks a rule of the front or the rear axle.

    Front: its grip or ECE R13H minimum-rate rule; rear: its grip, minimum
    rate or the stability rule (rear utilisation above front). Evaluated with
    the independent checker's rules (:func:`blendopt.design.check.check_forces`).
    """
    from blendopt.design.check import RULES, check_forces

    phi = problem.brakes.front_share
    d = red.demand_n
    zero = np.zeros_like(d)
    meta = {"design": spec.as_dict(), "architecture": spec.architecture}
    amt = check_forces(problem, meta, red.decel_g, red.speed_mps, red.soc, red.mu, phi * d, (1 - phi) * d,
                       zero, zero)

    def any_of(*rules):
        return np.any([amt[RULES.index(r)] > 1e-9 for r in rules], axis=0)

    return {"front": any_of("front_grip", "front_min_rate"),
            "rear": any_of("rear_grip", "rear_min_rate", "stability")}


CHORD_SAMPLES = 2001  # speeds per interval at which the chord's excess over the motor envelope is evaluated
CHORD_SLACK_N = 0.01  # added to each margin for the sampling (the excess is smooth between the samples)


def motor_chord_margin_n(problem, info, speeds_mps) -> np.ndarray:
    """Per speed node [m/s]: how far below a unit's regen force limit [N] the table keeps its regen.

    Above the constant-power corner the envelope P/omega is convex in speed, so
    the straight line between two nodes lies above it (by 17.6 N between 45
    and 50 km/h on the urban car). Lowering both ends of an interval by the
    chord's largest excess over the envelope on it (evaluated at
    :data:`CHORD_SAMPLES` speeds, plus :data:`CHORD_SLACK_N`) puts the line
    under the envelope; each node takes the larger of its two intervals'. The
    envelope depends on speed alone and the table's regen at a cell is at most
    the lowered limit, so no interpolated regen anywhere exceeds the envelope
    (the checker confirms it). The back-off's iterated margin (1.5 times the
    found excess plus 0.1 N) would take half as much again.
    """
    v = np.asarray(speeds_mps, dtype=float)
    r = problem.powertrain.wheel_radius_m
    t = np.linspace(0.0, 1.0, CHORD_SAMPLES)
    vs = v[:-1, None] + (v[1:] - v[:-1])[:, None] * t[None, :]
    lim = ptm.unit_regen_force_limit_n(info.unit, vs, r)
    chord = lim[:, :1] + (lim[:, -1:] - lim[:, :1]) * t[None, :]
    excess = np.maximum((chord - lim).max(axis=1), 0.0)
    excess = np.where(excess > 0, excess + CHORD_SLACK_N, 0.0)
    return np.maximum(np.concatenate([[0.0], excess]), np.concatenate([excess, [0.0]]))


# The axes each rule's limit depends on. A margin a violation calls for is applied to every cell that shares the
# violating box's corners on those axes, at every node of the other axes: the limit is the same there, and where
# it binds the cells hold the same forces, so the same chord error recurs in boxes the random points missed
# (measured on urban_fwd: the battery's taper between SoC 0.7875 and 0.8 at 30-40 km/h broke the limit by up to
# 11 N in a fresh 250,000-point sample after 16 rounds of corner-only back-off).
RULE_AXES = {"front_grip": ("decel_g", "speed_kmh", "mu"), "rear_grip": ("decel_g", "speed_kmh", "mu"),
             "front_min_rate": ("decel_g", "speed_kmh"), "rear_min_rate": ("decel_g", "speed_kmh"),
             "stability": ("decel_g", "speed_kmh"), "front_motor": ("speed_kmh",), "rear_motor": ("speed_kmh",),
             "battery": ("speed_kmh", "soc")}
# random points per grid box in each back-off round: uniform points alone rarely land in the fade band's
# 0.22-0.55 km/h boxes at the SoC taper's top, where the cap-lifted fwd series table still broke the battery
# limit by up to 30 N at 1-3 of 250,000 fresh points after converging
BACKOFF_BOX_POINTS = 1
BACKOFF_CLEAN_ROUNDS = 2
# a round is clean when no point breaks a rule by more than this [N] (the threshold); points between
# BACKOFF_TOL_N and it are still cured. Next to the grip edge the pinned cells leave no room for a margin and
# interpolation keeps 0.5-0.85 N of grip excess there, so "nothing over BACKOFF_TOL_N" never came
BACKOFF_CLEAN_N = 1.0  # the back-off stops after this many consecutive rounds of fresh points find nothing


def _spread_margin(axes, x, add, rule) -> np.ndarray:
    """A margin per cell (C order): at each point's box corners on the rule's axes (:data:`RULE_AXES`), the
    largest ``add`` among the points sharing them, at every node of the other axes."""
    names = [a.name for a in axes]
    dep = [k for k, nm in enumerate(names) if nm in RULE_AXES.get(rule, names)]
    shape = tuple(a.values.size for a in axes)
    red_shape = tuple(shape[k] for k in dep)
    red = np.zeros(red_shape)
    lo_idx = []
    for k in dep:
        vals = axes[k].values
        lo_idx.append(np.clip(np.searchsorted(vals, np.clip(x[:, k], vals[0], vals[-1]), side="right") - 1, 0,
                              vals.size - 2))
    for c in range(1 << len(dep)):
        sel = tuple(lo_idx[j] + ((c >> j) & 1) for j in range(len(dep)))
        np.maximum.at(red, sel, add)
    full = red.reshape(tuple(shape[k] if k in dep else 1 for k in range(len(shape))))
    return np.broadcast_to(full, shape).ravel()


def _battery_cure_weight(problem, axes, soc) -> np.ndarray:
    """Share of a point's interpolation weight in SoC on nodes where the battery accepts any power.

    Where the charge limit is zero at a node (the top of the regen taper) the
    cells there hold no regen and no margin lowers them: a margin m at the other
    node lowers the interpolated power by only its weight times m, so the cure
    is divided by that weight (at least 0.2). Without it the back-off crept
    toward the taper's top by a few percent of the need per round (urban_fwd
    with the fade cap lifted: 17 N left after 30 rounds at SoC 0.7987).
    """
    from blendopt.physics import battery as bat

    nodes = axes[2].values
    if problem.battery is None:
        return np.ones(np.shape(soc))
    accepts = bat.max_charge_power_w(problem.battery, nodes) > 0
    x = np.clip(soc, nodes[0], nodes[-1])
    j = np.clip(np.searchsorted(nodes, x, side="right") - 1, 0, nodes.size - 2)
    w = (x - nodes[j]) / (nodes[j + 1] - nodes[j])
    return np.maximum((1 - w) * accepts[j] + w * accepts[j + 1], 0.2)


def back_off(problem, spec: DesignSpec, axes, sol: PointSolutions, check_points: int, nlp=None, solver="auto",
             progress=None, initial: Tightening | None = None) -> tuple[PointSolutions, Tightening, dict]:
    """Tighten the cells around every violation the checker finds until none is left.

    Each round checks the table (cells, box centres, ``check_points`` fresh
    random points and :data:`BACKOFF_BOX_POINTS` in every grid box); for each violating point the margin that cures its rule
    (front force ceiling or floor, a motor's limit, the battery's) grows by 1.5
    times the violation plus 0.1 N at the corners of its box on the axes the
    rule's limit depends on, at every node of the others
    (:data:`RULE_AXES`), and those cells are designed again. The rounds stop
    after :data:`BACKOFF_CLEAN_ROUNDS` consecutive rounds find no point over
    :data:`BACKOFF_CLEAN_N` (or after :data:`BACKOFF_ROUNDS`; the report says
    whether it converged); every point over :data:`BACKOFF_TOL_N` is cured.
    """
    from blendopt.design.check import CURE, RULES, check_table

    z, v, s, mu = grid_points(axes, spec)
    n = z.size
    infos = unit_infos(problem)
    front, rear, _ = axle_units(problem)
    tight = Tightening.zeros(n, len(infos)) if initial is None else Tightening(
        initial.lo_n.copy(), initial.hi_n.copy(), initial.cap_n.copy(), initial.battery_w.copy())
    stored0 = sol.stored_w.copy()
    history = []
    first = None
    clean = 0
    converged = False
    for rnd in range(BACKOFF_ROUNDS):
        table = table_from_solutions(problem, spec, axes, sol)
        # fresh random points every round, and one in every grid box (narrow boxes get their share)
        res = check_table(problem, table, check_points, seed=rnd, box_points=BACKOFF_BOX_POINTS)
        summary = res.summary()
        history.append(summary)
        if first is None:
            first = summary
        bad = res.worst_n > BACKOFF_TOL_N
        clean = clean + 1 if not (res.worst_n > BACKOFF_CLEAN_N).any() else 0
        if clean >= BACKOFF_CLEAN_ROUNDS:
            converged = True
            break
        if not bad.any():
            continue
        x = np.stack([res.decel_g, res.speed_mps * KMH_PER_MPS, res.soc] + ([res.mu] if len(axes) > 3 else []),
                     axis=1)[bad]
        changed = np.zeros(n, bool)
        for k, rule in enumerate(RULES):
            cure = CURE.get(rule)
            amt = res.amount_n[k, bad]
            hit = amt > BACKOFF_TOL_N
            if cure is None or not hit.any():
                continue
            add = 1.5 * amt[hit] + 0.1
            if cure == "battery":
                add = add * np.maximum(res.speed_mps[bad][hit], 1.0)  # N at the point's speed -> W
                add = add / _battery_cure_weight(problem, axes, res.soc[bad][hit])
            margin = _spread_margin(axes, x[hit], add, rule)
            if cure == "hi":
                tight.hi_n[:] += margin
            elif cure == "lo":
                tight.lo_n[:] += margin
            elif cure == "battery":
                tight.battery_w[:] += margin
            else:
                info = front if cure == "cap_front" else rear
                if info is None:
                    continue
                tight.cap_n[info.index] += margin
            changed |= margin > 0
        idx = np.nonzero(changed & sol.feasible)[0]
        if idx.size == 0:
            break
        sub = solve_points(problem, spec, z[idx], v[idx], s[idx], mu[idx], tight.take(idx), solver=solver, nlp=nlp,
                           progress=progress)
        sol = merge_solutions(sol, idx, sub)
    feas = sol.feasible
    total0 = float(stored0[feas].sum())
    cost = float((stored0 - sol.stored_w)[feas].sum())
    report = {
        "rounds": len(history),
        "converged": converged,
        "clean_rounds_required": BACKOFF_CLEAN_ROUNDS,
        "tolerance_n": BACKOFF_TOL_N,
        "clean_n": BACKOFF_CLEAN_N,
        "before": first,
        "after": history[-1],
        "cells_tightened": int(((tight.lo_n > 0) | (tight.hi_n > 0) | (tight.battery_w > 0)
                                | np.any(tight.cap_n > 0, axis=0)).sum()),
        "stored_power_cost_pct": 100.0 * cost / total0 if total0 > 0 else 0.0,
        "stored_power_cost_max_w": float(np.max((stored0 - sol.stored_w)[feas], initial=0.0)),
    }
    return sol, tight, report


def merge_solutions(sol: PointSolutions, idx, sub: PointSolutions, key: str = "backoff_resolved") -> PointSolutions:
    """``sol`` with the points ``idx`` replaced by ``sub``'s solutions (``counts[key]`` counts them)."""
    forces = sol.forces_n.copy()
    forces[:, idx] = sub.forces_n
    regen = sol.regen_unit_n.copy()
    regen[:, idx] = sub.regen_unit_n
    out = []
    for name in ("stored_w", "upper_w", "gap_w", "feasible", "status"):
        arr = getattr(sol, name).copy()
        arr[idx] = getattr(sub, name)
        out.append(arr)
    counts = dict(sol.counts)
    counts[key] = counts.get(key, 0) + int(idx.size)
    return PointSolutions(forces, regen, *out, counts=counts)


def tightening_meta(tight: Tightening) -> dict:
    """The back-off margins of the cells that have one (flat C-order index: margins)."""
    any_t = (tight.lo_n > 0) | (tight.hi_n > 0) | (tight.battery_w > 0) | np.any(tight.cap_n > 0, axis=0)
    idx = np.nonzero(any_t)[0]
    return {"cells": idx.tolist(), "lo_n": tight.lo_n[idx].tolist(), "hi_n": tight.hi_n[idx].tolist(),
            "cap_n": tight.cap_n[:, idx].tolist(), "battery_w": tight.battery_w[idx].tolist()}

