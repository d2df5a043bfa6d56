"""The fast path: closed-form optima where the problem's structure is proved at run time.

Premise (checked per point, on every piece of the efficiency map the point can
reach): no axle has more than one drive unit, and each motor's DC power never
falls as its regen force grows (the derivative of each quadratic piece is >= 0
at both of its ends, so on the whole piece; in closed form,
:meth:`~blendopt.design.power.RegenPower.monotone_upto`). Then:

* one regen variable (one drive unit on the car): stored power rises with the
  regen force, so the optimum is the smallest active upper bound: the motor
  envelope, the total-regen cap, the axle rules (series: the front force limit
  for a front motor, the rear's for a rear motor; parallel: the K_b friction
  line's band), and, where the battery binds, the force whose DC power is the
  battery's limit (the exact root on the power's quadratic pieces,
  :func:`~blendopt.design.power.scale_to_limit`);
* one motor on each axle: the optimum lies on the regen polygon's upper
  frontier, where the certificate's piecewise-quadratic search
  (:mod:`blendopt.design.certify`) is exact; the fast path takes its point.

Points where the premise fails go to the NLP. The friction split then follows
the secondary objective in closed form: the front force closest to the ideal
split inside the band of every rule (series; parallel friction sits on the K_b
line), which never changes the stored power.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from blendopt.design.certify import Certificate, axle_units
from blendopt.design.power import RegenPower, scale_to_limit
from blendopt.design.reduce import Reduced, unit_infos


@dataclass(frozen=True, slots=True, eq=False)
class FastResult:
    """Fast-path regen per unit (U, N) [N], where the premise holds, and where the point is feasible."""

    regen_n: np.ndarray
    applies: np.ndarray
    feasible: np.ndarray


def monotone_upto(problem, info, r_max, v) -> np.ndarray:
    """Per point: the unit's DC power is nondecreasing in regen force on [0, r_max] [N] at speed v [m/s]."""
    return RegenPower.build(problem, info, v).monotone_upto(r_max)


def single_unit_bounds(red: Reduced, axle: str, cap_n):
    """(lowest, highest) regen force [N] of a car's one drive unit on ``axle`` (before the battery)."""
    F, lo, hi = red.demand_n, red.f1_lo_n, red.f1_hi_n
    top = np.minimum(np.minimum(cap_n, red.fade_cap_n), F)
    if red.architecture == "series":
        bound = hi if axle == "front" else F - lo
        return np.zeros_like(F), np.minimum(top, bound)
    phi = red.front_share
    if axle == "front":  # F1 = phi F + (1 - phi) r
        r_lo, r_hi = (lo - phi * F) / (1 - phi), (hi - phi * F) / (1 - phi)
    else:  # F1 = phi (F - r)
        r_lo, r_hi = F - hi / phi, F - lo / phi
    return np.maximum(r_lo, 0.0), np.minimum(r_hi, top)


def fast_path(problem, red: Reduced, cert: Certificate) -> FastResult:
    """Closed-form regen per unit where the premise holds (see the module docstring)."""
    n = red.size
    infos = unit_infos(problem)
    regen = np.zeros((len(infos), n))
    front, rear, supported = axle_units(problem)
    if not infos or not supported:
        return FastResult(regen, np.zeros(n, bool), red.axles_feasible.copy())
    v = red.speed_mps
    if len(infos) == 1:
        info = infos[0]
        r_lo, r_hi = single_unit_bounds(red, info.axle, red.cap_n[info.index])
        tol = 1e-9 * np.maximum(red.demand_n, 1.0)
        feasible = red.axles_feasible & (r_lo <= r_hi + tol)
        r_hi = np.maximum(r_hi, r_lo)
        pw = RegenPower.build(problem, info, v)
        applies = pw.monotone_upto(r_hi)
        p_max = red.battery_w
        p_hi = pw.power(r_hi)
        p_lo = pw.power(r_lo)
        feasible &= p_lo <= p_max * (1 + 1e-12) + 1e-9
        binding = feasible & (p_hi > p_max)
        r = r_hi.copy()
        if np.any(binding):  # the first force whose DC power reaches the battery's limit (exact root)
            idx = np.nonzero(binding)[0]
            a = scale_to_limit([(pw.take(idx), r_lo[idx], r_hi[idx])], p_max[idx])
            r[idx] = r_lo[idx] + a * (r_hi[idx] - r_lo[idx])
        regen[info.index] = np.where(feasible, r, 0.0)
        return FastResult(regen, applies & feasible, feasible)
    # one motor per axle: the certificate's frontier search is exact where both powers rise with force
    applies = np.ones(n, dtype=bool)
    for info in (front, rear):
        if info is not None:
            applies &= RegenPower.build(problem, info, v).monotone_upto(red.cap_n[info.index])
    feasible = cert.feasible
    return FastResult(np.where(feasible, cert.regen_n, 0.0), applies & cert.exact & feasible, feasible)


def friction_split(red: Reduced, problem, regen_n):
    """(friction_front, friction_rear, regen_front, regen_rear) [N] for regen per unit (U, N).

    Series: the front force nearest the ideal split within
    [max(F1_min, front regen), min(F1_max, F - rear regen)]; parallel: the
    remaining force on the K_b line.
    """
    infos = unit_infos(problem)
    n = red.size
    rf = np.zeros(n)
    rr = np.zeros(n)
    for info in infos:
        if info.axle == "front":
            rf = rf + regen_n[info.index]
        else:
            rr = rr + regen_n[info.index]
    F = red.demand_n
    if red.architecture == "series":
        lo = np.maximum(red.f1_lo_n, rf)
        hi = np.maximum(np.minimum(red.f1_hi_n, F - rr), lo)
        f1 = np.clip(red.f1_target_n, lo, hi)
        return np.maximum(f1 - rf, 0.0), np.maximum(F - f1 - rr, 0.0), rf, rr
    friction = np.maximum(F - rf - rr, 0.0)
    return red.front_share * friction, (1.0 - red.front_share) * friction, rf, rr
