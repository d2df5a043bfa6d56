"""Blending strategies behind one interface (:class:`~blendopt.strategies.base.Strategy`)."""

from __future__ import annotations

from blendopt.errors import BlendoptError
from blendopt.strategies.base import (
    BrakeSplit,
    OperatingPoint,
    RegenCapacity,
    Strategy,
    unlimited_capacity,
)
from blendopt.strategies.parallel import FrictionOnly, ReferenceParallel
from blendopt.vehicle import VehicleModel

STRATEGIES: dict[str, type[Strategy]] = {cls.name: cls for cls in (FrictionOnly, ReferenceParallel)}


def make_strategy(name: str, problem, capacity: RegenCapacity | None = None, load_state: str | None = None) -> Strategy:
    """Build strategy ``name`` for ``problem`` (its design load state unless given)."""
    if name not in STRATEGIES:
        raise BlendoptError(f"--strategy: expected one of {', '.join(sorted(STRATEGIES))}, got {name!r}")
    cls = STRATEGIES[name]
    model = VehicleModel.from_problem(problem, load_state)
    kwargs = {}
    if name in problem.strategies:
        kwargs["params"] = problem.strategies[name]
    elif name == "parallel":
        raise BlendoptError(f"{problem.source_file}: strategies.parallel: missing (required by --strategy parallel)")
    return cls(model, problem.brakes, capacity, **kwargs)


__all__ = [
    "STRATEGIES",
    "BrakeSplit",
    "OperatingPoint",
    "RegenCapacity",
    "Strategy",
    "make_strategy",
    "unlimited_capacity",
]
