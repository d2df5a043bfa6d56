"""``blendopt cycle list|stats``."""

from __future__ import annotations

import json

from blendopt import cycle_analysis
from blendopt.cycles import SPEED_UNITS, describe_builtins, get_cycle
from blendopt.problem import load_problem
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

    base = unit.motor.base_speed_rpm * 2 * 3.141592653589793 / 60 / unit.gear_ratio * pt.wheel_radius_m
    return limit, base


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
