"""Problem-file sections for the motors, the powertrain and the battery.

Kept apart from :mod:`blendopt.problem` so each module stays small; the tables
are optional (a problem without ``[powertrain]`` is a friction-only vehicle).
Data files named in the problem are looked up next to the problem file, then
in the package's ``data/motors`` and ``data/cells``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from blendopt.battery import Battery, OcvCurve
from blendopt.errors import ProblemError
from blendopt.powertrain import DATA_DIR, DriveUnit, EfficiencyMap, Motor, Powertrain
from blendopt.units import radps_to_rpm, rpm_to_radps


def _data_file(t, key: str, subdir: str) -> Path:
    name = t.string(key)
    base = Path(t.file).parent
    for candidate in (base / name, DATA_DIR / subdir / name):
        if candidate.is_file():
            return candidate
    raise t.error(key, f"expected an existing data file (looked in {base} and the package's data/{subdir}), got {name!r}")


def _source_corner(path: Path) -> tuple[float, float]:
    """(peak torque [N m], base speed [rpm]) of a speed,max_trq limits table."""
    frame = pd.read_csv(path, comment="#")
    n = frame.iloc[:, 0].to_numpy(float)
    t = frame.iloc[:, 1].to_numpy(float)
    t_peak = float(t.max())
    p_max = float(np.max(t * rpm_to_radps(n)))
    return t_peak, float(radps_to_rpm(p_max / t_peak))


def _efficiency(t, peak_torque_nm: float, base_speed_rpm: float) -> EfficiencyMap:
    if t.has("constant"):
        eta = t.number("constant")
        t.finish()
        return t.build(EfficiencyMap.constant, eta=eta)
    path = _data_file(t, "file", "motors")
    scaling = t.string("scaling", choices=("base_speed", "none"))
    if scaling == "base_speed":
        limits = _data_file(t, "limits_file", "motors")
        src_t, src_n = _source_corner(limits)
        ts, ns = peak_torque_nm / src_t, base_speed_rpm / src_n
        note = (f"{path.name} scaled: torque x {ts:.4f} (peak {src_t:g} -> {peak_torque_nm:g} N m), "
                f"speed x {ns:.4f} (base {src_n:.0f} -> {base_speed_rpm:.0f} rpm); efficiencies unchanged")
    else:
        ts = ns = 1.0
        note = f"{path.name} as measured"
    t.finish()
    return EfficiencyMap.from_csv(path, ts, ns, note)


def _motor(name: str, t) -> Motor:
    peak_t = t.number("peak_torque_nm")
    peak_p = t.number("peak_power_kw") * 1e3
    values = dict(
        name=name,
        peak_torque_nm=peak_t,
        peak_power_w=peak_p,
        max_speed_rpm=t.number("max_speed_rpm"),
        regen_peak_torque_nm=t.number("regen_peak_torque_nm"),
        regen_peak_power_w=t.number("regen_peak_power_kw") * 1e3,
        regen_cutoff_rpm=t.number("regen_cutoff_rpm"),
        regen_fade_start_rpm=t.number("regen_fade_start_rpm"),
    )
    base = float(radps_to_rpm(peak_p / peak_t)) if peak_t > 0 else 1.0
    values["efficiency"] = _efficiency(t.table("efficiency_map"), peak_t, base)
    motor = t.build(Motor, **values)
    t.finish()
    return motor


def _powertrain(t, motors: dict[str, Motor], vehicle) -> Powertrain:
    units = []
    for ut in t.table_list("drive_units"):
        mname = ut.string("motor", choices=tuple(motors) or ("(define [motors.NAME])",))
        units.append(
            ut.build(
                DriveUnit,
                axle=ut.string("axle", choices=("front", "rear")),
                motor=motors[mname],
                count=ut.integer("count"),
                gear_ratio=ut.number("gear_ratio"),
                transmission_efficiency=ut.number("transmission_efficiency"),
            )
        )
        ut.finish()
    t.finish()
    return Powertrain(units=tuple(units), wheel_radius_m=vehicle.wheel_radius_m)


def _battery(t) -> Battery:
    ct = t.table("cell")
    ocv_path = _data_file(ct, "ocv_file", "cells")
    sw = t.table("soc_window")
    battery = t.build(
        Battery,
        cells_series=t.integer("cells_series"),
        cells_parallel=t.integer("cells_parallel"),
        cell_capacity_ah=ct.number("capacity_ah"),
        cell_nominal_voltage_v=ct.number("nominal_voltage_v"),
        cell_resistance_ohm=ct.number("resistance_ohm"),
        cell_max_voltage_v=ct.number("max_voltage_v"),
        cell_min_voltage_v=ct.number("min_voltage_v"),
        cell_max_charge_current_a=ct.number("max_charge_current_a"),
        cell_max_discharge_current_a=ct.number("max_discharge_current_a"),
        ocv=OcvCurve.from_csv(ocv_path, note=ocv_path.name),
        regen_full_below_soc=sw.number("regen_full_below"),
        regen_max_soc=sw.number("regen_max"),
        discharge_min_soc=sw.number("discharge_min"),
    )
    ct.finish()
    sw.finish()
    t.finish()
    return battery


def read_extensions(root: Any, vehicle: Any) -> tuple[Any, Any, Any]:
    """Read ``[motors.*]``, ``[powertrain]``, ``[battery]`` and ``[simulation]`` if present.

    Returns ``(powertrain, battery, simulation)``; each is ``None`` when its
    table is absent.
    """
    motors = {}
    if root.has("motors"):
        motors = {name: _motor(name, sub) for name, sub in root.tables("motors").items()}
    else:
        root.known.add("motors")
    powertrain = _powertrain(root.table("powertrain"), motors, vehicle) if root.has("powertrain") else None
    root.known.add("powertrain")
    if motors and powertrain is None:
        raise ProblemError(root.file, "powertrain", "missing: [motors] are defined but no [[powertrain.drive_units]] uses them")
    battery = _battery(root.table("battery")) if root.has("battery") else None
    root.known.add("battery")
    simulation = None
    if root.has("simulation"):
        from blendopt.problem_sim import read_simulation

        simulation = read_simulation(root.table("simulation"))
    root.known.add("simulation")
    return powertrain, battery, simulation
