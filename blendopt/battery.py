"""Battery pack: open-circuit voltage + internal resistance (thesis section 3.2, Fig. 3.2).

Pack = ``series`` x ``parallel`` identical cells. Terminal voltage
U = E(SoC) - R I with the current positive on discharge; terminal power
P = U I. Charge and discharge are limited by cell current, cell voltage
window and the SoC window (regen tapered to zero at the top of the window,
no discharge below its bottom; section 2.2.1 and Figs. 3.3-3.4).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from blendopt.errors import ParameterError, ProblemError


@dataclass(frozen=True, slots=True, kw_only=True)
class OcvCurve:
    """Cell open-circuit voltage against SoC (0..1), linear interpolation, clamped."""

    soc: np.ndarray
    ocv_v: np.ndarray
    note: str = ""

    def __post_init__(self) -> None:
        if self.soc.size < 2 or np.any(np.diff(self.soc) <= 0):
            raise ParameterError("ocv", "an OCV table with strictly increasing SoC", self.soc.size)

    @classmethod
    def from_csv(cls, path: Path, note: str = "") -> OcvCurve:
        """Read ``soc_pct,ocv_V`` (``#`` comments allowed); SoC may be in % or 0..1."""
        try:
            frame = pd.read_csv(path, comment="#")
            soc = frame.iloc[:, 0].to_numpy(float)
            ocv = frame.iloc[:, 1].to_numpy(float)
        except (OSError, ValueError, IndexError) as exc:
            raise ProblemError(str(path), "", f"not a two-column SoC/OCV table ({exc})") from None
        if "pct" in frame.columns[0] or soc.max() > 1.5:
            soc = soc / 100.0
        order = np.argsort(soc)
        return cls(soc=soc[order], ocv_v=ocv[order], note=note)

    def __call__(self, soc):
        return np.interp(np.asarray(soc, dtype=float), self.soc, self.ocv_v)


@dataclass(frozen=True, slots=True, kw_only=True)
class Battery:
    """Battery pack from cells in series and parallel, with its limits."""

    cells_series: int
    cells_parallel: int
    cell_capacity_ah: float
    cell_nominal_voltage_v: float
    cell_resistance_ohm: float
    cell_max_voltage_v: float
    cell_min_voltage_v: float
    cell_max_charge_current_a: float
    cell_max_discharge_current_a: float
    ocv: OcvCurve
    regen_full_below_soc: float
    regen_max_soc: float
    discharge_min_soc: float
    notes: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        for key in ("cells_series", "cells_parallel"):
            v = getattr(self, key)
            if not isinstance(v, int) or v < 1:
                raise ParameterError(key, "a whole number >= 1", v)
        for key in (
            "cell_capacity_ah",
            "cell_nominal_voltage_v",
            "cell_resistance_ohm",
            "cell_max_voltage_v",
            "cell_min_voltage_v",
            "cell_max_charge_current_a",
            "cell_max_discharge_current_a",
        ):
            v = getattr(self, key)
            if not np.isfinite(v) or v <= 0:
                raise ParameterError(key, "a number > 0", v)
        if not self.cell_min_voltage_v < self.cell_max_voltage_v:
            raise ParameterError("cell_max_voltage_v", "cell_min_voltage_v < cell_max_voltage_v [V]", self.cell_max_voltage_v)
        if not 0 <= self.discharge_min_soc < self.regen_full_below_soc <= self.regen_max_soc <= 1:
            raise ParameterError(
                "soc_window",
                "0 <= discharge_min_soc < regen_full_below_soc <= regen_max_soc <= 1",
                (self.discharge_min_soc, self.regen_full_below_soc, self.regen_max_soc),
            )

    # -- pack quantities ----------------------------------------------------
    @property
    def capacity_ah(self) -> float:
        return self.cell_capacity_ah * self.cells_parallel

    @property
    def capacity_as(self) -> float:
        return self.capacity_ah * 3600.0

    @property
    def resistance_ohm(self) -> float:
        return self.cell_resistance_ohm * self.cells_series / self.cells_parallel

    @property
    def nominal_energy_kwh(self) -> float:
        return self.capacity_ah * self.cell_nominal_voltage_v * self.cells_series / 1000.0

    def ocv_v(self, soc):
        """Pack open-circuit voltage E(SoC) [V]."""
        return self.ocv(soc) * self.cells_series

    @property
    def max_charge_current_a(self) -> float:
        return self.cell_max_charge_current_a * self.cells_parallel

    @property
    def max_discharge_current_a(self) -> float:
        return self.cell_max_discharge_current_a * self.cells_parallel

    # -- terminal behaviour ---------------------------------------------------
    def terminal_voltage_v(self, soc, current_a):
        """U = E(SoC) - R I [V] (current positive on discharge)."""
        return self.ocv_v(soc) - self.resistance_ohm * np.asarray(current_a, dtype=float)

    def current_for_power_a(self, soc, power_w):
        """Current [A] that delivers terminal power ``power_w`` (positive discharge).

        Solves P = (E - R I) I for the physical root; powers beyond the maximum
        transferable power E^2/(4R) are clipped to it.
        """
        e = self.ocv_v(soc)
        r = self.resistance_ohm
        p = np.minimum(np.asarray(power_w, dtype=float), e * e / (4 * r))
        return (e - np.sqrt(np.maximum(e * e - 4 * r * p, 0.0))) / (2 * r)

    def regen_soc_factor(self, soc):
        """Regen permission in [0, 1]: 1 below ``regen_full_below_soc``, 0 at ``regen_max_soc``."""
        s = np.asarray(soc, dtype=float)
        width = self.regen_max_soc - self.regen_full_below_soc
        if width <= 0:
            return np.where(s < self.regen_max_soc, 1.0, 0.0)
        return np.clip((self.regen_max_soc - s) / width, 0.0, 1.0)

    def max_charge_current_at_a(self, soc):
        """Largest charge current magnitude [A]: cell current and cell voltage limits, SoC taper."""
        e = self.ocv_v(soc)
        by_voltage = np.maximum(self.cell_max_voltage_v * self.cells_series - e, 0.0) / self.resistance_ohm
        return np.minimum(self.max_charge_current_a, by_voltage) * self.regen_soc_factor(soc)

    def max_charge_power_w(self, soc):
        """Largest power the pack accepts at its terminals [W] (>= 0)."""
        i = self.max_charge_current_at_a(soc)
        return (self.ocv_v(soc) + self.resistance_ohm * i) * i

    def max_discharge_power_w(self, soc):
        """Largest power the pack delivers at its terminals [W] (>= 0); 0 below the SoC window."""
        s = np.asarray(soc, dtype=float)
        e = self.ocv_v(s)
        by_voltage = np.maximum(e - self.cell_min_voltage_v * self.cells_series, 0.0) / self.resistance_ohm
        i = np.minimum(np.minimum(self.max_discharge_current_a, by_voltage), e / (2 * self.resistance_ohm))
        return np.where(s > self.discharge_min_soc, (e - self.resistance_ohm * i) * i, 0.0)

    def step(self, soc, power_w, dt_s):
        """Advance SoC by one step at terminal power ``power_w`` (positive discharge).

        Returns
        -------
        (soc_next, current_a, terminal_voltage_v, chemical_power_w)
            ``chemical_power_w`` = E I, the rate the stored energy falls.
        """
        i = self.current_for_power_a(soc, power_w)
        u = self.terminal_voltage_v(soc, i)
        soc_next = np.asarray(soc, dtype=float) - i * dt_s / self.capacity_as
        return soc_next, i, u, self.ocv_v(soc) * i
