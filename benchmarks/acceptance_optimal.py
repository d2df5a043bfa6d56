"""Acceptance of the optimal tables (issue 10): eta_b of each architecture's optimal table against the best
heuristic of that architecture on WLTC, NEDC and US06, with the violation counts. Prints a text table and one
JSON line. Tables are designed with the problem's [design] grid and cached ($BLENDOPT_CACHE).

The series heuristics do not carry the force-fade cap the default series table keeps, so for series a second
row runs the table designed with the cap lifted (``series_fade_cap = false``): like against like. Both rows are
printed; the first is what ``blendopt design`` ships by default.

    BLENDOPT_CACHE=/tmp/optimal-cache python benchmarks/acceptance_optimal.py [--arch=series|parallel] [urban_fwd urban_awd]
"""

from __future__ import annotations

import json
import sys
import time

from blendopt.design.cache import cached_table
from blendopt.problem import load_problem
from blendopt.sim.simulate import simulate
from blendopt.strategies import make_strategy, strategy_names

CYCLES = ("wltc3b", "nedc", "us06")


def heuristics(problem, architecture):
    """The heuristics of an architecture: parallel = 'parallel' (and parallel_basic), series = series_*."""
    names = strategy_names(problem)
    if architecture == "parallel":
        return [n for n in names if n.startswith("parallel")]
    return [n for n in names if n.startswith("series_")]


def kpi(res):
    """eta_b [%], eta over brake work [%], regen energy [kWh], violation events (grip, ece, stability)."""
    k = res.kpis
    v = k.violations
    return {"braking_efficiency_pct": k.braking_efficiency_pct, "brake_work_efficiency_pct": k.brake_work_efficiency_pct,
            "regen_energy_kwh": k.regen_energy_kwh, "grip_violations": v.grip, "ece_violations": v.ece,
            "stability_violations": v.stability}


def main(argv):
    archs = ("series", "parallel")
    if argv and argv[0].startswith("--arch="):
        archs = (argv[0].split("=", 1)[1],)
        argv = argv[1:]
    problems = argv or ["urban_fwd", "urban_awd"]
    doc = {}
    rows = []
    for name in problems:
        pb = load_problem(name)
        for arch in archs:
            t0 = time.perf_counter()
            table = cached_table(pb, arch)
            design_s = time.perf_counter() - t0
            variants = [(arch, table)]
            if arch == "series":
                from blendopt.design.grid import design_table

                variants.append(("series/lifted", design_table(pb, "series", series_fade_cap=False)))
            for label, tab in variants:
                opt = make_strategy(f"optimal_{arch}", pb, table=tab)
                for cyc in CYCLES:
                    res = {f"optimal_{arch}": kpi(simulate(pb, opt, cyc))}
                    for h in heuristics(pb, arch):
                        res[h] = kpi(simulate(pb, h, cyc))
                    doc[f"{name}/{label}/{cyc}"] = {"design_s": round(design_s, 1), "check": tab.meta.get("check"),
                                                    **res}
                    best = max((h for h in res if h != f"optimal_{arch}"),
                               key=lambda h: res[h]["braking_efficiency_pct"])
                    o = res[f"optimal_{arch}"]
                    rows.append((name, label, cyc, o["braking_efficiency_pct"], best, res[best]["braking_efficiency_pct"],
                                 o["braking_efficiency_pct"] - res[best]["braking_efficiency_pct"],
                                 o.get("grip_violations"), o.get("ece_violations"), o.get("stability_violations")))
    print(f"{'problem':10} {'arch':13} {'cycle':7} {'eta_opt':>8} {'best heuristic':>18} {'eta_h':>7} {'diff':>6} "
          f"{'grip':>5} {'ece':>4} {'stab':>5}")
    for r in rows:
        print(f"{r[0]:10} {r[1]:13} {r[2]:7} {r[3]:8.2f} {r[4]:>18} {r[5]:7.2f} {r[6]:+6.2f} {r[7]!s:>5} {r[8]!s:>4} "
              f"{r[9]!s:>5}")
    print(json.dumps(doc, sort_keys=True, default=str))


if __name__ == "__main__":
    main(sys.argv[1:])
