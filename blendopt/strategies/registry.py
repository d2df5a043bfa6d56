"""The strategy registry: one line per strategy, declaring everything the rest of the package reads.

An entry says where the strategy's class lives (imported on first use, so reading the registry is
cheap: the CLI's parser lists the names from it), how figures and reports show it, which
``[strategies.NAME]`` parameters it needs, whether it runs a designed lookup table, and which cycle
bound's rules it keeps. What depends on a built strategy (its corner awareness, pedal compensation,
stability range, compiled split) is declared on :class:`blendopt.strategies.base.Strategy`.

Adding a strategy: its module (a :class:`~blendopt.strategies.base.Strategy` subclass) and one line in
:data:`ENTRIES`. ``python -c "from blendopt.strategies.registry import describe; print(describe())"``
lists every strategy with its declared properties.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass, fields

TABLE_ARCHITECTURES = ("series", "parallel")  # the architectures a designed table can have
BOUND_CASES = ("series", "series_no_cap", "parallel")  # the study's cycle bounds (blendopt.study.BOUND_CASES)


@dataclass(frozen=True, slots=True, kw_only=True)
class Entry:
    """One strategy as the package knows it.

    Attributes
    ----------
    name : str
        The name users type (``--strategy NAME``, ``make_strategy(NAME, problem)``).
    factory : str
        ``module:Class`` of its :class:`~blendopt.strategies.base.Strategy` subclass.
    label : str
        How figures and reports name it.
    colour : str
        Its matplotlib colour in every figure.
    parameters : str or None
        The :mod:`blendopt.params` dataclass of its ``[strategies.NAME]`` table (the problem must define
        it, else the strategy is not among the problem's), or None.
    table : str or None
        The architecture of the designed lookup table it runs (``series``, ``parallel``), ``problem`` when
        its ``[strategies.NAME]`` parameters name it, or None (no table).
    bound : str or None
        The study's cycle bound whose rules it keeps (one of :data:`BOUND_CASES`), ``table`` when its
        table's design decides (a fade cap or not), None for none (friction recovers nothing).
    needs_powertrain : bool
        It converts motor torque to tyre force (the pedal strategies): a problem without a powertrain
        cannot run it.
    thesis_name : str or None
        Its name in the thesis' Table 4.1 / 5.5, where the thesis has it.
    """

    name: str
    factory: str
    label: str
    colour: str
    parameters: str | None = None
    table: str | None = None
    bound: str | None = None
    needs_powertrain: bool = False
    thesis_name: str | None = None

    def load(self) -> type:
        """The strategy's class (its module imported)."""
        module, _, cls = self.factory.partition(":")
        return getattr(importlib.import_module(module), cls)

    def parameters_type(self) -> type | None:
        """The :mod:`blendopt.params` dataclass of its ``[strategies.NAME]`` table (None: no parameters)."""
        if self.parameters is None:
            return None
        from blendopt import params

        return getattr(params, self.parameters)


_P, _S, _T = "blendopt.strategies.parallel", "blendopt.strategies.series", "blendopt.strategies.pedal"
_O = "blendopt.strategies.optimal"

ENTRIES: tuple[Entry, ...] = (
    Entry(name="friction", factory=f"{_P}:FrictionOnly", label="friction only", colour="0.5"),
    Entry(name="parallel", factory=f"{_P}:ReferenceParallel", label="reference parallel", colour="tab:red",
          parameters="ParallelParams", bound="parallel", thesis_name="Parallel"),
    Entry(name="parallel_basic", factory=f"{_P}:BasicParallel", label="basic parallel", colour="tab:orange",
          parameters="BasicParallelParams", bound="parallel"),
    Entry(name="series_ideal", factory=f"{_S}:SeriesIdeal", label="series, ideal curve", colour="tab:cyan",
          bound="series_no_cap"),
    Entry(name="series_fwd", factory=f"{_S}:SeriesFwd", label="series, driven axle first", colour="tab:blue",
          parameters="SeriesFwdParams", bound="series_no_cap", thesis_name="Series"),
    Entry(name="series_max_regen", factory=f"{_S}:SeriesMaxRegen", label="series, most regen", colour="tab:green",
          bound="series_no_cap", thesis_name="Series Optimized"),
    Entry(name="optimal_series", factory=f"{_O}:OptimalSeries", label="optimal table, series", colour="tab:purple",
          table="series", bound="table"),
    Entry(name="optimal_parallel", factory=f"{_O}:OptimalParallel", label="optimal table, parallel",
          colour="tab:brown", table="parallel", bound="parallel"),
    Entry(name="accel_pedal", factory=f"{_T}:AcceleratorPedal", label="accelerator regen", colour="tab:olive",
          parameters="AccelPedalParams", needs_powertrain=True, thesis_name="Accelerator contribution"),
    Entry(name="brake_0p6g", factory=f"{_T}:Brake0p6g", label="0.6 g brake pedal", colour="tab:blue",
          parameters="BrakePedalParams", needs_powertrain=True, thesis_name="0.6g strategy"),
    Entry(name="brake_0p8g", factory=f"{_T}:Brake0p8g", label="0.8 g brake pedal", colour="tab:green",
          parameters="BrakePedalParams", needs_powertrain=True, thesis_name="0.8g strategy"),
    Entry(name="optimal", factory="blendopt.strategies.inwheel:OptimalInWheel", label="optimal table, in-wheel motors", colour="tab:purple",
          parameters="OptimalStrategyParams", table="problem", bound="table"),
)

FALLBACK_COLOUR = "tab:pink"  # a strategy built outside the registry


def names() -> tuple[str, ...]:
    """Every registered strategy's name, in the registry's order."""
    return tuple(e.name for e in ENTRIES)


def entry(name: str) -> Entry | None:
    """The registry entry of a strategy name (None if it has none)."""
    for e in ENTRIES:
        if e.name == name:
            return e
    return None


def colour(name: str) -> str:
    """The colour of a strategy in every figure (:data:`FALLBACK_COLOUR` outside the registry)."""
    e = entry(name)
    return e.colour if e is not None else FALLBACK_COLOUR


def label(name: str) -> str:
    """How figures and reports name a strategy (its name outside the registry)."""
    e = entry(name)
    return e.label if e is not None else name


def describe() -> str:
    """Every registered strategy with its declared properties, one line each (entry and class)."""
    lines = []
    for e in ENTRIES:
        cls = e.load()
        declared = {f.name: getattr(e, f.name) for f in fields(e) if f.name not in ("name", "factory")}
        declared.update(cls.declared())
        lines.append(f"{e.name}: " + ", ".join(f"{k}={v!r}" for k, v in declared.items()))
    return "\n".join(lines)


__all__ = ["BOUND_CASES", "ENTRIES", "Entry", "FALLBACK_COLOUR", "TABLE_ARCHITECTURES", "colour", "describe",
           "entry", "label", "names"]
