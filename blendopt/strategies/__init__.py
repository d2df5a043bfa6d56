"""Blending strategies behind one interface (:class:`~blendopt.strategies.base.Strategy`).

:func:`make_strategy` builds one by name for a problem, from its entry in the registry
(:mod:`blendopt.strategies.registry`: one line per strategy). By default the strategy sees the
problem's real regen capacity (motor envelopes with the low-speed fade, the battery's charge limit at
the SoC); ``view="design"`` is the thesis' design view of section 2.6 (unlimited regen on the driven
axles).
"""

from __future__ import annotations

import difflib
import importlib
from types import MappingProxyType

from blendopt.errors import BlendoptError
from blendopt.strategies import registry

VIEWS = ("limits", "design")
# names this package hands on, imported on first use (reading the registry stays cheap: the CLI's parser)
_LAZY = MappingProxyType({"BrakeSplit": "base", "OperatingPoint": "base", "Strategy": "base", "enforce_grip": "base",
                          "unlimited_capacity": "base", "OptimalInWheel": "inwheel", "OptimalTable": "optimal"})


def __getattr__(name: str):
    if name in _LAZY:
        return getattr(importlib.import_module(f"blendopt.strategies.{_LAZY[name]}"), name)
    if name in ("DesignCapacity", "RegenCapacity"):
        return getattr(importlib.import_module("blendopt.physics.limits"), name)
    raise AttributeError(f"module 'blendopt.strategies' has no attribute {name!r}")


class _Classes:
    """``STRATEGIES[name]``: the class of a registered strategy (imported on first use), as a read-only mapping."""

    def __getitem__(self, name: str) -> type:
        e = registry.entry(name)
        if e is None:
            raise KeyError(name)
        return e.load()

    def __contains__(self, name: object) -> bool:
        return isinstance(name, str) and registry.entry(name) is not None

    def __iter__(self):
        return iter(registry.names())

    def __len__(self) -> int:
        return len(registry.names())

    def keys(self):
        """The registered names, in the registry's order."""
        return list(registry.names())


STRATEGIES = _Classes()  # name -> Strategy class, read from the registry (no state of its own)


def _table(name: str) -> str | None:
    e = registry.entry(name)
    return None if e is None else e.table


def table_kind(problem, name: str) -> str:
    """The kind (``grid`` or ``robust``) of the table a table-driven strategy runs for ``problem``: its
    ``[strategies.NAME]`` parameters' where it has them, else ``grid``."""
    if _table(name) == "problem" and name in problem.strategies:
        return problem.strategies[name].kind
    return "grid"


def table_architecture(problem, name: str) -> str:
    """The architecture of the table a table-driven strategy runs for ``problem`` (its entry's, or the one
    its ``[strategies.NAME]`` parameters name; ``parallel`` when the problem has none)."""
    arch = _table(name)
    if arch == "problem":
        return problem.strategies[name].architecture if name in problem.strategies else "parallel"
    if arch is None:
        raise BlendoptError(f"strategy {name}: runs no lookup table")
    return arch


def needs_table(name: str) -> bool:
    """Whether a strategy runs a designed lookup table."""
    return _table(name) is not None


def runs_on(problem, name: str) -> bool:
    """Whether ``problem`` defines what strategy ``name`` needs: its ``[strategies.NAME]`` parameters, a
    powertrain where it converts motor torque, a ``[design]`` and a powertrain where it runs a table."""
    e = registry.entry(name)
    if e is None:
        return False
    if e.parameters is not None and name not in problem.strategies:
        return False
    if e.needs_powertrain and problem.powertrain is None:
        return False
    return e.table is None or (problem.design is not None and problem.powertrain is not None)


def strategy_names(problem=None, tables: bool = False) -> list[str]:
    """Names of the strategies (for a problem: those it defines what they need for).

    Parameters
    ----------
    problem : Problem, optional
        When given, strategies needing a ``[strategies.NAME]`` table the problem
        lacks are left out (and the table-driven ones when it has no
        ``[design]`` or no powertrain).
    tables : bool
        Include the table-driven strategies (``optimal_series``,
        ``optimal_parallel``), which need a designed table; left out by default
        so that "all" never designs a table unasked (one the problem asks for in
        its ``[strategies.NAME]``, as the SC19's ``optimal``, is included).
    """
    # a table strategy with [strategies.NAME] parameters is asked for by the problems that define them
    names = [e.name for e in registry.ENTRIES
             if tables or e.table is None or (problem is not None and e.parameters is not None)]
    if problem is None:
        return names
    return [n for n in names if runs_on(problem, n)]


def unknown_strategy(name: object, names: list[str]) -> BlendoptError:
    """The error for an unknown strategy name, with the closest valid one."""
    if not isinstance(name, str):  # e.g. make_strategy(problem, name): never echo a whole object
        return BlendoptError(f"strategy: expected a strategy name (make_strategy(name, problem)), "
                             f"got a {type(name).__name__}")
    close = difflib.get_close_matches(name, names, n=1, cutoff=0.5)
    hint = f"; did you mean {close[0]}?" if close else ""
    text = repr(name) if len(name) <= 60 else repr(name[:57] + "...")
    return BlendoptError(f"strategy: expected one of {', '.join(names)}, got {text}{hint}")


def make_strategy(name: str, problem, capacity=None, load_state: str | None = None, view: str = "limits",
                  table=None, table_problem=None):
    """Build strategy ``name`` for ``problem``.

    Parameters
    ----------
    name : str
        A registered strategy (:func:`blendopt.strategies.registry.names`: ``friction``, ``parallel``,
        ``parallel_basic``, ``series_ideal``, ``series_fwd``, ``series_max_regen``; for the SC19
        ``accel_pedal``, ``brake_0p6g``, ``brake_0p8g``, ``optimal``; the tables ``optimal_series``,
        ``optimal_parallel``).
    problem : Problem
        The vehicle, brakes, regulation, powertrain and battery.
    capacity : RegenCapacity, optional
        Regen capacity per axle [N]; overrides ``view``.
    load_state : str, optional
        Load state of the vehicle (default: the problem's design load state).
    view : {'limits', 'design'}
        ``limits`` (default): the problem's motor and battery limits apply.
        ``design``: unlimited regen on the driven axles (the thesis' design view,
        section 2.6). A problem without a powertrain brakes on friction alone
        in both.
    table : LookupTable, optional
        The designed table of a table-driven strategy (without it, one is designed on the fly and cached
        by the problem's design digest, :func:`blendopt.strategies.optimal.table_for`).
    table_problem : Problem, optional
        The problem the table was designed for, when the car runs in other conditions than the design's (a
        logged trip's own air density and tyre temperature, :mod:`blendopt.logs.replay`): the table is held
        to that problem (its design digest), the strategy to ``problem``. Default: ``problem``.

    Returns
    -------
    Strategy
    """
    from blendopt.physics.limits import DesignCapacity, regen_capacity
    from blendopt.physics.vehicle import VehicleModel
    from blendopt.strategies.optimal import table_for

    e = registry.entry(name) if isinstance(name, str) else None
    if e is None:
        raise unknown_strategy(name, list(registry.names()))
    if view not in VIEWS:
        raise BlendoptError(f"view: expected one of {', '.join(VIEWS)}, got {view!r}")
    cls = e.load()
    if load_state is not None and load_state not in problem.vehicle.load_states:
        raise BlendoptError(f"load_state: expected one of {', '.join(problem.vehicle.load_states)}, got {load_state!r}")
    model = VehicleModel.from_problem(problem, load_state)
    driven = problem.powertrain.driven_axles if problem.powertrain is not None else ()
    if capacity is None:
        capacity = regen_capacity(problem) if view == "limits" else None
        if capacity is None:
            capacity = DesignCapacity(driven)
    kwargs = {}
    if e.parameters is not None:
        if name not in problem.strategies:
            raise BlendoptError(f"{problem.source_file}: strategies.{name}: missing (the {name} strategy needs it)")
        kwargs["params"] = problem.strategies[name]
    if e.needs_powertrain:  # the pedal strategies convert motor torque to tyre force
        if problem.powertrain is None:
            raise BlendoptError(f"{problem.source_file}: powertrain: missing (the {name} strategy needs it)")
        kwargs["powertrain"] = problem.powertrain
    if e.table is not None:
        # the kind the problem asks for ([strategies.NAME] kind), else none: a given table of either kind, a grid
        # table designed
        kind = problem.strategies[name].kind if e.table == "problem" and name in problem.strategies else None
        kwargs["table"] = table_for(problem if table_problem is None else table_problem,
                                    table_architecture(problem, name), table, kind)
    return cls(model, problem.brakes, capacity, driven_axles=driven, regulation=problem.regulation, **kwargs)


__all__ = [
    "STRATEGIES",
    "OptimalInWheel",
    "OptimalTable",
    "BrakeSplit",
    "DesignCapacity",
    "OperatingPoint",
    "RegenCapacity",
    "Strategy",
    "enforce_grip",
    "make_strategy",
    "needs_table",
    "registry",
    "runs_on",
    "strategy_names",
    "table_architecture",
    "table_kind",
    "unknown_strategy",
    "unlimited_capacity",
]
