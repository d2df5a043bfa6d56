"""Blending strategies behind one interface (:class:`~blendopt.strategies.base.Strategy`)."""

from __future__ import annotations

from blendopt.errors import BlendoptError
from blendopt.strategies.base import (
    BrakeSplit,
    DesignCapacity,
    OperatingPoint,
    RegenCapacity,
    Strategy,
    enforce_grip,
    unlimited_capacity,
)
from blendopt.strategies.parallel import BasicParallel, FrictionOnly, ReferenceParallel
from blendopt.strategies.series import SeriesFwd, SeriesIdeal, SeriesMaxRegen
from blendopt.vehicle import VehicleModel

STRATEGIES: dict[str, type[Strategy]] = {
    cls.name: cls
    for cls in (FrictionOnly, ReferenceParallel, BasicParallel, SeriesIdeal, SeriesFwd, SeriesMaxRegen)
}
NEEDS_PARAMS = {"parallel", "parallel_basic", "series_fwd"}


def strategy_names(problem=None) -> list[str]:
    """Strategies available (for a problem: those whose parameters it defines)."""
    names = list(STRATEGIES)
    if problem is None:
        return names
    return [n for n in names if n not in NEEDS_PARAMS or n in problem.strategies]


def make_strategy(name: str, problem, capacity: RegenCapacity | None = None, load_state: str | None = None) -> Strategy:
    """Build strategy ``name`` for ``problem`` (its design load state unless given).

    Without ``capacity`` regen is unlimited on the driven axles (the design
    view of the thesis' section 2.6); a problem without a powertrain has no
    driven axle and brakes on friction alone.
    """
    if name not in STRATEGIES:
        raise BlendoptError(f"--strategy: expected one of {', '.join(STRATEGIES)} or all, got {name!r}")
    cls = STRATEGIES[name]
    model = VehicleModel.from_problem(problem, load_state)
    driven = problem.powertrain.driven_axles if problem.powertrain is not None else ()
    kwargs = {}
    if name in NEEDS_PARAMS:
        if name not in problem.strategies:
            raise BlendoptError(f"{problem.source_file}: strategies.{name}: missing (required by --strategy {name})")
        kwargs["params"] = problem.strategies[name]
    return cls(model, problem.brakes, capacity, driven_axles=driven, regulation=problem.regulation, **kwargs)


__all__ = [
    "STRATEGIES",
    "BrakeSplit",
    "DesignCapacity",
    "OperatingPoint",
    "RegenCapacity",
    "Strategy",
    "enforce_grip",
    "make_strategy",
    "strategy_names",
    "unlimited_capacity",
]
