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


HELPERS = {"_interp_at": _interp_at, "interp_uniform": interp_uniform, "interp_sorted": interp_sorted}

__all__ = ["HELPERS", "grip_layer", "interp_sorted", "interp_uniform", "pedal_compensation"]
