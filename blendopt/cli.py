"""Command-line interface: ``blendopt braking|split|cycle|simulate ...``.

Every user error prints one line ``blendopt: error: ...`` and exits with 2.
"""

from __future__ import annotations

import argparse
import json
import math
import sys

from blendopt import __version__, braking
from blendopt.errors import BlendoptError
from blendopt.problem import load_problem
from blendopt.units import kmh_to_mps
from blendopt.vehicle import VehicleModel


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, exit 2
        raise BlendoptError(f"{self.prog}: {message}")


def _finite_float(name: str, lo: float | None = None):
    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name}: expected a number, got {text!r}") from None
        if not math.isfinite(value) or (lo is not None and value < lo):
            bound = f" >= {lo:g}" if lo is not None else ""
            raise argparse.ArgumentTypeError(f"{name}: expected a finite number{bound}, got {text!r}")
        return value

    return parse


# ---------------------------------------------------------------------------
# braking
# ---------------------------------------------------------------------------


def braking_report(problem) -> dict:
    """Per load state: K_b share, crossing, lock order, efficient grip range, ECE verdict."""
    phi = problem.brakes.front_share
    report = {}
    for name in problem.vehicle.load_states:
        model = VehicleModel.from_problem(problem, name)
        zc = float(braking.ideal_crossing_decel_g(model, phi))
        below = braking.lock_order(model, phi, max(zc - 0.05, 0.01) if math.isfinite(zc) else 0.3)
        above = braking.lock_order(model, phi, zc + 0.05) if math.isfinite(zc) else below
        grip = braking.efficient_grip_range(model, phi, 0.9)
        verdict = braking.ece_check_line(model, problem.regulation, phi)
        report[name] = {
            "mass_kg": model.mass_kg,
            "kb_front_share": round(phi, 6),
            "kb": round(problem.brakes.kb, 6),
            "ideal_crossing_decel_g": round(zc, 6) if math.isfinite(zc) else None,
            "lock_first_below_crossing": str(below),
            "lock_first_above_crossing": str(above),
            "grip_range_efficiency_ge_0p9": [round(grip[0], 4), round(grip[1], 4)] if grip else None,
            "ece_compliant": verdict.compliant,
            "ece_first_violation": None
            if verdict.compliant
            else {"rule": verdict.rule, "decel_g": round(float(verdict.decel_g or 0.0), 4), "detail": verdict.detail},
        }
    return report


def cmd_braking(args) -> int:
    problem = load_problem(args.problem)
    report = braking_report(problem)
    if args.plot:
        from blendopt.plots import braking_figure

        braking_figure(problem, args.plot)
    if args.json:
        print(json.dumps(report, indent=2, sort_keys=True))
        return 0
    print(f"{problem.name}: friction distribution {problem.brakes.distribution_note}")
    for name, r in report.items():
        grip = r["grip_range_efficiency_ge_0p9"]
        print(f"[{name}] {r['mass_kg']:.0f} kg")
        print(f"  K_b front share            {r['kb_front_share'] * 100:.1f} % (K_b = {r['kb']:.3f})")
        zc = r["ideal_crossing_decel_g"]
        print(f"  meets the ideal curve at   {zc:.3f} g" if zc is not None else "  never meets the ideal curve")
        print(f"  locks first                {r['lock_first_below_crossing']} below, {r['lock_first_above_crossing']} above")
        print(f"  braking efficiency >= 0.9  for grip {grip[0]:.2f} .. {grip[1]:.2f}" if grip else "  braking efficiency never reaches 0.9")
        if r["ece_compliant"]:
            print("  ECE R13H                   compliant")
        else:
            v = r["ece_first_violation"]
            print(f"  ECE R13H                   NOT compliant: {v['rule']} at z = {v['decel_g']:.3f} ({v['detail']})")
    if args.plot:
        print(f"figure: {args.plot}")
    return 0


# ---------------------------------------------------------------------------
# split
# ---------------------------------------------------------------------------


def cmd_split(args) -> int:
    from blendopt.strategies import make_strategy

    problem = load_problem(args.problem)
    capacity = None
    speed = 0.0
    if args.speed_kmh is not None:
        speed = float(kmh_to_mps(args.speed_kmh))
        if problem.powertrain is not None:
            from blendopt.limits import regen_capacity

            capacity = regen_capacity(problem)
    strategy = make_strategy(args.strategy, problem, capacity)
    result = strategy.split(args.decel_g, speed, args.soc, args.mu)
    out = result.as_dict()
    if args.json:
        print(json.dumps(out, indent=2, sort_keys=True))
        return 0
    total = float(result.total_n)
    regen = float(result.regen_n)
    print(f"{problem.name} / {args.strategy}: {args.decel_g:g} g at {args.speed_kmh or 0:g} km/h "
          f"-> {total:.0f} N at the tyres")
    print(f"  front: friction {out['friction_front_n']:8.1f} N  regen {out['regen_front_n']:8.1f} N")
    print(f"  rear:  friction {out['friction_rear_n']:8.1f} N  regen {out['regen_rear_n']:8.1f} N")
    share = 100.0 * regen / total if total > 0 else 0.0
    print(f"  regen share {share:.1f} %")
    return 0


# ---------------------------------------------------------------------------
# entry point
# ---------------------------------------------------------------------------


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="blendopt", description="Brake-blending strategy design for electric vehicles")
    parser.add_argument("--version", action="version", version=f"blendopt {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    p = sub.add_parser("braking", help="fixed-line braking analysis: K_b, ideal crossing, lock order, ECE R13H")
    p.add_argument("problem", help="problem TOML file or built-in name (urban_fwd)")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.add_argument("--plot", metavar="PNG", help="draw Figs. 1.3 and 1.4 to this PNG")
    p.set_defaults(func=cmd_braking)

    p = sub.add_parser("split", help="the four brake forces of a strategy at one operating point")
    p.add_argument("problem")
    p.add_argument("--strategy", required=True)
    p.add_argument("--decel-g", required=True, type=_finite_float("--decel-g", 0.0), help="demanded deceleration [g] (>= 0)")
    p.add_argument("--speed-kmh", type=_finite_float("--speed-kmh", 0.0), default=None,
                   help="vehicle speed [km/h]; with it, road loads and motor/battery limits apply")
    p.add_argument("--soc", type=_finite_float("--soc", 0.0), default=0.75, help="state of charge [0..1]")
    p.add_argument("--mu", type=_finite_float("--mu", 0.0), default=1.0, help="road grip [-]")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_split)

    from blendopt import cli_cycles

    cli_cycles.add_commands(sub, _finite_float)
    from blendopt import cli_sim

    cli_sim.add_commands(sub, _finite_float)

    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the CLI; returns the exit status (2 for any user error)."""
    try:
        args = build_parser().parse_args(argv)
        if getattr(args, "soc", None) is not None and args.soc > 1.0:
            raise BlendoptError(f"--soc: expected a state of charge between 0 and 1, got {args.soc!r}")
        return int(args.func(args) or 0)
    except BlendoptError as exc:
        print(f"blendopt: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("blendopt: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
