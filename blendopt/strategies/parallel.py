"""Parallel (hydraulic line fixed by the pedal, regen added) strategies (section 2.6.1)."""

from __future__ import annotations

import numpy as np

from blendopt.params import ParallelParams
from blendopt.strategies.base import BrakeSplit, OperatingPoint, Strategy


class FrictionOnly(Strategy):
    """Friction brakes alone on the K_b line: the baseline (eta_b = 0)."""

    name = "friction"
    architecture = "friction"
    description = "friction only on the fixed K_b line"

    def _split(self, point: OperatingPoint, demand_n, cap_front_n, cap_rear_n) -> BrakeSplit:
        front, rear = self.kb_friction(demand_n)
        zero = np.zeros_like(demand_n)
        return BrakeSplit(front, rear, zero, zero.copy())


class ReferenceParallel(Strategy):
    """The thesis' reference parallel system (section 2.6.1.3, Figs. 2.20-2.22).

    Regen alone on the driven (front) axle below ``regen_only_below_g``; above it
    the hydraulic line grows with the pedal (``friction_gain`` m g per g) on the
    K_b split and regen supplies the rest up to the force-fade cap; regen is
    held at the cap to ``regen_hold_until_g`` and ramped to zero at
    ``regen_zero_at_g``. When the motors or battery cannot give the scheduled
    regen, the driver's extra pedal puts the shortfall on the friction line.
    """

    name = "parallel"
    architecture = "parallel"
    description = "reference parallel: regen alone < 0.1 g, 3500 N fade cap, off at 0.7 g"
    regen_axle = "front"

    def __init__(self, model, brakes, capacity=None, params: ParallelParams | None = None):
        super().__init__(model, brakes, capacity)
        if params is None:
            raise ValueError("the parallel strategy needs its [strategies.parallel] parameters")
        self.params = params

    def scheduled_regen_n(self, decel_g, demand_n):
        """Regen the blending map asks for at a demanded deceleration [N] (Fig. 2.20)."""
        p = self.params
        z = np.asarray(decel_g, dtype=float)
        hydraulic = p.friction_gain * self.model.weight_n * np.maximum(z - p.regen_only_below_g, 0.0)
        ramp = np.clip((p.regen_zero_at_g - z) / (p.regen_zero_at_g - p.regen_hold_until_g), 0.0, 1.0)
        cap = p.fade_cap_n * ramp
        return np.clip(np.minimum(demand_n - hydraulic, cap), 0.0, None)

    def _split(self, point: OperatingPoint, demand_n, cap_front_n, cap_rear_n) -> BrakeSplit:
        cap = cap_front_n if self.regen_axle == "front" else cap_rear_n
        regen = np.minimum(self.scheduled_regen_n(point.decel_g, demand_n), np.maximum(cap, 0.0))
        front, rear = self.kb_friction(demand_n - regen)
        zero = np.zeros_like(demand_n)
        if self.regen_axle == "front":
            return BrakeSplit(front, rear, regen, zero)
        return BrakeSplit(front, rear, zero, regen)
