"""Blending-rate limit of a designed series table (issue 25, item 4): friction the brakes can follow.

A table is a map from (deceleration, speed, SoC, grip) to forces; a driver moves
through it. Pressing or releasing the pedal moves along the deceleration axis,
braking moves down the speed axis. Between two neighbouring cells the friction
force of an axle changes by dF; the brakes build that up no faster than
``R_a`` = the axle's line-pressure build-up rate (``[actuators]``) times its
force per pascal (:func:`blendopt.physics.actuators.friction_force_per_pa`). So
the table asks no more of the brakes than they give when, per axle a:

* along deceleration (either direction: pressing raises the friction where it
  grows with z, releasing where it falls; a pedal moved at the jerk J crosses
  dz in dz g / J)::

      |Ff_a(z_i+1) - Ff_a(z_i)| <= R_a dz g / J

* along speed (down only: braking at the vehicle's deceleration z_v crosses dv
  in dv / (z_v g); the friction must rise where regen fades as speed falls)::

      Ff_a(v_j) - Ff_a(v_j+1) <= R_a dv / (z_v g)

J is ``[design] blending_jerk_mps3``: the pedal jerk the table is designed for
(a firm application is 5-10 m/s^3; an emergency stop reaches 20-30 m/s^3 and
is the ABS's business). Rows that touch a cell beyond the axles' grip (the
fallback) are not constrained: that is where the ABS takes over.

For each (SoC, grip) slice, one QP (cvxpy + Clarabel) over the slice's cells:
variables the front axle force f1 in the cell's rule interval [f1_lo, f1_hi]
(grip, R13H, stability: :func:`~blendopt.design.reduce.reduce_points`) and the
regen of each axle between 0 and the cell's certified regen (the motor, battery
and fade-cap limits only relax below it; regen at most the axle's force); the
friction is what is left. In two stages: the least squared excess of the rows over
their limits any such table has (slacks, so that a limit no table can meet is
reported, not failed: the rules themselves may ask for a step, as R13H's switch
does; squared, so that no row takes the excess of others), then, no row
exceeding its limit by more than there (+ 0.1 N), the most stored power (linear in regen, as the
drivability smoothing) with a small pull of f1 toward the certified table's. A row the QP cannot bring
within the limit is counted in ``meta['blending_rate']``. The result is checked
again by the independent checker and its certificates are recomputed: it may
give up energy, never a rule.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from blendopt.design.certify import axle_units, table_spec_and_points, table_stored_power_w
from blendopt.design.reduce import (
    reduce_points,
    tightening_from_meta,
    unit_infos,
    unit_power_w,
)
from blendopt.errors import BlendoptError
from blendopt.units import KMH_PER_MPS

STATUS_RATE_LIMITED = "rate_limited"
EXCESS_SLACK_N = 0.1  # [N] room each row has in the second stage over its excess in the first
F1_PULL_W_PER_N = 1e-3  # [W/N] tie-break toward the certified table's front force (L1: a squared pull this
# small left Clarabel reporting an unbounded problem; gains are 5-40 W/N)
EXCESS_TOL_N = 1.0  # [N] a row counts as over the limit beyond this (the checker's tolerance)


def friction_rates_n_per_s(problem) -> tuple[float, float]:
    """(front, rear) friction force build-up rate [N/s]: ``[actuators]`` pressure rate x force per pascal."""
    from blendopt.physics.actuators import friction_force_per_pa

    act = problem.actuators
    if act is None or not (math.isfinite(act.pressure_rate_front_pa_per_s)
                           and math.isfinite(act.pressure_rate_rear_pa_per_s)):
        raise BlendoptError(f"{problem.source_file}: design.blending_jerk_mps3: expected [actuators] with finite "
                            "pressure_rate_front_bar_per_s and pressure_rate_rear_bar_per_s (the brakes' build-up "
                            "rates the limit comes from)")
    gain_f, gain_r = friction_force_per_pa(problem.brakes, problem.vehicle.wheel_radius_m)
    return act.pressure_rate_front_pa_per_s * gain_f, act.pressure_rate_rear_pa_per_s * gain_r


def rate_limits(table, problem, jerk_mps3: float):
    """The rows' limits of a table [N]: (along deceleration, shape (nz-1, 1, ...) per axle, along speed, shape
    (nz, nv-1, ...) per axle; ``inf`` where a row is free). Built from the table's axes and the problem."""
    rf_rate, rr_rate = friction_rates_n_per_s(problem)
    from blendopt.physics.vehicle import VehicleModel

    model = VehicleModel.from_problem(problem)
    g = model.g
    z = np.asarray(table.axes[0].values, float)
    v = np.asarray(table.axes[1].values, float) / KMH_PER_MPS
    extra = (1,) * (len(table.axes) - 2)
    dz = np.diff(z).reshape(-1, 1, *extra)
    dv = np.diff(v).reshape(1, -1, *extra)
    # the vehicle's deceleration at each cell: the brakes' rate plus the road load (or, on an older flat-road
    # axis, the demanded deceleration itself)
    if (table.meta.get("design") or {}).get("decel_basis") == "brake_rate":
        zz, vv = np.meshgrid(z, v, indexing="ij")
        zv = (zz * model.mass_kg * g + model.road_load_n(vv.ravel()).reshape(vv.shape)) / (model.mass_kg * g)
    else:
        zv = np.broadcast_to(z.reshape(-1, 1), (z.size, v.size))
    zv = zv.reshape(z.size, v.size, *extra)
    with np.errstate(divide="ignore"):
        t_speed = np.where(zv[:, 1:] > 0, dv / (np.maximum(zv[:, 1:], 1e-300) * g), np.inf)
    t_decel = dz * g / jerk_mps3
    return ((rf_rate * t_decel, rr_rate * t_decel), (rf_rate * t_speed, rr_rate * t_speed))


def rate_excess_n(table, problem, jerk_mps3: float) -> dict:
    """How far a table's friction steps exceed the limits (the module docstring's rows) [N].

    Rows touching an infeasible cell are left out. Returns ``rows`` (constrained rows), ``over`` (rows over
    by more than :data:`EXCESS_TOL_N`) and ``worst_n`` (largest excess), per axle summed."""
    (ld_f, ld_r), (ls_f, ls_r) = rate_limits(table, problem, jerk_mps3)
    feas = np.asarray(table.feasible, bool)
    out = {"rows": 0, "over": 0, "worst_n": 0.0, "excess_sum_n": 0.0}
    for name, ld, ls in (("friction_front_n", ld_f, ls_f), ("friction_rear_n", ld_r, ls_r)):
        f = table.values[..., table.output_index(name)]
        both_z = feas[1:] & feas[:-1]
        both_v = feas[:, 1:] & feas[:, :-1]
        ex_z = np.abs(np.diff(f, axis=0)) - ld
        ex_v = (f[:, :-1] - f[:, 1:]) - ls
        ex = np.concatenate([ex_z[both_z & np.isfinite(ld + 0 * ex_z)], ex_v[both_v & np.isfinite(ls + 0 * ex_v)]])
        out["rows"] += int(ex.size)
        out["over"] += int((ex > EXCESS_TOL_N).sum())
        out["worst_n"] = max(out["worst_n"], float(ex.max(initial=0.0)))
        out["excess_sum_n"] += float(np.maximum(ex, 0.0).sum())
    return out


def _rows(feas, lim, axis: int):
    """Rows (lower cell, upper cell, limit) between neighbouring feasible cells of a slice along ``axis`` (flat
    C-order indices; limits ``inf`` are free rows and left out)."""
    nz, nv = feas.shape
    ids = np.arange(nz * nv).reshape(nz, nv)
    a, b = (ids[:-1], ids[1:]) if axis == 0 else (ids[:, :-1], ids[:, 1:])
    fa, fb = (feas[:-1], feas[1:]) if axis == 0 else (feas[:, :-1], feas[:, 1:])
    lim = np.broadcast_to(lim, a.shape)
    keep = fa & fb & np.isfinite(lim)
    return a[keep], b[keep], lim[keep]


def _solve(problem, out: dict) -> None:
    """Solve with Clarabel; an "optimal_inaccurate" solve is counted in ``out`` (its result is clipped into the
    rules and checked again like every other), not warned about."""
    import warnings

    import cvxpy as cp

    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="Solution may be inaccurate")
        try:
            problem.solve(solver=cp.CLARABEL)
        except cp.error.SolverError as exc:
            raise BlendoptError(f"blending-rate limit: Clarabel failed on a slice ({exc})") from None
    out["inaccurate"] += problem.status == "optimal_inaccurate"


def _solve_slice(F, lo, hi, f1_0, feas, fb_f, caps, gains, lims, weight_pull):
    """The two programmes of one (nz, nv) slice over its feasible cells (the module docstring); ``caps`` and
    ``gains`` per axle (None without a motor), ``lims`` per axle ((along decel (nz-1, 1), along speed
    (nz, nv-1))). Returns the slice's f1 and regen per axle (the certified values at infeasible cells)."""
    import cvxpy as cp
    import scipy.sparse as sp

    cells = np.flatnonzero(feas.ravel())
    out = {"f1": np.where(feas, f1_0, fb_f), "inaccurate": 0}
    for a in ("front", "rear"):
        if caps[a] is not None:
            out[a] = np.zeros(F.shape)
    if cells.size == 0:
        return out
    pos = np.full(F.size, -1)
    pos[cells] = np.arange(cells.size)
    # in kN (and the objective in kW): the solver sees numbers of order one
    Fv, lov, hiv, f10 = (x.ravel()[cells] * 1e-3 for x in (F, lo, hi, f1_0))
    f1 = cp.Variable(cells.size)
    cons = [f1 >= lov, f1 <= hiv]
    objective = 0
    fric = {"front": f1, "rear": Fv - f1}
    regen = {}
    for a in ("front", "rear"):
        if caps[a] is None:
            continue
        r = cp.Variable(cells.size)
        regen[a] = r
        cons += [r >= 0, r <= caps[a].ravel()[cells] * 1e-3]
        cons += [r <= f1] if a == "front" else [r <= Fv - f1]
        objective = objective + gains[a].ravel()[cells] @ r
        fric[a] = fric[a] - r
    slack, rows = [], []
    for a in ("front", "rear"):
        for axis, two_sided in ((0, True), (1, False)):
            lo_i, up_i, lim = _rows(feas, lims[a][axis], axis)
            if lo_i.size == 0:
                continue
            m = lo_i.size
            # speed rows: the friction at the lower speed less that at the higher one (it rises as speed falls)
            first, second = (up_i, lo_i) if two_sided else (lo_i, up_i)
            D = sp.csr_matrix((np.r_[np.ones(m), -np.ones(m)], (np.r_[np.arange(m), np.arange(m)],
                                                                  np.r_[pos[first], pos[second]])),
                              shape=(m, cells.size))
            x = cp.Variable(m, nonneg=True)
            step = D @ fric[a]
            cons += [step <= lim * 1e-3 + x] + ([-step <= lim * 1e-3 + x] if two_sided else [])
            slack.append(x)
            rows.append(m)
    if slack:  # first the least squared excess any table within the rules has here (spread, not piled up) [N]
        stage = cp.Problem(cp.Minimize(sum(cp.sum_squares(x) for x in slack)), cons)
        _solve(stage, out)
        if stage.status not in ("optimal", "optimal_inaccurate") or any(x.value is None for x in slack):
            raise BlendoptError(f"blending-rate limit: the QP did not solve ({stage.status})")
        # then no row over its limit by more than there (+ 0.1 N): a linear programme with no coupling row
        cons = cons + [x <= np.maximum(x.value, 0.0) + EXCESS_SLACK_N * 1e-3 for x in slack]
    pull = cp.sum(cp.abs(f1 - f10))
    prob = cp.Problem(cp.Minimize(weight_pull * pull - objective), cons)  # the most stored power [kW]
    _solve(prob, out)
    if f1.value is None or prob.status not in ("optimal", "optimal_inaccurate"):
        raise BlendoptError(f"blending-rate limit: the LP did not solve ({prob.status})")
    f1v = np.clip(f1.value, lov, hiv) * 1e3
    Fv, lov, hiv = Fv * 1e3, lov * 1e3, hiv * 1e3
    full = out["f1"].ravel().copy()
    full[cells] = f1v
    out["f1"] = full.reshape(F.shape)
    for a, r in regen.items():
        room = f1v if a == "front" else Fv - f1v
        vals = np.zeros(F.size)
        vals[cells] = np.clip(r.value * 1e3, 0.0, np.minimum(caps[a].ravel()[cells], np.maximum(room, 0.0)))
        out[a] = vals.reshape(F.shape)
    return out


def rate_limit_table(problem, table, jerk_mps3: float, check_points: int | None = None, progress=None):
    """A copy of a series ``table`` whose friction steps the brakes can follow (see the module docstring).

    Parameters
    ----------
    problem : Problem
        The problem the table was designed for (with ``[actuators]`` pressure rates).
    table : LookupTable
        A series table from :func:`~blendopt.design.grid.design_table`.
    jerk_mps3 : float
        The pedal jerk J the table is designed for [m/s^3], > 0.
    check_points : int, optional
        Random off-grid points of the independent check (default: ``[design] check_points``).
    progress : callable, optional
        ``progress(k)`` as the cells of each slice are done (the design's progress bar).

    Returns
    -------
    LookupTable
        ``meta['blending_rate']``: the jerk, the friction rates, the rows over the limit before and after, the
        stored power given up; ``meta['check']`` the checker's summary of the result.
    """
    from blendopt.design.check import check_table
    from blendopt.design.pipeline import FINAL_SEED
    from blendopt.design.reduce import ideal_fallback_n

    meta = table.meta
    if meta.get("architecture") != "series":
        raise BlendoptError("blending-rate limit: expected a series table (a parallel table's friction follows "
                            "regen on the K_b line: the split is not the design's to move)")
    if not (isinstance(jerk_mps3, (int, float)) and math.isfinite(jerk_mps3) and jerk_mps3 > 0):
        raise BlendoptError(f"design.blending_jerk_mps3: expected a finite jerk > 0 [m/s^3], got {jerk_mps3!r}")
    front, rear, one_per_axle = axle_units(problem)
    if not one_per_axle:
        raise BlendoptError("blending-rate limit: expected at most one drive unit per axle")
    before = rate_excess_n(table, problem, jerk_mps3)
    (ld_f, ld_r), (ls_f, ls_r) = rate_limits(table, problem, jerk_mps3)
    shape = table.values.shape[:-1]
    spec, (z, v, s, mu) = table_spec_and_points(table)
    d = meta.get("design", {})
    n = z.size
    units = len(unit_infos(problem))
    names = table.axis_names
    lat = (np.meshgrid(*(a.values for a in table.axes), indexing="ij")[names.index("lateral_g")].ravel()
           if "lateral_g" in names else 0.0)
    red = reduce_points(problem, spec, z, v, s, mu, tightening_from_meta(meta, n, units), lat)
    feasible = np.asarray(table.feasible, bool)
    stored0 = np.asarray(table.stored_power_w, float)
    upper = stored0 + np.asarray(table.gap_w, float)
    col = {k: table.output_index(k) for k in ("regen_front_n", "regen_rear_n", "friction_front_n", "friction_rear_n")}
    vals = table.values
    rf0 = np.where(feasible, vals[..., col["regen_front_n"]], 0.0)
    rr0 = np.where(feasible, vals[..., col["regen_rear_n"]], 0.0)
    f1_0 = vals[..., col["regen_front_n"]] + vals[..., col["friction_front_n"]]
    F = red.demand_n.reshape(shape)
    lo, hi = red.f1_lo_n.reshape(shape), red.f1_hi_n.reshape(shape)
    lo = np.minimum(lo, f1_0)  # the certified split is admissible (its tightening may differ by rounding)
    hi = np.maximum(hi, f1_0)
    fb_f = ideal_fallback_n(problem, z, v, spec)[0].reshape(shape)
    # stored power per newton of regen of each axle at each cell (as the drivability smoothing)
    bus = sum(unit_power_w(problem, info, (rf0 if info is front else rr0).ravel(), v)
              for info in (front, rear) if info is not None)
    ratio = np.where(bus > 0, stored0.ravel() / np.where(bus > 0, bus, 1.0), 0.0)
    caps, gains = {"front": None, "rear": None}, {"front": None, "rear": None}
    for a, info, r0 in (("front", front, rf0), ("rear", rear, rr0)):
        if info is None:
            continue
        r = r0.ravel()
        per_n = np.where(r > 0, unit_power_w(problem, info, r, v) / np.where(r > 0, r, 1.0), 0.0) * ratio
        # a cell without regen now keeps none (its stored power per newton is not known there)
        caps[a], gains[a] = r0, per_n.reshape(shape)
    out_f1 = np.empty(shape)
    inaccurate = 0
    out_r = {a: np.zeros(shape) for a in ("front", "rear")}
    for idx in np.ndindex(*shape[2:]):
        sl = (slice(None), slice(None)) + idx
        one = (slice(None), slice(None)) + (0,) * len(idx)  # the limits' extra axes have size 1
        lims = {"front": (ld_f[one], ls_f[one]), "rear": (ld_r[one], ls_r[one])}
        res = _solve_slice(F[sl], lo[sl], hi[sl], f1_0[sl], feasible[sl], fb_f[sl],
                           {a: (caps[a][sl] if caps[a] is not None else None) for a in caps},
                           {a: (gains[a][sl] if gains[a] is not None else None) for a in gains}, lims,
                           F1_PULL_W_PER_N)
        out_f1[sl] = res["f1"]
        inaccurate += res["inaccurate"]
        if progress is not None:
            progress(int(np.prod(shape[:2])))
        for a in ("front", "rear"):
            if a in res:
                out_r[a][sl] = res[a]
    rf, rr = out_r["front"], out_r["rear"]
    ff = np.maximum(out_f1 - rf, 0.0)
    fr = np.maximum(F - out_f1 - rr, 0.0)
    values = vals.copy()
    for name, arr in (("regen_front_n", rf), ("regen_rear_n", rr), ("friction_front_n", ff), ("friction_rear_n", fr)):
        values[..., col[name]] = np.where(feasible, arr, vals[..., col[name]])
    for info, arr in ((front, rf), (rear, rr)):  # per-unit regen columns (several units: one per axle here)
        if info is not None and len(table.outputs) > 4:
            values[..., 4 + info.index] = np.where(feasible, arr, 0.0)
    stored = np.where(feasible.ravel(), table_stored_power_w(problem, rf.ravel(), rr.ravel(), v, s),
                      stored0.ravel()).reshape(shape)
    changed = feasible & (np.abs(values - vals).max(axis=-1) > 1e-6)
    status = np.where(changed, STATUS_RATE_LIMITED, table.status).astype(object)
    total0 = float(stored0[feasible].sum())
    out = dataclasses.replace(table, values=values, status=status, stored_power_w=stored, gap_w=upper - stored,
                              meta=dict(meta))
    after = rate_excess_n(out, problem, jerk_mps3)
    rf_rate, rr_rate = friction_rates_n_per_s(problem)
    out.meta["blending_rate"] = {
        "jerk_mps3": float(jerk_mps3), "friction_rate_n_per_s": [rf_rate, rr_rate],
        "rows": after["rows"], "rows_over_before": before["over"], "worst_excess_before_n": before["worst_n"],
        "rows_over_after": after["over"], "worst_excess_after_n": after["worst_n"],
        "excess_sum_before_n": before["excess_sum_n"], "excess_sum_after_n": after["excess_sum_n"],
        "cells_changed": int(changed.sum()), "solves_inaccurate": int(inaccurate),
        "stored_power_cost_pct": 100.0 * float((stored0 - stored)[feasible].sum()) / total0 if total0 > 0 else 0.0,
        "note": "friction build-up between neighbouring cells: along deceleration at the pedal jerk, along speed "
                "at the cell's deceleration; rows touching a cell beyond grip are free (the ABS's)"}
    pts = check_points if check_points is not None else (problem.design.check_points if problem.design else 100_000)
    out.meta["check"] = {**check_table(problem, out, pts, seed=FINAL_SEED + 2).summary(), "seed": FINAL_SEED + 2}
    out.meta["certification"] = out.certification(float(d.get("gap_tol_w", 1.0)), float(d.get("gap_tol_rel", 1e-3)))
    return out
