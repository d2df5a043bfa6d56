"""A strategy's run on a prepared speed trace: the split, the battery as a causal pass, the trace and its sums.

Both modes end here: backward mode evaluates the cycle's own motion (thesis chapter 3, the demand
from the cycle's acceleration over each interval, eq. 3.1), forward mode the motion its driver made
(:mod:`blendopt.sim.forward`). The brakes get the force the motion needs, F = -(m a + road loads)
where that is positive (grade included), through the strategy; everything that does not depend on the
state of charge is evaluated once; the battery is then a causal recursion over the intervals
(:func:`blendopt.sim.loops.battery_recursion`): at each interval the SoC before it sets the charge
limit (which may scale the regen capacity, so the strategy is re-split there) and the discharge limit
(traction beyond it is unmet, and no discharge at all below the window's bottom), so SoC stays inside
its window. Energies are integrals of U I over each interval.
"""

from __future__ import annotations

import numpy as np

from blendopt.errors import BlendoptError
from blendopt.physics import battery as bat
from blendopt.physics.limits import RegenLimits
from blendopt.sim.numbers import BatteryInputs, BatteryState, SumInputs
from blendopt.sim.prepare import Prepared
from blendopt.sim.results import Trace


def window_charge_power_w(battery, soc, dt_s):
    """The charge power [W] (>= 0) whose current over steps of ``dt_s`` [s] from ``soc`` [-] ends at the top of the
    battery's regen window (``regen_max_soc``): the within-step charge limit of
    :func:`blendopt.sim.loops.battery_recursion` (numpy, for the re-splits).

    Parameters
    ----------
    battery : Battery
        The pack [-].
    soc : array_like
        SoC before each step [-].
    dt_s : array_like
        Step lengths [s].

    Returns
    -------
    ndarray
        The power [W].
    """
    s = np.asarray(soc, float)
    e = np.interp(s, battery.ocv.soc, battery.ocv.ocv_v) * battery.cells_series
    i = np.maximum(battery.regen_max_soc - s, 0.0) * battery.capacity_as / np.asarray(dt_s, float)
    return (e + battery.resistance_ohm * i) * i


SINGLE_RESPLITS = 8  # battery-bound intervals re-split one at a time before the suffix fixed point
FIXED_POINT_PASSES = 60


def check_strategy(prep: Prepared, strategy) -> None:
    """Refuse a strategy built for another car or load state than the preparation's (one line)."""
    m, p = strategy.model, prep.model
    if m.vehicle is not p.vehicle or m.environment is not p.environment or m.load_state != p.load_state:
        raise BlendoptError(f"strategy {strategy.name}: built for another car or load state ({m.load_state}) than "
                            f"the prepared cycle {prep.name} ({p.load_state}); prepare it with load_state=")


def capacity_at_points(prep: Prepared, capacity, soc0: float):
    """(motor-limited regen capacity (front, rear) [N] at the braking points, its DC power [W] or None): the
    preparation's for the problem's own capacity, else evaluated here (another capacity model is called
    at the start SoC; its arrays are copied, never kept)."""
    vb = prep.points.speed_mps
    if isinstance(capacity, RegenLimits):
        pt = prep.problem.powertrain
        if type(capacity) is RegenLimits and capacity.powertrain is pt and capacity.battery is prep.problem.battery:
            return prep.motor_capacity_n, prep.capacity_power_w
        if type(capacity) is RegenLimits and capacity.powertrain is pt:
            motor = prep.loops.motor_limits(capacity, prep.axles, vb)
        else:
            motor = capacity.motor_limits_n(vb)
        motor = tuple(_points_shaped(x, vb.shape) for x in motor)
        p_cap = None
        if capacity.battery is not None:
            p_cap = (-prep.regen_power_w(*motor, vb) if capacity.powertrain is pt
                     else -capacity.dc_power_w(motor[0], motor[1], vb))
        return motor, p_cap
    motor = capacity(vb, np.full(vb.shape, soc0))
    return tuple(_points_shaped(x, vb.shape) for x in motor), None


def _points_shaped(x, shape) -> np.ndarray:
    """``x`` as a contiguous float array of the points' ``shape`` in memory of its own (never the caller's)."""
    x = np.asarray(x, dtype=float)
    if x.shape != shape:
        x = np.broadcast_to(x, shape)
    return np.array(x, dtype=float, order="C")


def first_split(prep: Prepared, strategy, motor_cap, soc0: float, corner: dict):
    """The strategy at every braking point with the motor-limited capacity: (forces (4, nb) friction front,
    rear, regen front, rear [N], grip limited, unmet [N], pedal compensation [g] or None when not computed)."""
    pts = prep.points
    spec = strategy.compiled_split() if prep.backend != "numpy" and not corner else None
    if spec is not None:
        forces, grip, unmet, pedal = prep.loops.split(strategy, spec, pts, motor_cap)
        return forces, grip, unmet, pedal
    sp = strategy.split_force(pts.demand_n, pts.speed_mps, soc0, prep.mu, pts.grade_rad, capacity=motor_cap,
                              loads=pts.loads, **corner)
    shape = pts.demand_n.shape
    forces = np.array([np.broadcast_to(np.asarray(x, dtype=float), shape) for x in
                       (sp.friction_front_n, sp.friction_rear_n, sp.regen_front_n, sp.regen_rear_n)], dtype=float)
    grip = np.array(np.broadcast_to(np.asarray(sp.grip_limited, dtype=bool), shape))
    unmet = np.array(np.broadcast_to(np.asarray(sp.unmet_n, dtype=float), shape))
    return forces, grip, unmet, None


class _Resplit:
    """Re-splits braking points at the SoC before them with the battery-scaled capacity (one run's own)."""

    def __init__(self, prep, strategy, motor_cap, forces, grip, unmet, p_regen, corner):
        self.prep, self.strategy, self.motor_cap = prep, strategy, motor_cap
        self.forces, self.grip, self.unmet, self.p_regen, self.corner = forces, grip, unmet, p_regen, corner
        self.count = 0

    def __call__(self, j, s) -> None:
        """Re-split braking points ``j`` (positions among the points) at SoCs ``s`` [-]."""
        prep, pts = self.prep, self.prep.points
        cap = self.strategy.capacity
        vb = pts.speed_mps[j]
        battery = prep.problem.battery
        # the charge limit, and within the step the room to the window's top (battery_recursion's)
        p_ch = np.minimum(bat.max_charge_power_w(battery, s),
                          window_charge_power_w(battery, s, prep.motion.dt_s[prep.motion.braking[j]]))
        if isinstance(cap, RegenLimits) and cap.battery is not None:
            scaled = cap.scale_to_battery(self.motor_cap[0][j], self.motor_cap[1][j], vb, p_ch)
        else:  # a SoC-reading strategy with a capacity the battery does not scale: its own, at the new SoC
            scaled = (self.motor_cap[0][j], self.motor_cap[1][j])
        extra = {"lateral_mps2": self.corner["lateral_mps2"][j]} if self.corner else {}
        sp = self.strategy.split_force(pts.demand_n[j], vb, s, prep.mu, pts.grade_rad[j], capacity=scaled, **extra)
        for row, new in enumerate((sp.friction_front_n, sp.friction_rear_n, sp.regen_front_n, sp.regen_rear_n)):
            self.forces[row, j] = new
        self.grip[j] = np.asarray(sp.grip_limited, dtype=bool)
        self.unmet[j] = np.asarray(sp.unmet_n, dtype=float)
        self.p_regen[prep.motion.braking[j]] = prep.regen_power_w(sp.regen_front_n, sp.regen_rear_n, vb)
        self.count += 1


def battery_pass(prep: Prepared, resplit: _Resplit, inputs: BatteryInputs, state: BatteryState, soc0: float,
                 singles: int = SINGLE_RESPLITS) -> bool:
    """The battery over the intervals, in one exact causal pass from SoC ``soc0`` (``state`` written).

    Where the charge limit at the SoC scales the regen capacity the recursion stops, the strategy is
    re-split at that interval and the pass resumes there: one at a time for the first ``singles`` such
    intervals (a start just below the taper), then every later braking interval re-split at the SoC before
    it, iterated to a fixed point (:func:`fixed_point`). A strategy whose split reads the SoC
    (:attr:`~blendopt.strategies.base.Strategy.soc_dependent`) goes to the fixed point from the first interval:
    its first split, at the start SoC, holds nowhere else. Returns whether it came to the fixed point.
    """
    idx = prep.motion.braking
    if resplit.strategy.soc_dependent:
        fixed_point(prep, resplit, inputs, state, 0, soc0)
        return True
    has_cap = inputs.has_cap
    pos = None
    k, s0 = 0, soc0
    while True:
        k = prep.loops.battery_recursion(k, s0, inputs, prep.pack, state)
        if k < 0:
            return False
        s0 = float(state.soc[k])
        if resplit.count < singles:
            if pos is None:
                pos = np.full(inputs.dt_s.size, -1)
                pos[idx] = np.arange(idx.size)
            resplit(np.array([pos[k]]), np.array([s0]))
            has_cap[k] = False
            continue
        fixed_point(prep, resplit, inputs, state, k, s0)
        return True


def fixed_point(prep: Prepared, resplit: _Resplit, inputs: BatteryInputs, state: BatteryState, k: int,
                s0: float) -> None:
    """Every braking interval from ``k`` whose capacity the battery may scale re-split at the SoC before it,
    the recursion from ``k`` (SoC ``s0``) run again, until those SoCs settle (each split depends only on
    earlier intervals, so the iteration is the causal solution)."""
    idx = prep.motion.braking
    j = np.nonzero(inputs.has_cap[idx] & (idx >= k))[0]
    inputs.has_cap[idx[j]] = False
    if j.size == 0:  # nothing to re-split (a drive without braking): the recursion alone
        prep.loops.battery_recursion(k, s0, inputs, prep.pack, state)
        return
    previous = None
    for _ in range(FIXED_POINT_PASSES):
        prep.loops.battery_recursion(k, s0, inputs, prep.pack, state)
        s_j = state.soc[idx[j]]
        if previous is not None and np.max(np.abs(s_j - previous)) < 1e-13:
            return
        resplit(j, s_j)
        previous = s_j.copy()
    raise BlendoptError("simulate: the battery's charge limit did not settle (SoC fixed point)")


def battery_inputs(prep: Prepared, strategy, forces, motor_cap, p_cap0) -> tuple[np.ndarray, BatteryInputs]:
    """(regen DC power over the intervals [W], the recursion's inputs) of a strategy's first split."""
    m, idx, n = prep.motion, prep.motion.braking, prep.intervals
    p_regen = np.zeros(n)
    p_regen[idx] = prep.regen_power_w(forces[2], forces[3], prep.points.speed_mps)
    p_cap, has_cap = np.zeros(n), np.zeros(n, dtype=bool)
    cap = strategy.capacity
    if prep.pack is not None and isinstance(cap, RegenLimits) and cap.battery is not None:
        p_cap[idx] = p_cap0  # a capacity the battery may scale
        has_cap[idx] = True
    if prep.pack is not None and strategy.soc_dependent:
        has_cap[idx] = True  # a split that reads the SoC: every braking interval re-split at the SoC before it
    return p_regen, BatteryInputs(m.dt_s, m.traction_power_w + float(prep.settings.auxiliary_power_w), p_regen,
                                  p_cap, has_cap)


def evaluate(prep: Prepared, strategy) -> tuple[Trace, tuple]:
    """A strategy's run on a prepared trace: (the :class:`~blendopt.sim.results.Trace`, (Sums, Events) of its
    KPIs). The preparation's ``reference_speed_mps`` is not known here: forward mode sets it."""
    check_strategy(prep, strategy)
    soc0 = float(prep.settings.initial_soc)
    pts, n = prep.points, prep.intervals
    motor_cap, p_cap0 = capacity_at_points(prep, strategy.capacity, soc0)
    corner = {"lateral_mps2": pts.lateral_mps2} if strategy.corner_aware and pts.lateral_mps2 is not None else {}
    forces, grip_b, unmet_b, pedal_b = first_split(prep, strategy, motor_cap, soc0, corner)
    p_regen, inputs = battery_inputs(prep, strategy, forces, motor_cap, p_cap0)
    limited = np.zeros(n, dtype=bool)
    resplits = 0
    if prep.pack is None:
        soc = np.full(n + 1, soc0)
        p_batt = inputs.base_w + p_regen
        current, volt = np.zeros(n), np.zeros(n)
        battery_power = p_batt
    else:
        state = BatteryState(np.empty(n + 1), np.empty(n), limited, np.empty(n), np.empty(n))
        resplit = _Resplit(prep, strategy, motor_cap, forces, grip_b, unmet_b, p_regen, corner)
        battery_pass(prep, resplit, inputs, state, soc0)
        resplits = resplit.count
        soc, p_batt, current, volt = state.soc, state.power_w, state.current_a, state.voltage_v
        battery_power = current * volt
    return assemble(prep, strategy, forces, grip_b, unmet_b, None if resplits else pedal_b,
                    (soc, p_batt, limited, current, volt, battery_power, p_regen))


def assemble(prep: Prepared, strategy, forces, grip_b, unmet_b, pedal_b, battery) -> tuple[Trace, tuple]:
    """The trace of a run from its forces at the braking points and its battery over the intervals (soc,
    terminal power, limited, current, voltage, battery power, regen DC power), and its KPI sums."""
    model = strategy.model
    m, pts = prep.motion, prep.points
    idx, n = m.braking, prep.intervals
    aux = float(prep.settings.auxiliary_power_w)
    soc, p_batt, limited, current, volt, battery_power, p_regen = battery
    out = np.zeros((5, n))
    out[:4, idx] = forces
    out[4, idx] = unmet_b
    ff, fr, rf, rr, unmet_braking = out
    active, ece_b, stab_b = prep.loops.braking_flags(prep, strategy, forces)
    flags = np.zeros((3, n), dtype=bool)
    flags[0, idx] = grip_b & active
    flags[1, idx] = ece_b
    flags[2, idx] = stab_b
    # motor and battery power; traction the powertrain delivered: the motor limit, then the battery's share
    # where it capped the power
    p_trac = m.traction_power_w
    p_motor = np.where(limited, p_batt - aux, p_trac + p_regen)
    delivered = m.delivered_n
    if limited.any():
        with np.errstate(divide="ignore", invalid="ignore"):
            fraction = np.where(p_trac > 0, np.clip(p_motor / p_trac, 0.0, 1.0), 0.0)
        delivered = np.where(limited, delivered * fraction, delivered)
        empty = limited & (soc[:-1] <= prep.problem.battery.discharge_min_soc + 1e-9)
    else:
        empty = np.zeros(n, dtype=bool)
    pedal = np.zeros(n)
    if strategy.pedal_compensation:
        pedal[idx] = pedal_b if pedal_b is not None else strategy.pedal_compensation_g(
            pts.demand_n / model.weight_n, forces[0] + forces[1])
    unmet_traction = m.unmet_motor | limited
    trace = Trace(
        time_s=prep.time_s, speed_mps=prep.speed_mps, dt_s=m.dt_s, v_mid_mps=m.v_mid_mps, accel_mps2=m.accel_mps2,
        wheel_force_n=m.wheel_force_n, decel_demand_g=m.decel_demand_g, friction_front_n=ff, friction_rear_n=fr,
        regen_front_n=rf, regen_rear_n=rr, traction_n=m.traction_n, motor_dc_power_w=p_motor,
        battery_power_w=battery_power, current_a=current, voltage_v=volt, soc=soc, grip_flag=flags[0],
        ece_flag=flags[1], stability_flag=flags[2], pedal_compensation_g=pedal, unmet_traction=unmet_traction,
        grade_rad=m.grade_mid_rad, unmet_braking_n=unmet_braking, battery_limited=limited, battery_empty=empty,
        traction_delivered_n=delivered, mass_kg=model.mass_kg, gravity_mps2=model.g)
    c = np.ascontiguousarray
    arrays = SumInputs(m.dt_s, m.v_mid_mps, prep.speed_mps, m.wheel_force_n, m.traction_n, c(delivered, dtype=float),
                       ff, fr, rf, rr, unmet_braking, c(battery_power, dtype=float), pedal, flags[0], flags[1],
                       flags[2], unmet_traction, empty)
    return trace, prep.loops.trace_sums(arrays, model.mass_kg, True)


__all__ = ["FIXED_POINT_PASSES", "SINGLE_RESPLITS", "window_charge_power_w", "assemble", "battery_inputs", "battery_pass",
           "capacity_at_points", "check_strategy", "evaluate", "first_split", "fixed_point"]
