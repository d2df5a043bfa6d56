"""A backward run's trace on floats, compiled with numba (via blendopt.sim.kernels).

- :func:`unit_power`: a drive unit's DC power through its efficiency map;
- :func:`braking_trace`: the braking points onto the trace, with grip, R13H and stability flags;
- :func:`trace_sums`: the sums the KPIs need, in one pass;
- :func:`backward_run`: everything after the strategy's split, chained;
- :func:`braking_run`: a heuristic's split, the ABS/EBD layer and the pedal compensation, then
  :func:`backward_run` (a whole backward run after the motion's preparation).

Plain loops: the undecorated functions are the references, and the numpy functions they stand in for
stay the simulator's path without numba; tests check they agree.
"""

from __future__ import annotations

import math

import numpy as np

from blendopt import jit
from blendopt.sim.battery_kernels import battery_inputs, battery_outputs, battery_recursion
from blendopt.strategies.kernels import grip_layer, pedal_compensation, split_any

# --------------------------------------------------------------------------------------------------
# motor DC power through the efficiency map (blendopt.physics.powertrain.unit_electrical_power_w on floats)


@jit.inline
def _axis_index(axis, x):
    # left node of x on a strictly increasing axis (x already clamped to it), as _bracket in powertrain
    n = axis.shape[0]
    lo, hi = 0, n
    while lo < hi:  # number of nodes <= x (searchsorted side="right")
        mid = (lo + hi) // 2
        if axis[mid] <= x:
            lo = mid + 1
        else:
            hi = mid
    i = lo - 1
    if i < 0:
        i = 0
    if i > n - 2:
        i = n - 2
    return i


@jit.inline
def _axis_walk(axis, x, i):
    # _axis_index(axis, x), walked from cell i: the cell [axis[i], axis[i + 1]) holding x, the first or the
    # last cell beyond the ends (x is clamped to the axis: then its end node's cell)
    n = axis.shape[0]
    while i > 0 and axis[i] > x:
        i -= 1
    while i < n - 2 and axis[i + 1] <= x:
        i += 1
    return i


def _unit_constants(pars, speed_axis, torque_axis):
    # a unit's constants for _unit_power_at: motor rpm per m/s, wheel torque per tyre force, motor torque per
    # wheel torque in traction (losses on the motor side) and in regeneration (on the wheel side), the count,
    # the map's ends and its cells' reciprocal widths (the divisions by constants as products with their
    # reciprocals, each within an ulp of the quotient: a division costs a point as much as the rest of it)
    r, count, gear, eta_t = pars[0], pars[1], pars[2], pars[3]
    ns, nt = speed_axis.shape[0], torque_axis.shape[0]
    inv_ds, inv_dt = np.empty(ns - 1), np.empty(nt - 1)
    for q in range(ns - 1):
        inv_ds[q] = 1.0 / (speed_axis[q + 1] - speed_axis[q])
    for q in range(nt - 1):
        inv_dt[q] = 1.0 / (torque_axis[q + 1] - torque_axis[q])
    return (gear * (60.0 / (2.0 * math.pi)) / r, r / count, 1.0 / (gear * eta_t), eta_t / gear, count,
            speed_axis[0], speed_axis[ns - 1], torque_axis[0], torque_axis[nt - 1], inv_ds, inv_dt)


@jit.inline
def _unit_power_at(f, v, c, speed_axis, torque_axis, eta, i, j):
    # (DC power [W] at tyre force f [N] and vehicle speed v [m/s], the map cells i, j walked from the last)
    rpm_per_mps, torque_per_n, motor_traction, motor_regen, count, s0, s1, t0, t1, inv_ds, inv_dt = c
    n_rpm = v * rpm_per_mps
    wheel_torque = f * torque_per_n
    if f >= 0:
        torque = wheel_torque * motor_traction
    else:
        torque = wheel_torque * motor_regen
    p_mech = torque * (n_rpm * (2.0 * math.pi / 60.0))
    x = abs(n_rpm)
    x = min(max(x, s0), s1)
    y = min(max(torque, t0), t1)
    i = _axis_walk(speed_axis, x, i)
    j = _axis_walk(torque_axis, y, j)
    wi = (x - speed_axis[i]) * inv_ds[i]
    wj = (y - torque_axis[j]) * inv_dt[j]
    e = ((1 - wi) * ((1 - wj) * eta[i, j] + wj * eta[i, j + 1])
         + wi * ((1 - wj) * eta[i + 1, j] + wj * eta[i + 1, j + 1]))
    if p_mech >= 0.0:
        return count * (p_mech / e), i, j
    return count * (p_mech * e), i, j


def unit_power(force, speed, pars, speed_axis, torque_axis, eta, out):
    """DC power [W] of one drive unit for signed tyre forces [N] at vehicle speeds [m/s] (fills ``out``).

    The same formulas as
    :func:`blendopt.physics.powertrain.unit_electrical_power_w` (divisions by constants as products with
    their reciprocals, each within an ulp, so the power within a few ulps of it): motor speed and
    torque through the gear (its losses on the motor side in traction, on the
    wheel side in regeneration), the efficiency bilinear on the map's grid with
    the inputs clamped to its edges, P_m/eta in traction and P_m eta in
    regeneration, times the number of motors.

    Parameters
    ----------
    force, speed : ndarray
        Tyre force of the unit's axle, traction > 0 [N], and vehicle speed [m/s].
    pars : ndarray
        Wheel radius [m], motor count, gear ratio, transmission efficiency [-].
    speed_axis, torque_axis, eta : ndarray
        The efficiency map: speeds [rpm], signed torques [N m], efficiency [-] per (speed, torque).
    out : ndarray
        DC power [W], negative in regeneration.
    """
    c = _unit_constants(pars, speed_axis, torque_axis)
    i = j = 0  # map cells, walked from the last point's (a trace's points are mostly close)
    for k in range(force.shape[0]):
        out[k], i, j = _unit_power_at(force[k], speed[k], c, speed_axis, torque_axis, eta, i, j)


def unit_parameters(unit, wheel_radius_m: float) -> np.ndarray:
    """Parameter vector of a drive unit for :func:`unit_power`."""
    return np.array([wheel_radius_m, unit.count, unit.gear_ratio, unit.transmission_efficiency], dtype=float)


def braking_trace_parameters(model, regulation, stability_range_g) -> np.ndarray:
    """Parameter vector of a car in its load state, its R13H and a strategy's stability range for
    :func:`braking_trace`."""
    env, aero, reg = model.environment, model.vehicle.aero, regulation
    lo, hi = (-math.inf, math.inf) if stability_range_g is None else stability_range_g
    return np.array([model.weight_n, model.mass_kg, model.g, model.a_m, model.b_m, model.h_m, model.l_m,
                     0.5 * env.air_density_kgpm3, aero.drag_coefficient, aero.frontal_area_m2, aero.drag_height_m,
                     aero.downforce_area_m2, aero.downforce_front_share, *reg.stability_decel_range_g,
                     *reg.min_rate_k_range, reg.min_rate_k_offset, reg.min_rate_intercept, reg.min_rate_slope,
                     lo, hi], dtype=float)


# --------------------------------------------------------------------------------------------------
# KPI sums of a trace (blendopt.sim.simulate.kpis; its numpy path is the reference)

N_SUMS = 21  # length of trace_sums' ``out``


def trace_sums(dt, vm, v, wheel_force, traction, delivered, ff, fr, rf, rr, unmet_b, p_batt, pedal, grip, ece,
               stab, unmet_tr, empty, mass, out, counts, brakes_only=False):
    """The sums over a trace's intervals its KPIs need, in one pass (fills ``out`` and ``counts``).

    ``out``: [0-7] integrals of F v dt [J] of the braking work max(-F_wheel, 0), the traction, the four
    brakes (friction front, rear, regen front, rear), the unmet traction (demanded less delivered) and
    the unmet braking; [8, 9] of max(-P, 0) dt and max(P, 0) dt of the battery power [J]; [10] distance
    [m]; [11] kinetic energy lost while braking, 1/2 m (v_k^2 - v_k+1^2) over braking intervals [J];
    [12-16] time [s] with the grip, ECE, stability, unmet-traction flags and unmet braking above 1e-9 N;
    [17] largest pedal compensation [g]; [18] its sum over braking intervals; [19] their number;
    [20] distance before the first empty-battery interval [m]. ``counts``: rising edges of the grip, ECE
    and stability flags; [3] the first empty-battery interval (-1: none).

    ``brakes_only``: the caller knows the brakes' forces, the unmet braking, the flags and the pedal
    compensation are zero (False) where the wheel force is not negative, as the simulator writes them;
    the loop then sums them over the braking intervals only (the same sums, without the exact zeros).
    Otherwise (any trace, :func:`blendopt.sim.kpis.kpis`) over every interval.
    """
    n = dt.shape[0]
    # local accumulators (a store to ``out`` in every interval would chain the loop through memory)
    brake_work = kinetic = pedal_sum = n_braking = 0.0
    trac = e_ff = e_fr = e_rf = e_rr = unmet_tr_e = unmet_b_e = 0.0
    e_in = e_out = dist = dist_empty = 0.0
    t_grip = t_ece = t_stab = t_unmet_tr = t_unmet_b = 0.0
    c_grip = c_ece = c_stab = 0
    first_empty = -1
    prev_g, prev_e, prev_s = False, False, False
    pmax = -math.inf
    for k in range(n):
        d = dt[k]
        vdt = vm[k] * d
        f = wheel_force[k]
        trac += traction[k] * vdt
        unmet_tr_e += (traction[k] - delivered[k]) * vdt
        p = p_batt[k]
        if p < 0.0:
            e_in += -p * d
        else:
            e_out += p * d
        if first_empty < 0:
            if empty[k]:
                first_empty = k
                dist_empty = dist
        dist += vdt
        if unmet_tr[k]:
            t_unmet_tr += d
        braking = f < 0.0
        if braking:
            brake_work += -f * vdt
            kinetic += 0.5 * mass * (v[k] * v[k] - v[k + 1] * v[k + 1])
            pedal_sum += pedal[k]
            n_braking += 1.0
        if braking or not brakes_only:
            e_ff += ff[k] * vdt
            e_fr += fr[k] * vdt
            e_rf += rf[k] * vdt
            e_rr += rr[k] * vdt
            unmet_b_e += unmet_b[k] * vdt
            g, e, s = grip[k], ece[k], stab[k]
            if g:
                t_grip += d
                if not prev_g:
                    c_grip += 1
            if e:
                t_ece += d
                if not prev_e:
                    c_ece += 1
            if s:
                t_stab += d
                if not prev_s:
                    c_stab += 1
            prev_g, prev_e, prev_s = g, e, s
            if unmet_b[k] > 1e-9:
                t_unmet_b += d
            if pedal[k] > pmax:
                pmax = pedal[k]
        else:
            prev_g, prev_e, prev_s = False, False, False
            if pmax < 0.0:
                pmax = 0.0
    out[0], out[1], out[2], out[3], out[4], out[5], out[6], out[7] = (brake_work, trac, e_ff, e_fr, e_rf, e_rr,
                                                                      unmet_tr_e, unmet_b_e)
    out[8], out[9], out[10], out[11] = e_in, e_out, dist, kinetic
    out[12], out[13], out[14], out[15], out[16] = t_grip, t_ece, t_stab, t_unmet_tr, t_unmet_b
    out[17] = pmax if n > 0 else 0.0
    out[18], out[19], out[20] = pedal_sum, n_braking, dist_empty
    counts[0], counts[1], counts[2], counts[3] = c_grip, c_ece, c_stab, first_empty


# --------------------------------------------------------------------------------------------------
# a backward run's braking points onto its trace, with their flags (blendopt.sim.simulate.evaluate_motion)


def braking_trace(idx, ffb, frb, rfb, rrb, unmet_b, grip_b, road_b, vb, cos_b, sin_b, pars, ff, fr, rf, rr, unmet,
                  flags):
    """Scatter the braking points' forces onto the trace and flag grip, ECE R13H and stability (in place).

    The same formulas as the numpy reference in
    :func:`blendopt.sim.simulate._braking_flags_numpy` (divisions by constants as products with their
    reciprocals): R13H in the regulation's frame
    (:func:`blendopt.physics.braking.ece_utilisation`, Annex 5 loads at the brakes' rate
    z = (T1 + T2)/(m g)), its stability and minimum-rate rules with a 1e-6 tolerance
    (:func:`~blendopt.physics.braking.ece_violations`), and the stability flag from the
    adhesion utilisation with the loads at the deceleration the forces produce
    (:meth:`blendopt.physics.vehicle.VehicleModel.axle_loads_n`), in the strategy's own
    range of braking rates. A flag is raised only where the brakes act (T1 + T2 > 1 N).

    Parameters
    ----------
    idx : ndarray of int
        Interval index of each braking point.
    ffb, frb, rfb, rrb, unmet_b : ndarray
        Friction front, rear, regen front, rear and unmet braking force [N] at the braking points.
    grip_b : ndarray of bool
        Whether the ABS/EBD layer limited the point.
    road_b, vb, cos_b, sin_b : ndarray
        Road load [N], speed [m/s] and the grade's cosine and sine at the braking points.
    pars : ndarray
        weight [N], mass [kg], g [m/s^2], a, b, h, l [m], 1/2 rho [kg/m^3], C_x [-], S [m^2], drag height [m],
        C_z S [m^2], downforce front share [-], R13H stability range lo, hi [g], k_lo, k_hi [-], k0 [-],
        c0 [g], c1 [-], the strategy's stability range lo, hi [g] (-inf, inf: every rate).
    ff, fr, rf, rr, unmet : ndarray
        Trace arrays over all intervals, zero outside braking; written at ``idx``.
    flags : ndarray of bool, shape (3, n)
        Grip, ECE and stability flags over all intervals, False outside braking; written at ``idx``.
    """
    w, m, g, a, b, h, l = pars[0], pars[1], pars[2], pars[3], pars[4], pars[5], pars[6]
    half_rho, cx, area, hd, czs, share = pars[7], pars[8], pars[9], pars[10], pars[11], pars[12]
    s_lo, s_hi, klo, khi, k0, c0, c1 = pars[13], pars[14], pars[15], pars[16], pars[17], pars[18], pars[19]
    r_lo, r_hi = pars[20], pars[21]
    z_hi = c0 + c1 * (khi - k0)
    # the divisions by constants as products with their reciprocals (each within an ulp of the quotient)
    inv_w, inv_l, inv_c1, inv_m = 1.0 / w, 1.0 / l, 1.0 / c1, 1.0 / m
    w_l = w * inv_l
    for j in range(idx.shape[0]):
        k = idx[j]
        f1f, f2f, f1r, f2r = ffb[j], frb[j], rfb[j], rrb[j]
        ff[k], fr[k], rf[k], rr[k] = f1f, f2f, f1r, f2r
        unmet[k] = unmet_b[j]
        front = f1f + f1r
        rear = f2f + f2r
        total = front + rear
        if not total > 1.0:
            flags[0, k], flags[1, k], flags[2, k] = False, False, False
            continue
        # R13H in the regulation's frame
        z = (front + rear) * inv_w
        n1 = w_l * (b + z * h)
        n2 = w_l * (a - z * h)
        k1 = front / n1 if n1 > 0 else math.inf
        if n2 > 0:
            k2 = rear / n2
        else:
            k2 = math.inf if rear > 0 else 0.0
        stab_ece = (z >= s_lo) and (z <= s_hi) and (k2 - k1 > 1e-6)
        rate_ece = False
        if z <= z_hi:
            allowed = k0 + (z - c0) * inv_c1
            if allowed < klo:
                allowed = klo
            kmax = k1 if k1 >= k2 else k2
            rate_ece = kmax - allowed > 1e-6
        # adhesion utilisation with the loads at the deceleration the forces produce
        d = (total + road_b[j]) * inv_m
        v = vb[j]
        q = half_rho * v * v
        down = q * czs
        moment = q * cx * area * hd
        ca, sa = cos_b[j], sin_b[j]
        fz1 = (m * g * (b * ca - h * sa) + m * d * h - moment) * inv_l + down * share
        fz2 = (m * g * (a * ca + h * sa) - m * d * h + moment) * inv_l + down * (1.0 - share)
        stability = (rear / fz2 > front / fz1 + 1e-6) and (z >= r_lo) and (z <= r_hi)
        flags[0, k] = grip_b[j]
        flags[1, k] = stab_ece or rate_ece
        flags[2, k] = stability


# --------------------------------------------------------------------------------------------------
# a backward run after the strategy's split, in one call (blendopt.sim.simulate.evaluate_motion's common path)


def _add_regen_power(force, vb, unit, sp, tq, eta, neg, part, out):
    # one axle's unit: its DC power at the negated (regen) tyre force added to ``out``
    for j in range(vb.shape[0]):
        neg[j] = -force[j]
    unit_power(neg, vb, unit, sp, tq, eta, part)
    for j in range(vb.shape[0]):
        out[j] += part[j]


def _regen_power(rfb, rrb, vb, has_f, unit_f, sp_f, tq_f, eta_f, has_r, unit_r, sp_r, tq_r, eta_r, out):
    # _regen_dc_w: each axle with a unit adds its DC power at the negated (regen) tyre force
    nb = vb.shape[0]
    neg, part = np.empty(nb), np.empty(nb)
    for j in range(nb):
        out[j] = 0.0
    if has_f:
        _add_regen_power(rfb, vb, unit_f, sp_f, tq_f, eta_f, neg, part, out)
    if has_r:
        _add_regen_power(rrb, vb, unit_r, sp_r, tq_r, eta_r, neg, part, out)


def backward_run(idx, ffb, frb, rfb, rrb, unmet_b, grip_b, vb, road_b, cos_b, sin_b, flag_pars,
                 has_f, unit_f, sp_f, tq_f, eta_f, has_r, unit_r, sp_r, tq_r, eta_r,
                 p_cap_b, capped, p_trac, aux, dt, soc0, soc_grid, ocv_grid, bpars, delivered_in, empty_soc,
                 unmet_motor, wheel_force, traction, vm, v, pedal, mass, p_regen_b, work, out, bools, soc, sums,
                 counts):
    """The regen DC power at the braking points, the battery inputs and recursion, then (when no interval is
    battery-bound) the trace's battery outputs, its braking forces and flags and its KPI sums: the chain of
    :func:`battery_inputs`, :func:`battery_recursion`, :func:`battery_outputs`, :func:`braking_trace` and
    :func:`trace_sums`, whose reference paths the simulator keeps. Returns the recursion's result: -1 when
    every output is written, else the first battery-bound interval (only the inputs, and the recursion up to
    it, are written; the caller re-splits and finishes).

    The outputs over the intervals in three blocks of rows: ``work`` (4, n) the recursion's inputs and its
    terminal power (p_base, p_regen, p_cap, p_batt [W]); ``out`` (10, n) friction front, rear, regen front,
    rear, unmet braking [N], current [A], terminal voltage [V], motor DC and battery power [W], traction
    delivered [N]; ``bools`` (7, n) the grip, ECE and stability flags, battery-limited, empty, unmet traction
    and has_cap. ``soc`` (n + 1), ``p_regen_b`` at the braking points, ``sums`` and ``counts`` as
    :func:`trace_sums`.
    """
    p_base, p_regen, p_cap, p_batt = work[0], work[1], work[2], work[3]
    ff, fr, rf, rr, unmet, current, volt = out[0], out[1], out[2], out[3], out[4], out[5], out[6]
    p_motor, battery_power, delivered = out[7], out[8], out[9]
    flags = bools[0:3]
    limited, empty, unmet_tr, has_cap = bools[3], bools[4], bools[5], bools[6]
    _regen_power(rfb, rrb, vb, has_f, unit_f, sp_f, tq_f, eta_f, has_r, unit_r, sp_r, tq_r, eta_r, p_regen_b)
    battery_inputs(idx, p_regen_b, p_cap_b, capped, p_trac, aux, p_base, p_regen, p_cap, has_cap)
    k = battery_recursion(0, soc0, dt, p_base, p_regen, p_cap, has_cap, soc_grid, ocv_grid, bpars, soc, p_batt,
                          limited, current, volt)
    if k >= 0:
        return k
    battery_outputs(limited, p_batt, current, volt, soc, p_trac, p_regen, aux, delivered_in, empty_soc, p_motor,
                    battery_power, delivered, empty)
    n = p_trac.shape[0]
    for i in range(n):
        ff[i] = fr[i] = rf[i] = rr[i] = unmet[i] = 0.0
        flags[0, i] = flags[1, i] = flags[2, i] = False
        unmet_tr[i] = unmet_motor[i] or limited[i]
    braking_trace(idx, ffb, frb, rfb, rrb, unmet_b, grip_b, road_b, vb, cos_b, sin_b, flag_pars, ff, fr, rf, rr,
                  unmet, flags)
    trace_sums(dt, vm, v, wheel_force, traction, delivered, ff, fr, rf, rr, unmet, battery_power, pedal, flags[0],
               flags[1], flags[2], unmet_tr, empty, mass, sums, counts, True)  # (zero outside braking: written so)
    return -1


def braking_run(kind, split_pars, db, rate, mu_b, ideal, fz1, fz2, cap_f, cap_r, met, unmet_in, lim1, lim2,
                pedal_on, grid, fmap, start, own, split, grip_b, pedal_b,
                idx, vb, road_b, cos_b, sin_b, flag_pars,
                has_f, unit_f, sp_f, tq_f, eta_f, has_r, unit_r, sp_r, tq_r, eta_r,
                p_cap_b, capped, p_trac, aux, dt, soc0, soc_grid, ocv_grid, bpars, delivered_in, empty_soc,
                unmet_motor, wheel_force, traction, vm, v, pedal, mass, p_regen_b, work, out, bools, soc, sums,
                counts):
    """A heuristic strategy's whole backward run after the motion's preparation, in one call: its split
    (:func:`blendopt.strategies.kernels.split_any` of ``kind``, parameters ``split_pars``) at the braking
    points (demand, braking rate, grip, ideal share, axle loads, regen capacity), the ABS/EBD layer
    (:func:`~blendopt.strategies.kernels.grip_layer`: the demand grip gives, the rest, the axles' grip),
    where ``pedal_on`` the parallel system's pedal compensation (:func:`~blendopt.strategies.kernels.
    pedal_compensation` on the map ``grid``, ``fmap`` from ``start``), then :func:`backward_run`.

    Writes ``split`` (5, nb) friction front, rear, regen front, rear and unmet braking after the grip
    layer, ``grip_b`` whether grip limited a point, ``pedal`` over the intervals (``pedal_b`` at the
    points); ``own`` (4, nb) is scratch (the split before the grip layer, then the friction the pedal must
    give). Returns :func:`backward_run`'s result (the forces stand when it is a battery-bound interval: the
    caller re-splits from there).
    """
    split_any(kind, db, rate, mu_b, ideal, fz1, fz2, cap_f, cap_r, split_pars, own[0], own[1], own[2], own[3])
    ffb, frb, rfb, rrb, unmet_b = split[0], split[1], split[2], split[3], split[4]
    grip_layer(db, met, unmet_in, lim1, lim2, own[0], own[1], own[2], own[3], ffb, frb, rfb, rrb, grip_b, unmet_b)
    for i in range(pedal.shape[0]):
        pedal[i] = 0.0
    if pedal_on:
        need = own[0]  # the friction the pedal must give (the split's own forces are spent)
        for j in range(idx.shape[0]):
            need[j] = ffb[j] + frb[j]
        pedal_compensation(rate, need, grid, fmap, start, pedal_b)
        for j in range(idx.shape[0]):
            pedal[idx[j]] = pedal_b[j]
    return backward_run(idx, ffb, frb, rfb, rrb, unmet_b, grip_b, vb, road_b, cos_b, sin_b, flag_pars,
                        has_f, unit_f, sp_f, tq_f, eta_f, has_r, unit_r, sp_r, tq_r, eta_r,
                        p_cap_b, capped, p_trac, aux, dt, soc0, soc_grid, ocv_grid, bpars, delivered_in, empty_soc,
                        unmet_motor, wheel_force, traction, vm, v, pedal, mass, p_regen_b, work, out, bools, soc,
                        sums, counts)


__all__ = ["N_SUMS", "backward_run", "braking_run", "braking_trace", "braking_trace_parameters", "trace_sums", "unit_parameters",
           "unit_power"]
