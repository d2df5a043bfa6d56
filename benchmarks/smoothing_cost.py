"""What drivability smoothing costs (issue 10, item 8): the series table of each problem smoothed at several
weights (blendopt.design.smooth), simulated on WLTC, NEDC and US06 against the unsmoothed table. Prints a text
table and one JSON line. Tables come from the cache ($BLENDOPT_CACHE), designed when missing.

    BLENDOPT_CACHE=/tmp/optimal-cache python benchmarks/smoothing_cost.py [--weights 0.001,0.01,0.1] [urban_fwd]
"""

from __future__ import annotations

import argparse
import json
import sys
import time

from blendopt.design.cache import cached_table
from blendopt.design.smooth import roughness_n, smooth_table
from blendopt.problem import load_problem
from blendopt.sim.simulate import simulate
from blendopt.strategies import make_strategy

CYCLES = ("wltc3b", "nedc", "us06")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--weights", default="0.001,0.01,0.1", help="smoothing weights [W/N^2], comma-separated")
    ap.add_argument("problems", nargs="*", default=["urban_fwd"])
    a = ap.parse_args(argv)
    weights = [float(w) for w in a.weights.split(",")]
    doc = {}
    lines = []
    for name in a.problems:
        pb = load_problem(name)
        base = cached_table(pb, "series")
        k = base.output_index("regen_front_n")
        variants = [(0.0, base)]
        for w in weights:
            t0 = time.perf_counter()
            variants.append((w, smooth_table(pb, base, w)))
            variants[-1][1].meta["smoothing"]["time_s"] = round(time.perf_counter() - t0, 1)
        ref = {}
        for w, tab in variants:
            strat = make_strategy("optimal_series", pb, table=tab)
            row = {"roughness_front_n": roughness_n(tab.values[..., k]),
                   "check_over_1_n": tab.meta["check"]["over_1_n"], "smoothing": tab.meta.get("smoothing")}
            for cyc in CYCLES:
                kp = simulate(pb, strat, cyc).kpis
                row[cyc] = {"braking_efficiency_pct": kp.braking_efficiency_pct, "regen_energy_kwh": kp.regen_energy_kwh,
                            "violations": [kp.violations.grip, kp.violations.ece, kp.violations.stability]}
                if w == 0.0:
                    ref[cyc] = kp.braking_efficiency_pct
                row[cyc]["cost_pts"] = ref[cyc] - kp.braking_efficiency_pct
            doc[f"{name}/w={w:g}"] = row
            cells = "  ".join(f"{c} {row[c]['braking_efficiency_pct']:6.2f} (-{row[c]['cost_pts']:.3f}) v{row[c]['violations']}"
                              for c in CYCLES)
            lines.append(f"{name:10} w={w:<6g} rough {row['roughness_front_n']:7.1f} N  check>1N {row['check_over_1_n']}  {cells}")
    print("\n".join(lines))
    print(json.dumps(doc, sort_keys=True, default=str))
    return 0


if __name__ == "__main__":
    sys.exit(main())
