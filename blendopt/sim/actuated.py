"""Forward mode with actuator dynamics (issue 25): the brakes and motors follow the split, not at once.

Opt-in (``simulate(..., mode="forward", actuators=...)``; off by default, so every forward KPI is the
causal pass of :mod:`blendopt.sim.forward`). The same PI driver (feed-forward of the cycle acceleration
plus a PI on the speed error, the same gains, limits and integrator rule as
:func:`blendopt.sim.loops.driver_run`) commands a wheel force at the forward step; where it brakes, the
strategy splits that force (its public ``split_force``, with its regen capacity at the SoC the pass has
reached) and the actuators deliver it (:mod:`blendopt.physics.actuators`): each axle's friction through
its dead time, lag and pressure-rate limit, its regen through the motors' torque slew under their
capacity; a brake-by-wire (series) controller fills each axle's force with friction where regen falls
short, a parallel system's friction is its pedal's. The point mass moves with the forces delivered (each
axle within mu F_z at the loads of the last step's deceleration), so the driver's PI makes up what the
actuators lag, as a driver does. The motion is then evaluated like every forward run
(:func:`blendopt.sim.backward.evaluate`): the KPIs of the speed trace the actuated car made.

What this pass does not model: the battery's discharge limit does not cut traction here (the evaluation
reports traction the battery could not give as unmet, as in backward mode); the SoC that sets the split's
regen capacity is integrated in the pass with the pack's R-int model
(:func:`blendopt.physics.battery.step`) from the regen and traction it delivers.
"""

from __future__ import annotations

import math

import numpy as np

from blendopt.params import ActuatorParams
from blendopt.physics import battery as bat
from blendopt.physics import powertrain as ptm
from blendopt.physics.actuators import actuator_model, delayed, friction_step, motor_step
from blendopt.sim.forward import ForwardPass, evaluate_driven, reference
from blendopt.sim.prepare import Prepared


def actuated_trace(prep: Prepared, strategy, cycle, actuators: ActuatorParams) -> ForwardPass:
    """The speed trace the PI driver makes with a strategy whose brakes and motors follow with ``actuators``.

    Parameters
    ----------
    prep : Prepared
        The cycle prepared for the problem (its settings: the driver, the step, the start SoC) [-].
    strategy : Strategy
        The blending strategy [-].
    cycle : Cycle
        The cycle [m/s over s].
    actuators : ActuatorParams
        The actuator dynamics [-].

    Returns
    -------
    ForwardPass
        The reference cycle at the driver's step and the speed at each step [m/s] (no battery cut, no
        settling stops: empty arrays).
    """
    problem, settings = prep.problem, prep.settings
    step = float(settings.forward_step_s)
    ref_cycle, ref = reference(problem, cycle, step)
    vref, aref, cos_g, sin_g = ref.speed_mps, ref.accel_mps2, ref.cos_grade, ref.sin_grade
    lim_grid, grid_step = ref.limit_n, ref.grid_step_mps
    model, car = prep.model, prep.car
    m, w, cd, f0, kk, cz = car.mass_kg, car.weight_n, car.drag_n_per_v2, car.rolling_f0, car.rolling_k_s2pm2, \
        car.downforce_n_per_v2
    kp, ki, mu = float(settings.driver_kp_per_s), float(settings.driver_ki_per_s2), float(prep.mu)
    act = actuator_model(actuators, problem.brakes, problem.powertrain, problem.vehicle.wheel_radius_m, w, step)
    series = strategy.architecture == "series"
    pt, pack = problem.powertrain, problem.battery
    n = vref.size
    ng = lim_grid.size - 1
    v_out = np.zeros(n)
    v_out[0] = v = float(vref[0])
    cmd_f, cmd_r = np.zeros(n), np.zeros(n)
    ff = fr = rf = rr = 0.0
    integ, decel, soc = 0.0, 0.0, float(settings.initial_soc)
    one = np.ones(1)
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
        brake_lim = -mu * normal - road
        saturated = False
        if f_cmd > lim:
            f_cmd, saturated = lim, True
        elif f_cmd < brake_lim:
            f_cmd, saturated = brake_lim, True
        standing = vref[k] == 0.0 and vref[k + 1] == 0.0 and v < 0.05
        demand = -f_cmd if (f_cmd < 0.0 and not standing) else 0.0
        cap_f = cap_r = 0.0
        c_ff = c_fr = c_rf = c_rr = 0.0
        if demand > 0.0:
            cap_f, cap_r = (float(c[0]) for c in strategy.capacity(v * one, soc * one))
            sp = strategy.split_force(demand * one, v * one, soc * one, mu * one, capacity=(cap_f * one, cap_r * one))
            c_ff, c_fr = float(sp.friction_front_n[0]), float(sp.friction_rear_n[0])
            c_rf, c_rr = float(sp.regen_front_n[0]), float(sp.regen_rear_n[0])
        rf = float(motor_step(rf, c_rf, cap_f, act.regen_max_step_n[0]))
        rr = float(motor_step(rr, c_rr, cap_r, act.regen_max_step_n[1]))
        if series:  # brake-by-wire: friction fills each axle's force where the motors fall short
            c_ff, c_fr = max(c_ff + c_rf - rf, 0.0), max(c_fr + c_rr - rr, 0.0)
        cmd_f[k], cmd_r[k] = c_ff, c_fr
        ff = float(friction_step(ff, delayed(cmd_f, k, *act.friction_delay, 0.0), act.friction_keep,
                                 act.friction_max_rise_n[0]))
        fr = float(friction_step(fr, delayed(cmd_r, k, *act.friction_delay, 0.0), act.friction_keep,
                                 act.friction_max_rise_n[1]))
        # the tyres: each axle within mu F_z at the last step's deceleration
        fz1, fz2 = (float(z) for z in model.axle_loads_n(decel, v, math.asin(max(min(sin_g[k], 1.0), -1.0))))
        brake = min(ff + rf, mu * max(fz1, 0.0)) + min(fr + rr, mu * max(fz2, 0.0))
        traction = f_cmd if f_cmd > 0.0 else 0.0
        v_next = 0.0
        if not standing:
            v_next = max(v + (traction - brake - road) / m * step, 0.0)
        decel = (brake + road - traction) / m
        if standing:
            integ = 0.0
        elif not saturated:
            integ += e * step
        if pt is not None and pack is not None:  # the SoC the split's capacity reads, from what was delivered
            vm = 0.5 * (v + v_next)
            p = float(ptm.axle_electrical_power_w(pt, "front", -rf, vm) + ptm.axle_electrical_power_w(pt, "rear", -rr, vm))
            if traction > 0.0:
                tf, tr, _ = ptm.traction_split_n(pt, traction, vm)
                p += float(ptm.axle_electrical_power_w(pt, "front", tf, vm) + ptm.axle_electrical_power_w(pt, "rear", tr, vm))
            soc = float(bat.step(pack, soc, p + float(settings.auxiliary_power_w), step)[0])
            soc = min(max(soc, 0.0), 1.0)
        v = v_next
        v_out[k + 1] = v
    empty = np.zeros(0)
    return ForwardPass(ref_cycle, v_out, np.zeros(n, dtype=bool), empty.astype(np.int64), empty)


def run(prep: Prepared, strategy, cycle, actuators: ActuatorParams) -> tuple:
    """Forward mode with actuators: (the trace, its KPI sums) of :func:`actuated_trace`'s motion, evaluated as a
    backward run (as :func:`blendopt.sim.forward.run`); the trace's ``reference_speed_mps`` is the cycle's."""
    return evaluate_driven(prep, strategy, actuated_trace(prep, strategy, cycle, actuators))


__all__ = ["actuated_trace", "run"]
