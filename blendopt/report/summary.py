"""summary.md of a study: the stages, the thesis' tables beside ours, the certification, the bounds, the files.

Every number is read from the problem or the study's results (``blendopt.study.StudyResult``, read by
attribute); what differs from the thesis and why is :mod:`blendopt.report.differences`.
"""

from __future__ import annotations

import math

from blendopt import thesis
from blendopt._version import __version__
from blendopt.report.common import markdown_table
from blendopt.report.differences import differences_section
from blendopt.report.tables import markdown_table_2_1, markdown_table_4_1
from blendopt.strategies.registry import BOUND_CASES

MARKER = "<!-- blendopt study -->"  # first line of summary.md: marks a folder the study may replace
STAGES = ("cycles", "design", "simulate", "bound", "export", "figures", "replay")  # in summary.md's order
__all__ = ["MARKER", "STAGES", "bound_case_of", "summary_markdown", "table_files"]


def table_files(architecture: str) -> dict[str, str]:
    """The export format -> path (relative to the study folder) of one architecture's table."""
    base = f"tables/{architecture}"
    return {"json": f"{base}/lut.json", "csv": f"{base}/lut.csv", "mat": f"{base}/lut.mat",
            "cdfx": f"{base}/lut.cdfx", "c": f"{base}/c"}


def _find(meta, key: str):
    """The first value of ``key`` anywhere in a nested dict (None if absent)."""
    if isinstance(meta, dict):
        if key in meta:
            return meta[key], True
        for v in meta.values():
            found = _find(v, key)
            if found[1]:
                return found
    return None, False


def bound_case_of(strategy: str, tables: dict) -> str | None:
    """The bound whose rules a strategy keeps, as its registry entry declares (None: none, friction); a
    table-driven one's by its table: a parallel table keeps the problem's fade cap, a series one its design's
    ``fade_cap_n`` (lifted when it has none)."""
    from blendopt.strategies import registry

    e = registry.entry(strategy)
    if e is None or e.bound != "table":
        return None if e is None else e.bound
    arch = e.table if e.table in registry.TABLE_ARCHITECTURES else next(iter(tables), None)
    if arch == "parallel":
        return "parallel"
    cap, found = _find(tables["series"].meta, "fade_cap_n") if "series" in tables else (None, False)
    return "series" if found and cap is not None and math.isfinite(float(cap)) else "series_no_cap"


def _stage_section(res) -> list[str]:
    rows = []
    for name in STAGES:
        s = res.stages.get(name)
        if s is None:
            continue
        rows.append([name, "ran" if s.ran else "**not run**", s.note if s.ran else s.note.removeprefix("not run: ")])
    return ["## Stages", "", markdown_table(["stage", "status", "detail"], rows, "lll"), ""]


def _table_2_1_section(res) -> list[str]:
    p = res.problem
    lines = ["## Table 2.1: cycle characteristics concerning braking", ""]
    beside = p.name == thesis.URBAN_PROBLEM
    car = f"{res.stats[0]['vehicle_mass_kg']:.0f} kg, the problem's design load state" if res.stats else ""
    lines.append(f"{p.name} ({car}); " + ("the thesis' value in brackets." if beside else
                 "the thesis' Table 2.1 belongs to urban_fwd, so no thesis values are shown."))
    lines += ["", markdown_table_2_1(p, res.stats), ""]
    return lines


def _table_4_1_section(res) -> list[str]:
    p = res.problem
    beside = p.name == thesis.URBAN_PROBLEM
    lines = ["## Table 4.1: strategies on the cycles", "",
             f"Backward simulation from {p.simulation.initial_soc * 100:g} % SoC (section 4.3)" + ("; the thesis' value in brackets where it has one "
             "(WLTC and NEDC; its 'Series' is series_fwd, 'Series Optimized' series_max_regen)." if beside else
             "; the thesis' Table 4.1 belongs to urban_fwd, so no thesis values are shown."),
             "eta_b follows eq. 4.1 as printed (energy into the battery over the kinetic energy lost while "
             "braking); eta_w divides the same energy by the brake work at the wheels.", ""]
    for c in res.cycles:
        lines += [f"### {c.name}", "", markdown_table_4_1(p, res.runs, c.name), ""]
        notes = []
        for r in res.runs:
            k = r.kpis
            if r.cycle != c.name:
                continue
            v = k.violations
            if v.grip or v.ece or v.stability:
                notes.append(f"{r.strategy}: violation events grip {v.grip:g}, ECE R13H {v.ece:g}, "
                             f"stability {v.stability:g}")
            if k.unmet_braking_kwh > 0:
                notes.append(f"{r.strategy}: grip could not give {k.unmet_braking_kwh * 1000:.1f} Wh of braking")
            if k.unmet_traction_kwh > 0:
                notes.append(f"{r.strategy}: {k.unmet_traction_kwh * 1000:.1f} Wh of traction unmet")
        if notes:
            lines += [f"- {n}" for n in notes] + [""]
    return lines


def _table_5_5_section(res) -> list[str]:
    """Table 5.5 (the SC19 on its endurance): every run, the thesis' value in brackets where it has one."""
    p = res.problem
    start = p.simulation.initial_soc * 100 if p.simulation is not None else float("nan")
    lines = ["## Table 5.5: strategies on the endurance", "",
             f"Backward simulation from {start:.0f} % SoC; the thesis' value in brackets where it has one (its "
             "'Accelerator contribution' is accel_pedal, '0.6g/0.8g strategy' brake_0p6g/brake_0p8g; logged 2019 "
             "Spain endurance). eta_b is eq. 4.1 as printed.", ""]
    ref = {(r.strategy): row for r in res.runs
           for (cyc, name), row in thesis.reference_results(p.name)[0].items() if name == r.strategy and cyc == r.cycle}
    keys = [("braking_share_pct", "K_dc [%]", "{:.1f}"), ("braking_efficiency_pct", "eta_b [%]", "{:.2f}"),
            ("brake_work_efficiency_pct", "eta_w [%]", "{:.2f}"), ("distance_km", "distance [km]", "{:.2f}"),
            ("range_extension_km", "range extension [km]", "{:.2f}"), ("xi_reg_pct", "xi_reg [%]", "{:.2f}"),
            ("regen_energy_kwh", "into the battery [kWh]", "{:.3f}"), ("soc_end", "SoC at the end [-]", "{:.3f}")]
    for c in res.cycles:
        runs = [r for r in res.runs if r.cycle == c.name]
        rows = []
        for key, label, fmt in keys:
            cells = []
            for r in runs:
                row = ref.get(r.strategy, {})
                val = row.get(key) if row.get(key) not in (None, "") else None
                cells.append(fmt.format(getattr(r.kpis, key)) + (f" ({float(val):g})" if val is not None else ""))
            rows.append([label] + cells)
        lines += [f"### {c.name}", "", markdown_table(["KPI"] + [r.strategy for r in runs], rows), ""]
    return lines


def _fsae_section(res) -> list[str]:
    """Braking in corners and the four-motor checks (:func:`fsae_stage`)."""
    if not res.fsae:
        return []
    lines = ["## Braking in corners (friction ellipse per axle, section 1.6.3)", "",
             "Per run: braking intervals whose longitudinal force leaves the axle's friction ellipse beside the "
             "lateral force it carries (steady yaw balance F_y1 = m a_y b/L, F_y2 = m a_y a/L; `blendopt fsae "
             "corners`). `optimal` cuts regen where an axle would leave it; `optimal_ignoring_corners` is the same "
             "table with the lateral acceleration ignored.", ""]
    for cname, rows in res.fsae.get("corners", {}).items():
        table = []
        for name, r in rows.items():
            table.append([name, str(r["front"]["intervals"]), f"{r['front']['worst_excess_n']:.1f}",
                          f"{r['front']['peak_combined_use']:.3f}", str(r["rear"]["intervals"]),
                          f"{r['rear']['worst_excess_n']:.1f}", f"{r['rear']['peak_combined_use']:.3f}"])
        first = next(iter(rows.values()), None)
        lines += [f"### {cname}", ""]
        if first:
            lines += [f"{first['braking_intervals']} braking intervals, {first['braking_in_corners']} with "
                      f"|a_y| > 0.1 g; grip mu = {first['mu']:g}.", ""]
        lines += [markdown_table(["strategy", "front: intervals outside", "front: worst [N]",
                                         "front: peak use", "rear: intervals outside", "rear: worst [N]",
                                         "rear: peak use"], table), ""]
        ign = rows.get("optimal_ignoring_corners")
        if ign is not None:
            lines += [f"Ignoring the lateral acceleration, the optimal table leaves the ellipse in "
                      f"{ign['front']['intervals']} front and {ign['rear']['intervals']} rear braking intervals "
                      f"(worst {max(ign['front']['worst_excess_n'], ign['rear']['worst_excess_n']):.1f} N) and "
                      f"reaches eta_b {ign['braking_efficiency_pct']:.2f} %.", ""]
    checked = [fm["dense_search"]["cells"] for fm in res.fsae.get("four_motor", {}).values()]
    cells = "/".join(str(c) for c in dict.fromkeys(checked)) or "no"
    lines += ["## Four motors: the certified allocation", "",
              "Left/right symmetric in straight braking (unequal forces would yaw the car): each axle's two motors "
              "share its regen equally, and the per-axle problem is certified by the piecewise-quadratic frontier "
              "search. Cross-check: a dense search over the front share and the total regen, written from the "
              f"reduced bounds alone, on {cells} feasible cells (`blendopt.design.multi.cross_check`).", ""]
    for arch, fm in res.fsae.get("four_motor", {}).items():
        d = fm["dense_search"]
        gains = ", ".join(f"{k} {v:.0f} W" for k, v in fm["symmetry_gain_w"].items())
        lines += [f"- {arch}: {d['cells']} cells, search grid {d['shares']} shares x {d['totals']} totals; the "
                  f"search beats the table at {d['search_beats_table']} cells (largest gain "
                  f"{d['max_search_gain_over_table_w']:.3g} W) and exceeds the bound at {d['search_above_bound']}.",
                  f"- what unequal left/right torques could add at most per axle (concave-envelope gap of one "
                  f"motor's derived map, light braking): {gains}; not used (yaw moment).", ""]
    return lines


def _certification_section(res) -> list[str]:
    lines = ["## Optimal tables: certification", ""]
    st = res.stages.get("design")
    if not res.tables:
        lines += [f"Not run: {st.note.removeprefix('not run: ') if st else 'designer not available'}. "
                  "No optimal strategy was simulated and no table exported.", ""]
        return lines
    rows = []
    for arch, t in res.tables.items():
        c = t.meta.get("certification") or t.certification()
        chk = t.meta.get("check") or {}
        shape = " x ".join(str(n) for n in t.shape)
        bytes_ = ""
        for e in res.exports.get(arch, []):
            if e.format == "c":
                bytes_ = f"{e.const_bytes}"
        rows.append([arch, f"{shape} ({', '.join(t.axis_names)})", f"{c['feasible']}/{c['cells']}",
                     f"{c['certified']}", f"{c['uncertified']}", f"{c['worst_gap_w']:.3g}",
                     ", ".join(f"{k} {v}" for k, v in sorted(chk.items())
                               if isinstance(v, (int, str)) and k not in ("includes", "seed")) or "-",
                     bytes_ or "-", t.digest()[:16]])
    lines += [markdown_table(["table", "grid", "feasible cells", "certified", "uncertified",
                                     "worst gap [W]", "checker", "C constant data [byte]", "digest"], rows,
                                    "llrrrrlrl"), ""]
    tol = next(iter(res.tables.values())).meta.get("certification", {}).get("tolerance")
    if tol:
        lines += [f"A cell is certified when its gap to the independent upper bound is at most {tol}.", ""]
    if res.exports:
        lines.append("Exported (every format of `blendopt export`; `tables/SHA256SUMS` holds the sha256 of each file):")
        for arch in res.exports:
            lines.append(f"- {arch}: " + ", ".join(f"`{p}`" for p in table_files(arch).values()))
        lines.append("")
    return lines


def _bound_label(b) -> str:
    cap = "no fade cap" if b.fade_cap_n is None else f"fade cap {b.fade_cap_n:.0f} N"
    return f"{b.architecture}, {cap}"


def _bound_section(res) -> list[str]:
    lines = ["## Cycle bounds and gaps", ""]
    if not res.bounds:
        st = res.stages.get("bound")
        lines += [f"Not run: {st.note.removeprefix('not run: ') if st else 'cycle bound not available'}.", ""]
        return lines
    lines += ["Upper bound on the energy any strategy keeping a set of rules can put into the battery on the cycle "
              "(`blendopt.design.bound.cycle_bound`: grip, ECE R13H, the motor and battery limits, the architecture, "
              "and the force-fade cap or not). Each strategy's gap (bound less what it stored, kWh and % of the "
              "bound) is given to every bound; **bold** is the bound of the rules the strategy keeps (the series "
              "heuristics have no fade cap; the parallel ones keep the problem's).", ""]
    cases = [case for case in BOUND_CASES if any(key[1] == case for key in res.bounds)]
    for c in res.cycles:
        lines += [f"### {c.name}", ""]
        k = next((r.kpis for r in res.runs if r.cycle == c.name), None)
        for case in cases:
            b = res.bounds.get((c.name, case))
            if b is not None and k is not None:
                cap = b.recoverable_energy_kwh
                eta_b = 100 * cap / k.kinetic_braking_energy_kwh if k.kinetic_braking_energy_kwh > 0 else 0.0
                eta_w = 100 * cap / k.braking_energy_kwh if k.braking_energy_kwh > 0 else 0.0
                lines.append(f"- bound {_bound_label(b)}: {cap:.4f} kWh into the battery (eta_b <= {eta_b:.2f} %, "
                             f"eta_w <= {eta_w:.2f} %), solver status {b.solver_status}")
        rows, over = [], []
        for r in res.runs:
            if r.cycle != c.name or bound_case_of(r.strategy, res.tables) is None:
                continue
            own = bound_case_of(r.strategy, res.tables)
            got = r.kpis.regen_energy_kwh
            cells = []
            for case in cases:
                b = res.bounds.get((c.name, case))
                if b is None:
                    cells.append("-")
                    continue
                gap = b.recoverable_energy_kwh - got
                text = f"{gap:.4f} ({gap / b.recoverable_energy_kwh * 100:.1f} %)" if b.recoverable_energy_kwh > 0 \
                    else f"{gap:.4f}"
                if case == own:
                    text = f"**{text}**"
                    if gap < -5e-5:
                        over.append((r.strategy, -gap, _bound_label(b), r.kpis.violations))
                cells.append(text)
            rows.append([r.strategy, f"{got:.4f}"] + cells)
        header = ["strategy", "stored [kWh]"] + [f"gap to {_bound_label(res.bounds[(c.name, case)])}"
                                                 for case in cases if (c.name, case) in res.bounds]
        lines += ["", markdown_table(header, rows), ""]
        if over:
            for s, e, label, v in over:
                broken = v.grip + v.ece + v.stability
                if broken:  # it stores more by breaking the rules the bound keeps: say so, not "the bound fails"
                    lines.append(f"- {s} stores {e:.4f} kWh more than the bound of its rules ({label}) while breaking "
                                 f"them: {broken:g} violation event{'' if broken == 1 else 's'} (grip {v.grip:g}, ECE R13H {v.ece:g}, "
                                 f"stability {v.stability:g}); the bound holds for strategies that keep its rules.")
                else:
                    lines.append(f"- **{s} stores {e:.4f} kWh more than the bound of its rules ({label})** with no "
                                 "violation counted: the bound does not hold for it here; a bound must never be "
                                 "beaten by a strategy that keeps its rules.")
            lines.append("")
    if getattr(res, "rule_costs", None):  # issue 21: what each optional rule of [rules] costs
        from blendopt.design.rulecost import rule_cost_lines

        lines += rule_cost_lines(res.rule_costs)
    return lines


def summary_markdown(res) -> str:
    """summary.md of a study (deterministic: fixed precision, no timestamps, no paths outside the folder)."""
    p = res.problem
    cycles = ", ".join(c.name for c in res.cycles)
    strategies = ", ".join(dict.fromkeys(r.strategy for r in res.runs))
    lines = [MARKER, f"# blendopt study: {p.name}", "",
             f"{p.description}" if p.description else "",
             "",
             f"- problem digest: `{p.digest[:16]}`; blendopt {__version__}",
             f"- cycles (the problem's `[problem] cycles`): {cycles}",
             f"- strategies: {strategies}",
             f"- regenerate: `blendopt study {p.name} --out results/{p.name}` (byte-identical apart from the figures)",
             ""]
    lines += _stage_section(res)
    lines += _table_2_1_section(res)
    lines += _table_5_5_section(res) if res.problem.name == thesis.FSAE_PROBLEM else _table_4_1_section(res)
    lines += _certification_section(res)
    lines += _fsae_section(res)
    lines += getattr(res, "replay", {}).get("summary", [])  # issue 22: the logged trips' section
    lines += _bound_section(res)
    lines += differences_section(res)
    figs = sorted(res.figures)
    lines += ["## Files", "", "- `study.json`: every number above (6 significant digits); `table_2_1.csv`; "
              "`runs/CYCLE/STRATEGY.json`: the KPIs of each run"
              + ("; `bounds/CYCLE_CASE.json`" if res.bounds else "")
              + ("; `tables/ARCH/`: the optimal tables in every export format" if res.tables else "")]
    if figs:
        lines.append(f"- `figures/` ({len(figs)} PNG): " + ", ".join(f"`{f}.png`" for f in figs))
    lines.append("")
    return "\n".join(lines)
