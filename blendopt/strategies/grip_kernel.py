"""The ABS/EBD layer on floats (:func:`blendopt.strategies.base.enforce_grip`), compiled with numba.

The numpy function stays the reference and the path without numba; this loop
is the same formulas in the same order, used for the simulator's 1-D arrays of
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


__all__ = ["grip_layer"]
