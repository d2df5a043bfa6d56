"""Acceptance of the optimal tables (issues 10 and 21): each table against its own cycle bound, and the SC19's
optimal strategy against its heuristics at three driver paces. Prints a text table and one JSON line.

Road-cycle cases: urban_fwd (front-driven), its rear-driven copy (the front drive unit moved to the rear axle,
nothing else changed: ``blendopt.vary(problem, {"powertrain.drive_units[0].axle": "rear"})``), urban_awd and
the rear-driven bmw_i3, each with its series and parallel grid table, and the SC19 with its parallel robust
and grid tables, on WLTC, NEDC, US06 and UDDS: the energy the table stores as a
share of the bound of the same rules (``blendopt.design.bound.cycle_bound`` with the problem's ``[rules]``),
the simulator's violation counts (grip, ECE R13H, stability; by the same rules), the table's final
independent check (points over 1 N among ``check_points`` random off-grid points, every cell and box centre)
a fresh check of the table at 100,000 random off-grid points (another seed than the design's) and the best
heuristic of the architecture for reference.

SC19 cases: ``--laps`` laps of its track at driver factors 0.65 (the thesis' pace), 0.8 and 0.9: eta_b of
``optimal`` (the problem's robust table, with its corner move) and of the grid table, of every heuristic with
its violation counts and the braking intervals outside an axle's friction ellipse; the best violation-free
heuristic; at 0.65 the cycle bound and the gap to it [points of eta_b].

Tables are designed once and cached by design digest (``$BLENDOPT_CACHE``).

    BLENDOPT_CACHE=/tmp/optimal-cache python benchmarks/acceptance_optimal.py [--laps 10] [--no-sc19] [--no-urban]
"""

from __future__ import annotations

import argparse
import json
import sys

import blendopt
from blendopt.design.bound import cycle_bound
from blendopt.design.cache import cached_table
from blendopt.design.check import check_table
from blendopt.problem import load_problem
from blendopt.sim import corners, lapsim
from blendopt.sim.simulate import simulate
from blendopt.strategies import STRATEGIES, make_strategy, strategy_names

CYCLES = ("wltc3b", "nedc", "us06", "udds")
URBAN = (("urban_fwd", None), ("urban_fwd_rear", {"powertrain.drive_units[0].axle": "rear"}), ("urban_awd", None),
         ("bmw_i3", None), ("sc19", None))
DRIVER_FACTORS = (0.65, 0.8, 0.9)
FRESH_CHECK_POINTS, FRESH_CHECK_SEED = 100_000, 987_654_321  # a seed no design round uses


def _violations(res) -> dict:
    v = res.kpis.violations
    return {"grip": v.grip, "ece": v.ece, "stability": v.stability}


def urban_rows(name: str, changes: dict | None) -> list[dict]:
    """Every architecture and cycle of one urban car (see the module docstring)."""
    base = load_problem("urban_fwd" if name == "urban_fwd_rear" else name)
    pb = blendopt.vary(base, changes) if changes else base
    rows = []
    # the SC19 (a parallel car: FS rules forbid brake-by-wire) with the table its optimal strategy runs, the
    # robust one, and its grid table
    cases = [("parallel", "robust"), ("parallel", "grid")] if name == "sc19" else [("series", "grid"),
                                                                                   ("parallel", "grid")]
    for arch, kind in cases:
        table = cached_table(pb, arch, kind)
        check = table.meta["check"]
        # and a fresh check at 100,000 random off-grid points (another seed than the design's rounds)
        fresh = check_table(pb, table, FRESH_CHECK_POINTS, seed=FRESH_CHECK_SEED).summary()
        strat = make_strategy(f"optimal_{arch}", pb, table=table)
        heur = [h for h in strategy_names(pb) if STRATEGIES[h].architecture == arch]
        for cyc in CYCLES:
            run = simulate(pb, strat, cyc)
            bound = cycle_bound(pb, cyc, arch)
            best = max(((h, simulate(pb, h, cyc)) for h in heur), key=lambda x: x[1].kpis.regen_energy_kwh)
            rows.append({"problem": name if kind == "grid" or name != "sc19" else f"{name} ({kind})",
                         "architecture": arch, "cycle": cyc,
                         "stored_wh": run.kpis.regen_energy_kwh * 1e3, "bound_wh": bound.recoverable_energy_kwh * 1e3,
                         "share_of_bound_pct": 100.0 * run.kpis.regen_energy_kwh / bound.recoverable_energy_kwh,
                         "violations": _violations(run), "check_points": check["points"],
                         "check_over_1_n": check["over_1_n"], "check_worst_n": check["worst_n"],
                         "fresh_check_points": fresh["points"], "fresh_check_over_1_n": fresh["over_1_n"],
                         "fresh_check_worst_n": fresh["worst_n"],
                         "best_heuristic": best[0], "best_heuristic_wh": best[1].kpis.regen_energy_kwh * 1e3})
    return rows


def sc19_rows(laps: int) -> list[dict]:
    """The SC19 at each driver factor (see the module docstring)."""
    pb = load_problem("sc19")
    arch = pb.strategies["optimal"].architecture
    tables = {"robust": cached_table(pb, arch, "robust"), "grid": cached_table(pb, arch, "grid")}
    rows = []
    for df in DRIVER_FACTORS:
        cycle = lapsim.simulate_race(pb, laps=laps, driver_factor=df).to_cycle()
        ay = corners.interval_lateral_mps2(cycle)
        out = {"driver_factor": df, "laps": laps, "strategies": {}}
        for name in strategy_names(pb):
            if name in ("optimal", "friction"):
                continue
            run = simulate(pb, name, cycle)
            c = corners.corner_braking_summary(pb, run.trace, ay)
            out["strategies"][name] = {"eta_b_pct": run.kpis.braking_efficiency_pct, "violations": _violations(run),
                                       "outside_ellipse": c["front"]["intervals"] + c["rear"]["intervals"]}
        for kind, table in tables.items():
            # the strategy runs a table of the kind [strategies.optimal] names: the grid one through a variant
            # that names it (the same design digest: [strategies] is not a section a design reads)
            p_k = pb if kind == pb.strategies["optimal"].kind else blendopt.vary(pb, {"strategies.optimal.kind": kind})
            run = simulate(p_k, make_strategy("optimal", p_k, table=table), cycle)
            c = corners.corner_braking_summary(pb, run.trace, ay)
            out["strategies"][f"optimal ({kind})"] = {"eta_b_pct": run.kpis.braking_efficiency_pct,
                                                      "violations": _violations(run),
                                                      "outside_ellipse": c["front"]["intervals"] + c["rear"]["intervals"]}
            if kind == "robust" and df == DRIVER_FACTORS[0]:
                b = cycle_bound(pb, cycle, arch)
                k = run.kpis
                out["bound_eta_b_pct"] = 100.0 * b.recoverable_energy_kwh / k.kinetic_braking_energy_kwh
                out["bound_exact_eta_b_pct"] = 100.0 * b.exact_energy_kwh / k.kinetic_braking_energy_kwh
                out["bound_status"] = b.solver_status
                out["gap_to_bound_points"] = out["bound_eta_b_pct"] - k.braking_efficiency_pct
        clean = {n: r for n, r in out["strategies"].items() if not n.startswith("optimal")
                 and not any(r["violations"].values())}
        best = max(clean, key=lambda n: clean[n]["eta_b_pct"]) if clean else None
        out["best_violation_free_heuristic"] = best
        out["optimal_minus_best_points"] = (out["strategies"]["optimal (robust)"]["eta_b_pct"]
                                            - clean[best]["eta_b_pct"]) if best else None
        out["grid_minus_robust_points"] = (out["strategies"]["optimal (grid)"]["eta_b_pct"]
                                           - out["strategies"]["optimal (robust)"]["eta_b_pct"])
        rows.append(out)
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--laps", type=int, default=10, help="laps of the SC19 race at each driver factor")
    ap.add_argument("--no-sc19", action="store_true")
    ap.add_argument("--no-urban", action="store_true")
    ap.add_argument("--only", action="append", help="only these urban problems (urban_fwd, urban_fwd_rear, ...)")
    a = ap.parse_args(argv)
    doc = {"urban": [], "sc19": []}
    if not a.no_urban:
        for name, changes in URBAN:
            if not a.only or name in a.only:
                doc["urban"] += urban_rows(name, changes)
        print(f"{'problem':15} {'arch':9} {'cycle':7} {'stored':>8} {'bound':>8} {'share':>7} {'viol g/e/s':>11} "
              f"{'check>1N':>9} {'100k>1N':>8} {'best heuristic':>18}")
        for r in doc["urban"]:
            v = r["violations"]
            print(f"{r['problem']:15} {r['architecture']:9} {r['cycle']:7} {r['stored_wh']:8.1f} {r['bound_wh']:8.1f} "
                  f"{r['share_of_bound_pct']:6.2f}% {v['grip']:>3}/{v['ece']}/{v['stability']:<5} "
                  f"{r['check_over_1_n']:>9} {r['fresh_check_over_1_n']:>8} {r['best_heuristic']:>18}")
        doc["urban_min_share_pct"] = min(r["share_of_bound_pct"] for r in doc["urban"])
    if not a.no_sc19:
        doc["sc19"] = sc19_rows(a.laps)
        for r in doc["sc19"]:
            s = r["strategies"]
            print(f"SC19 driver factor {r['driver_factor']}: optimal {s['optimal (robust)']['eta_b_pct']:.2f} % "
                  f"(grid {s['optimal (grid)']['eta_b_pct']:.2f} %), best violation-free heuristic "
                  f"{r['best_violation_free_heuristic']} {s[r['best_violation_free_heuristic']]['eta_b_pct']:.2f} %"
                  + (f", bound {r['bound_eta_b_pct']:.2f} % (exact {r['bound_exact_eta_b_pct']:.2f} %), gap "
                     f"{r['gap_to_bound_points']:.2f} points" if "bound_eta_b_pct" in r else ""))
    print(json.dumps(doc, sort_keys=True, default=float))
    return 0


if __name__ == "__main__":
    sys.exit(main())
