"""Regen capacity per axle from the motors and the battery (power management, Figs. 3.3-3.4).

The motors' regen envelope (with the low-speed fade) gives a tyre force per
axle; the battery's charge power limit at the current SoC (current, voltage
and SoC-window limits) caps the DC power all regenerating motors may send. When
the battery binds, both axles' limits are scaled by one factor.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from blendopt.battery import Battery
from blendopt.powertrain import Powertrain


@dataclass(frozen=True, slots=True)
class RegenLimits:
    """Callable ``(speed_mps, soc) -> (front_max_n, rear_max_n)`` (a RegenCapacity)."""

    powertrain: Powertrain
    battery: Battery | None

    def motor_limits_n(self, speed_mps):
        v = np.asarray(speed_mps, dtype=float)
        return self.powertrain.regen_force_limit_n("front", v), self.powertrain.regen_force_limit_n("rear", v)

    def dc_power_w(self, front_n, rear_n, speed_mps):
        """DC power [W] of regen tyre forces (negative: into the battery)."""
        v = np.asarray(speed_mps, dtype=float)
        return self.powertrain.electrical_power_w("front", -np.asarray(front_n, float), v) + (
            self.powertrain.electrical_power_w("rear", -np.asarray(rear_n, float), v)
        )

    def __call__(self, speed_mps, soc):
        v, s = np.broadcast_arrays(np.asarray(speed_mps, dtype=float), np.asarray(soc, dtype=float))
        front, rear = self.motor_limits_n(v)
        if self.battery is None:
            return front, rear
        p_max = self.battery.max_charge_power_w(s)
        scale = np.ones_like(v)
        binding = -self.dc_power_w(front, rear, v) > p_max
        # P_dc is nearly proportional to the force: fixed-point steps on the binding points
        for _ in range(30):
            if not np.any(binding):
                break
            p = -self.dc_power_w(front * scale, rear * scale, v)
            ratio = np.where(p > 0, p_max / np.where(p > 0, p, 1.0), 0.0)
            scale = np.where(binding, np.minimum(scale * ratio, 1.0), scale)
            if np.all(np.abs(ratio[binding] - 1.0) < 1e-10):
                break
        return front * scale, rear * scale


def regen_capacity(problem) -> RegenLimits | None:
    """The regen capacity of ``problem`` (None without a powertrain)."""
    if problem.powertrain is None:
        return None
    return RegenLimits(problem.powertrain, problem.battery)
