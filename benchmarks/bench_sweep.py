"""Sweep speed (issue 24): a Latin-hypercube sweep of urban_fwd (motor peak power with its regen power tied to
it, gear ratio, CG height, laden mass) x series and parallel x WLTC, NEDC and US06, run three ways:

1. a plain serial loop in this process (``vary``, ``design_table``, ``make_strategy``, ``simulate``, the
   study's ``bound_stage`` with the cases a sweep row carries: the table's own bound and, for a series table,
   the bound without the force-fade cap; what a user would write without the sweep to get the same numbers),
   its wall and CPU time;
2. ``blendopt.sweep`` on a LocalCluster with ``--workers 1``;
3. the same with ``--workers 2``;

each sweep with a fresh, empty table cache (every table designed, none reused). CPU time of a sweep is the
client process (with its in-process nannies) plus every worker process from its start (imports, numba's
kernel cache, the tasks). Prints one JSON line: wall and CPU times, the speed-up of 2 workers over 1, the CPU
time of 2 workers over the serial loop's, whether every KPI, bound and table digest is the same in all three,
and the machine's load average (the machine may be shared: read the speed-up with it).

    python benchmarks/bench_sweep.py                      # 200 variants (the issue's target; hours on 2 cores)
    python benchmarks/bench_sweep.py --variants 20        # a smaller measured run
    python benchmarks/bench_sweep.py --variants 20 --coarse   # a coarse [design] grid (minutes)
    python benchmarks/bench_sweep.py --variants 20 --keep sweeps/bench   # keep the 2-worker sweep's folder
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

COMPARE = ("regen_energy_kwh", "braking_efficiency_pct", "brake_work_efficiency_pct", "bound_energy_kwh",
           "bound_no_fade_cap_kwh", "table_digest")
COARSE = {"design.decel_step_g": 0.1, "design.speed_kmh": [0.0, 20.0, 40.0, 60.0, 80.0, 100.0, 120.0, 140.0, 160.0],
          "design.soc": [0.3, 0.7, 0.8], "design.mu": [0.5, 1.0], "design.check_points": 10000}


def make_spec(variants: int, coarse: bool, seed: int = 0) -> dict:
    """The benchmark's sweep spec (a dict, as a TOML [sweep] table would read)."""
    sweep = {"problem": "urban_fwd", "architectures": ["series", "parallel"], "cycles": ["wltc3b", "nedc", "us06"],
             "latin_hypercube": {"samples": variants, "seed": seed, "ranges": {
                 "motors.em80.peak_power_kw": [60.0, 100.0],
                 "powertrain.drive_units[0].gear_ratio": [6.5, 7.5],
                 "vehicle.load_states.laden.cg_height_m": [0.5, 0.7],
                 "vehicle.load_states.laden.mass_kg": [1400.0, 1600.0]}},
             "tie": {"motors.em80.regen_peak_power_kw": "motors.em80.peak_power_kw"}}
    if coarse:
        sweep["set"] = dict(COARSE)
    return {"sweep": sweep}


def serial_loop(spec) -> tuple[dict, float, float]:
    """The plain loop: {(variant, architecture, cycle): values}, wall [s], CPU [s] of this process."""
    import math

    import blendopt
    from blendopt.design.grid import design_table
    from blendopt.stages import bound_stage

    t0, c0 = time.perf_counter(), time.process_time()
    out = {}
    for v in spec.variants:
        problem = blendopt.vary(spec.problem, v.changes)
        for arch in spec.architectures:
            table = design_table(problem, arch, "grid")
            strategy = blendopt.make_strategy(f"optimal_{arch}", problem, table=table)
            cases = ("series", "series_no_cap") if arch == "series" else (arch,)
            for cycle in spec.cycles:
                k = blendopt.simulate(problem, strategy, cycle).kpis
                b = {case: r.as_dict()["recoverable_energy_kwh"] for (_, case), r in
                     bound_stage(problem, [cycle], cases=cases).items()}
                out[(v.index, arch, cycle.name)] = {
                    "regen_energy_kwh": k.regen_energy_kwh, "braking_efficiency_pct": k.braking_efficiency_pct,
                    "brake_work_efficiency_pct": k.brake_work_efficiency_pct,
                    # (a problem that lifts the series cap has one series bound, the no-cap one)
                    "bound_energy_kwh": b.get(arch, b.get("series_no_cap")),
                    "bound_no_fade_cap_kwh": b.get("series_no_cap", math.nan),
                    "table_digest": table.digest()}
    return out, time.perf_counter() - t0, time.process_time() - c0


def _worker_cpu_s() -> float:
    import psutil

    t = psutil.Process().cpu_times()
    return t.user + t.system


def sweep_run(spec, workers: int, keep: str | None = None) -> tuple[dict, float, float, float]:
    """``blendopt.sweep`` on a LocalCluster of ``workers`` with an empty cache: values, wall [s], CPU [s] of
    client and workers together, CPU [s] of the workers alone (the sweep's folder written to ``keep`` when
    given, else to a temporary one)."""
    from distributed import Client

    from blendopt.sweep.run import local_cluster, run_sweep

    with tempfile.TemporaryDirectory(prefix="bench-sweep-") as tmp:
        os.environ["BLENDOPT_CACHE"] = str(Path(tmp) / "cache")  # the workers are started with it
        t0, c0 = time.perf_counter(), time.process_time()
        with local_cluster(workers) as cluster, Client(cluster) as client:
            res = run_sweep(spec, client=client, out=keep or Path(tmp) / "out", progress=True)
            worker_cpu = sum(client.run(_worker_cpu_s).values())
        wall = time.perf_counter() - t0
        cpu = time.process_time() - c0 + worker_cpu
    f = res.frame
    bad = f.loc[f["status"] != "ok"]
    if len(bad):
        raise SystemExit(f"bench_sweep: {len(bad)} failed rows, first: {bad['error'].iloc[0]}")
    out = {(r["variant"], r["architecture"], r["cycle"]): {k: r[k] for k in COMPARE} for _, r in f.iterrows()}
    return out, wall, cpu, worker_cpu


def same(a, b) -> bool:
    """Equal values, NaN equal to NaN (the no-fade-cap bound of a parallel row)."""
    return a == b or (isinstance(a, float) and isinstance(b, float) and a != a and b != b)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--variants", type=int, default=200, help="Latin-hypercube variants (default 200)")
    p.add_argument("--coarse", action="store_true", help="a coarse [design] grid instead of the problem's")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--keep", metavar="DIR", help="write the --workers 2 sweep's folder here (a new folder)")
    args = p.parse_args(argv)
    from blendopt.sweep.spec import read_spec

    spec = read_spec(make_spec(args.variants, args.coarse, args.seed), file="bench_sweep")
    print(f"bench_sweep: {len(spec.variants)} variants x 2 architectures x 3 cycles, "
          f"{'coarse' if args.coarse else 'full'} grid", file=sys.stderr)
    serial, serial_wall, serial_cpu = serial_loop(spec)
    print(f"bench_sweep: serial loop {serial_wall:.1f} s wall, {serial_cpu:.1f} s CPU", file=sys.stderr)
    one, w1_wall, w1_cpu, w1_workers = sweep_run(spec, 1)
    two, w2_wall, w2_cpu, w2_workers = sweep_run(spec, 2, args.keep)
    identical = serial.keys() == one.keys() == two.keys() and all(
        same(serial[k][c], one[k][c]) and same(serial[k][c], two[k][c]) for k in serial for c in COMPARE)
    doc = {"benchmark": "sweep", "problem": "urban_fwd", "variants": len(spec.variants), "architectures": 2,
           "cycles": 3, "tasks": 2 * len(spec.variants), "grid": "coarse" if args.coarse else "full",
           "serial_wall_s": round(serial_wall, 2), "serial_cpu_s": round(serial_cpu, 2),
           "workers_1_wall_s": round(w1_wall, 2), "workers_1_cpu_s": round(w1_cpu, 2),
           "workers_2_wall_s": round(w2_wall, 2), "workers_2_cpu_s": round(w2_cpu, 2),
           "workers_1_worker_cpu_s": round(w1_workers, 2), "workers_2_worker_cpu_s": round(w2_workers, 2),
           "speedup_2_vs_1": round(w1_wall / w2_wall, 3), "cpu_2_over_serial": round(w2_cpu / serial_cpu, 3),
           "identical_kpis": bool(identical), "cpu_count": os.cpu_count(),
           "load_average_1_5_15": [round(x, 2) for x in os.getloadavg()]}
    print(json.dumps(doc))
    return 0


if __name__ == "__main__":
    sys.exit(main())
