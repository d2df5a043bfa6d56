"""Design grids, the per-point pipeline and the certified :class:`~blendopt.lut.LookupTable`.

Per point: reduce to bounds (:mod:`~blendopt.design.reduce`), certify
(:mod:`~blendopt.design.certify`: an upper bound on stored power and the best
point of its search), take the fast path where its premise is proved
(:mod:`~blendopt.design.fast`), solve the NLP (:mod:`~blendopt.design.nlp`)
from the search's best point everywhere else, keeping the better of the two
and IPOPT's return status; then the friction split of the secondary
objective, the stored power through the simulator's power model, and the gap
to the certificate. Infeasible points (demand above grip, or no split meeting
every rule) keep the safe fallback: no regen, friction on the ideal split.

Tables: ``kind="grid"`` over (decel_g, speed_kmh, soc, mu); ``kind="robust"``
over (decel_g, speed_kmh, soc), designed at the problem's
``robust_min_mu``: grip enters only as upper bounds on the axle forces, so a
split meeting them at the design minimum meets them on every better road.
After the design, the independent checker (:mod:`~blendopt.design.check`)
evaluates the table between its cells and the back-off tightens the bounds of
the cells around any violation until none is left (:func:`design_table`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from blendopt._version import __version__
from blendopt.design.certify import axle_units, certify_points, table_stored_power_w
from blendopt.design.fast import fast_path, friction_split
from blendopt.design.reduce import (
    DesignSpec,
    Reduced,
    Tightening,
    ideal_fallback_n,
    reduce_points,
    stability_active,
    stored_power_w,
    unit_infos,
)
from blendopt.errors import BlendoptError
from blendopt.lut import FORCE_OUTPUTS, Axis, LookupTable, Output
from blendopt.physics import powertrain as ptm
from blendopt.units import KMH_PER_MPS

STATUS_FAST = "fast_path"
# Speed nodes between each motor's regen cut-off and fade start (sub-intervals). Not in the thesis, chosen once:
# there the regen a point can take is min(demand, the fading envelope), whose kink moves with the demand; a
# straight line between two nodes lies below it (safe, but it gives regen away). With the urban car's band of
# 13.2-19.8 km/h in one interval the tables lost 1.3-2.0 points of eta_b on NEDC/WLTC against series_max_regen;
# 12 sub-intervals (0.55 km/h) confine the loss to one narrow interval per demand.
FADE_SUBINTERVALS = 12
STATUS_INFEASIBLE = "infeasible"


# ---------------------------------------------------------------------------
# Axes
# ---------------------------------------------------------------------------


def _merge_nodes(values, extra, lo, hi) -> np.ndarray:
    nodes = np.concatenate([np.asarray(values, float), [e for e in extra if lo < e < hi]])
    nodes = np.unique(np.round(nodes, 12))
    return nodes[np.concatenate([[True], np.diff(nodes) > 1e-9])]


def design_axes(problem, spec: DesignSpec) -> tuple[Axis, ...]:
    """The table's axes from ``[design]``, with the switch points of the rules added.

    Deceleration 0 .. ``decel_max_g`` by ``decel_step_g`` plus the stability
    range's lower end (``regulation`` margin); the listed speeds plus each
    motor's regen cut-off, fade start (with :data:`FADE_SUBINTERVALS` between
    them) and constant-power corner (not its speed limit, where the envelope
    steps to zero: list a node just above it); the listed
    SoC plus both ends of the battery's regen taper; the listed grips (none in
    the robust table).
    """
    d = problem.design
    if d is None:
        raise BlendoptError(f"{problem.source_file}: design: missing ([design] is needed to design tables)")
    steps = int(math.floor(d.decel_max_g / d.decel_step_g + 1e-9))
    decel = [round(k * d.decel_step_g, 12) for k in range(steps + 1)]
    if decel[-1] < d.decel_max_g - 1e-12:
        decel.append(d.decel_max_g)
    extra_z = [problem.regulation.stability_decel_range_g[0]] if spec.stability_margin == "regulation" else []
    decel = _merge_nodes(decel, extra_z, 0.0, d.decel_max_g)
    speeds = np.asarray(d.speed_mps, float)
    extra_v = []
    if problem.powertrain is not None:
        r = problem.powertrain.wheel_radius_m
        for u in problem.powertrain.units:
            m = u.motor
            # not the speed limit: the envelope steps to zero there, which no node can represent
            for rpm in (m.regen_cutoff_rpm, m.regen_fade_start_rpm, m.regen_base_speed_rpm):
                extra_v.append(float(ptm.vehicle_speed_mps(u, rpm, r)))
            if m.regen_fade_start_rpm > m.regen_cutoff_rpm:
                for rpm in np.linspace(m.regen_cutoff_rpm, m.regen_fade_start_rpm, FADE_SUBINTERVALS + 1)[1:-1]:
                    extra_v.append(float(ptm.vehicle_speed_mps(u, rpm, r)))
    speed_kmh = _merge_nodes(speeds * KMH_PER_MPS, [x * KMH_PER_MPS for x in extra_v], speeds[0] * KMH_PER_MPS,
                             speeds[-1] * KMH_PER_MPS)
    extra_s = []
    if problem.battery is not None:
        extra_s = [problem.battery.regen_full_below_soc, problem.battery.regen_max_soc]
    soc = _merge_nodes(d.soc, extra_s, d.soc[0], d.soc[-1])
    axes = [Axis("decel_g", "g", decel, "low"), Axis("speed_kmh", "km/h", speed_kmh, "low"),
            Axis("soc", "-", soc, "high")]
    if spec.kind == "grid":
        axes.append(Axis("mu", "-", np.asarray(d.mu, float), "low"))
    return tuple(axes)


def grid_points(axes: tuple[Axis, ...], spec: DesignSpec):
    """(decel_g, speed_mps, soc, mu) flat arrays of every grid point in C order."""
    grids = np.meshgrid(*(a.values for a in axes), indexing="ij")
    z, v_kmh, s = (g.ravel() for g in grids[:3])
    mu = grids[3].ravel() if len(grids) > 3 else np.full(z.size, spec.robust_min_mu)
    return z, v_kmh / KMH_PER_MPS, s, mu


# ---------------------------------------------------------------------------
# The per-point pipeline
# ---------------------------------------------------------------------------


@dataclass(frozen=True, slots=True, eq=False)
class PointSolutions:
    """Designed forces and their certificate at N points.

    ``forces_n`` (4, N) in :data:`blendopt.lut.FORCE_OUTPUTS` order, ``regen_unit_n`` (U, N),
    ``stored_w`` the stored power of the forces [W], ``upper_w`` the certificate's bound [W]
    (NaN without one), ``gap_w`` = upper - stored, ``status`` per point.
    """

    forces_n: np.ndarray
    regen_unit_n: np.ndarray
    stored_w: np.ndarray
    upper_w: np.ndarray
    gap_w: np.ndarray
    feasible: np.ndarray
    status: np.ndarray
    counts: dict = field(default_factory=dict)


def solve_points(problem, spec: DesignSpec, decel_g, speed_mps, soc, mu, tightening: Tightening | None = None,
                 solver: str = "auto", nlp=None, progress=None) -> PointSolutions:
    """The design pipeline at points (see the module docstring).

    Parameters
    ----------
    problem : Problem
    spec : DesignSpec
    decel_g, speed_mps, soc, mu : array_like
        Points [g, m/s, -, -].
    tightening : Tightening, optional
        Back-off margins.
    solver : {'auto', 'nlp'}
        ``auto``: the fast path where its premise holds, the NLP elsewhere;
        ``nlp``: the NLP at every feasible point (from the search's best point).
    nlp : PointNLP, optional
        A built NLP to reuse (built on first need otherwise).
    progress : callable, optional
        ``progress(k)`` after every k NLP solves (a progress bar's update).
    """
    red = reduce_points(problem, spec, decel_g, speed_mps, soc, mu, tightening)
    n = red.size
    infos = unit_infos(problem)
    cert = certify_points(problem, red)
    fp = fast_path(problem, red, cert)
    feasible = cert.feasible if cert.supported else fp.feasible
    regen = np.where(feasible[None, :], fp.regen_n, 0.0) if infos else np.zeros((0, n))
    status = np.full(n, STATUS_FAST, dtype=object)
    use_nlp = feasible & (~fp.applies if solver == "auto" else np.ones(n, bool))
    if not infos:
        use_nlp[:] = False
    counts = {"fast_path": int((feasible & ~use_nlp).sum()), "nlp": int(use_nlp.sum()), "nlp_kept_search": 0,
              "infeasible": int((~feasible).sum())}
    stage2 = {}
    if np.any(use_nlp):
        if nlp is None:
            from blendopt.design.nlp import PointNLP

            nlp = PointNLP(problem, spec)
        regen, status, stage2, kept = _nlp_points(problem, spec, red, cert, regen, status, np.nonzero(use_nlp)[0],
                                                  tightening, nlp, progress)
        counts["nlp_kept_search"] = kept
    ff, fr, rf, rr = friction_split(red, problem, regen)
    for i, x in stage2.items():  # the NLP's own lexicographic second stage
        ff[i], fr[i] = x[0], x[1]
    fb_f, fb_r = ideal_fallback_n(problem, red.decel_g, red.speed_mps)
    ff = np.where(feasible, ff, fb_f)
    fr = np.where(feasible, fr, fb_r)
    rf = np.where(feasible, rf, 0.0)
    rr = np.where(feasible, rr, 0.0)
    status = np.where(feasible, status, STATUS_INFEASIBLE)
    stored = np.where(feasible, table_stored_power_w(problem, rf, rr, red.speed_mps, red.soc), 0.0)
    upper = np.where(feasible, cert.upper_w, np.nan)
    gap = upper - stored
    forces = np.stack([rf, rr, ff, fr])
    return PointSolutions(forces, np.where(feasible[None, :], regen, 0.0), stored, upper, gap, feasible, status,
                          counts)


def _nlp_points(problem, spec, red: Reduced, cert, regen, status, idx, tightening, nlp, progress):
    """NLP at points ``idx``: stage 1 from the search's point (the better of the two kept), then stage 2."""
    regen = regen.copy()
    status = status.copy()
    stage2: dict[int, np.ndarray] = {}
    kept = 0
    nu = len(nlp.units)
    lam = (None, None)
    for count, i in enumerate(idx):
        t = tightening
        p = nlp.params(red.decel_g[i], red.speed_mps[i], red.soc[i], red.mu[i],
                       0.0 if t is None else t.lo_n[i], 0.0 if t is None else t.hi_n[i],
                       None if t is None else t.cap_n[:, i], 0.0 if t is None else t.battery_w[i])
        search = cert.regen_n[:, i]
        rest = max(red.demand_n[i] - search.sum(), 0.0)
        x0 = np.concatenate([[red.front_share * rest, (1 - red.front_share) * rest], search])
        sol = nlp.solve(p, x0, *lam)
        lam = (sol.lam_x, sol.lam_g) if sol.success else (None, None)
        s_search = float(stored_power_w(problem.battery, red.soc[i], cert.bus_w[i])) if cert.supported else -np.inf
        ok = sol.success and nlp.violation_n(p, sol.x_n) <= 1e-4
        best_x = sol.x_n if ok and sol.stored_w >= s_search else x0
        if best_x is x0:
            kept += 1
        best_s = nlp.evaluate(p, best_x)["stored_w"]
        regen[:, i] = best_x[2:2 + nu]
        status[i] = sol.status
        tol2 = max(1e-3, 1e-7 * abs(best_s))
        if spec.architecture == "series" and best_s > 0:
            s2 = nlp.solve_stage2(p, best_x, best_s - tol2)
            if s2.success and nlp.violation_n(p, s2.x_n) <= 1e-4 and s2.stored_w >= best_s - 2 * tol2:
                regen[:, i] = s2.x_n[2:2 + nu]
                stage2[int(i)] = s2.x_n[:2]
        if progress is not None and (count + 1) % 50 == 0:
            progress(50)
    if progress is not None and len(idx) % 50:
        progress(len(idx) % 50)
    return regen, status, stage2, kept


# ---------------------------------------------------------------------------
# Tables
# ---------------------------------------------------------------------------


def outputs_for(problem) -> tuple[Output, ...]:
    """Table outputs: the four forces, and each unit's regen where an axle has several units."""
    outs = [Output(name, "N") for name in FORCE_OUTPUTS]
    _, _, one_per_axle = axle_units(problem)
    if not one_per_axle:
        outs += [Output(f"regen_unit{i.index}_n", "N") for i in unit_infos(problem)]
    return tuple(outs)


def table_from_solutions(problem, spec: DesignSpec, axes, sol: PointSolutions, extra_meta: dict | None = None
                         ) -> LookupTable:
    """A :class:`LookupTable` from the solutions at every grid point (C order)."""
    shape = tuple(a.values.size for a in axes)
    outs = outputs_for(problem)
    cols = [sol.forces_n[k] for k in range(4)]
    if len(outs) > 4:
        cols += [sol.regen_unit_n[i] for i in range(sol.regen_unit_n.shape[0])]
    values = np.stack(cols, axis=-1).reshape(*shape, len(outs))
    z, v, _, _ = grid_points(axes, spec)
    fb_f, fb_r = ideal_fallback_n(problem, z, v)
    fb_cols = [np.zeros_like(fb_f), np.zeros_like(fb_f), fb_f, fb_r] + [np.zeros_like(fb_f)] * (len(outs) - 4)
    fallback = np.stack(fb_cols, axis=-1).reshape(*shape, len(outs))
    d = problem.design
    meta = {
        "problem": problem.name,
        "problem_digest": problem.digest,
        "parameters": problem.resolved,
        "architecture": spec.architecture,
        "kind": spec.kind,
        "design": {**spec.as_dict(), "decel_step_g": d.decel_step_g, "decel_max_g": d.decel_max_g,
                   "valid_for_mu_at_least": spec.robust_min_mu if spec.kind == "robust" else None,
                   "decel_axis": "demanded deceleration on a flat road [g]"},
        "blendopt_version": __version__,
        "counts": sol.counts,
    }
    meta.update(extra_meta or {})
    return LookupTable(axes=axes, outputs=outs, values=values, fallback=fallback,
                       feasible=sol.feasible.reshape(shape), status=sol.status.reshape(shape),
                       gap_w=sol.gap_w.reshape(shape), stored_power_w=sol.stored_w.reshape(shape), meta=meta)


# ---------------------------------------------------------------------------
# Design with back-off
# ---------------------------------------------------------------------------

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
        sol = _merge(sol, idx, sub)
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


def _merge(sol: PointSolutions, idx, sub: PointSolutions, key: str = "backoff_resolved") -> PointSolutions:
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


def _tightening_meta(tight: Tightening) -> dict:
    """The back-off margins of the cells that have one (flat C-order index: margins)."""
    any_t = (tight.lo_n > 0) | (tight.hi_n > 0) | (tight.battery_w > 0) | np.any(tight.cap_n > 0, axis=0)
    idx = np.nonzero(any_t)[0]
    return {"cells": idx.tolist(), "lo_n": tight.lo_n[idx].tolist(), "hi_n": tight.hi_n[idx].tolist(),
            "cap_n": tight.cap_n[:, idx].tolist(), "battery_w": tight.battery_w[idx].tolist()}


def design_table(problem, architecture: str, kind: str = "grid", *, solver: str = "auto", backoff: bool | None = None,
                 check_points: int | None = None, progress=None, smoothing_w_per_n2: float | None = None,
                 **spec_overrides) -> LookupTable:
    """Design, certify and check the optimal table of ``problem`` for an architecture.

    Parameters
    ----------
    problem : Problem
        With a ``[design]`` section.
    architecture : {'series', 'parallel'}
    kind : {'grid', 'robust'}
        With a grip axis, or the robust table valid for every grip >= ``robust_min_mu``.
    solver : {'auto', 'nlp'}
        See :func:`solve_points`.
    backoff : bool, optional
        Back the table off where the checker finds violations (default: ``[design] backoff``).
    check_points : int, optional
        Random off-grid points of the checker (default: ``[design] check_points``).
    progress : callable, optional
        ``progress(k)`` as NLP points are solved.
    smoothing_w_per_n2 : float, optional
        Drivability smoothing weight [W/N^2] (series only; 0: none): the certified table's regen
        surfaces are smoothed afterwards by :func:`blendopt.design.smooth.smooth_table`. Default:
        ``[design] drivability_weight_w_per_n2`` for a series table, none for a parallel one.
    **spec_overrides
        Fields of :class:`~blendopt.design.reduce.DesignSpec` (``stability_margin``, ``series_fade_cap``...).

    Returns
    -------
    LookupTable
        ``meta`` holds the certification summary, the back-off report and the final check.
    """
    from blendopt.design.check import check_table

    spec = DesignSpec.from_problem(problem, architecture, kind, **spec_overrides)
    d = problem.design
    backoff = d.backoff if backoff is None else backoff
    check_points = d.check_points if check_points is None else check_points
    if smoothing_w_per_n2 is None:
        smoothing_w_per_n2 = d.drivability_weight_w_per_n2 if architecture == "series" else 0.0
    axes = design_axes(problem, spec)
    z, v, s, mu = grid_points(axes, spec)
    nlp = None
    sol0 = solve_points(problem, spec, z, v, s, mu, solver=solver, nlp=nlp, progress=progress)
    pin, edge = grip_edge_tightening(problem, spec, axes)
    idx = np.nonzero(sol0.feasible)[0]
    sol = _merge(sol0, idx, solve_points(problem, spec, z[idx], v[idx], s[idx], mu[idx], pin.take(idx),
                                         solver=solver, nlp=nlp, progress=progress), key="with_margins")
    feas = sol0.feasible
    total0 = float(sol0.stored_w[feas].sum())
    extra_pin = {"pinned_cells": int(edge.sum()), "rule_margin_n": RULE_MARGIN_N,
                 "battery_margin_rel": BATTERY_MARGIN_REL, "battery_margin_w": BATTERY_MARGIN_W,
                 "stored_power_cost_pct": 100.0 * float((sol0.stored_w - sol.stored_w)[feas].sum()) / total0
                 if total0 > 0 else 0.0}
    extra: dict = {"margins": extra_pin, "backoff_margins": _tightening_meta(pin)}
    if backoff:
        sol, tight, report = back_off(problem, spec, axes, sol, check_points, solver=solver, progress=progress,
                                      initial=pin)
        extra["backoff"] = report
        extra["backoff_margins"] = _tightening_meta(tight)
    table = table_from_solutions(problem, spec, axes, sol, extra)
    final = check_table(problem, table, check_points, seed=FINAL_SEED)
    table.meta["check"] = {**final.summary(), "seed": FINAL_SEED, "includes": "every cell, every box centre, random points"}
    table.meta["certification"] = table.certification(spec.gap_tol_w, spec.gap_tol_rel)
    if smoothing_w_per_n2:
        from blendopt.design.smooth import smooth_table

        table = smooth_table(problem, table, smoothing_w_per_n2, check_points)
    return table
