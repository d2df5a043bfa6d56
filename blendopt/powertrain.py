"""Electric motors and drivelines (thesis sections 2.1 and 3.3, Figs. 2.1, 3.5, 3.6).

A motor has a torque-speed envelope for traction and for regeneration (peak
torque up to base speed, then constant power, zero at the speed limit), a
two-quadrant motor+inverter efficiency map, and a regen fade at low speed that
ramps the regen torque to zero at the cut-off speed. A drive unit puts one or
more identical motors on an axle through a gear ratio and a transmission
efficiency. Motor torque and power are signed: regeneration is negative.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.interpolate import RectBivariateSpline

from blendopt.errors import ParameterError, ProblemError
from blendopt.units import radps_to_rpm, rpm_to_radps

DATA_DIR = Path(__file__).resolve().parent / "data"


@dataclass(frozen=True, slots=True, kw_only=True)
class EfficiencyMap:
    """Motor+inverter efficiency over (speed [rpm], signed torque [N m]).

    Interpolated bilinearly; outside the measured range the edge value is used.
    """

    speed_rpm: np.ndarray
    torque_nm: np.ndarray
    eta: np.ndarray
    note: str = ""
    _interp: RectBivariateSpline | None = field(default=None, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.eta.shape != (self.speed_rpm.size, self.torque_nm.size):
            raise ParameterError("efficiency_map", "a speed x torque grid", self.eta.shape)
        if not np.all((self.eta > 0) & (self.eta <= 1)):
            raise ParameterError("efficiency_map", "efficiencies in (0, 1]", float(self.eta.min()))
        # degree-1 tensor spline = bilinear interpolation, evaluated point-wise by FITPACK
        interp = RectBivariateSpline(self.speed_rpm, self.torque_nm, self.eta, kx=1, ky=1, s=0)
        object.__setattr__(self, "_interp", interp)

    @classmethod
    def constant(cls, eta: float) -> EfficiencyMap:
        """A flat map (closed-form checks, or a motor without data)."""
        if not 0 < eta <= 1:
            raise ParameterError("efficiency_map.constant", "an efficiency 0 < eta <= 1 [-]", eta)
        return cls(
            speed_rpm=np.array([0.0, 1e6]),
            torque_nm=np.array([-1e6, 1e6]),
            eta=np.full((2, 2), float(eta)),
            note=f"constant {eta:g}",
        )

    @classmethod
    def from_csv(cls, path: Path, torque_scale: float = 1.0, speed_scale: float = 1.0, note: str = "") -> EfficiencyMap:
        """Read a rows-rpm x columns-Nm map (``#`` comment lines allowed), scaling both axes."""
        try:
            frame = pd.read_csv(path, comment="#", index_col=0)
            torque = np.asarray([float(c) for c in frame.columns]) * torque_scale
            speed = np.asarray(frame.index, dtype=float) * speed_scale
            eta = frame.to_numpy(dtype=float)
        except (OSError, ValueError) as exc:
            raise ProblemError(str(path), "", f"not a speed x torque efficiency table ({exc})") from None
        return cls(speed_rpm=speed, torque_nm=torque, eta=eta, note=note)

    def __call__(self, torque_nm, speed_rpm):
        """Efficiency at signed torque [N m] and speed [rpm] (clamped to the map)."""
        t = np.clip(np.asarray(torque_nm, dtype=float), self.torque_nm[0], self.torque_nm[-1])
        n = np.clip(np.abs(np.asarray(speed_rpm, dtype=float)), self.speed_rpm[0], self.speed_rpm[-1])
        t, n = np.broadcast_arrays(t, n)
        return self._interp.ev(n.ravel(), t.ravel()).reshape(t.shape)


@dataclass(frozen=True, slots=True, kw_only=True)
class Motor:
    """One electric machine (section 3.3): envelope, regen fade and efficiency map."""

    name: str
    peak_torque_nm: float
    peak_power_w: float
    max_speed_rpm: float
    regen_peak_torque_nm: float
    regen_peak_power_w: float
    regen_cutoff_rpm: float
    regen_fade_start_rpm: float
    efficiency: EfficiencyMap

    def __post_init__(self) -> None:
        for key in ("peak_torque_nm", "peak_power_w", "max_speed_rpm", "regen_peak_torque_nm", "regen_peak_power_w"):
            value = getattr(self, key)
            if not np.isfinite(value) or value <= 0:
                raise ParameterError(key, "a number > 0", value)
        if not 0 <= self.regen_cutoff_rpm <= self.regen_fade_start_rpm < self.max_speed_rpm:
            raise ParameterError(
                "regen_fade_start_rpm",
                "0 <= regen_cutoff_rpm <= regen_fade_start_rpm < max_speed_rpm [rpm]",
                (self.regen_cutoff_rpm, self.regen_fade_start_rpm),
            )

    @property
    def base_speed_rpm(self) -> float:
        """Corner of the traction envelope: peak power / peak torque [rpm]."""
        return float(radps_to_rpm(self.peak_power_w / self.peak_torque_nm))

    def max_torque_nm(self, speed_rpm):
        """Traction torque limit [N m] (>= 0): T_peak to base speed, then P/omega, 0 at the limit."""
        n = np.abs(np.asarray(speed_rpm, dtype=float))
        omega = rpm_to_radps(np.maximum(n, 1e-9))
        t = np.minimum(self.peak_torque_nm, self.peak_power_w / omega)
        return np.where(n < self.max_speed_rpm, t, 0.0)

    def regen_fade(self, speed_rpm):
        """Low-speed regen factor in [0, 1]: linear from fade start down to the cut-off."""
        n = np.abs(np.asarray(speed_rpm, dtype=float))
        width = self.regen_fade_start_rpm - self.regen_cutoff_rpm
        if width <= 0:
            return np.where(n > self.regen_cutoff_rpm, 1.0, 0.0)
        return np.clip((n - self.regen_cutoff_rpm) / width, 0.0, 1.0)

    def max_regen_torque_nm(self, speed_rpm):
        """Regen torque magnitude limit [N m] (>= 0), including the low-speed fade."""
        n = np.abs(np.asarray(speed_rpm, dtype=float))
        omega = rpm_to_radps(np.maximum(n, 1e-9))
        t = np.minimum(self.regen_peak_torque_nm, self.regen_peak_power_w / omega)
        return np.where(n < self.max_speed_rpm, t, 0.0) * self.regen_fade(n)

    def electrical_power_w(self, torque_nm, speed_rpm):
        """DC power [W] for a signed torque: P_m/eta in traction, P_m*eta in regen (negative)."""
        t = np.asarray(torque_nm, dtype=float)
        p_mech = t * rpm_to_radps(speed_rpm)
        eta = self.efficiency(t, speed_rpm)
        return np.where(p_mech >= 0.0, p_mech / eta, p_mech * eta)


@dataclass(frozen=True, slots=True, kw_only=True)
class DriveUnit:
    """``count`` identical motors on one axle through ``gear_ratio``."""

    axle: str
    motor: Motor
    count: int
    gear_ratio: float
    transmission_efficiency: float

    def __post_init__(self) -> None:
        if self.axle not in ("front", "rear"):
            raise ParameterError("axle", "'front' or 'rear'", self.axle)
        if not isinstance(self.count, int) or self.count < 1:
            raise ParameterError("count", "a whole number >= 1", self.count)
        if not self.gear_ratio > 0:
            raise ParameterError("gear_ratio", "a number > 0 [-]", self.gear_ratio)
        if not 0 < self.transmission_efficiency <= 1:
            raise ParameterError("transmission_efficiency", "an efficiency 0 < eta <= 1 [-]", self.transmission_efficiency)

    def motor_speed_rpm(self, speed_mps, wheel_radius_m):
        """Motor speed [rpm] at a vehicle speed (no slip)."""
        return radps_to_rpm(np.asarray(speed_mps, dtype=float) / wheel_radius_m * self.gear_ratio)

    def vehicle_speed_mps(self, motor_speed_rpm, wheel_radius_m):
        """Vehicle speed [m/s] at a motor speed (inverse of :meth:`motor_speed_rpm`)."""
        return rpm_to_radps(motor_speed_rpm) / self.gear_ratio * wheel_radius_m

    def regen_force_limit_n(self, speed_mps, wheel_radius_m):
        """Largest regen tyre force of the unit [N] (motor limit through the gear, losses included)."""
        n = self.motor_speed_rpm(speed_mps, wheel_radius_m)
        t = self.motor.max_regen_torque_nm(n)
        # the wheel torque feeding the motor exceeds the motor torque by the gear losses
        return self.count * t * self.gear_ratio / (self.transmission_efficiency * wheel_radius_m)

    def traction_force_limit_n(self, speed_mps, wheel_radius_m):
        """Largest traction tyre force of the unit [N]."""
        n = self.motor_speed_rpm(speed_mps, wheel_radius_m)
        t = self.motor.max_torque_nm(n)
        return self.count * t * self.gear_ratio * self.transmission_efficiency / wheel_radius_m

    def electrical_power_w(self, tyre_force_n, speed_mps, wheel_radius_m):
        """DC power [W] of the unit for a signed tyre force (traction > 0, regen < 0)."""
        f = np.asarray(tyre_force_n, dtype=float)
        n = self.motor_speed_rpm(speed_mps, wheel_radius_m)
        eta_t = self.transmission_efficiency
        wheel_torque = f * wheel_radius_m / self.count
        motor_torque = np.where(f >= 0, wheel_torque / (self.gear_ratio * eta_t), wheel_torque * eta_t / self.gear_ratio)
        return self.count * self.motor.electrical_power_w(motor_torque, n)


@dataclass(frozen=True, slots=True, kw_only=True)
class Powertrain:
    """All drive units of a vehicle."""

    units: tuple[DriveUnit, ...]
    wheel_radius_m: float

    def axle_units(self, axle: str) -> tuple[DriveUnit, ...]:
        return tuple(u for u in self.units if u.axle == axle)

    @property
    def driven_axles(self) -> tuple[str, ...]:
        return tuple(a for a in ("front", "rear") if self.axle_units(a))

    def _axle_sum(self, axle: str, speed_mps, limit: str):
        v = np.asarray(speed_mps, dtype=float)
        total = np.zeros_like(v)
        for unit in self.axle_units(axle):
            total = total + getattr(unit, limit)(v, self.wheel_radius_m)
        return total

    def regen_force_limit_n(self, axle: str, speed_mps):
        """Motor-limited regen tyre force on an axle [N] (0 if the axle has no motor)."""
        return self._axle_sum(axle, speed_mps, "regen_force_limit_n")

    def traction_force_limit_n(self, axle: str, speed_mps):
        """Motor-limited traction tyre force on an axle [N]."""
        return self._axle_sum(axle, speed_mps, "traction_force_limit_n")

    def electrical_power_w(self, axle: str, tyre_force_n, speed_mps):
        """DC power [W] of an axle's units for a signed tyre force shared by their limits."""
        f = np.asarray(tyre_force_n, dtype=float)
        v = np.asarray(speed_mps, dtype=float)
        units = self.axle_units(axle)
        if not units:
            return np.zeros(np.broadcast(f, v).shape)
        if len(units) == 1:
            return units[0].electrical_power_w(f, v, self.wheel_radius_m)
        limits = [u.regen_force_limit_n(v, self.wheel_radius_m) + u.traction_force_limit_n(v, self.wheel_radius_m) for u in units]
        total = sum(limits)
        power = 0.0
        for unit, lim in zip(units, limits, strict=True):
            share = np.where(total > 0, lim / np.where(total > 0, total, 1.0), 1.0 / len(units))
            power = power + unit.electrical_power_w(f * share, v, self.wheel_radius_m)
        return power
