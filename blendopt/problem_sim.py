"""The ``[simulation]`` table."""

from __future__ import annotations

from blendopt.params import SimulationParams


def read_simulation(t) -> SimulationParams:
    sim = t.build(
        SimulationParams,
        initial_soc=t.number("initial_soc"),
        road_grip=t.number("road_grip"),
        auxiliary_power_w=t.number("auxiliary_power_w"),
        forward_step_s=t.number("forward_step_s"),
        driver_kp_per_s=t.number("driver_kp_per_s"),
        driver_ki_per_s2=t.number("driver_ki_per_s2"),
    )
    t.finish()
    return sim
