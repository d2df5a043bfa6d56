"""Forward mode in one causal pass: the driver, the point mass, the strategy's split and the battery, in time order.

A PI driver (feed-forward of the cycle acceleration plus a PI on the speed error, which must make up
the road load) commands a wheel force; the motors' envelope, grip and the battery's discharge power at
the SoC before each step limit it; the point mass advances (:func:`blendopt.sim.loops.driver_run`).
The battery's SoC moves with traction and auxiliaries step by step; the regen of a braking stretch
needs the strategy, so the loop carries a lower bound of the SoC past it (regen only adds charge, and
the discharge limit rises with the SoC) and, at a step where the battery could limit at that bound,
stops for this module to settle the braking since the last settled step exactly (the strategy's split
and the battery pass of :mod:`blendopt.sim.backward` on that stretch) and resume with the SoC there.
Every step thus sees the SoC the run itself reaches, and the speed trace is evaluated like a backward
run (:func:`blendopt.sim.backward.evaluate`, the same semantics), so the battery never gives traction
it does not have. The pass is exact for power-limited packs and needs no iteration: it always settles.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from blendopt.physics import powertrain as ptm
from blendopt.sim import loops
from blendopt.sim.backward import (
    SINGLE_RESPLITS,
    _Resplit,
    battery_inputs,
    battery_pass,
    capacity_at_points,
    evaluate,
    first_split,
    fixed_point,
)
from blendopt.sim.numbers import NO_PACK, NO_UNIT, BatteryState, Driver, DriverState, Reference
from blendopt.sim.prepare import Prepared, prepare_trace

# The driver's traction from a pack within this much SoC of its floor is zero (the car's power management does not
# restart a stranded car on the little regen of its last stop: ~4 Wh on the urban car's 40 kWh pack); without it
# a car at its floor crawls on each stop's regen.
FLOOR_BAND_SOC = 1e-4


def safe_soc(pack, axles, aux_w: float, dt_s: float = 0.1) -> float:
    """The SoC from which the battery cannot limit traction [-]: its discharge limit (and its room to the window's
    bottom over a step of ``dt_s`` [s]) covers the motors' largest DC power (every motor at its peak power
    through the map's lowest efficiency) and the auxiliaries, with 1 % to spare; inf when it never does (or
    the map has no positive efficiency)."""
    bound = aux_w
    for u in (axles.front, axles.rear):
        if u.present != 0.0:
            e_min = float(np.min(u.eta))
            if not e_min > 0.0:
                return math.inf
            bound += u.count * u.peak_power_w / e_min
    bound *= 1.01

    def limit(s):
        e = float(np.interp(s, pack.soc_grid, pack.ocv_grid))
        return min(loops.discharge_limit(s, e, pack), loops.discharge_room(s, e, pack, dt_s))

    if limit(1.0) < bound:
        return math.inf
    lo, hi = pack.discharge_min_soc + FLOOR_BAND_SOC, 1.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if limit(mid) >= bound else (mid, hi)
    return hi


def reference(problem, cycle, step_s: float) -> tuple:
    """(the cycle resampled at the driver's step, its :class:`~blendopt.sim.numbers.Reference`)."""
    ref = cycle.resampled(step_s)
    vref = np.ascontiguousarray(ref.speed_mps, dtype=float)
    grade = np.ascontiguousarray(ref.grade(), dtype=float)
    pt = problem.powertrain
    grid = np.linspace(0.0, max(float(vref.max()) * 1.3, 1.0), 600)
    if pt is not None:
        lim = ptm.traction_force_limit_n(pt, "front", grid) + ptm.traction_force_limit_n(pt, "rear", grid)
    else:
        lim = np.zeros_like(grid)
    return ref, Reference(vref, np.append(np.diff(vref) / float(step_s), 0.0), np.cos(grade), np.sin(grade),
                          0.5 * (grade[1:] + grade[:-1]), np.diff(ref.time_s), np.ascontiguousarray(lim, dtype=float),
                          float(grid[1] - grid[0]))


class ForwardPass(NamedTuple):
    """The motion forward mode's driver made: the reference cycle at its step, the speed at each sample [m/s],
    where the battery cut the driver's command, and the steps where the pass stopped to settle the braking
    before them with the SoC it found there [-]."""

    reference: object
    speed_mps: np.ndarray
    battery_cut: np.ndarray
    settled_at: np.ndarray
    settled_soc: np.ndarray


class _Settler:
    """Settles the battery over stretches of the driver's motion, in time order (one run's own state)."""

    def __init__(self, prep: Prepared, strategy, ref_cycle, v_out):
        self.prep, self.strategy, self.ref_cycle, self.v = prep, strategy, ref_cycle, v_out
        self.start, self.soc = 0, float(prep.settings.initial_soc)
        self.singles_left, self.fixed = SINGLE_RESPLITS, False
        self.stops: list = []  # (step, SoC) of each stop (this run's own)

    def __call__(self, k: int) -> float:
        """The SoC before interval ``k`` [-], every interval before it settled (its braking split and re-split)."""
        prep, strategy, c = self.prep, self.strategy, self.ref_cycle
        r = self.start
        lat = None if c.lateral_accel_mps2 is None else c.lateral_accel_mps2[r:k + 1]
        chunk = prepare_trace(prep.problem, prep.name, c.time_s[r:k + 1], self.v[r:k + 1], c.grade()[r:k + 1], lat,
                              prep.settings, prep.mu, backend=prep.backend, model=prep.model)
        soc0 = float(prep.settings.initial_soc)
        motor_cap, p_cap0 = capacity_at_points(chunk, strategy.capacity, soc0)
        pts = chunk.points
        corner = {"lateral_mps2": pts.lateral_mps2} if strategy.corner_aware and pts.lateral_mps2 is not None else {}
        forces, grip, unmet, _ = first_split(chunk, strategy, motor_cap, soc0, corner)
        p_regen, inputs = battery_inputs(chunk, strategy, forces, motor_cap, p_cap0)
        n = chunk.intervals
        state = BatteryState(np.empty(n + 1), np.empty(n), np.zeros(n, dtype=bool), np.empty(n), np.empty(n))
        resplit = _Resplit(chunk, strategy, motor_cap, forces, grip, unmet, p_regen, corner)
        if self.fixed or strategy.soc_dependent:  # every braking interval at the SoC before it (as evaluate)
            if inputs.has_cap.any():
                fixed_point(chunk, resplit, inputs, state, 0, self.soc)
            else:
                chunk.loops.battery_recursion(0, self.soc, inputs, chunk.pack, state)
        else:
            self.fixed = battery_pass(chunk, resplit, inputs, state, self.soc, self.singles_left)
            self.singles_left -= resplit.count if not self.fixed else 0
        self.start, self.soc = k, float(state.soc[n])
        self.stops.append((k, self.soc))
        return self.soc


def forward_trace(prep: Prepared, strategy, cycle, on_stop=None) -> ForwardPass:
    """The speed trace forward mode's driver makes with a strategy on a cycle, in one causal pass (``on_stop(k)``
    after the k-th stop to settle the battery, when given)."""
    problem, settings = prep.problem, prep.settings
    step = float(settings.forward_step_s)
    ref_cycle, ref = reference(problem, cycle, step)
    axles = prep.axles
    # the loops know one drive unit an axle: with several on one, the driver follows the motors' envelope only and
    # the evaluation says where the battery could not give it (unmet traction)
    single = axles is not None and axles.single
    front, rear = (axles.front, axles.rear) if single else (NO_UNIT, NO_UNIT)
    pack = prep.pack if (prep.pack is not None and single) else NO_PACK
    model, aux = prep.model, float(settings.auxiliary_power_w)
    car = prep.car
    monotone = bool(np.all(np.diff(pack.ocv_grid) >= 0.0))
    drv = Driver(model.mass_kg, settings.driver_kp_per_s, settings.driver_ki_per_s2, prep.mu, step, car.drag_n_per_v2,
                 car.rolling_f0, car.rolling_k_s2pm2, car.weight_n, car.downforce_n_per_v2, aux,
                 safe_soc(pack, axles, aux, step) if pack is not NO_PACK and monotone else math.inf, monotone, FLOOR_BAND_SOC)
    n = ref.speed_mps.size
    v_out, cut = np.zeros(n), np.zeros(n, dtype=bool)
    v_out[0] = ref.speed_mps[0]
    state = DriverState(np.array([ref.speed_mps[0]]), np.zeros(1), np.array([float(settings.initial_soc)]),
                        np.zeros(1, dtype=np.int64), np.zeros(1, dtype=bool))
    settle = _Settler(prep, strategy, ref_cycle, v_out)
    k = 0
    while True:
        k = prep.loops.driver_run(k, state, ref, drv, car, front, rear, pack, (v_out, cut))
        if k < 0:
            break
        state.soc[0] = settle(k)
        state.pending[0] = False
        if on_stop is not None:
            on_stop(len(settle.stops))
    at = np.array([k for k, _ in settle.stops], dtype=np.int64)
    return ForwardPass(ref_cycle, v_out, cut, at, np.array([s for _, s in settle.stops], dtype=float))


def run(prep: Prepared, strategy, cycle, on_stop=None) -> tuple:
    """Forward mode: (the trace, its KPI sums) of the motion the driver makes (:func:`forward_trace`), evaluated
    as a backward run; the trace's ``reference_speed_mps`` is the cycle's."""
    return evaluate_driven(prep, strategy, forward_trace(prep, strategy, cycle, on_stop))


def evaluate_driven(prep: Prepared, strategy, fp: ForwardPass) -> tuple:
    """(the trace, its KPI sums) of a driven motion ``fp`` evaluated as a backward run along the speed it made;
    the trace's ``reference_speed_mps`` is the cycle's (used by this module's and the actuated forward pass)."""
    ref_cycle, v = fp.reference, fp.speed_mps
    ay = ref_cycle.lateral_accel_mps2
    motion = prepare_trace(prep.problem, prep.name, ref_cycle.time_s, v, ref_cycle.grade(),
                           ay if ay is not None and np.size(ay) == np.size(v) else None, prep.settings, prep.mu,
                           backend=prep.backend, model=prep.model)
    trace, sums = evaluate(motion, strategy)
    trace.reference_speed_mps = ref_cycle.speed_mps
    return trace, sums


__all__ = ["FLOOR_BAND_SOC", "ForwardPass", "forward_trace", "reference", "run", "safe_soc"]
