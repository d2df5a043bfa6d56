"""Benchmark of the optimal-table design (issue 10, item 13): one JSON line.

Per problem (urban_fwd, urban_awd: series architecture; sc19: the architecture of its [strategies.optimal],
parallel, four in-wheel motors as two left/right-symmetric pairs; the problem's full [design] grid):

* ``certified_points_per_s``: grid points per second of the per-point pipeline
  (:func:`blendopt.design.grid.solve_points`, solver ``auto``): reduction, the
  independent certificate, the fast path where its premise is proved, the NLP
  elsewhere; every point ends with a bound and its gap;
* ``nlp_points_per_s``: the same pipeline with the NLP at every feasible point
  (built once, warm started), on a random subset of ``--nlp-points`` points;
* ``naive_points_per_s``: a loop that builds a new CasADi/IPOPT problem for
  every point and solves it once (``--naive-points`` points);
* ``speedup_vs_naive`` = certified / naive; ``points`` the grid size; ``battery_binding`` the feasible
  points where the battery's charge limit caps the regen (the certificate's flag);
  ``design_table_s``: the whole ``design_table`` (grip-edge pin, back-off and
  the final check at the problem's ``check_points``), timed once.

For sc19 also ``dense_search``: :func:`blendopt.design.multi.cross_check` on 300 cells of the designed table
(an independent dense search over the front share; both counts must be 0).

``peak_memory_mb`` is the process's peak resident set (ru_maxrss).

    python benchmarks/bench_design.py [--nlp-points 200] [--naive-points 20] [--no-table] [urban_fwd urban_awd sc19]
"""

from __future__ import annotations

import argparse
import json
import resource
import sys
import time

import numpy as np

from blendopt.design.grid import design_axes, design_table, grid_points, solve_points
from blendopt.design.nlp import PointNLP
from blendopt.design.reduce import DesignSpec, reduce_points
from blendopt.problem import load_problem


def bench(name: str, nlp_points: int, naive_points: int, table: bool) -> dict:
    pb = load_problem(name)
    arch = pb.strategies["optimal"].architecture if "optimal" in pb.strategies else "series"
    kind = pb.strategies["optimal"].kind if "optimal" in pb.strategies else "grid"
    spec = DesignSpec.from_problem(pb, arch, kind)
    axes = design_axes(pb, spec)
    z, v, s, mu = grid_points(axes, spec)
    t0 = time.perf_counter()
    sol = solve_points(pb, spec, z, v, s, mu, solver="auto")
    t_auto = time.perf_counter() - t0
    feas = sol.feasible
    tol = np.maximum(spec.gap_tol_w, spec.gap_tol_rel * np.nan_to_num(sol.upper_w))
    certified = int((feas & (sol.gap_w <= tol)).sum())
    rng = np.random.default_rng(0)
    idx = rng.choice(np.nonzero(feas)[0], size=min(nlp_points, int(feas.sum())), replace=False)
    nlp = PointNLP(pb, spec)  # built once (its build time is not in the rate)
    t0 = time.perf_counter()
    solve_points(pb, spec, z[idx], v[idx], s[idx], mu[idx], solver="nlp", nlp=nlp)
    t_nlp = time.perf_counter() - t0
    red = reduce_points(pb, spec, z[idx[:naive_points]], v[idx[:naive_points]], s[idx[:naive_points]],
                        mu[idx[:naive_points]])
    t0 = time.perf_counter()
    for k in range(red.size):
        one = PointNLP(pb, spec)  # built for every point
        p = one.params(red.decel_g[k], red.speed_mps[k], red.soc[k], red.mu[k])
        f = red.demand_n[k]
        x0 = np.concatenate([[0.5 * f, 0.5 * f], np.zeros(len(one.units))])
        one.solve(p, x0)
    t_naive = time.perf_counter() - t0
    out = {
        "points": int(z.size),
        "feasible": int(feas.sum()),
        "certified": certified,
        "fast_path": int(sol.counts["fast_path"]),
        "nlp_points_in_table": int(sol.counts["nlp"]),
        "certified_points_per_s": z.size / t_auto,
        "nlp_points_per_s": idx.size / t_nlp,
        "naive_points_per_s": red.size / t_naive,
        "worst_gap_w": float(np.nanmax(np.where(feas, sol.gap_w, np.nan))),
        "median_gap_w": float(np.nanmedian(np.where(feas, sol.gap_w, np.nan))),
    }
    out["speedup_vs_naive"] = out["certified_points_per_s"] / out["naive_points_per_s"]
    from blendopt.design.certify import certify_points

    out["battery_binding"] = int(certify_points(pb, reduce_points(pb, spec, z, v, s, mu)).battery_binding.sum())
    out["nlp_speedup_vs_naive"] = out["nlp_points_per_s"] / out["naive_points_per_s"]
    if table:
        t0 = time.perf_counter()
        tab = design_table(pb, arch, kind)
        out["design_table_s"] = time.perf_counter() - t0
        out["check_over_1_n"] = tab.meta["check"]["over_1_n"]
        out["backoff_cost_pct"] = tab.meta.get("backoff", {}).get("stored_power_cost_pct")
        out["table_certified"] = tab.meta["certification"]["certified"]
        out["table_feasible"] = tab.meta["certification"]["feasible"]
        if arch != "series" or "optimal" in pb.strategies:
            from blendopt.design.multi import cross_check

            out["dense_search"] = cross_check(pb, tab, sample=300)
    out["architecture"] = arch
    out["kind"] = kind
    return {k: (round(v, 4) if isinstance(v, float) else v) for k, v in out.items()}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nlp-points", type=int, default=200)
    ap.add_argument("--naive-points", type=int, default=20)
    ap.add_argument("--no-table", action="store_true", help="skip the whole design_table timing")
    ap.add_argument("problems", nargs="*", default=["urban_fwd", "urban_awd"])
    a = ap.parse_args(argv)
    doc = {name: bench(name, a.nlp_points, a.naive_points, not a.no_table) for name in a.problems}
    doc["peak_memory_mb"] = round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0, 1)
    print(json.dumps(doc, sort_keys=True))
    return 0


if __name__ == "__main__":
    sys.exit(main())
