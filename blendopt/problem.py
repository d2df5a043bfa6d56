"""Problem files (TOML) to parameter dataclasses: the one reader.

One function per TOML section, in the order the sections appear in a problem
file; the map from dataclass fields to file keys (with the unit as written and
the factor to SI) is :data:`KEYS`, in one place. Every error names the file,
the key as written and the expected value in the unit as written, on one line:
unknown keys are reported first, with the closest valid key suggested; values
are range-checked in file units against the plausible ranges the dataclasses
declare (:func:`blendopt.params.quantity`); data files named in the problem are
looked up only in the problem's folder and in the package data, and read
strictly (errors name the problem file, the key and the data file's line).
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import MISSING, dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np

from blendopt.cycles import builtin_names as builtin_cycle_names
from blendopt.errors import ParameterError, ProblemError
from blendopt.io import CsvError, read_numeric_csv, short
from blendopt.params import (
    RULE_STABILITY,
    STABILITY_MARGINS,
    AccelPedalParams,
    ActuatorParams,
    Aero,
    BasicParallelParams,
    Battery,
    BrakePedalParams,
    BrakeRules,
    DesignParams,
    DriveUnit,
    EceR13H,
    EfficiencyMap,
    Environment,
    FrictionBrakes,
    LapSimParams,
    LoadState,
    Motor,
    OcvCurve,
    OptimalStrategyParams,
    ParallelParams,
    Powertrain,
    Problem,
    RollingResistance,
    SeriesFwdParams,
    SimulationParams,
    Vehicle,
    describe_range,
    in_range,
    legacy_rules,
)

DATA_DIR = Path(__file__).resolve().parent / "data"
BUILTIN_DIR = DATA_DIR / "problems"
MAX_PROBLEM_BYTES = 20_000_000  # a problem is a few kB; a file this large is not one
_MISSING = object()
KGF_N = 9.80665  # one kilogram-force [N] (the thesis gives pedal forces in kg)


# ---------------------------------------------------------------------------
# The field-to-key map
# ---------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Key:
    """One dataclass field as written in a problem file.

    ``key`` is relative to the section's table (dotted for a sub-table),
    ``unit`` the unit as written, ``scale`` the factor from it to the field's
    SI unit.
    """

    field: str
    key: str
    unit: str = ""
    scale: float = 1.0


def _k(field: str, key: str | None = None, unit: str = "", scale: float = 1.0) -> Key:
    return Key(field, key or field, unit, scale)


KEYS: dict[type, tuple[Key, ...]] = {
    Environment: (_k("gravity_mps2"), _k("air_density_kgpm3")),
    Vehicle: (_k("wheelbase_m"), _k("track_m"), _k("wheel_radius_m")),
    LoadState: (_k("mass_kg"), _k("cg_to_front_axle_m"), _k("cg_height_m")),
    Aero: (_k("drag_coefficient"), _k("frontal_area_m2"), _k("downforce_area_m2"), _k("downforce_front_share"),
           _k("drag_height_m")),
    RollingResistance: (_k("f0"), _k("k_s2pm2")),
    FrictionBrakes: (_k("pad_friction"), _k("actuation_efficiency"), _k("front_piston_area_m2"),
                     _k("front_effective_radius_m"), _k("pads_per_caliper"), _k("max_line_pressure_pa"),
                     _k("front_share", "distribution.front_share")),
    EceR13H: (_k("min_rate_intercept"), _k("min_rate_slope"), _k("min_rate_k_offset"),
              _k("stability_decel_range_g"), _k("min_rate_k_range")),
    ParallelParams: (_k("regen_only_below_g"), _k("friction_gain"), _k("fade_cap_n"), _k("regen_hold_until_g"),
                     _k("regen_zero_at_g")),
    BasicParallelParams: (_k("regen_share"), _k("fade_cap_n"), _k("regen_hold_until_g"), _k("regen_zero_at_g")),
    SeriesFwdParams: (_k("regen_only_below_g"), _k("blend_band_g")),
    SimulationParams: (_k("initial_soc"), _k("road_grip"), _k("auxiliary_power_w"), _k("forward_step_s"),
                       _k("driver_kp_per_s"), _k("driver_ki_per_s2")),
    Motor: (_k("peak_torque_nm"), _k("peak_power_w", "peak_power_kw", "kW", 1e3), _k("max_speed_rpm"),
            _k("regen_peak_torque_nm"), _k("regen_peak_power_w", "regen_peak_power_kw", "kW", 1e3),
            _k("regen_cutoff_rpm"), _k("regen_fade_start_rpm")),
    DriveUnit: (_k("count"), _k("gear_ratio"), _k("transmission_efficiency")),
    Battery: (_k("cells_series"), _k("cells_parallel"),
              _k("pack_max_charge_power_w", "max_charge_power_kw", "kW", 1e3),
              _k("pack_max_discharge_power_w", "max_discharge_power_kw", "kW", 1e3),
              _k("cell_capacity_ah", "cell.capacity_ah"), _k("cell_nominal_voltage_v", "cell.nominal_voltage_v"),
              _k("cell_resistance_ohm", "cell.resistance_ohm"), _k("cell_max_voltage_v", "cell.max_voltage_v"),
              _k("cell_min_voltage_v", "cell.min_voltage_v"),
              _k("cell_max_charge_current_a", "cell.max_charge_current_a"),
              _k("cell_max_discharge_current_a", "cell.max_discharge_current_a"),
              _k("regen_full_below_soc", "soc_window.regen_full_below"), _k("regen_max_soc", "soc_window.regen_max"),
              _k("discharge_min_soc", "soc_window.discharge_min")),
    # Formula Student (issue 12): pedal strategies and the lap simulation
    AccelPedalParams: (_k("max_regen_torque_nm"), _k("regen_front_share"), _k("regen_travel_pct"),
                       _k("coast_travel_pct"), _k("shift_pct_per_kmh")),
    BrakePedalParams: (_k("max_regen_torque_nm"), _k("regen_front_share"),
                       _k("friction_gain_g_per_n", "friction_slope_g_per_kgf", "g/kgf", 1.0 / KGF_N)),
    LapSimParams: (_k("driver_factor"), _k("race_distance_m", "race_distance_km", "km", 1e3)),
    # issue 25: actuator dynamics
    ActuatorParams: (_k("friction_dead_time_s"), _k("friction_time_constant_s"),
                     _k("pressure_rate_front_pa_per_s", "pressure_rate_front_bar_per_s", "bar/s", 1e5),
                     _k("pressure_rate_rear_pa_per_s", "pressure_rate_rear_bar_per_s", "bar/s", 1e5),
                     _k("regen_torque_rise_time_s"), _k("driver_reaction_time_s"),
                     _k("driver_compensation_rate_g_per_s"), _k("fault_detection_s")),
    DesignParams: (_k("decel_step_g"), _k("decel_max_g"), _k("robust_min_mu"), _k("fade_cap_n"), _k("gap_tol_w"),
                   _k("gap_tol_rel"), _k("check_points"), _k("drivability_weight_w_per_n2"),
                   _k("blending_jerk_mps3")),
}


def _field_meta(cls: type) -> dict[str, Any]:
    return {f.name: f for f in fields(cls)}


def _unit_of(cls: type, k: Key) -> str:
    if k.unit:
        return k.unit
    meta = _field_meta(cls)[k.field].metadata
    return meta.get("unit", "")


# ---------------------------------------------------------------------------
# Reading tables
# ---------------------------------------------------------------------------


class Table:
    """A TOML table being read: the keys it may hold are declared first, so an
    unknown key is reported (with the closest valid one) before a missing one."""

    def __init__(self, file: str, path: str, data: Any, bases: tuple[Path, ...] | None = None) -> None:
        self.file = file
        self.path = path
        # folders where data files are looked up: the problem's own, then those of the problems it extends
        self.bases = bases if bases is not None else (Path(file).parent,)
        if not isinstance(data, dict):
            raise ProblemError(file, path or "(top level)", f"expected a table, got {type(data).__name__}")
        self.data = data
        self.resolved: dict[str, Any] = {}

    def key(self, name: str) -> str:
        """The dotted key of ``name`` in this table."""
        return f"{self.path}.{name}" if self.path else name

    def error(self, name: str, message: str) -> ProblemError:
        """A ProblemError naming the file and the key."""
        return ProblemError(self.file, self.key(name), message)

    def expect(self, names: tuple[str, ...] | list[str] | set[str]) -> None:
        """Reject keys outside ``names``, suggesting the closest valid one."""
        valid = sorted(set(names))
        for name in self.data:
            if name not in valid:
                import difflib  # only for the error message

                close = difflib.get_close_matches(str(name), valid, n=1, cutoff=0.6)
                hint = f"; did you mean {close[0]}?" if close else ""
                raise self.error(str(name), f"unknown key{hint} (valid keys here: {', '.join(valid) or 'none'})")

    def has(self, name: str) -> bool:
        """Whether the table holds ``name``."""
        return name in self.data

    def raw(self, name: str, default: Any = _MISSING) -> Any:
        """The value as parsed (or ``default``; missing is an error)."""
        if name in self.data:
            return self.data[name]
        if default is _MISSING:
            raise self.error(name, "missing (required)")
        return default

    def number(self, name: str, unit: str = "", default: Any = _MISSING) -> float:
        """A finite number (``unit`` is only for the message)."""
        value = self.raw(name, default)
        if isinstance(value, int) and not isinstance(value, bool) and abs(value) > 1e300:
            raise self.error(name, f"expected a finite number{f' [{unit}]' if unit else ''}, got an integer of "
                                   f"{len(str(abs(value)))} digits")
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise self.error(name, f"expected a finite number{f' [{unit}]' if unit else ''}, got {short(value)}")
        return float(value)

    def integer(self, name: str, default: Any = _MISSING) -> int:
        """A whole number."""
        value = self.raw(name, default)
        if isinstance(value, bool) or not isinstance(value, int):
            if isinstance(value, float) and value.is_integer():  # "got 96" for 96.0 read as a contradiction
                raise self.error(name, f"expected a whole number written without a decimal point "
                                       f"({int(value)}), got {value!r}")
            raise self.error(name, f"expected a whole number, got {short(value)}")
        return value

    def string(self, name: str, default: Any = _MISSING, choices: tuple[str, ...] | None = None) -> str:
        """A string, optionally one of ``choices``."""
        value = self.raw(name, default)
        if not isinstance(value, str):
            raise self.error(name, f"expected a string, got {short(value)}")
        if choices is not None and value not in choices:
            raise self.error(name, f"expected one of {', '.join(choices)}, got {short(value)}")
        if len(value) > 10_000:
            raise self.error(name, f"expected a string of at most 10000 characters, got {len(value)}")
        return value

    def strings(self, name: str, default: Any = _MISSING) -> tuple[str, ...]:
        """A list of strings."""
        value = self.raw(name, default)
        if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
            raise self.error(name, f"expected a list of strings, got {short(value)}")
        return tuple(value)

    def pair(self, name: str, unit: str) -> tuple[float, float]:
        """A [low, high] pair of finite numbers."""
        value = self.raw(name)
        if (not isinstance(value, list) or len(value) != 2
                or not all(in_range(v, -math.inf, math.inf, False, False) for v in value)):
            raise self.error(name, f"expected [low, high], two finite numbers [{unit}], got {short(value)}")
        return (float(value[0]), float(value[1]))

    def table(self, name: str, default: Any = _MISSING) -> Table:
        """A sub-table."""
        return Table(self.file, self.key(name), self.raw(name, default), self.bases)

    def table_list(self, name: str) -> list[Table]:
        """An array of tables (``[[section.name]]``)."""
        value = self.raw(name)
        if not isinstance(value, list) or not value or not all(isinstance(v, dict) for v in value):
            raise self.error(name, f"expected one or more [[{self.key(name)}]] tables, got {short(value)}")
        return [Table(self.file, f"{self.key(name)}[{i}]", v, self.bases) for i, v in enumerate(value)]

    def subtables(self, name: str) -> dict[str, Table]:
        """A table of tables (``[vehicle.load_states.laden]``)."""
        outer = self.table(name)
        if not outer.data:
            raise self.error(name, "expected at least one sub-table")
        return {str(sub): outer.table(sub) for sub in outer.data}

    def note(self, key: str, value: Any, unit: str, si: Any = None) -> None:
        """Record a resolved value for ``problem show``."""
        self.resolved[self.key(key)] = {"value": value, "unit": unit, **({"si": si} if si is not None else {})}


def _at(t: Table, dotted: str) -> tuple[Table, str]:
    """The table holding a (possibly dotted) relative key, and the last name."""
    parts = dotted.split(".")
    for part in parts[:-1]:
        t = t.table(part)
    return t, parts[-1]


def _keys_of(cls: type) -> set[str]:
    return {k.key.split(".")[0] for k in KEYS[cls]}


def read_quantities(t: Table, cls: type, resolved: dict, **others: Any) -> Any:
    """Read the fields :data:`KEYS` maps for ``cls`` from table ``t`` and build ``cls``.

    Numbers are range-checked in the unit as written; the dataclass's own
    cross-field checks are re-worded with the file's keys.
    """
    meta = _field_meta(cls)
    values: dict[str, Any] = {}
    for k in KEYS[cls]:
        if k.field in others:
            continue
        tt, name = _at(t, k.key) if (k.key.split(".")[0] in t.data or "." not in k.key) else (None, None)
        f = meta[k.field]
        fm = f.metadata
        has_default = f.default is not MISSING
        if tt is None or name not in tt.data:
            if has_default:
                continue
            raise t.error(k.key, "missing (required)")
        unit = _unit_of(cls, k)
        if fm.get("integer"):
            raw = tt.integer(name)
        elif "range" in fm:
            raw = tt.number(name, unit)
        else:  # a [low, high] pair
            raw = tt.pair(name, unit)
        if "range" in fm:
            lo, hi = fm["range"]
            lo_o, hi_o = fm["open"]
            lo_f, hi_f = lo / k.scale, hi / k.scale
            if not in_range(raw, lo_f, hi_f, lo_o, hi_o, fm.get("integer", False)):
                raise tt.error(name, f"expected {describe_range(lo_f, hi_f, lo_o, hi_o, unit, fm.get('integer', False))}, "
                                     f"got {short(raw)}")
            values[k.field] = raw * k.scale if k.scale != 1.0 else raw
        else:
            values[k.field] = raw
        resolved[tt.key(name)] = {"value": raw, "unit": unit, "field": f"{cls.__name__}.{k.field}"}
    return build(t, cls, **values, **others)


def build(t: Table, cls: type, **values: Any) -> Any:
    """Construct a dataclass, turning its validation errors into file/key errors with file keys."""
    try:
        return cls(**values)
    except ParameterError as exc:
        keymap = {k.field: k for k in KEYS.get(cls, ())}
        k = keymap.get(exc.key)
        key = t.key(k.key) if k else t.key(exc.key)
        expected = exc.expected
        for field_name, kk in sorted(keymap.items(), key=lambda item: -len(item[0])):
            expected = expected.replace(field_name, kk.key)
        value = exc.value
        if k is not None and k.scale != 1.0 and isinstance(value, (int, float)):
            value = value / k.scale
        raise ProblemError(t.file, key, f"expected {expected}, got {short(value)}") from None


# ---------------------------------------------------------------------------
# Data files
# ---------------------------------------------------------------------------


def data_file(t: Table, name_key: str, subdir: str) -> Path:
    """A data file named in the problem: in the problem's folder (or below), else the package data.

    Paths leading anywhere else are refused, so a problem file cannot make
    blendopt read (and quote) an arbitrary file.
    """
    name = t.string(name_key)
    if not name or "\x00" in name:
        raise t.error(name_key, "expected a data file name")
    base = t.bases[0]
    roots = [*t.bases, DATA_DIR / subdir]
    for root in roots:
        candidate = root / name
        try:
            resolved = candidate.resolve()
            inside = resolved.is_relative_to(root.resolve())
        except (OSError, ValueError):
            inside = False
        if inside and resolved.is_file():
            return resolved
    raise t.error(name_key, f"expected a data file in the problem's folder ({base}) or the package's data/{subdir}, "
                            f"got {short(name)}")


def _read_table(t: Table, key: str, path: Path, min_rows: int, min_cols: int) -> tuple[list[str], np.ndarray]:
    try:
        return read_numeric_csv(path, min_rows=min_rows, min_cols=min_cols)
    except CsvError as exc:
        raise t.error(key, f"{path.name}: {exc}") from None


# ---------------------------------------------------------------------------
# Section readers, in file order
# ---------------------------------------------------------------------------


def _problem_meta(t: Table, resolved: dict) -> tuple[str, str, tuple[str, ...]]:
    t.expect(("name", "description", "cycles", "extends"))
    name = t.string("name")
    if not name.replace("_", "").replace("-", "").isalnum():
        raise t.error("name", f"expected letters, digits, '_' or '-', got {short(name)}")
    description = t.string("description", "")
    extends = t.string("extends", "")
    if extends:
        resolved["problem.extends"] = {"value": extends, "unit": ""}
    cycles = t.strings("cycles", [])
    base = Path(t.file).parent
    known = set(builtin_cycle_names())
    checked = []
    for c in cycles:
        if c in known:
            checked.append(c)
        elif (base / c).is_file() and (base / c).resolve().is_relative_to(base.resolve()):
            checked.append(str(base / c))
        else:
            raise t.error("cycles", f"expected built-in cycle names ({', '.join(sorted(known))}) or CSV files in the "
                                    f"problem's folder, got {short(c)}")
    resolved["problem.name"] = {"value": name, "unit": ""}
    resolved["problem.cycles"] = {"value": list(cycles), "unit": ""}
    return name, description, tuple(checked)


def _replay(t: Table, resolved: dict) -> None:
    """[replay] (issue 22): the strategy reproducing the car's own regen, the log mapping and the trips that
    calibrate and validate; kept in ``resolved`` (``replay.*``) for :mod:`blendopt.logs.replay`."""
    t.expect(("strategy", "mapping", "calibration", "validation"))
    for key in ("strategy", "mapping"):
        if t.has(key):
            resolved[f"replay.{key}"] = {"value": t.string(key), "unit": ""}
    for key in ("calibration", "validation"):
        if t.has(key):
            resolved[f"replay.{key}"] = {"value": list(t.strings(key)), "unit": ""}
    both = set(resolved.get("replay.calibration", {}).get("value", ())) & set(
        resolved.get("replay.validation", {}).get("value", ()))
    if both:
        raise t.error("validation", f"expected trips not used to calibrate, got {sorted(both)[0]} in both")


def _environment(t: Table, resolved: dict) -> Environment:
    t.expect(_keys_of(Environment))
    return read_quantities(t, Environment, resolved)


def _vehicle(t: Table, resolved: dict) -> Vehicle:
    t.expect(_keys_of(Vehicle) | {"design_load_state", "load_states", "aero", "rolling_resistance"})
    # read the geometry first: the load states are checked against the wheelbase
    states = {}
    for name, sub in t.subtables("load_states").items():
        sub.expect(_keys_of(LoadState))
        states[name] = read_quantities(sub, LoadState, resolved)
    aero_t = t.table("aero")
    aero_t.expect(_keys_of(Aero))
    aero = read_quantities(aero_t, Aero, resolved)
    rr_t = t.table("rolling_resistance")
    rr_t.expect(_keys_of(RollingResistance))
    rr = read_quantities(rr_t, RollingResistance, resolved)
    design = t.string("design_load_state", choices=tuple(states))
    resolved[t.key("design_load_state")] = {"value": design, "unit": ""}
    return read_quantities(t, Vehicle, resolved, load_states=states, design_load_state=design, aero=aero,
                           rolling_resistance=rr)


def _brakes(t: Table, vehicle: Vehicle, resolved: dict) -> FrictionBrakes:
    t.expect(_keys_of(FrictionBrakes) | {"distribution"})
    dt = t.table("distribution")
    dt.expect(("front_share", "ideal_crossing_decel_g", "load_state"))
    if dt.has("front_share") and dt.has("ideal_crossing_decel_g"):
        raise dt.error("front_share", "give either front_share or ideal_crossing_decel_g, not both")
    if dt.has("front_share"):
        if dt.has("load_state"):
            raise dt.error("load_state", "only with ideal_crossing_decel_g")
        return read_quantities(t, FrictionBrakes, resolved, distribution_note="front share given in the problem file")
    z = dt.number("ideal_crossing_decel_g", "g")
    state_name = dt.string("load_state", choices=tuple(vehicle.load_states))
    if not 0.0 < z < 2.0:
        raise dt.error("ideal_crossing_decel_g", f"expected a deceleration in (0, 2) [g], got {short(z)}")
    # the input as written is the crossing point; the front share is derived from the vehicle (eq. 1.10) by
    # FrictionBrakes.for_vehicle, here and again for any vehicle the brakes are put on
    brakes = read_quantities(t, FrictionBrakes, resolved, ideal_crossing_decel_g=z, crossing_load_state=state_name)
    try:
        brakes = brakes.for_vehicle(vehicle)
    except ParameterError as exc:
        raise dt.error("ideal_crossing_decel_g", f"expected {exc.expected}, got {short(z)}") from None
    resolved[dt.key("ideal_crossing_decel_g")] = {"value": z, "unit": "g"}
    resolved[dt.key("load_state")] = {"value": state_name, "unit": ""}
    resolved[dt.key("front_share")] = {"value": brakes.front_share, "unit": "-", "derived": "eq. 1.10"}
    return brakes


def _regulation(t: Table, resolved: dict) -> EceR13H:
    t.expect(_keys_of(EceR13H))
    return read_quantities(t, EceR13H, resolved)


_STRATEGY_PARAMS: dict[str, type] = {
    "parallel": ParallelParams,
    "parallel_basic": BasicParallelParams,
    "series_fwd": SeriesFwdParams,
}


def _strategies(t: Table, resolved: dict) -> dict[str, Any]:
    t.expect(tuple(_STRATEGY_PARAMS) + tuple(PEDAL_STRATEGIES) + ("optimal",))
    result: dict[str, Any] = {}
    for name in t.data:
        if name in PEDAL_STRATEGIES:
            continue
        if name == "optimal":
            result[name] = _optimal_strategy(t.table(name), resolved)
            continue
        sub = t.table(name)
        cls = _STRATEGY_PARAMS[name]
        sub.expect(_keys_of(cls))
        result[name] = read_quantities(sub, cls, resolved)
    result.update(_pedal_strategies(t, resolved))
    return result


# ---------------------------------------------------------------------------
# Formula Student (issue 12): [strategies.accel_pedal|brake_*] and [lapsim]
# ---------------------------------------------------------------------------

PEDAL_STRATEGIES = {"accel_pedal": AccelPedalParams, "brake_0p6g": BrakePedalParams,
                    "brake_0p8g": BrakePedalParams}


def _boolean(t: Table, name: str) -> bool:
    value = t.raw(name)
    if not isinstance(value, bool):
        raise t.error(name, f"expected true or false, got {short(value)}")
    t.resolved[t.key(name)] = {"value": value, "unit": ""}
    return value


def _number_list(t: Table, name: str, unit: str) -> tuple[float, ...]:
    value = t.raw(name)
    ok = isinstance(value, list) and len(value) >= 2 and all(
        in_range(v, -math.inf, math.inf, False, False) for v in value)
    if not ok:
        raise t.error(name, f"expected a list of at least two finite numbers [{unit}], got {short(value)}")
    return tuple(float(v) for v in value)


def _pedal_strategies(t: Table, resolved: dict) -> dict[str, Any]:
    """The pedal strategies of the SC19 car; a brake strategy names the accelerator table it builds on."""
    out: dict[str, Any] = {}
    accel_names = [n for n in t.data if PEDAL_STRATEGIES.get(n) is AccelPedalParams]
    for name in accel_names:
        sub = t.table(name)
        sub.expect(_keys_of(AccelPedalParams) | {"aero_correction"})
        aero = _boolean(sub, "aero_correction")
        resolved.update(sub.resolved)
        out[name] = read_quantities(sub, AccelPedalParams, resolved, aero_correction=aero)
    for name in t.data:
        if PEDAL_STRATEGIES.get(name) is not BrakePedalParams:
            continue
        sub = t.table(name)
        sub.expect(_keys_of(BrakePedalParams) | {"aero_correction", "accelerator", "pedal_force_kgf", "regen_decel_g"})
        accel = sub.string("accelerator", choices=tuple(accel_names) or ("(define [strategies.accel_pedal])",))
        aero = _boolean(sub, "aero_correction")
        force = _number_list(sub, "pedal_force_kgf", "kgf")
        decel = _number_list(sub, "regen_decel_g", "g")
        if len(force) != len(decel):
            raise sub.error("regen_decel_g", f"expected as many values as pedal_force_kgf ({len(force)}), got {len(decel)}")
        resolved.update(sub.resolved)
        resolved[sub.key("accelerator")] = {"value": accel, "unit": ""}
        resolved[sub.key("pedal_force_kgf")] = {"value": list(force), "unit": "kgf"}
        resolved[sub.key("regen_decel_g")] = {"value": list(decel), "unit": "g"}
        out[name] = read_quantities(sub, BrakePedalParams, resolved, aero_correction=aero,
                                    accelerator=out[accel], pedal_force_n=tuple(f * KGF_N for f in force),
                                    regen_decel_g=decel)
    return out


def _optimal_strategy(t: Table, resolved: dict) -> OptimalStrategyParams:
    """``[strategies.optimal]``: the table-driven strategy of a car with in-wheel motors (issue 12)."""
    t.expect(("architecture", "kind", "corner_grip"))
    arch = t.string("architecture", choices=("parallel", "series"))
    kind = t.string("kind", choices=("grid", "robust"))
    corner = _boolean(t, "corner_grip")
    resolved.update(t.resolved)
    resolved[t.key("architecture")] = {"value": arch, "unit": ""}
    resolved[t.key("kind")] = {"value": kind, "unit": ""}
    return OptimalStrategyParams(architecture=arch, kind=kind, corner_grip=corner)


def _lapsim(t: Table, resolved: dict) -> LapSimParams:
    t.expect(_keys_of(LapSimParams) | {"track"})
    track = t.string("track")
    if not track or "\x00" in track:
        raise t.error("track", "expected a built-in track name or a CSV file next to the problem")
    resolved[t.key("track")] = {"value": track, "unit": ""}
    return read_quantities(t, LapSimParams, resolved, track=track)


def _simulation(t: Table, resolved: dict) -> SimulationParams:
    t.expect(_keys_of(SimulationParams))
    return read_quantities(t, SimulationParams, resolved)


def _actuators(t: Table, resolved: dict) -> ActuatorParams:
    """``[actuators]`` (issue 25): every key required (an omitted rate limit is not read as none)."""
    t.expect(_keys_of(ActuatorParams))
    for k in KEYS[ActuatorParams]:
        if not t.has(k.key):
            raise t.error(k.key, "missing (required)")
    return read_quantities(t, ActuatorParams, resolved)


def _source_corner(t: Table, key: str, path: Path) -> tuple[float, float]:
    """(peak torque [N m], base speed [rpm]) of a ``speed_rpm, max_trq_Nm`` limits table."""
    _, rows = _read_table(t, key, path, 2, 2)
    n, tq = rows[:, 0], rows[:, 1]
    if np.any(n < 0) or np.any(tq <= 0):
        raise t.error(key, f"{path.name}: expected speeds >= 0 [rpm] and torques > 0 [N m] in the first two columns")
    t_peak = float(tq.max())
    p_max = float(np.max(tq * n * 2 * math.pi / 60))
    if p_max <= 0:
        raise t.error(key, f"{path.name}: expected a torque curve with positive power")
    return t_peak, p_max / t_peak * 60 / (2 * math.pi)


def _efficiency_map(t: Table) -> EfficiencyMap:
    if t.has("constant"):
        t.expect(("constant",))
        eta = t.number("constant", "-")
        if not 0 < eta <= 1:
            raise t.error("constant", f"expected an efficiency in (0, 1] [-], got {short(eta)}")
        return EfficiencyMap.constant(eta)
    t.expect(("file", "limits_file", "scaling", "beyond"))
    path = data_file(t, "file", "motors")
    scaling = t.string("scaling", choices=("base_speed", "none"))
    beyond = t.string("beyond", "edge", choices=("edge", "cap", "extend"))
    header, rows = _read_table(t, "file", path, 2, 3)
    try:
        torque = np.array([float(c) for c in header[1:]])
    except ValueError:
        raise t.error("file", f"{path.name}: expected the header to list the torques [N m] after the first column") from None
    speed, eta = rows[:, 0], rows[:, 1:]
    corner = None
    if scaling == "base_speed":
        limits = data_file(t, "limits_file", "motors")
        corner = _source_corner(t, "limits_file", limits)  # the motor scales the map to its own corner
        note = path.name
    else:
        if t.has("limits_file"):
            raise t.error("limits_file", "only with scaling = \"base_speed\"")
        note = f"{path.name} as measured"
    try:
        return EfficiencyMap(speed_rpm=speed, torque_nm=torque, eta=eta, note=note, beyond=beyond,
                             scale_from_corner=corner)
    except ParameterError as exc:
        raise t.error("file", f"{path.name}: expected {exc.expected} (rows speed [rpm], columns torque [N m])") from None


def _motors(t: Table, resolved: dict) -> dict[str, Motor]:
    motors = {}
    for name, mt in t_subtables(t):
        mt.expect(_keys_of(Motor) | {"efficiency_map"})
        # the envelope is checked before the map is read (its errors come first)
        probe = read_quantities(mt, Motor, resolved, name=name, efficiency=EfficiencyMap.constant(1.0))
        emap = _efficiency_map(mt.table("efficiency_map"))
        motors[name] = build(mt, Motor, **{f.name: getattr(probe, f.name) for f in fields(Motor) if f.init
                                           and f.name != "efficiency"}, efficiency=emap)
    return motors


def t_subtables(t: Table) -> list[tuple[str, Table]]:
    """Sub-tables of a table given as the table itself (``[motors.NAME]``)."""
    if not t.data:
        raise ProblemError(t.file, t.path, "expected at least one [motors.NAME] table")
    return [(str(name), t.table(name)) for name in t.data]


def _powertrain(t: Table, motors: dict[str, Motor], vehicle: Vehicle, resolved: dict) -> Powertrain:
    t.expect(("drive_units",))
    units = []
    for ut in t.table_list("drive_units"):
        ut.expect(_keys_of(DriveUnit) | {"axle", "motor"})
        axle = ut.string("axle", choices=("front", "rear"))
        mname = ut.string("motor", choices=tuple(motors) or ("(define a [motors.NAME] table)",))
        units.append(read_quantities(ut, DriveUnit, resolved, axle=axle, motor=motors[mname]))
        resolved[ut.key("axle")] = {"value": axle, "unit": ""}
        resolved[ut.key("motor")] = {"value": mname, "unit": ""}
    return build(t, Powertrain, units=tuple(units), wheel_radius_m=vehicle.wheel_radius_m)


def _battery(t: Table, resolved: dict) -> Battery:
    t.expect(_keys_of(Battery))
    ct = t.table("cell")
    ct.expect({k.key.split(".")[1] for k in KEYS[Battery] if k.key.startswith("cell.")} | {"ocv_file"})
    t.table("soc_window").expect({k.key.split(".")[1] for k in KEYS[Battery] if k.key.startswith("soc_window.")})
    path = data_file(ct, "ocv_file", "cells")
    header, rows = _read_table(ct, "ocv_file", path, 2, 2)
    soc = rows[:, 0]
    if "pct" in header[0].lower() or "%" in header[0] or soc.max() > 1.5:
        soc = soc / 100.0
    order = np.argsort(soc, kind="stable")
    try:
        ocv = OcvCurve(soc=soc[order], ocv_v=rows[order, 1], note=path.name)
    except ParameterError as exc:
        raise ct.error("ocv_file", f"{path.name}: expected {exc.expected} (columns SoC, cell OCV [V])") from None
    return read_quantities(t, Battery, resolved, ocv=ocv)


# [design] (optimal tables): axes are lists, options strings and booleans
_DESIGN_LISTS = {"speed_mps": ("speed_kmh", "km/h", 1.0 / 3.6, 0.0, 720.0), "soc": ("soc", "-", 1.0, 0.0, 1.0),
                 "mu": ("mu", "-", 1.0, 1e-3, 3.0)}


def _design(t: Table, resolved: dict) -> DesignParams:
    t.expect(_keys_of(DesignParams) | {key for key, *_ in _DESIGN_LISTS.values()}
             | {"stability_margin", "series_fade_cap", "backoff", "lateral_g"})
    others: dict[str, Any] = {}
    for field_name, (key, unit, scale, lo, hi) in _DESIGN_LISTS.items():
        value = t.raw(key)
        ok = (isinstance(value, list) and len(value) >= 2
              and all(in_range(v, lo, hi, False, False) for v in value)
              and all(b > a for a, b in zip(value, value[1:], strict=False)))
        if not ok:
            raise t.error(key, f"expected a strictly increasing list of at least 2 numbers in [{lo:g}, {hi:g}] "
                               f"[{unit}], got {short(value)}")
        others[field_name] = tuple(float(v) * scale for v in value)
        resolved[t.key(key)] = {"value": list(value), "unit": unit, "field": f"DesignParams.{field_name}"}
    if t.has("stability_margin"):  # the older spelling of [rules] stability
        margin = t.string("stability_margin", choices=STABILITY_MARGINS)
        resolved[t.key("stability_margin")] = {"value": margin, "unit": ""}
        others["stability_margin"] = margin
    for name in ("series_fade_cap", "backoff"):
        if name == "series_fade_cap" and not t.has(name):
            continue  # the older spelling of [rules] fade_cap_series
        value = t.raw(name, True)
        if not isinstance(value, bool):
            raise t.error(name, f"expected true or false, got {short(value)}")
        resolved[t.key(name)] = {"value": value, "unit": ""}
        others[name] = value
    if t.has("lateral_g"):  # an optional lateral-acceleration axis (friction ellipse in the design, issue 21)
        value = t.raw("lateral_g")
        ok = (isinstance(value, list) and len(value) >= 2 and all(in_range(v, 0.0, 5.0, False, False) for v in value)
              and value[0] == 0 and all(b > a for a, b in zip(value, value[1:], strict=False)))
        if not ok:
            raise t.error("lateral_g", f"expected a strictly increasing list of at least 2 lateral accelerations "
                                       f"from 0 to at most 5 [g], got {short(value)}")
        others["lateral_g"] = tuple(float(v) for v in value)
        resolved[t.key("lateral_g")] = {"value": list(value), "unit": "g", "field": "DesignParams.lateral_g"}
    return read_quantities(t, DesignParams, resolved, **others)


# [rules] (issue 21): key -> (BrakeRules field, the older [design] key)
_RULE_KEYS = {"r13h_physical_frame": ("r13h_physical_frame", None), "stability": ("stability", "stability_margin"),
              "fade_cap_n": ("fade_cap_n", "fade_cap_n"), "fade_cap_series": ("fade_cap_series", "series_fade_cap")}


def _rules(t: Table | None, design_t: Table | None, design: DesignParams | None, strategies: dict,
           resolved: dict) -> BrakeRules:
    """The rule set: ``[rules]``, with the older ``[design]`` keys for what it leaves out (one declaration:
    a rule both give must agree)."""
    base = legacy_rules(design, strategies)
    if t is None:
        return base
    t.expect(set(_RULE_KEYS))
    values: dict[str, Any] = {}
    for key, (field_name, old) in _RULE_KEYS.items():
        if not t.has(key):
            continue
        if key == "stability":
            value: Any = t.string(key, choices=RULE_STABILITY)
        elif key == "fade_cap_n":
            value = t.number(key, "N")
            if not in_range(value, 0.0, 1e6, True, False):
                raise t.error(key, f"expected {describe_range(0.0, 1e6, True, False, 'N')}, got {short(value)}")
            value = float(value)
        else:
            value = t.raw(key)
            if not isinstance(value, bool):
                raise t.error(key, f"expected true or false, got {short(value)}")
        if old is not None and design_t is not None and design_t.has(old):
            given = getattr(design, {"stability_margin": "stability_margin", "fade_cap_n": "fade_cap_n",
                                     "series_fade_cap": "series_fade_cap"}[old])
            if given != value:
                raise t.error(key, f"expected the value [design] {old} gives ({short(given)}), or that key left out "
                                   f"([rules] declares the rules once), got {short(value)}")
        values[field_name] = value
        resolved[t.key(key)] = {"value": value, "unit": "N" if key == "fade_cap_n" else "",
                                "field": f"BrakeRules.{field_name}"}
    return base.replace(**values)


# ---------------------------------------------------------------------------
# Entry points
# ---------------------------------------------------------------------------

SECTIONS = ("problem", "environment", "vehicle", "brakes", "regulation", "strategies", "simulation", "motors",
            "powertrain", "battery", "design", "lapsim", "replay", "actuators", "rules")


def builtin_problems() -> list[str]:
    """Names of the problems shipped with blendopt."""
    return sorted(p.stem for p in BUILTIN_DIR.glob("*.toml"))


def resolve_problem_path(spec: str | Path) -> Path:
    """A problem file path, or the name of a built-in problem (``urban_fwd``)."""
    path = Path(spec)
    if path.is_file():
        return path
    if path.is_dir():
        raise ProblemError(str(spec), "", "expected a problem file, got a folder")
    if path.exists():
        from blendopt.io import check_regular_file

        check_regular_file(path, MAX_PROBLEM_BYTES)  # says what it is instead (a FIFO, a device...)
    builtin = BUILTIN_DIR / f"{spec}.toml"
    if not path.suffix and "/" not in str(spec) and builtin.is_file():
        return builtin
    raise ProblemError(str(spec), "", f"no such problem file (built-in problems: {', '.join(builtin_problems()) or 'none'})")


def load_problem(spec: str | Path) -> Problem:
    """Read and validate a problem file.

    Parameters
    ----------
    spec : str or Path
        Path of a TOML problem file, or a built-in problem name (``urban_fwd``).

    Returns
    -------
    Problem
        The validated parameters (SI units), with ``resolved`` (every key as
        written, its value and unit) and ``digest`` (SHA-256 of the parameters,
        :func:`blendopt.params.parameter_digest`).

    Raises
    ------
    ProblemError
        One line naming the file, the key and the expected value.
    """
    path = resolve_problem_path(spec)
    file = str(path) if Path(spec).is_file() else str(spec)
    data = _read_toml(path, file)
    data, bases = _extend(data, path, file, ())
    return problem_from_dict(data, file, bases=bases)


def _depth(obj: Any, limit: int = 16) -> int:
    stack = [(obj, 0)]
    deepest = 0
    while stack:
        item, d = stack.pop()
        deepest = max(deepest, d)
        if deepest > limit:
            return deepest
        if isinstance(item, dict):
            stack.extend((v, d + 1) for v in item.values())
        elif isinstance(item, list):
            stack.extend((v, d + 1) for v in item)
    return deepest


def _read_toml(path: Path, file: str) -> dict:
    from blendopt.io import FileLimitError, read_bytes_limited

    try:  # a regular file under the limit, checked before it is read (a FIFO or /dev/zero is never opened)
        text = read_bytes_limited(path, MAX_PROBLEM_BYTES).decode("utf-8")
    except UnicodeDecodeError:
        raise ProblemError(file, "", "not UTF-8 text (a problem file is TOML)") from None
    except FileLimitError as exc:
        raise ProblemError(file, "", exc.reason.replace("a file of", "a problem file of")) from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ProblemError(file, "", f"not valid TOML ({short(str(exc), 120)})") from None
    except RecursionError:
        raise ProblemError(file, "", "not usable TOML (nested too deeply)") from None
    if _depth(data) > 16:
        raise ProblemError(file, "", "expected tables nested at most 16 deep")
    return data


def _merge(parent: dict, child: dict) -> dict:
    """Deep merge: the child's tables update the parent's; other values (arrays of tables too) replace."""
    out = dict(parent)
    for key, value in child.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = _merge(out[key], value)
        else:
            out[key] = value
    return out


def _extend(data: dict, path: Path, file: str, chain: tuple[Path, ...]) -> tuple[dict, tuple[Path, ...]]:
    """Apply ``problem.extends`` (a built-in name or a path relative to the file), recursively."""
    meta = data.get("problem")
    parent_spec = meta.get("extends") if isinstance(meta, dict) else None
    if parent_spec is None:
        return data, (path.parent,)
    if not isinstance(parent_spec, str):
        raise ProblemError(file, "problem.extends", f"expected a problem name or file, got {short(parent_spec)}")
    parent_path = _extended_file(parent_spec, path, file)
    resolved = parent_path.resolve()
    if resolved in chain or resolved == path.resolve() or len(chain) > 8:
        raise ProblemError(file, "problem.extends", "expected a chain of problems without a loop")
    parent, bases = _extend(_read_toml(parent_path, str(parent_path)), parent_path, str(parent_path),
                            (*chain, path.resolve()))
    child = {k: v for k, v in data.items()}
    child["problem"] = {k: v for k, v in meta.items() if k != "extends"}
    merged = _merge(parent, child)
    merged["problem"] = {**merged.get("problem", {}), "extends": parent_spec}
    return merged, (path.parent, *bases)


def _extended_file(spec: str, path: Path, file: str) -> Path:
    """The file ``problem.extends`` names: a built-in name, or a file in the problem's folder (or below) or
    among the built-ins, confined like data files: an absolute path or ``..`` leading anywhere else, or a link
    out of those folders, is refused (a problem file cannot make blendopt read, and quote, a system file)."""
    if spec in builtin_problems():
        return BUILTIN_DIR / f"{spec}.toml"
    if spec and "\x00" not in spec:
        for root in (path.parent, BUILTIN_DIR):
            candidate = root / spec
            try:
                resolved = candidate.resolve()
                inside = any(resolved.is_relative_to(r.resolve()) for r in (path.parent, BUILTIN_DIR))
            except (OSError, ValueError):
                inside = False
            if inside and resolved.is_file():
                return resolved
    raise ProblemError(file, "problem.extends", f"expected a built-in problem ({', '.join(builtin_problems())}) or "
                                                f"a problem file in this one's folder ({path.parent}), got "
                                                f"{short(spec)}")


def problem_from_dict(data: dict[str, Any], file: str = "<problem>", bases: tuple[Path, ...] | None = None) -> Problem:
    """Validate an already parsed problem mapping (see :func:`load_problem`).

    Parameters
    ----------
    data : dict
        The TOML document as a mapping (``problem.extends`` already applied).
    file : str
        Name used in messages; its folder is where data files are looked up.
    bases : tuple of Path, optional
        Folders for data files (default: the folder of ``file``).
    """
    if _depth(data) > 16:
        raise ProblemError(file, "", "expected tables nested at most 16 deep")
    root = Table(file, "", data, bases)
    root.expect(SECTIONS)
    resolved: dict[str, Any] = {}
    name, description, cycles = _problem_meta(root.table("problem"), resolved)
    env = _environment(root.table("environment"), resolved)
    vehicle = _vehicle(root.table("vehicle"), resolved)
    brakes = _brakes(root.table("brakes"), vehicle, resolved)
    regulation = _regulation(root.table("regulation"), resolved)
    strategies = _strategies(root.table("strategies", {}), resolved)
    simulation = _simulation(root.table("simulation"), resolved) if root.has("simulation") else None
    motors = _motors(root.table("motors"), resolved) if root.has("motors") else {}
    powertrain = None
    if root.has("powertrain"):
        powertrain = _powertrain(root.table("powertrain"), motors, vehicle, resolved)
    elif motors:
        raise ProblemError(file, "powertrain", "missing: [motors] are defined but no [[powertrain.drive_units]] uses them")
    battery = _battery(root.table("battery"), resolved) if root.has("battery") else None
    lapsim = _lapsim(root.table("lapsim"), resolved) if root.has("lapsim") else None  # Formula Student (issue 12)
    design = _design(root.table("design"), resolved) if root.has("design") else None
    if root.has("replay"):  # issue 22: the replay of logged trips (blendopt.logs); labels only, no parameter
        _replay(root.table("replay"), resolved)
    actuators = _actuators(root.table("actuators"), resolved) if root.has("actuators") else None  # issue 25
    rules = _rules(root.table("rules") if root.has("rules") else None,
                   root.table("design") if root.has("design") else None, design, strategies, resolved)
    warnings = tuple(w for m in motors.values() for w in m.map_coverage_warnings())
    dirs = tuple(str(b) for b in (bases if bases is not None else (Path(file).parent,)))
    return Problem(name=name, description=description, source_file=file, environment=env, vehicle=vehicle,
                   brakes=brakes, regulation=regulation, strategies=strategies, powertrain=powertrain,
                   battery=battery, simulation=simulation, design=design, cycles=cycles, resolved=resolved,
                   warnings=warnings, lapsim=lapsim, document=_document_text(data), data_dirs=dirs,
                   actuators=actuators, rules=rules)


# ---------------------------------------------------------------------------
# Variants: the problem file's own keys, read again
# ---------------------------------------------------------------------------


def _document_text(data: dict) -> str | None:
    """The problem mapping as JSON (what :func:`vary` edits); None if a value has no JSON form."""
    import json

    try:
        return json.dumps(data, allow_nan=True)
    except (TypeError, ValueError):
        return None


def _parse_variant_key(key: str) -> list[str | int]:
    """``"powertrain.drive_units[0].gear_ratio"`` -> ``["powertrain", "drive_units", 0, "gear_ratio"]``."""
    import re

    parts: list[str | int] = []
    for piece in key.split("."):
        m = re.fullmatch(r"([^\[\]]+)((?:\[\d+\])*)", piece)
        if m is None:
            raise ValueError(piece)
        parts.append(m.group(1))
        parts += [int(i) for i in re.findall(r"\[(\d+)\]", m.group(2))]
    return parts


def _key_text(path: list[str | int]) -> str:
    """A parsed variant key written back (``drive_units[0]``)."""
    return "".join(f"[{p}]" if isinstance(p, int) else (f".{p}" if i else p) for i, p in enumerate(path))


def _toml_value(value: Any) -> Any:
    """A variant's value as the TOML reader would give it (numpy scalars and arrays as Python numbers)."""
    if isinstance(value, np.ndarray):
        return [_toml_value(v) for v in value.tolist()]
    if isinstance(value, (np.bool_,)):
        return bool(value)
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.floating):
        return float(value)
    if isinstance(value, (list, tuple)):
        return [_toml_value(v) for v in value]
    if isinstance(value, dict):
        return {str(k): _toml_value(v) for k, v in value.items()}
    if isinstance(value, (bool, int, float, str)):
        return value
    raise TypeError(type(value).__name__)


def vary(problem: Problem, changes: dict[str, Any]) -> Problem:
    """A variant of a problem: its problem file with some keys changed, read again.

    Keys are the problem file's own, dotted, with the unit the file writes
    (``"vehicle.load_states.laden.cg_to_front_axle_m"``, ``"motors.em80.peak_power_kw"``,
    ``"powertrain.drive_units[0].gear_ratio"``, ``"brakes.distribution.ideal_crossing_decel_g"``).
    The changed file is read by the same reader as a file on disk, so a variant has
    exactly the numbers, derived values (the brakes' front share from the crossing
    point, a motor's scaled map, ...), notes, ``resolved`` keys and digest of the
    equivalent TOML file, and a bad value gets the same one-line message. A key may
    replace a table or a list whole (``"design.speed_kmh" = [...]``) or add a key the
    section allows but the file leaves at its default.

    Parameters
    ----------
    problem : Problem
        A problem as read (:func:`load_problem`, or an earlier :func:`vary`) [-].
    changes : dict
        File key -> new value, in the file's units [-].

    Returns
    -------
    Problem
        The variant (its own ``digest`` and ``design_digest``) [-].

    Raises
    ------
    ProblemError
        One line naming the key: a key that is not in the file's structure (an unknown
        section, a missing table, an index past the end of a list), ``problem.extends``
        (already applied), a value TOML cannot hold, a problem changed in Python with
        ``dataclasses.replace`` (its file no longer describes it), or any value the
        reader refuses.
    """
    import json

    file = f"{problem.source_file} (variant)"
    if problem.document is None:
        raise ProblemError(file, "", "cannot vary a problem changed with dataclasses.replace or built in Python "
                                     "(its file no longer describes it): vary the problem as read instead")
    if not isinstance(changes, dict):
        raise ProblemError(file, "", f"expected a mapping of problem-file keys to values, got {short(changes)}")
    doc = json.loads(problem.document)
    for key, value in changes.items():
        if not isinstance(key, str):
            raise ProblemError(file, str(key), "expected a dotted problem-file key (a string)")
        try:
            path = _parse_variant_key(key)
        except ValueError:
            raise ProblemError(file, key, "expected a dotted key such as vehicle.load_states.laden.mass_kg or "
                                          "powertrain.drive_units[0].gear_ratio") from None
        if path[0] not in SECTIONS:
            raise ProblemError(file, key, f"expected a key in one of the sections {', '.join(SECTIONS)}")
        if path[:2] == ["problem", "extends"]:
            raise ProblemError(file, key, "cannot be varied (the problem it extends is already applied: vary "
                                          "the keys themselves)")
        try:
            new = _toml_value(value)
        except TypeError:
            raise ProblemError(file, key, f"expected a number, string, boolean, list or table, got "
                                          f"{short(value)}") from None
        node: Any = doc
        for depth, part in enumerate(path[:-1]):
            where = _key_text(path[:depth + 1])
            if isinstance(part, int):
                if not isinstance(node, list) or not 0 <= part < len(node):
                    size = len(node) if isinstance(node, list) else 0
                    raise ProblemError(file, key, f"expected an index below {size} at {_key_text(path[:depth])}")
                node = node[part]
            else:
                if not isinstance(node, dict) or part not in node:
                    raise ProblemError(file, key, f"the problem has no table {where}")
                node = node[part]
        last = path[-1]
        if isinstance(last, int):
            if not isinstance(node, list) or not 0 <= last < len(node):
                raise ProblemError(file, key, f"expected an index below {len(node) if isinstance(node, list) else 0}")
            node[last] = new
        elif isinstance(node, dict):
            node[last] = new
        else:
            raise ProblemError(file, key, "the key's parent is not a table")
    bases = tuple(Path(d) for d in problem.data_dirs) or None
    return problem_from_dict(doc, problem.source_file, bases=bases)

