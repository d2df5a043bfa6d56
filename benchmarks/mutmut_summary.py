"""Summarise a mutmut 3 run on blendopt/physics: counts per outcome and per file, and every survivor's diff.

Reads the ``mutants/`` directory mutmut leaves in the directory it ran in (the ``.meta`` verdicts and the
mutated sources, where each mutant is a function ``x_name__mutmut_N`` beside ``x_name__mutmut_orig``) and
prints one JSON line with the counts, then (``--survivors``) one line per surviving mutant: its name and the
changed source lines. ``--names FILE`` instead prints the names of one file's mutants of ``--status`` to run
next, leaving out the dtype-only ones (``np.asarray(x, dtype=float)`` -> ``dtype=None`` or no dtype: every
caller passes floats) and those of functions no selected test covers (mutmut 3.8 stops on an explicit name
without tests). Usage, from the run directory::

    python /path/to/benchmarks/mutmut_summary.py [--survivors] [--status "no tests"]
    mutmut run --max-children 1 $(python /path/to/benchmarks/mutmut_summary.py --names braking --status "not run")
"""

from __future__ import annotations

import argparse
import ast
import collections
import json
from pathlib import Path

# mutmut 3.8's exit codes (mutmut.stats.status_by_exit_code)
STATUS = {1: "killed", 3: "killed", 0: "survived", 5: "no tests", 33: "no tests", 34: "skipped", 36: "timeout",
          24: "timeout", -24: "timeout", 152: "timeout", 255: "timeout", 37: "caught by type check", None: "not run"}


def _functions(source: Path) -> dict[str, str]:
    """Mutant and original function sources of a mutated file, by name."""
    text = source.read_text(encoding="utf-8")
    lines = text.splitlines()
    out = {}
    for node in ast.walk(ast.parse(text)):
        if isinstance(node, ast.FunctionDef) and "__mutmut_" in node.name:
            out[node.name] = "\n".join(lines[node.lineno - 1:node.end_lineno])
    return out


def _diff(orig: str, mutant: str) -> str:
    """The changed lines, ``-old`` / ``+new`` (stripped), joined by ' | '."""
    a, b = orig.splitlines(), mutant.splitlines()
    if a and b:  # the def lines differ by the name; compare them without it (a default may be mutated)
        a[0], b[0] = a[0].split("(", 1)[-1], b[0].split("(", 1)[-1]
    removed = [x.strip() for x in a if x not in b]
    added = [x.strip() for x in b if x not in a]
    return " | ".join([f"-{x}" for x in removed] + [f"+{x}" for x in added])


def dtype_only(diff: str) -> bool:
    """True for a mutant that only drops the float dtype of an ``np.asarray`` / ``astype`` (or sets it to None)."""
    parts = diff.split(" | ")
    if len(parts) != 2 or not (parts[0].startswith("-") and parts[1].startswith("+")):
        return False
    old, new = parts[0][1:], parts[1][1:]
    variants = [("dtype=float", "dtype=None"), ("dtype=float", ""), (", float)", ", None)"), (", float)", ", )"),
                (".astype(float)", ".astype(None)"), (".astype(float)", ".astype()")]
    for a, b in variants:  # one occurrence changed (a line may hold several)
        at = old.find(a)
        while at >= 0:
            if new == old[:at] + b + old[at + len(a):]:
                return True
            at = old.find(a, at + 1)
    return False


def names_to_run(root: Path, group: str, statuses: list[str]) -> list[str]:
    """Mutants of ``blendopt/physics/<group>.py`` with one of ``statuses``, not dtype-only, covered by a test."""
    covered = json.loads((root / "mutmut-stats.json").read_text(encoding="utf-8"))["tests_by_mangled_function_name"]
    verdicts = json.loads((root / f"blendopt/physics/{group}.py.meta").read_text(encoding="utf-8"))["exit_code_by_key"]
    funcs = _functions(root / f"blendopt/physics/{group}.py")
    out = []
    for key, code in sorted(verdicts.items()):
        if STATUS.get(code, "suspicious") not in statuses or not covered.get(key.rsplit("__mutmut_", 1)[0]):
            continue
        short = key.split(".")[-1]
        base = short.rsplit("__mutmut_", 1)[0]
        if not dtype_only(_diff(funcs.get(base + "__mutmut_orig", ""), funcs.get(short, ""))):
            out.append(key)
    return out


def main() -> None:
    """Print the counts (one JSON line) and, on request, the mutants of one status with their diffs."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mutants", default="mutants", help="mutmut's mutants/ directory")
    ap.add_argument("--survivors", action="store_true", help="list the mutants of --status with their diffs")
    ap.add_argument("--status", default="survived", help="status to list (survived, no tests, timeout, not run); "
                    "comma-separated for --names")
    ap.add_argument("--names", metavar="FILE", help="print the names to run next in blendopt/physics/FILE.py")
    args = ap.parse_args()
    root = Path(args.mutants)
    if args.names:
        print("\n".join(names_to_run(root, args.names, args.status.split(","))))
        return
    counts: collections.Counter = collections.Counter()
    dtype_counts: collections.Counter = collections.Counter()
    per_file: dict[str, collections.Counter] = {}
    listed = []
    for meta in sorted(root.glob("blendopt/physics/*.py.meta")):
        verdicts = json.loads(meta.read_text(encoding="utf-8"))["exit_code_by_key"]
        name = meta.name.removesuffix(".py.meta")
        per_file[name] = collections.Counter(STATUS.get(v, "suspicious") for v in verdicts.values())
        counts.update(per_file[name])
        funcs = _functions(meta.with_name(meta.name.removesuffix(".meta")))
        for key, code in sorted(verdicts.items()):
            status = STATUS.get(code, "suspicious")
            if status not in (args.status, "not run", "survived"):
                continue
            short = key.split(".")[-1]
            base = short.rsplit("__mutmut_", 1)[0]
            diff = _diff(funcs.get(base + "__mutmut_orig", ""), funcs.get(short, ""))
            if status in ("not run", "survived") and dtype_only(diff):
                dtype_counts[f"{status}, dtype-only"] += 1
            if args.survivors and status == args.status:
                listed.append((key, diff))
    killed, survived = counts["killed"] + counts["timeout"], counts["survived"]
    score = 100.0 * killed / (killed + survived) if killed + survived else float("nan")
    print(json.dumps({"total": sum(counts.values()), **counts, **dtype_counts, "score_pct": round(score, 1),
                      "per_file": {k: dict(v) for k, v in per_file.items()}}))
    for key, diff in listed:
        print(f"{key}\t{diff}")


if __name__ == "__main__":
    main()
