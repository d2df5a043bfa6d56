"""The ``[simulation]`` table."""

from __future__ import annotations

from blendopt.params import SimulationParams


def read_simulation(t) -> SimulationParams:
    return t.numbers_into(
        SimulationParams,
        "initial_soc",
        "road_grip",
        "auxiliary_power_w",
        "forward_step_s",
        "driver_kp_per_s",
        "driver_ki_per_s2",
    )
