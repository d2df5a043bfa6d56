"""Strategy loops on floats, compiled with numba (:func:`blendopt.jit.compile_kernel`).

- :func:`grip_layer`: the ABS/EBD layer (:func:`blendopt.strategies.base.enforce_grip`);
- :func:`pedal_compensation`: the parallel systems' extra pedal
  (:meth:`blendopt.strategies.parallel.ReferenceParallel.pedal_compensation_g`), with
  ``np.interp``'s arithmetic.

The numpy functions stay the reference and the path without numba; these loops
are the same formulas in the same order, used for the simulator's 1-D arrays of
braking points; tests check both agree (tests/unit/test_kernels_trace.py).
"""

from __future__ import annotations

import math

from blendopt import jit


def grip_layer(demand, met, unmet, lim1, lim2, ff, fr, rf, rr, off, orr, orf, orrr, grip, unmet_out):
    """:func:`blendopt.strategies.base.enforce_grip` on 1-D arrays, the same formulas in the same order.

    Inputs: demand, grip-met demand and its shortfall, each axle's grip mu F_z [N], and the strategy's
    friction front, rear and regen front, rear [N]. Outputs (in place): the four forces after the
    layer, whether it acted, and the shortfall (zero everywhere when no point needs the layer, as
    the reference returns).
    """
    n = demand.shape[0]
    acted = False
    for k in range(n):
        tol = 1e-9 * max(demand[k], 1.0)
        short = unmet[k] > tol
        if short or ff[k] + rf[k] > lim1[k] + tol or fr[k] + rr[k] > lim2[k] + tol:
            acted = True
            break
    if not acted:
        for k in range(n):
            off[k], orr[k], orf[k], orrr[k] = ff[k], fr[k], rf[k], rr[k]
            grip[k] = False
            unmet_out[k] = 0.0
        return
    for k in range(n):
        tol = 1e-9 * max(demand[k], 1.0)
        f1 = ff[k] + rf[k]
        f2 = fr[k] + rr[k]
        l1, l2 = lim1[k], lim2[k]
        short = unmet[k] > tol
        over1 = (f1 > l1 + tol) or short
        over2 = (f2 > l2 + tol) or short
        new1 = min(f1, l1)
        new2 = min(f2, l2)
        new1, new2 = new1 + min(f2 - new2, l1 - new1), new2 + min(f1 - new1, l2 - new2)
        if short:
            total = l1 + l2
            new1 = l1 * (met[k] / total if total > 0 else 0.0)
            new2 = met[k] - new1
        new1 = max(new1, 0.0)
        new2 = max(new2, 0.0)
        regen1 = 0.0 if over1 else min(rf[k], new1)
        regen2 = 0.0 if over2 else min(rr[k], new2)
        off[k], orr[k], orf[k], orrr[k] = new1 - regen1, new2 - regen2, regen1, regen2
        grip[k] = over1 or over2
        unmet_out[k] = unmet[k]



@jit.inline
def _interp_at(x, j, xp, fp):
    # np.interp's value at x once the bracket j (xp[j] <= x < xp[j + 1], or the last node) is known
    n = xp.shape[0]
    if j == n - 1 or xp[j] == x:
        return fp[j]
    slope = (fp[j + 1] - fp[j]) / (xp[j + 1] - xp[j])
    r = slope * (x - xp[j]) + fp[j]
    if r != r:  # as numpy: from the right node, then the flat value
        r = slope * (x - xp[j + 1]) + fp[j + 1]
        if r != r and fp[j] == fp[j + 1]:
            r = fp[j]
    return r


@jit.inline
def interp_uniform(x, xp, fp):
    """``np.interp(x, xp, fp)`` for one x on an evenly spaced, increasing ``xp`` (np.linspace), no bisection."""
    n = xp.shape[0]
    if x != x:
        return x
    if x < xp[0]:
        return fp[0]
    if x > xp[n - 1]:
        return fp[n - 1]
    j = int((x - xp[0]) / (xp[n - 1] - xp[0]) * (n - 1))
    j = min(max(j, 0), n - 1)
    while j > 0 and xp[j] > x:
        j -= 1
    while j < n - 1 and xp[j + 1] <= x:
        j += 1
    return _interp_at(x, j, xp, fp)


@jit.inline
def interp_sorted(x, xp, fp, start):
    """``np.interp(x, xp[start:], fp[start:])`` for one x on an increasing ``xp``, by bisection."""
    n = xp.shape[0]
    if x != x:
        return x
    if x < xp[start]:
        return fp[start]
    if x > xp[n - 1]:
        return fp[n - 1]
    lo, hi = start, n - 1  # xp[lo] <= x, and x < xp[hi] unless x is the last node
    if x == xp[n - 1]:
        return fp[n - 1]
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if xp[mid] <= x:
            lo = mid
        else:
            hi = mid
    return _interp_at(x, lo, xp, fp)


def pedal_compensation(z, need, grid, fmap, start, out):
    """Extra pedal [g] at pedal rates ``z`` [g] for friction forces ``need`` [N] (fills ``out``).

    The blending map's friction at z (``np.interp(z, grid, fmap)``); where the friction needed exceeds
    it, the pedal rate whose map friction it is (the map inverted from node ``start``, where it starts to
    rise) less z, at least 0.
    """
    for k in range(z.shape[0]):
        scheduled = interp_uniform(z[k], grid, fmap)
        if need[k] > scheduled * (1 + 1e-9) + 1e-6:
            out[k] = max(interp_sorted(need[k], fmap, grid, start) - z[k], 0.0)
        else:
            out[k] = 0.0


# --------------------------------------------------------------------------------------------------
# the heuristics' own splits (each strategy's ``_split``) at the simulator's braking points
#
# One signature: demand d [N], braking rate z = d/(m g) [-], grip mu [-], the points' ideal front share
# [-] and axle loads F_z1, F_z2 [N] (braking_loads), the regen capacities [N], the strategy's parameter
# vector, and the four output forces (friction front, rear, regen front, rear) [N].


@jit.inline
def _series_forces(j, d, target, cf, cr, ff, fr, rf, rr):
    # SeriesIdeal._split from the target front force: regen first on each axle, friction makes up the rest
    f1 = min(max(target, 0.0), d)
    f2 = d - f1
    r1 = min(max(cf, 0.0), f1)
    r2 = min(max(cr, 0.0), f2)
    ff[j], fr[j], rf[j], rr[j] = f1 - r1, f2 - r2, r1, r2


def split_friction(d, z, mu, ideal, fz1, fz2, cap_f, cap_r, p, ff, fr, rf, rr):
    """FrictionOnly: the demand on the K_b line. p: front share."""
    share = p[0]
    for j in range(d.shape[0]):
        ff[j], fr[j], rf[j], rr[j] = d[j] * share, d[j] * (1.0 - share), 0.0, 0.0


@jit.inline
def _parallel_forces(j, d, regen, share, front_axle, ff, fr, rf, rr):
    # ReferenceParallel._split: regen on its axle, the rest on the K_b line
    rest = d - regen
    ff[j], fr[j] = rest * share, rest * (1.0 - share)
    if front_axle:
        rf[j], rr[j] = regen, 0.0
    else:
        rf[j], rr[j] = 0.0, regen


def _ramp(z, zero_at, hold_until):
    return min(max((zero_at - z) / (zero_at - hold_until), 0.0), 1.0)


def split_parallel(d, z, mu, ideal, fz1, fz2, cap_f, cap_r, p, ff, fr, rf, rr):
    """ReferenceParallel. p: front share, regen on the front (1) or rear (0), friction gain [-], W [N],
    regen alone below [g], ramped to zero from hold_until to zero_at [g], fade cap [N]."""
    share, front_axle, gain, w, only_below, zero_at, hold_until, fade = (p[0], p[1] > 0.5, p[2], p[3], p[4], p[5],
                                                                        p[6], p[7])
    for j in range(d.shape[0]):
        zj = z[j]
        hydraulic = gain * w * max(zj - only_below, 0.0)
        scheduled = max(min(d[j] - hydraulic, fade * _ramp(zj, zero_at, hold_until)), 0.0)
        cap = cap_f[j] if front_axle else cap_r[j]
        _parallel_forces(j, d[j], min(scheduled, max(cap, 0.0)), share, front_axle, ff, fr, rf, rr)


def split_parallel_basic(d, z, mu, ideal, fz1, fz2, cap_f, cap_r, p, ff, fr, rf, rr):
    """BasicParallel. p: front share, regen on the front (1) or rear (0), regen share [-], zero_at,
    hold_until [g], fade cap [N]."""
    share, front_axle, regen_share, zero_at, hold_until, fade = p[0], p[1] > 0.5, p[2], p[3], p[4], p[5]
    for j in range(d.shape[0]):
        scheduled = max(min(regen_share * d[j], fade * _ramp(z[j], zero_at, hold_until)), 0.0)
        cap = cap_f[j] if front_axle else cap_r[j]
        _parallel_forces(j, d[j], min(scheduled, max(cap, 0.0)), share, front_axle, ff, fr, rf, rr)


def split_series_ideal(d, z, mu, ideal, fz1, fz2, cap_f, cap_r, p, ff, fr, rf, rr):
    """SeriesIdeal: the ideal front share of the demand. p: unused."""
    for j in range(d.shape[0]):
        _series_forces(j, d[j], d[j] * ideal[j], cap_f[j], cap_r[j], ff, fr, rf, rr)


def split_series_fwd(d, z, mu, ideal, fz1, fz2, cap_f, cap_r, p, ff, fr, rf, rr):
    """SeriesFwd. p: driven axle (0: both, the ideal split; 1: front; 2: rear), threshold [g], blend band [g]."""
    mode, thr, band = p[0], p[1], p[2]
    for j in range(d.shape[0]):
        target = d[j] * ideal[j]
        if mode > 0.5:
            zj = z[j]
            if band <= 0:
                w = 1.0 if zj <= thr * (1 + 1e-9) else 0.0
            else:
                w = min(max((thr + band - zj) / band, 0.0), 1.0)
            alone = d[j] if mode < 1.5 else 0.0
            target = w * alone + (1.0 - w) * target
        _series_forces(j, d[j], target, cap_f[j], cap_r[j], ff, fr, rf, rr)


def split_series_max_regen(d, z, mu, ideal, fz1, fz2, cap_f, cap_r, p, ff, fr, rf, rr):
    """SeriesMaxRegen: the front force that recovers the most between the ideal and the R13H lines, within
    grip. p: W [N], b, h, l [m], R13H k0, c0, c1, k_lo, k_hi."""
    w, b, h, l, k0, c0, c1, klo, khi = p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[7], p[8]
    z_hi = c0 + c1 * (khi - k0)
    for j in range(d.shape[0]):
        dj, zj, mj = d[j], z[j], mu[j]
        ideal_f = dj * ideal[j]
        n1 = w * (b + zj * h) / l
        if zj <= z_hi:
            k_allowed = max(k0 + (zj - c0) / c1, klo) * (1.0 - 1e-9)
        else:
            k_allowed = math.inf
        stability = dj * n1 / w
        hi = min(min(k_allowed * n1, mj * fz1[j]), dj)
        lo = max(max(ideal_f, stability), dj - mj * fz2[j])
        hi = max(hi, lo)
        c_1 = max(cap_f[j], 0.0)
        c_2 = max(cap_r[j], 0.0)
        a = min(c_1, dj - c_2)
        bb = max(c_1, dj - c_2)
        target = min(max(min(max(ideal_f, a), bb), lo), hi)
        _series_forces(j, dj, target, cap_f[j], cap_r[j], ff, fr, rf, rr)


SPLITS = (split_friction, split_parallel, split_parallel_basic, split_series_ideal, split_series_fwd,
          split_series_max_regen)  # the loops split_any selects by their index here


def split_kind(kernel) -> int:
    """The index of a split loop in :data:`SPLITS` (-1: not one of them)."""
    for k, f in enumerate(SPLITS):
        if f is kernel:
            return k
    return -1


def split_any(kind, d, z, mu, ideal, fz1, fz2, cap_f, cap_r, p, ff, fr, rf, rr):
    """The split loop ``SPLITS[kind]`` (one compiled function for a chain that runs any of them)."""
    if kind == 0:
        split_friction(d, z, mu, ideal, fz1, fz2, cap_f, cap_r, p, ff, fr, rf, rr)
    elif kind == 1:
        split_parallel(d, z, mu, ideal, fz1, fz2, cap_f, cap_r, p, ff, fr, rf, rr)
    elif kind == 2:
        split_parallel_basic(d, z, mu, ideal, fz1, fz2, cap_f, cap_r, p, ff, fr, rf, rr)
    elif kind == 3:
        split_series_ideal(d, z, mu, ideal, fz1, fz2, cap_f, cap_r, p, ff, fr, rf, rr)
    elif kind == 4:
        split_series_fwd(d, z, mu, ideal, fz1, fz2, cap_f, cap_r, p, ff, fr, rf, rr)
    else:
        split_series_max_regen(d, z, mu, ideal, fz1, fz2, cap_f, cap_r, p, ff, fr, rf, rr)


HELPERS = {"_interp_at": _interp_at, "interp_uniform": interp_uniform, "interp_sorted": interp_sorted,
           "_series_forces": _series_forces, "_parallel_forces": _parallel_forces, "_ramp": _ramp}
# what a chain compiled elsewhere calls (blendopt.sim.trace_kernels.braking_run), after the helpers above
CHAIN = {**HELPERS, **{f.__name__: f for f in SPLITS}, "split_any": split_any, "grip_layer": grip_layer,
         "pedal_compensation": pedal_compensation}

__all__ = ["CHAIN", "HELPERS", "SPLITS", "grip_layer", "interp_sorted", "interp_uniform", "pedal_compensation", "split_friction",
           "split_parallel", "split_parallel_basic", "split_series_fwd", "split_series_ideal",
           "split_any", "split_kind", "split_series_max_regen"]
