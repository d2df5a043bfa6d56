"""KPI snapshot: every KPI of every strategy on every built-in cycle, both modes (prints JSON).

A snapshot check, not a test of the physics: run it before and after a change
that must not move any KPI (a refactor, a speed-up) and compare the two files
with ``--compare``. Usage::

    python benchmarks/kpi_snapshot.py before.json
    ... change ...
    python benchmarks/kpi_snapshot.py after.json --compare before.json [--rtol 1e-9]

``--initial-soc 0.79 0.205 --repeat 3`` adds the battery's edges (regen taper, discharge floor).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math

from blendopt import get_cycle, load_problem, simulate, strategy_names
from blendopt.cycles import builtin_names


def flatten(d, prefix=""):
    out = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(flatten(v, key + "."))
        else:
            out[key] = v
    return out


def snapshot(problem_name: str, socs=(None,), repeat: int = 1, cycles=None) -> dict:
    p = load_problem(problem_name)
    cycles = cycles or builtin_names()
    out = {}
    for soc in socs:
        settings = p.simulation if soc is None else dataclasses.replace(p.simulation, initial_soc=soc)
        tag = "" if soc is None else f"soc{soc}/"
        for mode in ("backward", "forward"):
            for c in cycles:
                cyc = get_cycle(c).repeated(repeat) if repeat > 1 else get_cycle(c)
                for s in strategy_names(p):
                    out[f"{tag}{mode}/{c}/{s}"] = simulate(p, s, cyc, mode, settings=settings).kpis.as_dict()
    return out


def compare(new: dict, old: dict, rtol: float) -> list[str]:
    bad = []
    for run, kold in old.items():
        if run not in new:
            bad.append(f"{run}: missing")
            continue
        fnew, fold = flatten(new[run]), flatten(kold)
        for key, vo in fold.items():
            vn = fnew.get(key)
            if isinstance(vo, (int, float)) and not isinstance(vo, bool):
                if vn is None or not math.isclose(vn, vo, rel_tol=rtol, abs_tol=1e-12):
                    bad.append(f"{run}: {key} {vo!r} -> {vn!r}")
    return bad


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("out")
    ap.add_argument("--problem", default="urban_fwd")
    ap.add_argument("--compare")
    ap.add_argument("--rtol", type=float, default=1e-9)
    ap.add_argument("--initial-soc", type=float, nargs="*", default=[None],
                    help="start SoCs to run besides the problem's own (e.g. 0.79 0.205: taper, floor)")
    ap.add_argument("--repeat", type=int, default=1, help="each cycle repeated N times back to back")
    ap.add_argument("--cycles", nargs="*", help="cycles to run (default: every built-in cycle)")
    args = ap.parse_args()
    snap = snapshot(args.problem, args.initial_soc, args.repeat, args.cycles)
    with open(args.out, "w") as fh:
        json.dump(snap, fh, indent=1, sort_keys=True)
    if args.compare:
        with open(args.compare) as fh:
            bad = compare(snap, json.load(fh), args.rtol)
        print(json.dumps({"runs": len(snap), "differences": len(bad), "first": bad[:20]}))


if __name__ == "__main__":
    main()
