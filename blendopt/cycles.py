"""Drive cycles: built-in regulatory cycles, the constant-deceleration test, CSV files.

A cycle is time [s] and speed [m/s] (optionally grade [rad]). Cycles are
validated: strictly increasing time, finite non-negative speed, at least two
samples; errors name the file and column.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from blendopt.errors import BlendoptError, ProblemError

DATA = Path(__file__).resolve().parent / "data" / "cycles"

SPEED_UNITS = {"kmh": 1 / 3.6, "kph": 1 / 3.6, "mps": 1.0, "ms": 1.0, "mph": 0.44704}
TIME_UNITS = {"s": 1.0, "min": 60.0, "h": 3600.0}


@dataclass(frozen=True, slots=True, kw_only=True)
class Cycle:
    """A speed trace."""

    name: str
    time_s: np.ndarray
    speed_mps: np.ndarray
    grade_rad: np.ndarray | None = None
    source: str = ""
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        validate(self.time_s, self.speed_mps, self.name)

    @property
    def duration_s(self) -> float:
        return float(self.time_s[-1] - self.time_s[0])

    @property
    def distance_m(self) -> float:
        return float(np.trapezoid(self.speed_mps, self.time_s))

    def grade(self) -> np.ndarray:
        return self.grade_rad if self.grade_rad is not None else np.zeros_like(self.time_s)

    def resampled(self, step_s: float) -> Cycle:
        """Linear resampling to a uniform step [s]."""
        if not np.isfinite(step_s) or step_s <= 0:
            raise BlendoptError(f"--step: expected a time step > 0 [s], got {step_s!r}")
        t = np.arange(self.time_s[0], self.time_s[-1] + step_s * 1e-9, step_s)
        grade = None if self.grade_rad is None else np.interp(t, self.time_s, self.grade_rad)
        return Cycle(name=self.name, time_s=t, speed_mps=np.interp(t, self.time_s, self.speed_mps),
                     grade_rad=grade, source=self.source, meta=dict(self.meta, step_s=step_s))


def validate(time_s, speed_mps, where: str, time_key: str = "time", speed_key: str = "speed") -> None:
    """Raise ProblemError unless the trace is a usable cycle."""
    t = np.asarray(time_s, dtype=float)
    v = np.asarray(speed_mps, dtype=float)
    if t.size < 2 or t.size != v.size:
        raise ProblemError(where, time_key, f"expected at least two samples of time and speed, got {t.size}")
    if not np.all(np.isfinite(t)):
        raise ProblemError(where, time_key, "expected finite times")
    bad = np.nonzero(np.diff(t) <= 0)[0]
    if bad.size:
        raise ProblemError(where, time_key, f"expected strictly increasing time, row {bad[0] + 2} is {t[bad[0] + 1]!r} after {t[bad[0]]!r}")
    if not np.all(np.isfinite(v)):
        i = int(np.argmax(~np.isfinite(v)))
        raise ProblemError(where, speed_key, f"expected finite speeds, row {i + 1} is {v[i]!r}")
    if np.any(v < 0):
        i = int(np.argmax(v < 0))
        raise ProblemError(where, speed_key, f"expected speeds >= 0, row {i + 1} is {v[i]!r}")


def _read_provenance(path: Path) -> str:
    with open(path, encoding="utf-8") as fh:
        lines = [ln[1:].strip() for ln in fh if ln.startswith("#")]
    return " ".join(lines)


def _unit_from_header(column: str, units: dict[str, float]) -> float | None:
    name = column.strip().lower().replace("[", "_").replace("]", "").replace("/", "")
    for unit, factor in units.items():
        if name.endswith("_" + unit) or name.endswith(" " + unit) or name == unit:
            return factor
    return None


def load_csv(path: str | Path, speed_unit: str | None = None, time_unit: str | None = None, name: str | None = None) -> Cycle:
    """Read a cycle CSV with a time and a speed column.

    Units come from the header (``time_s``, ``speed_kmh``, ``speed_mps``,
    ``speed_mph``, ``time_min``) or from ``speed_unit``/``time_unit``. An
    optional ``grade_pct`` or ``grade_rad`` column gives the road grade.
    """
    path = Path(path)
    where = str(path)
    try:
        frame = pd.read_csv(path, comment="#")
    except (OSError, ValueError, pd.errors.ParserError) as exc:
        raise ProblemError(where, "", f"cannot be read as CSV ({exc})") from None
    cols = list(frame.columns)
    tcol = next((c for c in cols if c.strip().lower().startswith("time") or c.strip().lower() in ("t", "t_s")), None)
    vcol = next((c for c in cols if c.strip().lower().startswith(("speed", "velocity", "v_"))), None)
    if tcol is None or vcol is None:
        raise ProblemError(where, "header", f"expected a time column and a speed column (e.g. time_s,speed_kmh), got {cols}")
    vf = SPEED_UNITS.get(speed_unit) if speed_unit else _unit_from_header(vcol, SPEED_UNITS)
    if vf is None:
        raise ProblemError(where, vcol, f"speed unit unknown: name it in the header ({', '.join('speed_' + u for u in SPEED_UNITS)}) or pass --speed-unit")
    tf = TIME_UNITS.get(time_unit) if time_unit else (_unit_from_header(tcol, TIME_UNITS) or 1.0)
    if tf is None:
        raise ProblemError(where, tcol, f"time unit unknown: expected one of {', '.join(TIME_UNITS)}")
    try:
        t = pd.to_numeric(frame[tcol], errors="raise").to_numpy(float) * tf
        v = pd.to_numeric(frame[vcol], errors="raise").to_numpy(float) * vf
    except (ValueError, TypeError) as exc:
        raise ProblemError(where, tcol, f"expected numbers ({exc})") from None
    validate(t, v, where, tcol, vcol)
    grade = None
    for gcol, factor in (("grade_pct", None), ("grade_rad", 1.0)):
        if gcol in cols:
            g = pd.to_numeric(frame[gcol], errors="coerce").to_numpy(float)
            if not np.all(np.isfinite(g)):
                raise ProblemError(where, gcol, "expected finite grades")
            grade = np.arctan(g / 100.0) if factor is None else g
    return Cycle(name=name or path.stem, time_s=t, speed_mps=v, grade_rad=grade, source=_read_provenance(path) or where)


def constant_decel_test(decels_g=(0.4, 0.3, 0.2, 0.1), start_speed_kmh=60.0, step_s=0.1, g=9.81) -> Cycle:
    """Thesis Fig. 4.1: stops from 60 km/h at constant decelerations.

    Each stop: accelerate from rest at 1.5 m/s^2 to the start speed, cruise
    10 s, brake at the given deceleration to rest, stand 5 s.
    """
    v0 = start_speed_kmh / 3.6
    segments_t, segments_v = [0.0], [0.0]

    def add(duration, v_end):
        n = max(int(round(duration / step_s)), 1)
        t0, va = segments_t[-1], segments_v[-1]
        for k in range(1, n + 1):
            segments_t.append(t0 + k * duration / n)
            segments_v.append(va + (v_end - va) * k / n)

    add(5.0, 0.0)
    for z in decels_g:
        add(v0 / 1.5, v0)
        add(10.0, v0)
        add(v0 / (z * g), 0.0)
        add(5.0, 0.0)
    return Cycle(name="decel_test", time_s=np.array(segments_t), speed_mps=np.array(segments_v),
                 source="thesis Fig. 4.1: stops from 60 km/h at " + ", ".join(f"{z:g}" for z in decels_g) + " g",
                 meta={"decels_g": list(decels_g)})


BUILTIN = {
    "wltc3b": ("wltc_class3b.csv", "WLTC class 3b"),
    "nedc": ("nedc.csv", "NEDC"),
    "us06": ("us06.csv", "US06"),
}


def builtin_names() -> list[str]:
    return [*BUILTIN, "decel_test"]


def describe_builtins() -> list[tuple[str, str]]:
    """(name, source line) of every built-in cycle."""
    rows = []
    for name, (file, _) in BUILTIN.items():
        rows.append((name, _read_provenance(DATA / file)))
    rows.append(("decel_test", constant_decel_test().source))
    return rows


def get_cycle(spec: str, speed_unit: str | None = None, step_s: float | None = None) -> Cycle:
    """A built-in cycle by name or a CSV path, optionally resampled to ``step_s``."""
    if spec in BUILTIN:
        file, label = BUILTIN[spec]
        cycle = load_csv(DATA / file, name=spec)
        cycle = Cycle(name=spec, time_s=cycle.time_s, speed_mps=cycle.speed_mps, source=cycle.source, meta={"label": label})
    elif spec == "decel_test":
        cycle = constant_decel_test()
    elif Path(spec).is_file():
        cycle = load_csv(spec, speed_unit=speed_unit)
    else:
        raise ProblemError(spec, "", f"no such cycle file or built-in cycle (built-ins: {', '.join(builtin_names())})")
    return cycle.resampled(step_s) if step_s else cycle
