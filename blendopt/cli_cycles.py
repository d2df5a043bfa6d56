"""``blendopt cycle list|stats``."""

from __future__ import annotations

import json

from blendopt import cycle_analysis
from blendopt.cycles import SPEED_UNITS, describe_builtins, get_cycle
from blendopt.problem import load_problem
from blendopt.units import KMH_PER_MPS
from blendopt.vehicle import VehicleModel


def cmd_cycle_list(args) -> int:
    rows = describe_builtins()
    if args.json:
        print(json.dumps({name: src for name, src in rows}, indent=2, sort_keys=True))
        return 0
    for name, src in rows:
        print(f"{name:12s} {src}")
    return 0


def analysis_inputs(problem):
    """(regen force limit of the driven axles as a function of speed, motor base speed [m/s])."""
    pt = problem.powertrain
    if pt is None:
        return None, None
    unit = pt.units[0]

    def limit(v):
        return pt.regen_force_limit_n("front", v) + pt.regen_force_limit_n("rear", v)

    return limit, float(unit.vehicle_speed_mps(unit.motor.base_speed_rpm, pt.wheel_radius_m))


def cmd_cycle_stats(args) -> int:
    problem = load_problem(args.problem)
    cycle = get_cycle(args.cycle, speed_unit=args.speed_unit, step_s=args.step)
    model = VehicleModel.from_problem(problem)
    stats = cycle_analysis.cycle_stats(model, cycle)
    if args.plot:
        from blendopt.plots_cycles import cycle_figures

        limit, base = analysis_inputs(problem)
        cycle_figures(cycle, cycle_analysis.full_analysis(model, cycle, limit, base), args.plot)
    if args.json:
        print(json.dumps(stats, indent=2, sort_keys=True))
        return 0
    print(f"{cycle.name} with {problem.name} ({model.load_state}, {model.mass_kg:.0f} kg)")
    rows = [
        ("distance", f"{stats['distance_km']:.2f} km"),
        ("maximum speed", f"{stats['max_speed_kmh']:.1f} km/h"),
        ("mean speed", f"{stats['mean_speed_kmh']:.2f} km/h"),
        ("maximum deceleration", f"{stats['max_decel_g']:.3f} g"),
        ("mean deceleration", f"{stats['mean_decel_g']:.3f} g"),
        ("traction energy", f"{stats['traction_energy_kwh']:.3f} kWh"),
        ("braking energy", f"{stats['braking_energy_kwh']:.3f} kWh"),
        ("braking share K_dc", f"{stats['braking_share_pct']:.1f} %"),
        ("braking events", f"{stats['braking_events']}"),
    ]
    for label, value in rows:
        print(f"  {label:22s} {value}")
    if args.plot:
        print(f"figures: {args.plot}")
    return 0


def add_commands(sub, finite_float) -> None:
    p = sub.add_parser("cycle", help="drive cycles: list the built-ins, energy analysis")
    csub = p.add_subparsers(dest="cycle_command", required=True, parser_class=type(p))
    q = csub.add_parser("list", help="built-in cycles with their source")
    q.add_argument("--json", action="store_true")
    q.set_defaults(func=cmd_cycle_list)
    q = csub.add_parser("stats", help="Table 2.1 figures and the chapter 2 plots for a vehicle")
    q.add_argument("cycle", help="built-in name (wltc3b, nedc, us06, decel_test) or CSV path")
    q.add_argument("--problem", required=True)
    q.add_argument("--speed-unit", choices=sorted(SPEED_UNITS), help="speed unit when the CSV header does not say")
    q.add_argument("--step", type=finite_float("--step", 1e-6), help="resample to this time step [s]")
    q.add_argument("--json", action="store_true")
    q.add_argument("--plot", metavar="DIR", help="write the figures into DIR")
    q.set_defaults(func=cmd_cycle_stats)
    add_powertrain_command(sub)


def powertrain_report(problem) -> dict:
    """Motors per drive unit and the battery pack, in edge units."""
    out: dict = {"drive_units": [], "battery": None}
    pt = problem.powertrain
    if pt is not None:
        for u in pt.units:
            m = u.motor
            out["drive_units"].append({
                "axle": u.axle, "motor": m.name, "count": u.count, "gear_ratio": u.gear_ratio,
                "transmission_efficiency": u.transmission_efficiency, "peak_torque_nm": m.peak_torque_nm,
                "peak_power_kw": m.peak_power_w / 1e3, "base_speed_rpm": m.base_speed_rpm, "max_speed_rpm": m.max_speed_rpm,
                "regen_cutoff_kmh": float(u.vehicle_speed_mps(m.regen_cutoff_rpm, pt.wheel_radius_m) * KMH_PER_MPS),
                "max_regen_force_n": float(u.regen_force_limit_n(10.0, pt.wheel_radius_m)),
                "efficiency_map": m.efficiency.note,
            })
    b = problem.battery
    if b is not None:
        out["battery"] = {
            "configuration": f"{b.cells_series}s{b.cells_parallel}p", "nominal_energy_kwh": b.nominal_energy_kwh,
            "capacity_ah": b.capacity_ah, "resistance_mohm": b.resistance_ohm * 1e3,
            "ocv_v_at_50pct": float(b.ocv_v(0.5)), "max_charge_power_kw_at_50pct": float(b.max_charge_power_w(0.5) / 1e3),
            "max_discharge_power_kw_at_50pct": float(b.max_discharge_power_w(0.5) / 1e3),
            "soc_window_pct": [b.discharge_min_soc * 100, b.regen_full_below_soc * 100, b.regen_max_soc * 100],
        }
    return out


def cmd_powertrain(args) -> int:
    problem = load_problem(args.problem)
    report = powertrain_report(problem)
    if args.plot:
        from blendopt.plots_powertrain import powertrain_figures

        powertrain_figures(problem, args.plot)
    if args.json:
        print(json.dumps(report, indent=2, sort_keys=True))
        return 0
    for u in report["drive_units"]:
        print(f"{u['axle']} axle: {u['count']} x {u['motor']} ({u['peak_torque_nm']:g} N m, {u['peak_power_kw']:g} kW, "
              f"base {u['base_speed_rpm']:.0f} rpm, max {u['max_speed_rpm']:g} rpm), ratio {u['gear_ratio']:g}, "
              f"regen off below {u['regen_cutoff_kmh']:.1f} km/h, {u['max_regen_force_n']:.0f} N regen at 36 km/h")
        print(f"  efficiency map: {u['efficiency_map']}")
    b = report["battery"]
    if b:
        print(f"battery: {b['configuration']}, {b['nominal_energy_kwh']:.2f} kWh, {b['capacity_ah']:g} Ah, "
              f"{b['resistance_mohm']:.1f} mOhm; at 50 % SoC: OCV {b['ocv_v_at_50pct']:.1f} V, charge <= "
              f"{b['max_charge_power_kw_at_50pct']:.1f} kW, discharge <= {b['max_discharge_power_kw_at_50pct']:.1f} kW")
    if not report["drive_units"] and not b:
        print(f"{problem.name}: no powertrain and no battery defined")
    return 0


def add_powertrain_command(sub) -> None:
    p = sub.add_parser("powertrain", help="motors (envelope, efficiency map) and battery (OCV, power limits)")
    p.add_argument("problem")
    p.add_argument("--json", action="store_true")
    p.add_argument("--plot", metavar="DIR")
    p.set_defaults(func=cmd_powertrain)
