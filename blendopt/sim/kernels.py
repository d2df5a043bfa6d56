"""The simulator's two sequential loops, compiled with numba, with pure-Python references.

- :func:`battery_recursion`: the battery as a causal recursion over the
  intervals (the SoC before an interval sets its charge and discharge limits).
- :func:`driver_loop`: forward mode's PI driver and point mass.
- :func:`lap_pass`: a forward or backward pass of the lap simulation (issue 12).

Both are plain loops over floats. The compiled versions (``numba.njit``) and
the Python references run the same source (the references are the undecorated
functions); tests check they agree to round-off. ``BLENDOPT_NO_JIT=1`` in the
environment, or numba missing, selects the references. Speed-ups measured in
``benchmarks/bench_simulate.py`` (``kernel_speedup_*``).
"""

from __future__ import annotations

import math
import os

import numpy as np

# --------------------------------------------------------------------------------------------------
# pack formulas on floats (the same as blendopt.physics.battery; tests check they agree)


def _ocv(s, soc_grid, ocv_grid):
    n = soc_grid.shape[0]
    if s <= soc_grid[0]:
        return ocv_grid[0]
    if s >= soc_grid[n - 1]:
        return ocv_grid[n - 1]
    lo, hi = 0, n - 1
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if soc_grid[mid] <= s:
            lo = mid
        else:
            hi = mid
    return ocv_grid[lo] + (ocv_grid[hi] - ocv_grid[lo]) * (s - soc_grid[lo]) / (soc_grid[hi] - soc_grid[lo])


def _charge_limit(s, e, p):
    # p: r, i_ch, v_max, full_below, regen_max, p_ch_max, i_dis, v_min, dmin, p_dis_max, q
    r = p[0]
    width = p[4] - p[3]
    if width <= 0.0:
        taper = 1.0 if s < p[4] else 0.0
    else:
        taper = min(max((p[4] - s) / width, 0.0), 1.0)
    i = min(p[1], max(p[2] - e, 0.0) / r) * taper
    return min((e + r * i) * i, p[5])


def _discharge_limit(s, e, p):
    if not s > p[8]:
        return 0.0
    r = p[0]
    i = min(p[6], max(e - p[7], 0.0) / r, e / (2.0 * r))
    return min((e - r * i) * i, p[9])


def _current(e, r, power):
    power = min(power, e * e / (4.0 * r))
    return (e - math.sqrt(max(e * e - 4.0 * r * power, 0.0))) / (2.0 * r)


def battery_recursion(start, soc0, dt, p_base, p_regen, p_cap, has_cap, soc_grid, ocv_grid, pars,
                      soc, p_batt, limited, current, voltage):
    """Advance the battery from interval ``start`` (SoC ``soc0`` before it); stop at a battery-bound regen.

    Parameters
    ----------
    start : int
        First interval to compute (``soc[start]`` = ``soc0``).
    dt, p_base, p_regen, p_cap : ndarray
        Interval lengths [s], traction + auxiliary DC power [W], regen DC power with the
        motor-limited capacity [W] (negative), the capacity's own DC power [W] (>= 0).
    has_cap : ndarray of bool
        Intervals whose regen capacity the battery may scale (braking intervals of a
        battery-limited capacity) and that have not been re-split yet.
    soc_grid, ocv_grid : ndarray
        Pack OCV table [-], [V].
    pars : ndarray
        R [ohm], charge current [A], max pack voltage [V], taper start, taper end [-],
        pack charge power [W], discharge current [A], min pack voltage [V], discharge
        minimum SoC [-], pack discharge power [W], capacity [A s].
    soc, p_batt, limited, current, voltage : ndarray
        Outputs, written in place from ``start``: SoC before each interval and after the last [-],
        terminal power [W], whether the discharge limit capped it, current (positive on
        discharge) [A] and terminal voltage U = E - R I [V] over each interval.

    Returns
    -------
    int
        -1 when every interval is done; otherwise the index k of an interval whose
        regen capacity the battery's charge limit at ``soc[k]`` scales: the caller
        re-splits it, updates ``p_regen[k]``, clears ``has_cap[k]`` and resumes at k.
    """
    n = dt.shape[0]
    s = soc0
    soc[start] = s
    r = pars[0]
    q = pars[10]
    for k in range(start, n):
        e = _ocv(s, soc_grid, ocv_grid)
        if has_cap[k] and p_cap[k] > _charge_limit(s, e, pars):
            return k
        power = p_base[k] + p_regen[k]
        p_dis = _discharge_limit(s, e, pars)
        if power > p_dis * (1.0 + 1e-12) + 1e-9:
            power = max(p_dis, min(power, 0.0))
            limited[k] = True
        else:
            limited[k] = False
        p_batt[k] = power
        i = _current(e, r, power)
        current[k] = i
        voltage[k] = e - r * i
        s = s - i * dt[k] / q
        soc[k + 1] = s
    return -1


def driver_loop(vref, aref, cos_g, sin_g, bf, lim_grid, grid_step, pars, v_out):
    """Forward mode's driver and point mass over the cycle's steps (fills ``v_out`` [m/s]).

    Parameters
    ----------
    vref, aref : ndarray
        Cycle speed [m/s] and acceleration [m/s^2] at each step.
    cos_g, sin_g : ndarray
        Cosine and sine of the grade at each step.
    bf : ndarray
        Battery-limited traction force per step [N] (inf: no limit).
    lim_grid : ndarray
        Motor traction force limit [N] on a uniform speed grid of step ``grid_step`` [m/s].
    pars : ndarray
        m [kg], kp [1/s], ki [1/s^2], mu [-], dt [s], 1/2 rho Cd A [kg/m], f0 [-],
        K [s^2/m^2], weight [N], 1/2 rho Cz A [kg/m].
    """
    m, kp, ki, mu, dt, cd, f0, kk, w, cz = (pars[0], pars[1], pars[2], pars[3], pars[4], pars[5], pars[6],
                                            pars[7], pars[8], pars[9])
    ng = lim_grid.shape[0] - 1
    n = vref.shape[0]
    v = vref[0]
    v_out[0] = v
    integ = 0.0
    for k in range(n - 1):
        e = vref[k] - v
        moving = 1.0 if v > 0.0 else 0.0
        v2 = v * v
        normal = w * cos_g[k] + cz * v2
        road = cd * v2 + (f0 + kk * v2) * normal * moving + w * sin_g[k]
        f_cmd = m * (aref[k] + kp * e + ki * integ)
        x = v / grid_step
        if x < ng:
            i = int(x)
            lim = lim_grid[i] + (lim_grid[i + 1] - lim_grid[i]) * (x - i)
        else:
            lim = lim_grid[ng]
        if bf[k] < lim:
            lim = bf[k]
        brake_lim = -mu * normal - road
        saturated = False
        if f_cmd > lim:
            f_cmd = lim
            saturated = True
        elif f_cmd < brake_lim:
            f_cmd = brake_lim
            saturated = True
        if vref[k] == 0.0 and vref[k + 1] == 0.0 and v < 0.05:
            v_next = 0.0  # standing: brakes hold the car
            integ = 0.0
        else:
            v_next = v + (f_cmd - road) / m * dt
            if v_next < 0.0:
                v_next = 0.0
            if not saturated:
                integ += e * dt
        v = v_next
        v_out[k + 1] = v


# --------------------------------------------------------------------------------------------------
# compiled versions

# --------------------------------------------------------------------------------------------------
# lap simulation (blendopt.sim.lapsim): one forward or backward pass of d(v^2)/ds = 2 a


def _lap_accel(v, kk, braking, trac, grid_step, pars):
    # pars: m, weight, 1/2 rho Cz S, 1/2 rho Cd S, f0, K, mu
    m, w, cz, cd, f0, kr, mu = pars[0], pars[1], pars[2], pars[3], pars[4], pars[5], pars[6]
    v2 = v * v
    normal = w + cz * v2
    grip = mu * normal
    lat = m * v2 * kk
    rem = grip * grip - lat * lat
    fx = math.sqrt(rem) if rem > 0.0 else 0.0
    road = cd * v2 + (f0 + kr * v2) * normal
    if braking:
        return (fx + road) / m
    ng = trac.shape[0] - 1
    x = v / grid_step
    if x < ng:
        i = int(x)
        t = trac[i] + (trac[i + 1] - trac[i]) * (x - i)
    else:
        t = 0.0
    return (min(fx, t) - road) / m


def lap_pass(kap, up, ds, v_start, braking, trac, grid_step, pars, out):
    """One Heun pass of d(v^2)/ds = 2 a over the points (backwards when ``braking``), bounded by ``up``.

    Parameters
    ----------
    kap, up : ndarray
        |curvature| [1/m] and the speed bound [m/s] at each point.
    ds : float
        Point spacing [m].
    v_start : float
        Speed at the first point of the pass [m/s] (the last point when braking).
    braking : bool
        Backward pass with the braking acceleration (grip + road load).
    trac : ndarray
        Traction force limit [N] on a uniform speed grid of step ``grid_step`` [m/s].
    pars : ndarray
        m [kg], weight [N], 1/2 rho Cz S, 1/2 rho Cd S [kg/m], f0 [-], K [s^2/m^2], mu [-].
    out : ndarray
        Speed at each point [m/s], written in place.
    """
    n = kap.shape[0]
    first = n - 1 if braking else 0
    step = -1 if braking else 1
    v = min(v_start, up[first])
    out[first] = v
    i_prev = first
    for j in range(1, n):
        i = first + step * j
        a1 = _lap_accel(v, kap[i_prev], braking, trac, grid_step, pars)
        v2p = v * v + 2.0 * ds * a1
        vp = math.sqrt(v2p) if v2p > 0.0 else 0.0
        a2 = _lap_accel(min(vp, up[i]), kap[i], braking, trac, grid_step, pars)
        v2 = v * v + ds * (a1 + a2)
        v = math.sqrt(v2) if v2 > 0.0 else 0.0
        if v > up[i]:
            v = up[i]
        out[i] = v
        i_prev = i


# --------------------------------------------------------------------------------------------------
# motor DC power through the efficiency map (blendopt.physics.powertrain.unit_electrical_power_w on floats)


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


def unit_power(force, speed, pars, speed_axis, torque_axis, eta, out):
    """DC power [W] of one drive unit for signed tyre forces [N] at vehicle speeds [m/s] (fills ``out``).

    The same formulas, in the same order, as
    :func:`blendopt.physics.powertrain.unit_electrical_power_w`: motor speed and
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
    r, count, gear, eta_t = pars[0], pars[1], pars[2], pars[3]
    to_rpm = 60.0 / (2.0 * math.pi)
    to_radps = 2.0 * math.pi / 60.0
    s0, s1 = speed_axis[0], speed_axis[speed_axis.shape[0] - 1]
    t0, t1 = torque_axis[0], torque_axis[torque_axis.shape[0] - 1]
    for k in range(force.shape[0]):
        f = force[k]
        n_rpm = speed[k] / r * gear * to_rpm
        wheel_torque = f * r / count
        if f >= 0:
            torque = wheel_torque / (gear * eta_t)
        else:
            torque = wheel_torque * eta_t / gear
        p_mech = torque * (n_rpm * to_radps)
        x = abs(n_rpm)
        x = min(max(x, s0), s1)
        y = min(max(torque, t0), t1)
        i = _axis_index(speed_axis, x)
        j = _axis_index(torque_axis, y)
        wi = (x - speed_axis[i]) / (speed_axis[i + 1] - speed_axis[i])
        wj = (y - torque_axis[j]) / (torque_axis[j + 1] - torque_axis[j])
        e = ((1 - wi) * ((1 - wj) * eta[i, j] + wj * eta[i, j + 1])
             + wi * ((1 - wj) * eta[i + 1, j] + wj * eta[i + 1, j + 1]))
        if p_mech >= 0.0:
            out[k] = count * (p_mech / e)
        else:
            out[k] = count * (p_mech * e)


def unit_parameters(unit, wheel_radius_m: float) -> np.ndarray:
    """Parameter vector of a drive unit for :func:`unit_power`."""
    return np.array([wheel_radius_m, unit.count, unit.gear_ratio, unit.transmission_efficiency], dtype=float)


# --------------------------------------------------------------------------------------------------
# KPI sums of a trace (blendopt.sim.simulate.kpis; its numpy path is the reference)

N_SUMS = 21  # length of trace_sums' ``out``


def trace_sums(dt, vm, v, wheel_force, traction, delivered, ff, fr, rf, rr, unmet_b, p_batt, pedal, grip, ece,
               stab, unmet_tr, empty, mass, out, counts):
    """The sums over a trace's intervals its KPIs need, in one pass (fills ``out`` and ``counts``).

    ``out``: [0-7] integrals of F v dt [J] of the braking work max(-F_wheel, 0), the traction, the four
    brakes (friction front, rear, regen front, rear), the unmet traction (demanded less delivered) and
    the unmet braking; [8, 9] of max(-P, 0) dt and max(P, 0) dt of the battery power [J]; [10] distance
    [m]; [11] kinetic energy lost while braking, 1/2 m (v_k^2 - v_k+1^2) over braking intervals [J];
    [12-16] time [s] with the grip, ECE, stability, unmet-traction flags and unmet braking above 1e-9 N;
    [17] largest pedal compensation [g]; [18] its sum over braking intervals; [19] their number;
    [20] distance before the first empty-battery interval [m]. ``counts``: rising edges of the grip, ECE
    and stability flags; [3] the first empty-battery interval (-1: none).
    """
    n = dt.shape[0]
    for i in range(N_SUMS):
        out[i] = 0.0
    counts[0] = 0
    counts[1] = 0
    counts[2] = 0
    counts[3] = -1
    prev_g, prev_e, prev_s = False, False, False
    pmax = -math.inf
    for k in range(n):
        d = dt[k]
        vdt = vm[k] * d
        f = wheel_force[k]
        if f < 0.0:
            out[0] += -f * vdt
            out[11] += 0.5 * mass * (v[k] * v[k] - v[k + 1] * v[k + 1])
            out[18] += pedal[k]
            out[19] += 1.0
        out[1] += traction[k] * vdt
        out[2] += ff[k] * vdt
        out[3] += fr[k] * vdt
        out[4] += rf[k] * vdt
        out[5] += rr[k] * vdt
        out[6] += (traction[k] - delivered[k]) * vdt
        out[7] += unmet_b[k] * vdt
        p = p_batt[k]
        if p < 0.0:
            out[8] += -p * d
        else:
            out[9] += p * d
        if counts[3] < 0:
            if empty[k]:
                counts[3] = k
                out[20] = out[10]
        out[10] += vdt
        g, e, s = grip[k], ece[k], stab[k]
        if g:
            out[12] += d
            if not prev_g:
                counts[0] += 1
        if e:
            out[13] += d
            if not prev_e:
                counts[1] += 1
        if s:
            out[14] += d
            if not prev_s:
                counts[2] += 1
        prev_g, prev_e, prev_s = g, e, s
        if unmet_tr[k]:
            out[15] += d
        if unmet_b[k] > 1e-9:
            out[16] += d
        if pedal[k] > pmax:
            pmax = pedal[k]
    out[17] = pmax if n > 0 else 0.0


REFERENCE = {"battery_recursion": battery_recursion, "driver_loop": driver_loop, "lap_pass": lap_pass,
             "unit_power": unit_power, "trace_sums": trace_sums}
_COMPILED: dict = {}


def jit_enabled() -> bool:
    """Whether the compiled kernels are used (numba importable and BLENDOPT_NO_JIT unset)."""
    if os.environ.get("BLENDOPT_NO_JIT"):
        return False
    try:
        import numba  # noqa: F401
    except ImportError:
        return False
    return True


def kernel(name: str):
    """The kernel ``name``: compiled when :func:`jit_enabled`, else the Python reference."""
    if not jit_enabled():
        return REFERENCE[name]
    if name not in _COMPILED:
        import numba

        opts = {"cache": True, "nogil": True}
        ocv = numba.njit(**opts)(_ocv)
        charge = numba.njit(**opts)(_charge_limit)
        discharge = numba.njit(**opts)(_discharge_limit)
        current = numba.njit(**opts)(_current)
        lap_accel = numba.njit(**opts)(_lap_accel)
        axis_index = numba.njit(**opts)(_axis_index)
        glb = {"_ocv": ocv, "_charge_limit": charge, "_discharge_limit": discharge, "_current": current,
               "_lap_accel": lap_accel, "_axis_index": axis_index, "math": math}
        func = REFERENCE[name]
        # rebind the helpers the loop calls to their compiled versions
        clone = type(func)(func.__code__, {**func.__globals__, **glb}, func.__name__, func.__defaults__,
                           func.__closure__)
        _COMPILED[name] = numba.njit(**opts)(clone)
    return _COMPILED[name]


def pack_parameters(battery) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(SoC grid, pack OCV grid [V], parameter vector) of a battery for :func:`battery_recursion`."""
    b = battery
    pars = np.array([b.resistance_ohm, b.max_charge_current_a, b.cell_max_voltage_v * b.cells_series,
                     b.regen_full_below_soc, b.regen_max_soc, b.pack_max_charge_power_w, b.max_discharge_current_a,
                     b.cell_min_voltage_v * b.cells_series, b.discharge_min_soc, b.pack_max_discharge_power_w,
                     b.capacity_as], dtype=float)
    return b.ocv.soc.astype(float), (b.ocv.ocv_v * b.cells_series).astype(float), pars


__all__ = ["battery_recursion", "driver_loop", "jit_enabled", "kernel", "lap_pass", "pack_parameters", "trace_sums",
           "unit_parameters", "unit_power"]
