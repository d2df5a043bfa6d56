"""Unit conversions, used only at the edges (problem files, CLI, plots, reports)."""

from __future__ import annotations

import numpy as np

KMH_PER_MPS = 3.6
J_PER_KWH = 3.6e6
STANDARD_GRAVITY_MPS2 = 9.80665


def kmh_to_mps(speed_kmh):
    """Convert km/h to m/s."""
    return np.asarray(speed_kmh, dtype=float) / KMH_PER_MPS


def mps_to_kmh(speed_mps):
    """Convert m/s to km/h."""
    return np.asarray(speed_mps, dtype=float) * KMH_PER_MPS


def rpm_to_radps(speed_rpm):
    """Convert rev/min to rad/s."""
    return np.asarray(speed_rpm, dtype=float) * (2.0 * np.pi / 60.0)


def radps_to_rpm(speed_radps):
    """Convert rad/s to rev/min."""
    return np.asarray(speed_radps, dtype=float) * (60.0 / (2.0 * np.pi))


def j_to_kwh(energy_j):
    """Convert joules to kWh."""
    return np.asarray(energy_j, dtype=float) / J_PER_KWH
