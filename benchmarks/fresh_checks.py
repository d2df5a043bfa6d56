"""Fresh independent checks of designed tables at many seeds: how often interpolation breaks a rule by more than
1 N where no design round looked (issue 21). Prints one JSON line.

Each table (the problem's optimal table of each architecture and kind given) is checked by
``blendopt.design.check.check_table`` at ``--points`` random off-grid points for each of ``--seeds`` seeds
from 5,000,000 on, which no design round uses (the back-off's rounds use 0-29 and, for its final retries,
1000-1029, 2000-2029, 3000-3029; the final checks 1,000,003 + 100 k; the acceptance 987,654,321). Per table:
the points over 1 N at each seed, the worst violation, its rule and point.
Tables are designed once and cached by design digest (``$BLENDOPT_CACHE``).

    BLENDOPT_CACHE=/tmp/c python benchmarks/fresh_checks.py sc19 --architecture parallel --kind grid --seeds 16
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from blendopt.design.cache import cached_table
from blendopt.design.check import RULES, check_table
from blendopt.problem import load_problem

FIRST_SEED = 5_000_000  # no design round's seed (see the module docstring)


def fresh_checks(problem, architecture: str, kind: str, seeds: int, points: int) -> dict:
    """The table's fresh checks at ``seeds`` seeds of ``points`` random points each (see the module docstring)."""
    table = cached_table(problem, architecture, kind)
    over, worst = [], None
    for k in range(seeds):
        seed = FIRST_SEED + k
        res = check_table(problem, table, points, seed=seed)
        w = res.worst_n
        over.append(int((w > 1.0).sum()))
        j = int(np.argmax(w))
        if worst is None or w[j] > worst["worst_n"]:
            worst = {"worst_n": float(w[j]), "rule": RULES[int(np.argmax(res.amount_n[:, j]))], "seed": seed,
                     "decel_g": float(res.decel_g[j]), "speed_kmh": float(res.speed_mps[j] * 3.6),
                     "soc": float(res.soc[j]), "mu": float(res.mu[j])}
    return {"problem": problem.name, "architecture": architecture, "kind": kind, "points_per_seed": points,
            "seeds": [FIRST_SEED, FIRST_SEED + seeds - 1], "over_1_n_per_seed": over,
            "seeds_with_a_point_over_1_n": sum(1 for o in over if o), "worst": worst,
            "backoff": {k: table.meta["backoff"][k] for k in ("rounds", "converged", "final_retries")}}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("problems", nargs="+", help="built-in problem names or problem files")
    ap.add_argument("--architecture", action="append", choices=("series", "parallel"),
                    help="(repeatable) default: the problem's optimal architectures")
    ap.add_argument("--kind", action="append", choices=("grid", "robust"), help="(repeatable) default: grid")
    ap.add_argument("--seeds", type=int, default=8)
    ap.add_argument("--points", type=int, default=100_000)
    args = ap.parse_args(argv)
    rows = []
    for name in args.problems:
        pb = load_problem(name)
        opt = pb.strategies.get("optimal") if hasattr(pb.strategies, "get") else None
        archs = args.architecture or ([opt.architecture] if opt is not None else ["series", "parallel"])
        for arch in archs:
            for kind in args.kind or ["grid"]:
                r = fresh_checks(pb, arch, kind, args.seeds, args.points)
                rows.append(r)
                print(f"{pb.name:10} {arch:9} {kind:7} seeds with a point over 1 N: "
                      f"{r['seeds_with_a_point_over_1_n']}/{args.seeds}  worst {r['worst']['worst_n']:.3f} N "
                      f"({r['worst']['rule']})", file=sys.stderr)
    print(json.dumps({"fresh_checks": rows}, sort_keys=True))
    return 0


if __name__ == "__main__":
    sys.exit(main())
