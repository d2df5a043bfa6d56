"""Certificates: an upper bound on the power a point can store, independent of the NLP.

After the force balance is eliminated (the total brake force is fixed, so the
axle rules bound the front force; see :mod:`blendopt.design.reduce`), a
point's decision is the regen force of each axle's motor, (x, y) = (front,
rear), over a convex polygon: each motor's envelope, the total-regen cap, the
rules on the axle forces (series: x <= F1_max, y <= F - F1_min; parallel: the
friction on the K_b line, so F1 = phi F + (1 - phi) x - phi y within the rules'
range). The stored power is E I(P_f(x) + P_r(y)), increasing in the bus power,
and the battery caps the bus power.

The bound is a search over the polygon's upper frontier y = U(x) (the largest
rear force each front force allows, a concave piecewise-linear function):
between the forces where a motor's torque crosses a node of its efficiency
map, where U kinks, and where U(x) crosses a rear map node, the bus power
P_f(x) + P_r(U(x)) is one quadratic, so its maximum over each such piece is
exact (three values and the vertex). Taking y = U(x) is optimal where the rear
motor's power never falls with force (checked per point on every piece of its
map the point can reach); elsewhere the bound relaxes to P_f's maximum on the
piece plus the rear's best power at any force up to U, on pieces cut into
eight, and the certificate says it is relaxed. Bus power above the battery's
limit is capped (every bus power between the polygon's least and its largest
is reachable, the polygon being convex), and the stored power is increasing in
it, so the bound on stored power is E I(min(bound on bus power, limit)).

Each unit's power is evaluated as its exact quadratic pieces at the point's
speed (:class:`~blendopt.design.power.RegenPower`, the simulator's power model
rearranged), so the search is a few numpy passes over all points at once; it
runs only on points whose polygon is non-empty. On a car with one drive unit
whose power never falls up to its largest admissible force (proved from the
pieces' derivatives) the frontier's maximum is that force itself, with no
piece search.

The search's best point (scaled back along the segment to the polygon's lowest
corner when the battery binds: the first crossing of the limit, the exact root
on the crossing piece) starts the NLP. Cars with more than one drive
unit on an axle have no certificate here (their cells are reported
uncertified).

This module must not import :mod:`blendopt.design.nlp` (``tests/test_layers.py``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from blendopt.design.pieces import piece_max, quadratic, sorted_breaks
from blendopt.design.power import RegenPower, scale_to_limit
from blendopt.design.reduce import Reduced, UnitInfo, stored_power_w, unit_infos

ROUNDING_REL = 1e-9  # relative slack on the bound for floating-point rounding


@dataclass(frozen=True, slots=True, eq=False)
class Frontier:
    """The regen polygon of each point: x in [x_lo, x_hi], y <= min_j(s_j x + b_j), y >= max_k(...)."""

    front: UnitInfo | None
    rear: UnitInfo | None
    x_lo: np.ndarray
    x_hi: np.ndarray
    up_s: np.ndarray  # (N, J)
    up_b: np.ndarray
    low_s: np.ndarray  # (N, K)
    low_b: np.ndarray
    feasible: np.ndarray

    def upper(self, x):
        """Largest rear regen force [N] at front regen force(s) x [N], shape (N,) or (N, M)."""
        x = np.asarray(x, dtype=float)
        col = (lambda a, j: a[:, j]) if x.ndim == 1 else (lambda a, j: a[:, j:j + 1])
        out = col(self.up_s, 0) * x + col(self.up_b, 0)
        for j in range(1, self.up_s.shape[1]):
            np.minimum(out, col(self.up_s, j) * x + col(self.up_b, j), out=out)
        return out

    def take(self, idx) -> Frontier:
        """The polygons of a subset of the points."""
        return Frontier(self.front, self.rear, self.x_lo[idx], self.x_hi[idx], self.up_s[idx], self.up_b[idx],
                        self.low_s[idx], self.low_b[idx], self.feasible[idx])

    def lower(self, x):
        """Smallest rear regen force [N] at front regen force(s) x [N] (shape (N,))."""
        return np.max(self.low_s * np.asarray(x, dtype=float)[:, None] + self.low_b, axis=1)


def axle_units(problem) -> tuple[UnitInfo | None, UnitInfo | None, bool]:
    """(front unit, rear unit, supported): supported when no axle has more than one drive unit."""
    infos = unit_infos(problem)
    front = [i for i in infos if i.axle == "front"]
    rear = [i for i in infos if i.axle == "rear"]
    ok = len(front) <= 1 and len(rear) <= 1
    return (front[0] if front and ok else None), (rear[0] if rear and ok else None), ok


def frontier(problem, red: Reduced) -> Frontier:
    """The regen polygon of every point (see the module docstring)."""
    front, rear, _ = axle_units(problem)
    n = red.size
    F, lo, hi = red.demand_n, red.f1_lo_n, red.f1_hi_n
    cap_f = red.cap_n[front.index] if front is not None else np.zeros(n)
    cap_r = red.cap_n[rear.index] if rear is not None else np.zeros(n)
    total = np.minimum(F, red.fade_cap_n)
    zeros = np.zeros(n)
    if red.architecture == "series":
        x_hi = np.minimum(cap_f, hi)
        up = [(zeros, np.minimum(cap_r, F - lo)), (zeros - 1.0, total)]
        low = [(zeros, zeros)]
    else:
        phi = red.front_share
        x_hi = cap_f
        slope = np.full(n, (1.0 - phi) / phi)
        up = [(zeros, cap_r), (zeros - 1.0, total), (slope, (phi * F - lo) / phi)]
        low = [(zeros, zeros), (slope, (phi * F - hi) / phi)]
    up_s = np.stack([s for s, _ in up], axis=1)
    up_b = np.stack([b for _, b in up], axis=1)
    low_s = np.stack([s for s, _ in low], axis=1)
    low_b = np.stack([b for _, b in low], axis=1)
    x_lo = np.zeros(n)
    x_hi = x_hi.copy()
    ok = red.axles_feasible & (x_hi >= 0.0)
    tol = 1e-9 * np.maximum(F, 1.0)
    for j in range(up_s.shape[1]):
        for k in range(low_s.shape[1]):
            d = up_s[:, j] - low_s[:, k]
            c = low_b[:, k] - up_b[:, j]
            with np.errstate(divide="ignore", invalid="ignore"):
                bound = c / np.where(d != 0, d, 1.0)
            x_lo = np.where(d > 0, np.maximum(x_lo, bound - tol), x_lo)
            x_hi = np.where(d < 0, np.minimum(x_hi, bound + tol), x_hi)
            ok &= (d != 0) | (c <= tol)
    ok &= x_lo <= x_hi
    x_lo = np.maximum(x_lo, 0.0)
    x_hi = np.maximum(x_hi, x_lo)
    return Frontier(front, rear, x_lo, x_hi, up_s, up_b, low_s, low_b, ok)


def _pw(model: RegenPower | None, r, cell=None):
    """DC power [W] of a unit's quadratic pieces at forces r (zeros without the unit)."""
    if model is None:
        return np.zeros(np.shape(r))
    return model.power(r, cell)


def frontier_breaks(fr: Frontier) -> np.ndarray:
    """Breakpoints (N, K) along x between which the bus power on the frontier is one quadratic."""
    cands = []
    if fr.front is not None:
        cands.append(fr.front.breaks_n[None, :])
    j = fr.up_s.shape[1]
    for a in range(j):
        for b in range(a + 1, j):
            ds = fr.up_s[:, a] - fr.up_s[:, b]
            with np.errstate(divide="ignore", invalid="ignore"):
                cands.append(np.where(ds != 0, (fr.up_b[:, b] - fr.up_b[:, a]) / np.where(ds != 0, ds, 1.0),
                                      np.nan)[:, None])
    if fr.rear is not None:
        yk = fr.rear.breaks_n[None, :]
        for a in range(j):
            s = fr.up_s[:, a:a + 1]
            if not np.any(s):  # a level line never crosses a rear node
                continue
            with np.errstate(divide="ignore", invalid="ignore"):
                cands.append(np.where(s != 0, (yk - fr.up_b[:, a:a + 1]) / np.where(s != 0, s, 1.0), np.nan))
    return sorted_breaks(fr.x_lo, fr.x_hi, *cands)


def rear_monotone(problem, fr: Frontier, v, model: RegenPower | None = None) -> np.ndarray:
    """Per point: the rear motor's power never falls with force on [0, largest reachable rear force].

    The largest reachable rear force is the frontier's maximum over [x_lo, x_hi]
    (at one of its breaks: the frontier is piecewise linear). ``model``: the rear
    unit's :class:`~blendopt.design.power.RegenPower` at the points (built if not given).
    """
    n = fr.x_lo.size
    if fr.rear is None:
        return np.ones(n, dtype=bool)
    if model is None:
        model = RegenPower.build(problem, fr.rear, v)
    y_max = np.maximum(fr.upper(frontier_breaks(fr)).max(axis=1), 0.0)
    return model.monotone_upto(y_max)


def _best_upto(model: RegenPower | None, c) -> np.ndarray:
    """max over 0 <= y <= c of a unit's power [W] (exact, piecewise quadratic), c shape (N, M)."""
    if model is None:
        return np.zeros(np.shape(c))
    n, m = c.shape
    cc = np.maximum(c, 0.0).reshape(-1)
    rep = RegenPower(model.nodes_n, model.alpha, model.beta, np.repeat(model.row, m), model.first_fall_n)
    yb = sorted_breaks(np.zeros(cc.size), cc, model.nodes_n[None, :])
    y0, y1 = yb[:, :-1], yb[:, 1:]
    ym = 0.5 * (y0 + y1)
    cell = rep.cell(ym)
    best, _ = piece_max(rep.power(y0, cell), rep.power(ym, cell), rep.power(y1, cell))
    return best.max(axis=1).reshape(n, m)


def best_rear_upto(problem, rear: UnitInfo | None, c, v) -> np.ndarray:
    """max over 0 <= y <= c of the rear motor's power [W] (exact, piecewise quadratic), c shape (N, M)."""
    if rear is None:
        return np.zeros(np.shape(c))
    return _best_upto(RegenPower.build(problem, rear, v), np.asarray(c, dtype=float))


@dataclass(frozen=True, slots=True, eq=False)
class Certificate:
    """Bound and search point of each point.

    Attributes
    ----------
    upper_w : ndarray
        Upper bound on the stored power [W] (NaN where no certificate exists).
    regen_n : ndarray (U, N)
        The search's best regen force per drive unit [N] (feasible; the NLP's start).
    bus_w : ndarray
        Bus power of the search point [W].
    exact : ndarray of bool
        The bound is the search's own maximum (rear power nondecreasing on the frontier).
    feasible : ndarray of bool
        Some split meets every rule (regen polygon non-empty, battery reachable).
    battery_binding : ndarray of bool
        The frontier's best bus power exceeds the battery's limit.
    supported : bool
        False for cars with several drive units on one axle (no certificate).
    """

    upper_w: np.ndarray
    regen_n: np.ndarray
    bus_w: np.ndarray
    exact: np.ndarray
    feasible: np.ndarray
    battery_binding: np.ndarray
    supported: bool


def certify_points(problem, red: Reduced) -> Certificate:
    """Upper bound on stored power and the best search point at every reduced point.

    The search runs on the points whose regen polygon is non-empty, with each
    unit's power as exact quadratic pieces (:class:`~blendopt.design.power.RegenPower`).
    """
    n = red.size
    infos = unit_infos(problem)
    _, _, supported = axle_units(problem)
    if not supported or not infos:
        nan = np.full(n, np.nan)
        feasible = red.axles_feasible.copy()
        return Certificate(nan if infos else np.zeros(n), np.zeros((len(infos), n)), np.zeros(n),
                           np.zeros(n, bool), feasible, np.zeros(n, bool), supported or not infos)
    fr_all = frontier(problem, red)
    idx = np.nonzero(fr_all.feasible)[0]
    fr = fr_all.take(idx)
    m = idx.size
    v = red.speed_mps[idx]
    pf = None if fr.front is None else RegenPower.build(problem, fr.front, v)
    pr = None if fr.rear is None else RegenPower.build(problem, fr.rear, v)
    # one unit on the car whose power never falls up to its largest force: the search's maximum is that force
    if pr is None:
        short = pf.monotone_upto(fr.x_hi)
    elif pf is None:
        short = pr.monotone_upto(np.maximum(fr.upper(fr.x_hi), 0.0))
    else:
        short = np.zeros(m, bool)
    x_best = fr.x_hi.copy()
    q_best = np.where(short, _pw(pf, fr.x_hi) + _pw(pr, np.maximum(fr.upper(fr.x_hi), 0.0)), 0.0)
    exact = short.copy()
    q_bound = q_best.copy()
    gen = np.nonzero(~short)[0]
    if gen.size:
        xg, qg, eg, bg = _frontier_search(fr.take(gen), None if pf is None else pf.take(gen),
                                          None if pr is None else pr.take(gen))
        x_best[gen], q_best[gen], exact[gen], q_bound[gen] = xg, qg, eg, bg
    y_best = fr.upper(x_best)
    # the battery: cap the bus power, scale the best point back toward the polygon's lowest corner
    p_max = red.battery_w[idx]
    binding = q_best > p_max
    x_c, y_c = fr.x_lo, np.maximum(fr.lower(fr.x_lo), 0.0)
    q_c = _pw(pf, x_c) + _pw(pr, y_c)
    battery_ok = q_c <= p_max * (1 + 1e-12) + 1e-9
    b = np.nonzero(binding & battery_ok)[0]
    if b.size:
        parts = [(mod.take(b), s0[b], s1[b]) for mod, s0, s1 in ((pf, x_c, x_best), (pr, y_c, y_best))
                 if mod is not None]
        a = scale_to_limit(parts, p_max[b])
        x_best[b] = x_c[b] + a * (x_best[b] - x_c[b])
        y_best[b] = y_c[b] + a * (y_best[b] - y_c[b])
    bus_best = _pw(pf, x_best) + _pw(pr, y_best)
    upper = stored_power_w(problem.battery, red.soc[idx], np.minimum(q_bound, p_max))
    upper = upper * (1 + ROUNDING_REL) + 1e-6

    def full(values, fill, dtype=float):
        out = np.full(n, fill, dtype=dtype)
        out[idx] = values
        return out

    feasible = full(battery_ok, False, bool)
    ok = battery_ok
    regen = np.zeros((len(infos), n))
    if fr.front is not None:
        regen[fr.front.index, idx] = np.where(ok, x_best, 0.0)
    if fr.rear is not None:
        regen[fr.rear.index, idx] = np.where(ok, np.maximum(y_best, 0.0), 0.0)
    return Certificate(full(np.where(ok, upper, np.nan), np.nan), regen, full(np.where(ok, bus_best, 0.0), 0.0),
                       full(exact & ok, False, bool), feasible, full(binding & ok, False, bool), True)


TIE_REL = 1e-9  # stored powers this close (relative) are a tie between two allocations (_frontier_search)


def _frontier_search(fr: Frontier, pf: RegenPower | None, pr: RegenPower | None):
    """(best front force, its bus power, exact, bus-power bound) of the piecewise-quadratic frontier search."""
    m = fr.x_lo.size
    xb = frontier_breaks(fr)
    yb = np.maximum(fr.upper(xb), 0.0)  # the frontier is linear between its breaks
    x0, x1, y0, y1 = xb[:, :-1], xb[:, 1:], yb[:, :-1], yb[:, 1:]
    xm, ym = 0.5 * (x0 + x1), 0.5 * (y0 + y1)
    # every piece lies in one cell of each map: one quadratic per unit and piece
    af, bf = (0.0, 0.0) if pf is None else pf.coefficients(xm)
    ar, br = (0.0, 0.0) if pr is None else pr.coefficients(ym)

    def bus(x, y):
        return x * (af + bf * x) + y * (ar + br * y)

    piece_best, t = piece_max(bus(x0, y0), bus(xm, ym), bus(x1, y1))
    # of pieces within TIE_REL of the best, the last (the most front regen): two identical axles (the SC19's
    # four in-wheel motors) tie exactly between all-front and all-rear at low demand, and the first maximum
    # went to either side with the rounding, node by node; interpolating between an all-front and an all-rear
    # node gave a half-and-half split with 12 % less power (SC19 on NEDC). Front, as R13H's stability rule
    # has it above its range and as the friction split's secondary objective (nearest the ideal) prefers
    top = piece_best.max(axis=1, keepdims=True)
    near = piece_best >= top - TIE_REL * np.abs(top)
    k = near.shape[1] - 1 - np.argmax(near[:, ::-1], axis=1)
    rows = np.arange(m)
    q_best = piece_best[rows, k]
    x_best = x0[rows, k] + t[rows, k] * (x1[rows, k] - x0[rows, k])
    exact = np.ones(m, bool) if pr is None else pr.monotone_upto(yb.max(axis=1))
    q_bound = q_best.copy()
    relax = np.nonzero(~exact)[0]
    if relax.size:
        q_bound[relax] = np.maximum(_relaxed_bound(fr.take(relax), None if pf is None else pf.take(relax),
                                                   None if pr is None else pr.take(relax), xb[relax]), q_best[relax])
    return x_best, q_best, exact, q_bound


def _relaxed_bound(fr: Frontier, pf: RegenPower | None, pr: RegenPower | None, xb) -> np.ndarray:
    """Bus-power bound where the rear power may fall with force: per piece (cut into eight),
    the front's exact maximum plus the rear's best at any force up to the frontier."""
    n = xb.shape[0]
    sub = np.linspace(0.0, 1.0, 9)
    a, b = xb[:, :-1, None], xb[:, 1:, None]
    pts = a + (b - a) * sub[None, None, :]
    s0, s1 = pts[..., :-1].reshape(n, -1), pts[..., 1:].reshape(n, -1)
    sm = 0.5 * (s0 + s1)
    cell = None if pf is None else pf.cell(sm)
    front_best, _ = piece_max(_pw(pf, s0, cell), _pw(pf, sm, cell), _pw(pf, s1, cell))
    y_top = np.maximum(fr.upper(s0), fr.upper(s1))
    rear_best = _best_upto(pr, y_top)
    return np.max(front_best + rear_best, axis=1)


# ---------------------------------------------------------------------------
# Certifying a finished table
# ---------------------------------------------------------------------------


def table_stored_power_w(problem, regen_front_n, regen_rear_n, speed_mps, soc) -> np.ndarray:
    """Stored power [W] of per-axle regen forces [N] at speeds [m/s] and SoC [-] (the simulator's power model)."""
    from blendopt.physics import powertrain as ptm

    pt = problem.powertrain
    if pt is None:
        return np.zeros(np.shape(regen_front_n))
    bus = -(ptm.axle_electrical_power_w(pt, "front", -np.asarray(regen_front_n, float), speed_mps)
            + ptm.axle_electrical_power_w(pt, "rear", -np.asarray(regen_rear_n, float), speed_mps))
    return stored_power_w(problem.battery, soc, bus)


def gap_tolerance_w(upper_w, tol_w: float, tol_rel: float):
    """The certificate tolerance max(tol_w, tol_rel * bound) [W]."""
    return np.maximum(tol_w, tol_rel * np.abs(np.nan_to_num(upper_w)))


def quadratic_coefficients(h0, hm, h1):
    """(B, A) of the quadratic through three values (re-exported for the tests)."""
    return quadratic(h0, hm, h1)


@dataclass(frozen=True, slots=True, eq=False)
class TableCertificate:
    """A finished table certified again from its own values, cell by cell (C order).

    ``stored_w`` the stored power of the cell's forces (the simulator's power
    model) [W]; ``upper_w`` the independent bound at the cell's operating point
    (with the table's back-off margins, NaN where the cell is infeasible);
    ``gap_w`` = upper - stored; ``certified`` where the gap is within
    tolerance; ``above_bound`` where a cell claims more than the bound allows
    (impossible for a correct table: its forces break a rule); ``mismatch``
    where the table's recorded stored power or gap differs from the recomputed
    one by more than the tolerance; ``feasibility_mismatch`` where the table's
    feasible flag differs from the certificate's.
    """

    stored_w: np.ndarray
    upper_w: np.ndarray
    gap_w: np.ndarray
    certified: np.ndarray
    above_bound: np.ndarray
    mismatch: np.ndarray
    feasibility_mismatch: np.ndarray

    def summary(self) -> dict:
        """Counts of every flag and the worst gap [W]."""
        return {"cells": int(self.gap_w.size), "certified": int(self.certified.sum()),
                "uncertified": int((np.isfinite(self.upper_w) & ~self.certified).sum()),
                "above_bound": int(self.above_bound.sum()), "mismatch": int(self.mismatch.sum()),
                "feasibility_mismatch": int(self.feasibility_mismatch.sum()),
                "worst_gap_w": float(np.nanmax(self.gap_w, initial=0.0)) if np.isfinite(self.gap_w).any() else 0.0}

    @property
    def ok(self) -> bool:
        """Every feasible cell certified, none above its bound, records consistent."""
        feasible = np.isfinite(self.upper_w)
        return bool(np.all(self.certified[feasible]) and not self.above_bound.any() and not self.mismatch.any()
                    and not self.feasibility_mismatch.any())


def table_spec_and_points(table, spec=None):
    """A finished table's design spec (from ``meta['design']`` unless given) and its grid points in C order.

    Parameters
    ----------
    table : LookupTable
        A designed table.
    spec : DesignSpec, optional
        Overrides the spec recorded in the table's meta.

    Returns
    -------
    (DesignSpec, (decel_g, speed_mps, soc, mu))
        The robust table's points take the spec's design grip ``robust_min_mu``.
    """
    from blendopt.design.reduce import DesignSpec
    from blendopt.units import KMH_PER_MPS

    if spec is None:
        spec = DesignSpec.from_meta(table.meta)
    grids = np.meshgrid(*(a.values for a in table.axes), indexing="ij")
    names = table.axis_names
    z, v, s = grids[0].ravel(), grids[1].ravel() / KMH_PER_MPS, grids[2].ravel()
    mu = grids[names.index("mu")].ravel() if "mu" in names else np.full(z.size, spec.robust_min_mu)
    return spec, (z, v, s, mu)


def table_lateral_g(table) -> np.ndarray:
    """The lateral acceleration [g] of every cell of a finished table in C order (zeros without that axis)."""
    names = table.axis_names
    if "lateral_g" not in names:
        return np.zeros(int(np.prod(table.values.shape[:-1])))
    grids = np.meshgrid(*(a.values for a in table.axes), indexing="ij")
    return grids[names.index("lateral_g")].ravel()


def certify_table(problem, table, spec=None, tightening=None) -> TableCertificate:
    """Certify a finished table again from its values alone (catches a corrupted or stale table).

    The cells' operating points are reduced again, bounded by
    :func:`certify_points` (independent of the NLP) and compared with the stored
    power of the forces in the table. ``spec`` defaults to the table's
    ``meta['design']``; ``tightening`` to the back-off margins recorded in its meta.
    """
    from blendopt.design.reduce import reduce_points, tightening_from_meta

    meta = table.meta
    spec, (z, v, s, mu) = table_spec_and_points(table, spec)
    n = z.size
    units = len(unit_infos(problem))
    if tightening is None:
        tightening = tightening_from_meta(meta, n, units)
    red = reduce_points(problem, spec, z, v, s, mu, tightening, table_lateral_g(table))
    cert = certify_points(problem, red)
    vals = table.values.reshape(n, -1)
    rf = vals[:, table.output_index("regen_front_n")]
    rr = vals[:, table.output_index("regen_rear_n")]
    stored = table_stored_power_w(problem, rf, rr, v, s)
    feasible = cert.feasible
    upper = np.where(feasible, cert.upper_w, np.nan)
    gap = upper - stored
    tol = gap_tolerance_w(upper, spec.gap_tol_w, spec.gap_tol_rel)
    certified = feasible & (gap <= tol)
    above = feasible & (gap < -tol)
    rec_stored = np.asarray(table.stored_power_w, float).ravel()
    rec_gap = np.asarray(table.gap_w, float).ravel()
    with np.errstate(invalid="ignore"):
        mismatch = feasible & ((np.abs(rec_stored - stored) > tol) | ~(np.abs(rec_gap - gap) <= tol))
    feas_mismatch = np.asarray(table.feasible, bool).ravel() != feasible
    # infeasible cells must hold no regen
    mismatch |= ~feasible & ((np.abs(rf) > 1e-9) | (np.abs(rr) > 1e-9))
    return TableCertificate(stored, upper, gap, certified, above, mismatch, feas_mismatch)
