"""The optimal table's margins and its back-off: from a designed grid to one the checker finds no violation in.

The initial margins (:func:`grip_edge_tightening`: a uniform margin inside the band of the axle rules, a
share below the battery's charge limit, the band next to infeasible cells that interpolation toward their
fallback forces (:func:`edge_bands`), the stability rule's floor where a box crosses the rule's range, the
motor envelope's chord), and the back-off (:func:`back_off`): the independent checker
(:mod:`~blendopt.design.check`) evaluates the table between its cells, and the cells around every violation
get the margin it calls for and are solved again, round after round, until fresh random points find none.
A cell that gets both a front-grip and a rear-grip margin with no band left between them is pinned to the
front force nearest the reference the edge bands measure from, within the gap between the two margins
(:func:`~blendopt.design.reduce.reduce_points`).
Used by :func:`blendopt.design.grid.design_table`, through the per-point pipeline of
:mod:`~blendopt.design.pipeline`.
"""

from __future__ import annotations

import numpy as np

from blendopt.design.axes import grid_lateral_g, grid_points
from blendopt.design.certify import axle_units
from blendopt.design.pipeline import (
    FINAL_SEED,
    PointPipeline,
    PointSolutions,
    merge_solutions,
    table_from_solutions,
)
from blendopt.design.reduce import (
    DesignSpec,
    Tightening,
    ideal_fallback_n,
    lateral_forces_n,
    point_demand,
    reduce_points,
    stability_active,
    unit_infos,
)
from blendopt.physics import powertrain as ptm
from blendopt.physics.braking import regulation_loads_n
from blendopt.physics.vehicle import VehicleModel
from blendopt.units import KMH_PER_MPS

__all__ = ["FINAL_SEED", "back_off", "edge_bands", "grip_edge_tightening", "merge_solutions", "tightening_meta"]

BACKOFF_TOL_N = 0.5  # the back-off cures every checked point that breaks a rule by more than this [N] (target: 1 N)
# a violation of a [N] calls for a margin of BACKOFF_CURE_GAIN a + BACKOFF_CURE_N at its box's cells [N]
BACKOFF_CURE_GAIN = 1.5
BACKOFF_CURE_N = 0.1
BACKOFF_ROUNDS = 30


RULE_MARGIN_N = 1.0  # every cell keeps its front force this far inside the band of the axle rules [N]
# every cell keeps its DC power this share below the battery's charge limit: where the battery binds the regen
# force ~ P/(v eta) is convex in speed and a straight line between two speed nodes lies above it (measured on
# urban_fwd: up to 4 N x speed, 0.2-0.4 % of the limit, at a few of 290,000 checked points)
BATTERY_MARGIN_REL = 0.01
# ... and at least this much [W]: in the SoC taper the limit is convex in SoC and falls to zero, so a relative
# margin alone vanishes where the chord's excess does not (measured: 2-4 N x speed at 3 of 290,000 points)
BATTERY_MARGIN_W = 150.0
# random points per grid box next to an infeasible cell at which the band interpolation toward the fallback
# leaves is evaluated (plus as many on the grip surface itself, where the band is narrowest)
EDGE_SAMPLES = 4
# the grip excess interpolation may leave next to an infeasible cell [N]: half the back-off's cure threshold,
# so that what the bands leave never calls for a cure
EDGE_TOL_N = 0.5 * BACKOFF_TOL_N


def _box_any(mask: np.ndarray) -> np.ndarray:
    """Per grid box (lower-corner index), whether any of its 2^D corner cells is set."""
    out = np.zeros(tuple(n - 1 for n in mask.shape), bool)
    for c in range(1 << mask.ndim):
        sl = tuple(slice((c >> k) & 1, ((c >> k) & 1) + mask.shape[k] - 1) for k in range(mask.ndim))
        out |= mask[sl]
    return out


def _allowed_axle_forces(problem, spec: DesignSpec, z, v, mu, lat):
    """(demand, front allowed, rear allowed, within grip) [N] at points: each axle's grip (its friction ellipse
    beside a lateral force), for a parallel table at least what friction on the K_b line alone puts there (the
    checker counts only the excess over it)."""
    model = VehicleModel.from_problem(problem)
    demand, _, z_v, _ = point_demand(problem, spec, z, v, model)
    fz1, fz2 = model.axle_loads_n(z_v * model.g, v)
    fy1, fy2 = lateral_forces_n(model, lat)
    room1 = np.sqrt(np.maximum((mu * fz1) ** 2 - fy1 * fy1, 0.0))
    room2 = np.sqrt(np.maximum((mu * fz2) ** 2 - fy2 * fy2, 0.0))
    within = demand <= room1 + room2
    if spec.architecture == "parallel":
        phi = problem.brakes.front_share
        room1, room2 = np.maximum(room1, phi * demand), np.maximum(room2, (1 - phi) * demand)
    return demand, room1, room2, within


def edge_bands(problem, spec: DesignSpec, axes, infeasible: np.ndarray, ref_n: np.ndarray, tol_n: float = EDGE_TOL_N,
               samples: int = EDGE_SAMPLES, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """How far each cell's front force may leave its reference next to an infeasible cell: (up, down) [N].

    An infeasible cell holds its fallback (friction on the ideal split, or on
    the K_b line in a parallel table); between it and a feasible neighbour the
    table interpolates the two. At a point x of such a grid box within grip the
    interpolated front force is F1_0(x) + sum_c w_c(x) d_c, F1_0 the
    interpolation of the references (the fallback's front at infeasible cells,
    the ideal split's (series) or the K_b line's (parallel) at feasible ones) and
    d_c each feasible cell's departure from its reference. With every |d_c| <= D
    the axles keep within their limits (grip, the friction ellipse; for a
    parallel table what the K_b line alone puts there) where
    D W(x) <= slack(x) + ``tol_n``, W(x) = the interpolated weight of the feasible
    corners. So each box allows D = min over x of (slack + tol) / W, toward the
    front and toward the rear separately. Along a line in the direction of the
    deceleration, the grip or the lateral-acceleration axis the interpolation, the loads and the demand are
    linear, so each slack is piecewise linear (for a parallel table it kinks where
    an axle's grip meets the K_b line's own share) and so is W: the minimum over
    the line is at its ends, where a slack or the grip margin crosses zero, or at
    a kink, and these points are evaluated, on lines through the box's corners on
    the other axes and ``samples`` random ones. A cell takes the least of its
    boxes. Far from the grip surface the slack is large and nothing is pinned; at
    a cell whose box holds the grip surface next to the infeasible corner, W is
    small there and the band wide: only what the infeasible neighbour forces,
    along the axis where it is.

    Parameters
    ----------
    problem : Problem
    spec : DesignSpec
    axes : tuple of Axis
    infeasible : ndarray of bool
        Per cell (C order): holds the fallback.
    ref_n : ndarray
        Per cell: the reference front force [N] (the fallback's at infeasible cells).
    tol_n : float
        Grip excess allowed at a point [N].
    samples : int
        Random lines per box and direction (besides those through its corners).
    seed : int
        Random seed.

    Returns
    -------
    (up_n, down_n) : ndarray
        Per cell: the largest departure toward the front / the rear [N] (inf where no infeasible cell binds).
    """
    shape = tuple(a.values.size for a in axes)
    n = int(np.prod(shape))
    up = np.full(n, np.inf)
    down = np.full(n, np.inf)
    inf_g = np.asarray(infeasible, bool).reshape(shape)
    if not inf_g.any() or inf_g.all():
        return up, down
    boxes = np.argwhere(_box_any(inf_g) & _box_any(~inf_g))
    if boxes.size == 0:
        return up, down
    names = [a.name for a in axes]
    vals = [a.values for a in axes]
    b, nd = boxes.shape
    lo = np.stack([vals[k][boxes[:, k]] for k in range(nd)], axis=1)
    hi = np.stack([vals[k][boxes[:, k] + 1] for k in range(nd)], axis=1)
    strides = np.array([int(np.prod(shape[k + 1:])) for k in range(nd)])
    base = boxes @ strides
    bits = np.array([[(c >> k) & 1 for k in range(nd)] for c in range(1 << nd)])  # corner c's offsets
    corner_cells = base[:, None] + bits @ strides  # (b, 2^D)
    ref_c = np.asarray(ref_n, float).ravel()[corner_cells]
    feas_c = (~inf_g.ravel())[corner_cells].astype(float)
    kz, kv = names.index("decel_g"), names.index("speed_kmh")
    km = names.index("mu") if "mu" in names else None
    kl = names.index("lateral_g") if "lateral_g" in names else None
    model = VehicleModel.from_problem(problem)
    rng = np.random.default_rng(seed)
    d_f = np.full(b, np.inf)
    d_r = np.full(b, np.inf)
    for kd in [kz] + [k for k in (km, kl) if k is not None]:
        others = [k for k in range(nd) if k != kd]
        corner_u = np.array([[(c >> j) & 1 for j in range(len(others))] for c in range(1 << len(others))], float)
        u = np.concatenate([np.broadcast_to(corner_u, (b, *corner_u.shape)),
                            rng.random((b, samples, len(others)))], axis=1)
        nl = u.shape[1]
        t = np.empty((b, nl, nd))  # relative coordinates in the box
        for j, k in enumerate(others):
            t[..., k] = u[..., j]
        # the multilinear weights over the other axes, once: along the line the interpolation is then linear,
        # (1 - s) A + s B with A, B the interpolations on the box's two faces across direction kd
        w_other = np.ones((b, nl, bits.shape[0]))
        for k in others:
            w_other *= np.where(bits[None, None, :, k] == 1, t[..., k, None], 1.0 - t[..., k, None])
        face = bits[:, kd] == 1
        faces = [(np.einsum("blc,bc->bl", w_other[..., ~face], arr[:, ~face]),
                  np.einsum("blc,bc->bl", w_other[..., face], arr[:, face])) for arr in (ref_c, feas_c)]

        def at(trel, t=t, kd=kd, nl=nl, faces=faces):
            """(front slack, rear slack, feasible weight, within grip) at relative position ``trel`` (b, nl) of
            every line in direction ``kd``: the references' multilinear interpolation in the box."""
            sr = np.clip(trel, 0.0, 1.0)
            f1_0 = faces[0][0] + sr * (faces[0][1] - faces[0][0])
            w_feas = faces[1][0] + sr * (faces[1][1] - faces[1][0])
            tt = t.copy()
            tt[..., kd] = sr
            x = lo[:, None, :] + (hi - lo)[:, None, :] * tt
            flat = x.reshape(-1, nd)
            mm = flat[:, km] if km is not None else np.full(flat.shape[0], spec.robust_min_mu)
            lat = flat[:, kl] if kl is not None else np.zeros(flat.shape[0])
            demand, allow_f, allow_r, within = _allowed_axle_forces(problem, spec, flat[:, kz],
                                                                    flat[:, kv] / KMH_PER_MPS, mm, lat)
            shp = (b, nl)
            g_f = allow_f.reshape(shp) - f1_0
            g_r = allow_r.reshape(shp) - (demand.reshape(shp) - f1_0)
            return g_f, g_r, w_feas, within.reshape(shp)

        end0, end1 = at(np.zeros((b, nl))), at(np.ones((b, nl)))
        cands = [np.zeros((b, nl)), np.ones((b, nl))]

        def zero_of(g0, g1):
            with np.errstate(divide="ignore", invalid="ignore"):
                return np.where((g0 > 0) != (g1 > 0), g0 / (g0 - g1), 0.0)

        cands += [zero_of(end0[0], end1[0]), zero_of(end0[1], end1[1])]
        if spec.architecture == "parallel":  # where an axle's grip meets the K_b line's own share of the demand
            phi = problem.brakes.front_share
            ends = []
            for tr in (0.0, 1.0):
                tt = t.copy()
                tt[..., kd] = tr
                flat = (lo[:, None, :] + (hi - lo)[:, None, :] * tt).reshape(-1, nd)
                mm = flat[:, km] if km is not None else np.full(flat.shape[0], spec.robust_min_mu)
                dmd, _, zv, _ = point_demand(problem, spec, flat[:, kz], flat[:, kv] / KMH_PER_MPS, model)
                fz1, fz2 = model.axle_loads_n(zv * model.g, flat[:, kv] / KMH_PER_MPS)
                ends.append(((phi * dmd - mm * fz1).reshape(b, nl), ((1 - phi) * dmd - mm * fz2).reshape(b, nl)))
            cands += [zero_of(ends[0][0], ends[1][0]), zero_of(ends[0][1], ends[1][1])]
        # the end of the points within grip (bisection: a friction ellipse is not linear)
        in0, in1 = end0[3], end1[3]
        cross = in0 != in1
        a, c = np.zeros((b, nl)), np.ones((b, nl))
        for _ in range(6):  # to 1/64 of the box: the slacks are linear there, the error of the point is tiny
            mid = 0.5 * (a + c)
            m_in = at(mid)[3]
            a = np.where(cross & (m_in == in0), mid, a)
            c = np.where(cross & (m_in != in0), mid, c)
        cands += [np.where(in0, a, c)]
        for trel in cands:
            g_f, g_r, w, within = at(trel)
            ok = within & (w > 1e-12)
            with np.errstate(divide="ignore", invalid="ignore"):
                d_f = np.minimum(d_f, np.where(ok, (np.maximum(g_f, 0.0) + tol_n) / w, np.inf).min(axis=1))
                d_r = np.minimum(d_r, np.where(ok, (np.maximum(g_r, 0.0) + tol_n) / w, np.inf).min(axis=1))
    for c in range(bits.shape[0]):
        np.minimum.at(up, corner_cells[:, c], d_f)
        np.minimum.at(down, corner_cells[:, c], d_r)
    up[np.asarray(infeasible, bool).ravel()] = np.inf
    down[np.asarray(infeasible, bool).ravel()] = np.inf
    return up, down


def stability_border_floor(problem, spec: DesignSpec, axes, red) -> np.ndarray:
    """Per cell: a floor on the front force [N] (-inf: none) where a grid box crosses the stability rule's range.

    The rear-not-above-front rule holds on R13H's range of braking rates in each frame the rules hold; a cell
    outside the range that shares a box whose inside reaches into it keeps the front at or above that frame's
    ideal split, else interpolating its rear-heavier split breaks the rule inside the range. On the braking-rate
    axis with the range's ends as nodes (:func:`blendopt.design.axes.decel_nodes`) no box crosses the
    regulation frame's range; the physical frame's rate (F + R(v))/(m g) moves with speed, so boxes along it
    do.
    """
    floor = np.full(red.size, -np.inf)
    shape = tuple(a.values.size for a in axes)
    model = VehicleModel.from_problem(problem)
    reg = problem.regulation
    s_lo, s_hi = reg.stability_decel_range_g
    for frame in spec.frames:
        rate = red.z_vehicle_g if frame == "physical" else red.z_brake_g
        g = rate.reshape(shape)
        rmin = np.full(tuple(k - 1 for k in shape), np.inf)
        rmax = np.full_like(rmin, -np.inf)
        for c in range(1 << len(shape)):
            sl = tuple(slice((c >> k) & 1, ((c >> k) & 1) + shape[k] - 1) for k in range(len(shape)))
            rmin = np.minimum(rmin, g[sl])
            rmax = np.maximum(rmax, g[sl])
        crossing = (rmax > s_lo) & (rmin < s_hi)
        active = stability_active(reg, "regulation", rate).reshape(shape)
        mixed = crossing & _box_any(~active)
        cells = np.zeros(shape, bool)
        for c in range(1 << len(shape)):
            sl = tuple(slice((c >> k) & 1, ((c >> k) & 1) + shape[k] - 1) for k in range(len(shape)))
            cells[sl] |= mixed
        cells &= ~active
        if frame == "physical":
            fz1, fz2 = model.axle_loads_n(rate * model.g, red.speed_mps)
        else:
            fz1, fz2 = regulation_loads_n(model, rate)
        ideal = red.demand_n * fz1 / (fz1 + fz2)
        floor = np.where(cells.ravel(), np.maximum(floor, ideal), floor)
    return floor


def grip_edge_tightening(problem, spec: DesignSpec, axes, margin_n: float = RULE_MARGIN_N, feasible=None
                         ) -> tuple[Tightening, np.ndarray]:
    """The design's initial margins (see the module docstring); returns them and the cells whose band the
    infeasible neighbours or the stability border narrowed (C order).

    Every feasible cell keeps its front force ``margin_n`` inside the band of
    grip, ECE R13H and stability (where the band is wide enough): the ideal
    curve and the grip limits bend with speed and deceleration, so a straight
    line between cells on a bound would cross it by a fraction of a newton,
    which the simulator counts as a violation. Next to an infeasible cell (which
    holds its fallback) the front force keeps within :func:`edge_bands` of its
    reference (series: the ideal split; parallel: friction on the K_b line
    alone); a box crossing the stability rule's range floors its out-of-range
    cells at the ideal split (:func:`stability_border_floor`). The battery's
    limit is lowered by :data:`BATTERY_MARGIN_REL` (at least
    :data:`BATTERY_MARGIN_W`) everywhere, each motor's limit by its chord margin
    (:func:`motor_chord_margin_n`). ``feasible`` (per cell, C order): the pipeline's feasibility of the
    cells when the caller has it (a parallel table's: the certificate's, computed here otherwise).
    """
    z, v, s, mu = grid_points(axes, spec)
    lat = grid_lateral_g(axes)
    shape = tuple(a.values.size for a in axes)
    red = reduce_points(problem, spec, z, v, s, mu, lateral_g=lat)
    parallel = spec.architecture == "parallel"
    if parallel and feasible is not None:
        infeasible = ~np.asarray(feasible, bool).ravel()
    elif parallel:
        # a parallel car's infeasible cells run the K_b line alone (the architecture cannot serve them)
        from blendopt.design.certify import certify_points

        infeasible = ~certify_points(problem, red).feasible
    else:
        infeasible = ~red.axles_feasible
    lo, hi = red.f1_lo_n, red.f1_hi_n
    phi = problem.brakes.front_share
    if parallel:
        ref = np.clip(phi * red.demand_n, lo, hi)
        fallback = phi * red.demand_n
    else:
        ref = np.clip(red.f1_target_n, lo, hi)
        fallback = ideal_fallback_n(problem, z, v, spec)[0]
    up, down = edge_bands(problem, spec, axes, infeasible, np.where(infeasible, fallback, ref))
    width = np.maximum(hi - lo, 0.0)
    m = np.minimum(margin_n, 0.5 * width)
    # only where a rule sets the bound: F1 <= F and F1 >= 0 are the force balance, no curved limit
    m_hi = np.where(hi < red.demand_n - 1e-9, m, 0.0)
    m_lo = np.where(lo > 1e-9, m, 0.0)
    tight = Tightening.zeros(z.size, len(unit_infos(problem)))
    feasible = red.axles_feasible & ~infeasible
    band_lo = np.where(feasible & np.isfinite(down), ref - down, -np.inf)
    band_hi = np.where(feasible & np.isfinite(up), ref + up, np.inf)
    border = stability_border_floor(problem, spec, axes, red)
    band_lo = np.maximum(band_lo, np.where(feasible & np.isfinite(border), np.minimum(border + margin_n, hi), -np.inf))
    tight.lo_n[:] = np.maximum(np.where(np.isfinite(band_lo), band_lo - lo, 0.0), m_lo)
    tight.hi_n[:] = np.maximum(np.where(np.isfinite(band_hi), hi - band_hi, 0.0), m_hi)
    edge = feasible & ((band_lo > lo + m_lo + 1e-9) | (band_hi < hi - m_hi - 1e-9))
    if problem.battery is not None:
        p_max = np.where(np.isfinite(red.battery_w), red.battery_w, 0.0)
        tight.battery_w[:] = np.minimum(np.maximum(BATTERY_MARGIN_REL * p_max, BATTERY_MARGIN_W), p_max)
    speed_shape = tuple(a.values.size if k == 1 else 1 for k, a in enumerate(axes))
    for info in unit_infos(problem):
        m_v = motor_chord_margin_n(problem, info, axes[1].values / KMH_PER_MPS)
        tight.cap_n[info.index] += np.broadcast_to(m_v.reshape(speed_shape), shape).ravel()
    return tight, edge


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
RULE_AXES = {"front_grip": ("decel_g", "speed_kmh", "mu", "lateral_g"),
             "rear_grip": ("decel_g", "speed_kmh", "mu", "lateral_g"),
             "front_min_rate": ("decel_g", "speed_kmh"), "rear_min_rate": ("decel_g", "speed_kmh"),
             "stability": ("decel_g", "speed_kmh"), "front_motor": ("speed_kmh",), "rear_motor": ("speed_kmh",),
             "battery": ("speed_kmh", "soc")}
# random points per grid box in each back-off round: uniform points alone rarely land in the fade band's
# 0.22-0.55 km/h boxes at the SoC taper's top, where the cap-lifted fwd series table still broke the battery
# limit by up to 30 N at 1-3 of 250,000 fresh points after converging
# (two: on the braking-rate axis, with one, a fresh final-check point in the SoC taper's top box of a coarse urban
# table still broke the battery limit by 2.6 N after the rounds converged; four: with two, 2 of 16 fresh
# 100,000-point checks of the SC19's grid table found a point 1.2-1.3 N over the battery's limit at 113-117 km/h
# and SoC 0.999, where the regen allocation shifts between deceleration nodes under a binding charge limit; with
# four none did, and the urban tables' design time rose by 3-12 %)
BACKOFF_BOX_POINTS = 4
BACKOFF_CLEAN_ROUNDS = 2
# every grid edge's midpoint along these axes is checked in each round (check_table's edge_axes): where the battery
# binds at both ends of a speed interval the regen force P / (v eta) is convex in speed and the DC power of the
# interpolated forces (their losses grow with the force squared) is most over the limit mid-interval; random
# points found it at 2 of 16 fresh 100,000-point seeds on the SC19's robust table (up to 2.9 N at 22.5 km/h,
# SoC 0.9995), with these midpoints at none
BACKOFF_EDGE_AXES = ("speed_kmh",)
# a round is clean when no point breaks a rule by more than this [N] (the threshold); points between
# BACKOFF_TOL_N and it are still cured. Next to the grip edge the pinned cells leave no room for a margin and
# interpolation keeps some grip excess there (0.5-0.85 N before clashing margins were pinned to the reference,
# mostly under EDGE_TOL_N since), so "nothing over BACKOFF_TOL_N" is not asked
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
             progress=None, initial: Tightening | None = None, pipeline: PointPipeline | None = None,
             first_check=None, seed0: int = 0) -> tuple[PointSolutions, Tightening, dict]:
    """Tighten the cells around every violation the checker finds until none is left.

    Each round checks the table (cells, box centres, ``check_points`` fresh
    random points, :data:`BACKOFF_BOX_POINTS` in every grid box and the midpoint of every grid edge along
    :data:`BACKOFF_EDGE_AXES`); for each violating point the margin that cures its rule
    (front force ceiling or floor, a motor's limit, the battery's) grows by 1.5
    times the violation plus 0.1 N at the corners of its box on the axes the
    rule's limit depends on, at every node of the others
    (:data:`RULE_AXES`), and those cells are designed again. The rounds stop
    after :data:`BACKOFF_CLEAN_ROUNDS` consecutive rounds find no point over
    :data:`BACKOFF_CLEAN_N` (or after :data:`BACKOFF_ROUNDS`; the report says
    whether it converged); every point over :data:`BACKOFF_TOL_N` is cured. Round ``k`` draws its points with
    seed ``seed0 + k``; ``first_check`` (a :class:`~blendopt.design.check.CheckResult` of the table of ``sol``,
    e.g. a final check that found what earlier rounds missed) stands for the first round's. The cells are solved again
    by ``pipeline`` (:class:`~blendopt.design.pipeline.PointPipeline`: its NLP built once for every round;
    one is made from ``nlp``, ``solver`` and ``progress`` when not given).
    """
    from blendopt.design.check import CURE, RULES, check_table

    if pipeline is None:
        pipeline = PointPipeline(problem, spec, solver, progress, nlp)
    z, v, s, mu = grid_points(axes, spec)
    lat = grid_lateral_g(axes)
    names = [a.name for a in axes]
    n = z.size
    infos = unit_infos(problem)
    front, rear, _ = axle_units(problem)
    tight = Tightening.zeros(n, len(infos)) if initial is None else Tightening(
        initial.lo_n.copy(), initial.hi_n.copy(), initial.cap_n.copy(), initial.battery_w.copy())
    stored0 = sol.stored_w.copy()
    feasible0 = sol.feasible.copy()
    history = []
    first = None
    clean = 0
    converged = False
    for rnd in range(BACKOFF_ROUNDS):
        table = table_from_solutions(problem, spec, axes, sol)
        # fresh random points every round, and one in every grid box (narrow boxes get their share)
        res = (first_check if rnd == 0 and first_check is not None
               else check_table(problem, table, check_points, seed=seed0 + rnd, box_points=BACKOFF_BOX_POINTS,
                                edge_axes=BACKOFF_EDGE_AXES))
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
        cols = {"decel_g": res.decel_g, "speed_kmh": res.speed_mps * KMH_PER_MPS, "soc": res.soc, "mu": res.mu,
                "lateral_g": res.lateral_g}
        x = np.stack([cols[nm] for nm in names], axis=1)[bad]
        changed = np.zeros(n, bool)
        for k, rule in enumerate(RULES):
            cure = CURE.get(rule)
            amt = res.amount_n[k, bad]
            hit = amt > BACKOFF_TOL_N
            if cure is None or not hit.any():
                continue
            add = BACKOFF_CURE_GAIN * amt[hit] + BACKOFF_CURE_N
            if cure == "battery":
                add = add * np.maximum(res.speed_mps[bad][hit], 1.0)  # N at the point's speed -> W
                add = add / _battery_cure_weight(problem, axes, res.soc[bad][hit])
            # (a cell holding its fallback is never solved again: it takes no margin, so that re-certifying the
            # table from its recorded margins finds it as infeasible as its first design did)
            margin = np.where(sol.feasible, _spread_margin(axes, x[hit], add, rule), 0.0)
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
        sub = pipeline.solve(z[idx], v[idx], s[idx], mu[idx], tight.take(idx), lat[idx])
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
        # feasible cells the margins left no reachable split (they hold the fallback now)
        "cells_made_fallback": int((feasible0 & ~sol.feasible).sum()),
        "cells_tightened": int(((tight.lo_n > 0) | (tight.hi_n > 0) | (tight.battery_w > 0)
                                | np.any(tight.cap_n > 0, axis=0)).sum()),
        "stored_power_cost_pct": 100.0 * cost / total0 if total0 > 0 else 0.0,
        "stored_power_cost_max_w": float(np.max((stored0 - sol.stored_w)[feas], initial=0.0)),
    }
    return sol, tight, report


def tightening_meta(tight: Tightening) -> dict:
    """The back-off margins of the cells that have one (flat C-order index: margins)."""
    any_t = (tight.lo_n > 0) | (tight.hi_n > 0) | (tight.battery_w > 0) | np.any(tight.cap_n > 0, axis=0)
    idx = np.nonzero(any_t)[0]
    return {"cells": idx.tolist(), "lo_n": tight.lo_n[idx].tolist(), "hi_n": tight.hi_n[idx].tolist(),
            "cap_n": tight.cap_n[:, idx].tolist(), "battery_w": tight.battery_w[idx].tolist()}

