"""``blendopt design``: the certified optimal lookup table of a problem (lut.json, lut.csv)."""

from __future__ import annotations

import sys
from pathlib import Path

from blendopt.cli.common import load, print_json
from blendopt.errors import BlendoptError


def figure_stem(*parts: str) -> str:
    """A figure's file stem from its parts (problem, architecture, kind or mode, figure), joined
    by ``_``; characters outside ``[A-Za-z0-9._-]`` become ``_`` so any problem name is a file name."""
    import re

    return re.sub(r"[^A-Za-z0-9._-]", "_", "_".join(str(p) for p in parts if p)).strip(".") or "figure"


def csv_text(table) -> str:
    """The long format: one row per grid point (columns as the issue lists; the robust table has no ``mu``)."""
    header, rows = table.long_rows()
    cols = ["decel_g", "speed_kmh", "soc"] + (["mu"] if "mu" in table.axis_names else []) + [
        "regen_front_n", "regen_rear_n", "friction_front_n", "friction_rear_n", "feasible", "solver_status", "gap_w"]
    pos = [header.index(c) for c in cols]
    lines = [",".join(cols)]
    for r in rows:
        out = []
        for k in pos:
            v = r[k]
            if isinstance(v, bool):
                out.append("true" if v else "false")
            elif isinstance(v, float):
                out.append("" if v != v else repr(round(v, 6)))
            else:
                out.append(str(v))
        lines.append(",".join(out))
    return "\n".join(lines) + "\n"


def summary_lines(table) -> list[str]:
    """The certification summary of a designed table (text)."""
    m = table.meta
    c = m["certification"]
    ch = m["check"]
    lines = [f"table: {m['problem']} {m['architecture']} {m['kind']}, axes "
             + " x ".join(f"{a.name}[{a.values.size}]" for a in table.axes) + f" = {table.feasible.size} cells",
             f"feasible cells: {c['feasible']}  certified: {c['certified']}  uncertified: {c['uncertified']}  "
             f"worst gap: {c['worst_gap_w']:.4g} W  (tolerance {c['tolerance']})",
             "solved: " + ", ".join(f"{k} {v}" for k, v in m["counts"].items()),
             f"checker: {ch['points']} points (cells, box centres, random), violations over 1 N: {ch['over_1_n']}, "
             f"worst {ch['worst_n']:.3g} N" + (f" ({ch['worst_rule']})" if ch.get("worst_rule") else "")]
    if "margins" in m:
        g = m["margins"]
        lines.append(f"margins: {g['rule_margin_n']:g} N inside the axle rules, battery limit less "
                     f"{100 * g['battery_margin_rel']:g} %, {g['pinned_cells']} cells next to infeasible ones (or "
                     f"beside the stability range) in the band interpolation allows; cost "
                     f"{g['stored_power_cost_pct']:.4f} % of the table's stored power")
    d = m.get("design", {})
    if "frames" in d:
        cap = d.get("fade_cap_n")
        lines.append(f"rules: R13H in the {' and '.join(d['frames'])} frame{'s' if len(d['frames']) > 1 else ''}, "
                     f"stability {d.get('stability_margin')}, fade cap "
                     f"{'none' if cap is None else f'{cap:g} N'}; decel_g input: {d.get('decel_axis')}")
    if "backoff" in m:
        b = m["backoff"]
        lost = b.get("cells_made_fallback", 0)
        lines.append(f"back-off: {b['rounds']} round(s), {b['cells_tightened']} cells tightened"
                     + (f", {lost} cells left to the fallback" if lost else "") + ", cost "
                     f"{b['stored_power_cost_pct']:.4f} % of the table's stored power (worst cell "
                     f"{b['stored_power_cost_max_w']:.3g} W); before it: {b['before']['over_1_n']} points over 1 N")
    return lines


def cmd_design(args) -> int:
    """``blendopt design``: design, certify and check a table; write DIR/lut.json and DIR/lut.csv."""
    from blendopt.design.grid import design_table
    from blendopt.io import check_output_dir, write_text

    problem = load(args.problem)
    if problem.design is None:
        raise BlendoptError(f"{problem.source_file}: design: missing ([design] is needed to design tables)")
    if problem.powertrain is None:
        raise BlendoptError(f"{problem.source_file}: powertrain: missing (an optimal table needs a motor to regenerate)")
    out = check_output_dir(args.out, "--out")
    from blendopt.cli.progress import progress_bar
    from blendopt.design.grid import grid_size

    cells = grid_size(problem, args.architecture, args.kind)  # (refuses a grid over the cell limit first)
    if not args.quiet:
        print(f"blendopt: designing the {args.architecture} {args.kind} table of {problem.name} ({cells:,} grid "
              f"points)", file=sys.stderr)
    update, close = progress_bar("designing: NLP points", unit="pt", enabled=not args.quiet)
    kwargs = {}
    if args.check_points is not None:
        kwargs["check_points"] = args.check_points
    try:
        table = design_table(problem, args.architecture, args.kind, progress=update, **kwargs)
    finally:
        close()
    json_path = write_text(Path(out) / "lut.json", table.to_json())
    csv_path = write_text(Path(out) / "lut.csv", csv_text(table))
    paths = []
    if args.plot:
        from blendopt.cli.common import save_figures
        from blendopt.plots.design import design_figures

        # named after problem, architecture and kind: a second design does not overwrite the first
        figs = design_figures(problem, table)
        paths = save_figures(args, {figure_stem(problem.name, args.architecture, args.kind, stem): fig
                                    for stem, fig in figs.items()})
    if args.json:
        print_json({"lut_json": str(json_path), "lut_csv": str(csv_path), "certification": table.meta["certification"],
                     "check": table.meta["check"], "counts": table.meta["counts"],
                     "backoff": {k: v for k, v in table.meta.get("backoff", {}).items()}})
        return 0
    for line in summary_lines(table):
        print(line)
    print(f"wrote {json_path}")
    print(f"wrote {csv_path}")
    for p in paths:
        print(f"figure: {p}")
    return 0
