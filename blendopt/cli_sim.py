"""``blendopt simulate``: strategies on drive cycles, KPIs, Table 4.1, chapter 4 figures."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd

from blendopt.cycles import get_cycle
from blendopt.errors import BlendoptError
from blendopt.problem import load_problem
from blendopt.simulate import simulate
from blendopt.strategies import STRATEGIES, strategy_names

THESIS_TABLE = Path(__file__).resolve().parent / "data" / "thesis" / "table_4_1.csv"

TABLE_ROWS = [
    ("braking_share_pct", "Braking energy over traction energy K_dc [%]", "{:.1f}"),
    ("braking_efficiency_pct", "Braking efficiency eta_b [%]", "{:.2f}"),
    ("distance_km", "Travelling distance per cycle [km]", "{:.2f}"),
    ("range_extension_km", "Range extension [km]", "{:.2f}"),
    ("xi_reg_pct", "Regenerated energy xi_reg [%]", "{:.2f}"),
    ("regen_share_pct", "Regen share of braking energy at the wheels [%]", "{:.1f}"),
    ("regen_path_efficiency_pct", "Regen path efficiency wheel -> battery [%]", "{:.1f}"),
]


def thesis_values() -> dict:
    frame = pd.read_csv(THESIS_TABLE, comment="#")
    return {(r["cycle"], r["strategy"]): r for r in frame.to_dict("records")}


def format_table(runs: dict[str, dict[str, dict]]) -> str:
    """Table 4.1 layout: KPI rows, a column per cycle and strategy, thesis value in brackets."""
    thesis = thesis_values()
    cols = [(c, s) for c, strategies in runs.items() for s in strategies]
    width = 18
    head1 = " " * 50 + "".join(f"{c:>{width}s}" for c, _ in cols)
    head2 = " " * 50 + "".join(f"{s:>{width}s}" for _, s in cols)
    lines = [head1, head2]
    for key, label, fmt in TABLE_ROWS:
        cells = []
        for c, s in cols:
            ours = fmt.format(runs[c][s][key])
            ref = thesis.get((c, s), {}).get(key)
            cells.append(f"{ours} ({ref:g})" if ref is not None else ours)
        lines.append(f"{label:50s}" + "".join(f"{cell:>{width}s}" for cell in cells))
    lines.append("(in brackets: thesis Table 4.1; 'Series' = series_fwd, 'Series Optimized' = series_max_regen)")
    return "\n".join(lines)


def cmd_simulate(args) -> int:
    problem = load_problem(args.problem)
    available = strategy_names(problem)
    if args.strategy == "all":
        names = available
    elif args.strategy in available:
        names = [args.strategy]
    elif args.strategy in STRATEGIES:
        raise BlendoptError(f"{problem.source_file}: strategies.{args.strategy}: missing (required by --strategy {args.strategy})")
    else:
        raise BlendoptError(f"--strategy: expected one of {', '.join(available)} or all, got {args.strategy!r}")
    cycles = [get_cycle(c, speed_unit=args.speed_unit) for c in args.cycle]
    runs: dict[str, dict[str, dict]] = {}
    results = {}
    for cycle in cycles:
        runs[cycle.name] = {}
        for name in names:
            res = simulate(problem, name, cycle, args.mode)
            runs[cycle.name][name] = res.kpis
            results[(cycle.name, name)] = res
    if args.plot:
        from blendopt.plots_sim import simulation_figures

        simulation_figures(problem, results, args.plot)
    if args.json:
        docs = [{"cycle": c, "mode": args.mode, "strategies": s} for c, s in runs.items()]
        print(json.dumps(docs[0] if len(docs) == 1 else {"cycles": docs}, indent=2, sort_keys=True))
        return 0
    if args.table:
        print(format_table(runs))
        return 0
    for cycle_name, strategies in runs.items():
        print(f"{cycle_name} ({args.mode}), {problem.name}:")
        print(f"  {'strategy':18s} {'eta_b %':>8s} {'regen %':>8s} {'xi_reg %':>8s} {'range km':>9s} {'SoC end':>8s}  violations")
        for name, k in strategies.items():
            v = k["violations"]
            print(f"  {name:18s} {k['braking_efficiency_pct']:8.2f} {k['regen_share_pct']:8.2f} {k['xi_reg_pct']:8.2f} "
                  f"{k['range_extension_km']:9.3f} {k['soc_end'] * 100:7.2f}%  grip {v['grip']} ece {v['ece']} stability {v['stability']}")
    if args.plot:
        print(f"figures: {args.plot}")
    return 0


def add_commands(sub, finite_float) -> None:
    p = sub.add_parser("simulate", help="run strategies on drive cycles (KPIs of chapter 4, Table 4.1)")
    p.add_argument("problem")
    p.add_argument("--cycle", action="append", required=True,
                   help="built-in cycle (wltc3b, nedc, us06, decel_test) or CSV path; repeat for several")
    p.add_argument("--strategy", default="all", help="strategy name or 'all' (default)")
    p.add_argument("--mode", choices=("backward", "forward"), default="backward")
    p.add_argument("--speed-unit", help="speed unit of a CSV cycle whose header does not say")
    p.add_argument("--json", action="store_true")
    p.add_argument("--table", action="store_true", help="print the thesis' Table 4.1 layout with its values beside")
    p.add_argument("--plot", metavar="DIR", help="write the chapter 4 figures into DIR")
    p.set_defaults(func=cmd_simulate)
