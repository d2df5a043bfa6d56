"""Problem files (TOML) to parameter dataclasses.

Every error names the file, the dotted key and the expected value; unknown keys
get the closest valid key suggested. Values the loader cannot place in a
dataclass never reach the physics.
"""

from __future__ import annotations

import difflib
import math
import tomllib
from pathlib import Path
from typing import Any

from blendopt.errors import ParameterError, ProblemError
from blendopt.params import (
    Aero,
    BasicParallelParams,
    EceR13H,
    Environment,
    FrictionBrakes,
    LoadState,
    ParallelParams,
    Problem,
    RollingResistance,
    SeriesFwdParams,
    Vehicle,
)

_MISSING = object()

BUILTIN_DIR = Path(__file__).resolve().parent.parent / "problems"


class Table:
    """A TOML table being read: tracks which keys were used and reports the rest."""

    def __init__(self, file: str, path: str, data: Any) -> None:
        self.file = file
        self.path = path
        if not isinstance(data, dict):
            raise ProblemError(file, path, f"expected a table, got {type(data).__name__}")
        self.data = data
        self.known: set[str] = set()

    def key(self, name: str) -> str:
        return f"{self.path}.{name}" if self.path else name

    def error(self, name: str, message: str) -> ProblemError:
        return ProblemError(self.file, self.key(name), message)

    def _get(self, name: str, default: Any) -> Any:
        self.known.add(name)
        if name in self.data:
            return self.data[name]
        if default is _MISSING:
            raise self.error(name, "missing (required)")
        return default

    def number(self, name: str, default: Any = _MISSING) -> float:
        value = self._get(name, default)
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise self.error(name, f"expected a finite number, got {value!r}")
        return float(value)

    def integer(self, name: str, default: Any = _MISSING) -> int:
        value = self._get(name, default)
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(name, f"expected a whole number, got {value!r}")
        return value

    def string(self, name: str, default: Any = _MISSING, choices: tuple[str, ...] | None = None) -> str:
        value = self._get(name, default)
        if not isinstance(value, str):
            raise self.error(name, f"expected a string, got {value!r}")
        if choices is not None and value not in choices:
            raise self.error(name, f"expected one of {', '.join(choices)}, got {value!r}")
        return value

    def pair(self, name: str, default: Any = _MISSING) -> tuple[float, float]:
        value = self._get(name, default)
        if (
            not isinstance(value, list)
            or len(value) != 2
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
        ):
            raise self.error(name, f"expected [low, high] (two numbers), got {value!r}")
        return (float(value[0]), float(value[1]))

    def strings(self, name: str, default: Any = _MISSING) -> tuple[str, ...]:
        value = self._get(name, default)
        if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
            raise self.error(name, f"expected a list of strings, got {value!r}")
        return tuple(value)

    def table_list(self, name: str) -> list[Table]:
        """An array of tables (``[[section.name]]``)."""
        value = self._get(name, _MISSING)
        if not isinstance(value, list) or not value:
            raise self.error(name, f"expected one or more [[{self.key(name)}]] tables, got {value!r}")
        return [Table(self.file, f"{self.key(name)}[{i}]", v) for i, v in enumerate(value)]

    def has(self, name: str) -> bool:
        return name in self.data

    def table(self, name: str, default: Any = _MISSING) -> Table:
        value = self._get(name, default)
        return Table(self.file, self.key(name), value)

    def tables(self, name: str) -> dict[str, Table]:
        """A table of tables (e.g. ``[vehicle.load_states.laden]``)."""
        outer = self.table(name)
        result = {}
        for sub in outer.data:
            outer.known.add(sub)
            result[sub] = Table(self.file, outer.key(sub), outer.data[sub])
        outer.finish()
        return result

    def finish(self) -> None:
        """Reject keys this table does not define, suggesting the closest valid one."""
        for name in self.data:
            if name not in self.known:
                close = difflib.get_close_matches(name, sorted(self.known), n=1, cutoff=0.6)
                hint = f"; did you mean '{close[0]}'?" if close else ""
                valid = ", ".join(sorted(self.known)) or "(none)"
                raise self.error(name, f"unknown key{hint} (valid keys here: {valid})")

    def numbers_into(self, cls: type, *names: str, **values: Any) -> Any:
        """Read ``names`` as numbers, build ``cls`` with them (and ``values``), reject other keys."""
        obj = self.build(cls, **{name: self.number(name) for name in names}, **values)
        self.finish()
        return obj

    def build(self, cls: type, **values: Any) -> Any:
        """Construct a dataclass, turning its validation errors into file/key errors."""
        try:
            return cls(**values)
        except ParameterError as exc:
            raise ProblemError(self.file, self.key(exc.key), f"expected {exc.expected}, got {exc.value!r}") from None


# ---------------------------------------------------------------------------
# Section readers
# ---------------------------------------------------------------------------


def _vehicle(t: Table) -> Vehicle:
    states = {
        name: sub.numbers_into(LoadState, "mass_kg", "cg_to_front_axle_m", "cg_height_m")
        for name, sub in t.tables("load_states").items()
    }
    aero = t.table("aero").numbers_into(
        Aero, "drag_coefficient", "frontal_area_m2", "downforce_area_m2", "downforce_front_share", "drag_height_m"
    )
    rr = t.table("rolling_resistance").numbers_into(RollingResistance, "f0", "k_s2pm2")
    vehicle = t.build(
        Vehicle,
        wheelbase_m=t.number("wheelbase_m"),
        track_m=t.number("track_m"),
        wheel_radius_m=t.number("wheel_radius_m"),
        load_states=states,
        design_load_state=t.string("design_load_state"),
        aero=aero,
        rolling_resistance=rr,
    )
    t.finish()
    return vehicle


def _brakes(t: Table, vehicle: Vehicle) -> FrictionBrakes:
    from blendopt.braking import kb_front_share_for_crossing

    dt = t.table("distribution")
    if dt.has("front_share") and dt.has("ideal_crossing_decel_g"):
        raise dt.error("front_share", "give either front_share or ideal_crossing_decel_g, not both")
    if dt.has("front_share"):
        share = dt.number("front_share")
        note = "front share given in the problem file"
    else:
        z = dt.number("ideal_crossing_decel_g")
        state_name = dt.string("load_state", choices=tuple(vehicle.load_states))
        if not 0.0 < z < 2.0:
            raise dt.error("ideal_crossing_decel_g", f"expected a deceleration 0 < z < 2 [g], got {z!r}")
        state = vehicle.load_states[state_name]
        share = kb_front_share_for_crossing(state, vehicle.wheelbase_m, z)
        if not 0.0 < share < 1.0:
            raise dt.error(
                "ideal_crossing_decel_g",
                f"expected a deceleration whose ideal front share lies in (0, 1); eq. 1.10 gives {share:.3f}",
            )
        note = f"eq. 1.10: laden line meets the ideal curve of '{state_name}' at {z:g} g"
    dt.finish()
    brakes = t.build(
        FrictionBrakes,
        front_share=share,
        pad_friction=t.number("pad_friction"),
        actuation_efficiency=t.number("actuation_efficiency"),
        front_piston_area_m2=t.number("front_piston_area_m2"),
        front_effective_radius_m=t.number("front_effective_radius_m"),
        pads_per_caliper=t.integer("pads_per_caliper"),
        max_line_pressure_pa=t.number("max_line_pressure_pa"),
        distribution_note=note,
    )
    t.finish()
    return brakes


def _regulation(t: Table) -> EceR13H:
    reg = t.build(
        EceR13H,
        stability_decel_range_g=t.pair("stability_decel_range_g"),
        min_rate_k_range=t.pair("min_rate_k_range"),
        min_rate_intercept=t.number("min_rate_intercept"),
        min_rate_slope=t.number("min_rate_slope"),
        min_rate_k_offset=t.number("min_rate_k_offset"),
    )
    t.finish()
    return reg


def _parallel(t: Table) -> ParallelParams:
    return t.numbers_into(
        ParallelParams, "regen_only_below_g", "friction_gain", "fade_cap_n", "regen_hold_until_g", "regen_zero_at_g"
    )


def _parallel_basic(t: Table) -> BasicParallelParams:
    return t.numbers_into(BasicParallelParams, "regen_share", "fade_cap_n", "regen_hold_until_g", "regen_zero_at_g")


def _series_fwd(t: Table) -> SeriesFwdParams:
    return t.numbers_into(SeriesFwdParams, "regen_only_below_g")


_STRATEGY_READERS = {"parallel": _parallel, "parallel_basic": _parallel_basic, "series_fwd": _series_fwd}


def _strategies(t: Table) -> dict[str, Any]:
    result: dict[str, Any] = {}
    for name in list(t.data):
        if name in _STRATEGY_READERS:
            result[name] = _STRATEGY_READERS[name](t.table(name))
    t.known.update(_STRATEGY_READERS)
    t.finish()
    return result


# ---------------------------------------------------------------------------
# Entry points
# ---------------------------------------------------------------------------


def resolve_problem_path(spec: str | Path) -> Path:
    """A problem file path, or the name of a built-in problem (``urban_fwd``)."""
    path = Path(spec)
    if path.is_file():
        return path
    builtin = BUILTIN_DIR / f"{spec}.toml"
    if not path.suffix and builtin.is_file():
        return builtin
    names = sorted(p.stem for p in BUILTIN_DIR.glob("*.toml")) if BUILTIN_DIR.is_dir() else []
    raise ProblemError(str(spec), "", f"no such problem file (built-in problems: {', '.join(names) or 'none'})")


def load_problem(spec: str | Path) -> Problem:
    """Read and validate a problem file.

    Parameters
    ----------
    spec : str or Path
        Path of a TOML problem file, or a built-in problem name.

    Returns
    -------
    Problem
        The validated parameters (SI units).
    """
    path = resolve_problem_path(spec)
    file = str(spec)
    try:
        with open(path, "rb") as fh:
            data = tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise ProblemError(file, "", f"not valid TOML ({exc})") from None
    except OSError as exc:
        raise ProblemError(file, "", f"cannot be read ({exc.strerror})") from None
    return problem_from_dict(data, file)


def problem_from_dict(data: dict[str, Any], file: str = "<problem>") -> Problem:
    """Validate an already parsed problem mapping (see :func:`load_problem`)."""
    root = Table(file, "", data)
    meta = root.table("problem")
    name = meta.string("name")
    description = meta.string("description", "")
    cycles = meta.strings("cycles", [])
    meta.finish()
    env = root.table("environment").numbers_into(Environment, "gravity_mps2", "air_density_kgpm3")
    vehicle = _vehicle(root.table("vehicle"))
    brakes = _brakes(root.table("brakes"), vehicle)
    regulation = _regulation(root.table("regulation"))
    strategies = _strategies(root.table("strategies", {}))
    from blendopt import problem_ext

    powertrain, battery, simulation = problem_ext.read_extensions(root, vehicle)
    root.finish()
    return Problem(
        name=name,
        description=description,
        source_file=file,
        environment=env,
        vehicle=vehicle,
        brakes=brakes,
        regulation=regulation,
        strategies=strategies,
        powertrain=powertrain,
        battery=battery,
        simulation=simulation,
        cycles=cycles,
    )
