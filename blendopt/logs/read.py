"""Vehicle logs (CSV, ASAM MDF4) to a :class:`Log`: mapped channels in SI, smoothed speed, grade.

What the import does, in order (each step that changes something adds a note;
each step that cannot go on raises one line naming the file, the column and the
line or time):

1. **Read.** CSV: gzip when the name ends in ``.gz``; encoding UTF-8, else
   Latin-1 (``encoding = "auto"``, reported); the delimiter the header holds most
   of (``auto``); CRLF and trailing spaces accepted. Header cells are split into a
   name and a ``[unit]`` (:func:`blendopt.logs.units.split_header`): malformed
   brackets and stray spaces are reported, duplicated names get ``#2``, ``#3``
   (reported; a mapping may name ``Name#2``). Every row must have the header's
   number of cells; a non-numeric cell in a mapped column is refused with its
   line; an empty cell is a missing sample. MDF4 (asammdf): channels by name,
   conversions applied, each resampled (linear) to one raster.
2. **Check.** Time finite and strictly increasing (else the line); values inside
   physical bounds (:data:`BOUNDS`; else the column and line).
3. **Units and signs** to SI (the header's unit, else the mapping's ``[units]``;
   a quantity whose unit is neither is refused), then the mapping's ``[scale]``.
4. **Segments.** A time step longer than ``max_gap_s``, a run of missing speed
   samples, or a speed jump no car makes (more than the mapping's ``splice_g``,
   default 1.5 g, between two samples: a splice of two recordings) ends a segment; segments shorter than 10 s are
   dropped. A stretch longer than ``max_gap_s`` where speed and the other fast channels are straight lines
   (a gap filled by interpolation, :func:`_interpolated_stretches`) is left out. Missing samples of other
   channels inside a segment are filled
   linearly (held at the ends) when the run is at most ``max_gap_s`` long;
   longer runs split the segment too. All reported.
5. **Raster.** Resampled to ``raster_s`` (or kept when the log's steps are
   uniform within 1 %; otherwise to the median step, reported).
6. **Smoothing** per segment (:mod:`blendopt.logs.filters`): speed, and elevation
   over distance to the grade. The raw speed stays in ``channels``.
"""

from __future__ import annotations

import gzip
import io
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from blendopt.cycles import Cycle
from blendopt.errors import BlendoptError
from blendopt.io import check_regular_file, read_bytes_limited, short
from blendopt.logs import filters, units
from blendopt.logs.mapping import QUANTITIES, LogMapping, load_mapping

MAX_LOG_BYTES = 2_000_000_000  # a log file (or its gzip) [bytes]
MAX_TEXT_BYTES = 2_000_000_000  # a CSV log's text after gunzip [bytes]
MIN_SEGMENT_S = 10.0
G = 9.80665  # [m/s^2] per g (the mapping's splice_g)
# physical bounds per dimension (SI): outside is an absurd value (refused, naming the line)
BOUNDS = {"speed": (-0.5, 120.0), "length": (-500.0, 9000.0), "grade": (-0.6, 0.6), "torque": (-5000.0, 5000.0),
          "angular_speed": (-30000.0, 30000.0), "voltage": (0.0, 1500.0), "current": (-3000.0, 3000.0),
          "fraction": (0.0, 1.0), "power": (-1e6, 1e6), "accel": (-100.0, 100.0), "dimensionless": (-1e9, 1e9),
          "temperature": (200.0, 350.0)}
CHANNEL_NAMES = {"speed": "speed_mps", "elevation": "elevation_m", "grade": "grade_rad", "motor_torque": "motor_torque_nm",
                 "motor_speed": "motor_speed_rpm", "battery_voltage": "battery_voltage_v",
                 "battery_current": "battery_current_a", "soc": "soc", "aux_power": "aux_power_w",
                 "longitudinal_accel": "longitudinal_accel_mps2", "lateral_accel": "lateral_accel_mps2",
                 "regen_signal": "regen_signal", "ambient_temperature": "ambient_temperature_k"}


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class Log:
    """An imported log on a uniform raster, in SI.

    Attributes
    ----------
    name : str
        The file's stem (``TripB02``).
    source : str
        The file as given and the mapping's citation.
    time_s : ndarray
        Sample times [s], uniform.
    speed_mps : ndarray
        Smoothed speed [m/s] (:mod:`blendopt.logs.filters`).
    grade_rad : ndarray
        Road grade [rad], positive uphill (from elevation, or the log's grade; 0 without either).
    channels : dict
        Mapped channels in SI, keyed ``speed_mps`` (raw), ``motor_torque_nm``, ``battery_voltage_v``,
        ``battery_current_a`` (positive on discharge), ``soc`` (0-1), ``aux_power_w``, ...
    segments : tuple of (int, int)
        Sample index ranges ``[start, stop)`` of continuous recording.
    notes : tuple of str
        What the import found and did (one line each).
    smoothing : dict
        Per segment: the speed's and the elevation's GCV ``lam`` and cut-off.
    mapping : str
        The mapping's name.
    """

    name: str
    source: str
    time_s: np.ndarray
    speed_mps: np.ndarray
    grade_rad: np.ndarray
    channels: dict
    segments: tuple
    notes: tuple = ()
    smoothing: tuple = ()
    mapping: str = ""
    meta: dict = field(default_factory=dict)

    def has(self, channel: str) -> bool:
        """Whether the log holds a channel (a key of :attr:`channels`)."""
        return channel in self.channels

    def segment_cycle(self, k: int) -> Cycle:
        """Segment ``k`` as a :class:`~blendopt.cycles.Cycle` (time from 0 [s], speed [m/s], grade [rad])."""
        a, b = self.segments[k]
        t = self.time_s[a:b]
        return Cycle(name=f"{self.name}_{k + 1}" if len(self.segments) > 1 else self.name, time_s=t - t[0],
                     speed_mps=self.speed_mps[a:b], grade_rad=self.grade_rad[a:b], source=self.source)

    def to_cycle(self) -> Cycle:
        """The segments joined into one cycle (a dropped stretch between segments is left out, time made
        continuous), for ``blendopt log import --out``."""
        ts, vs, gs = [], [], []
        offset = 0.0
        step = float(np.median(np.diff(self.time_s)))
        for a, b in self.segments:
            t = self.time_s[a:b] - self.time_s[a] + offset
            ts.append(t)
            vs.append(self.speed_mps[a:b])
            gs.append(self.grade_rad[a:b])
            offset = float(t[-1]) + step
        return Cycle(name=self.name, time_s=np.concatenate(ts), speed_mps=np.concatenate(vs),
                     grade_rad=np.concatenate(gs), source=self.source)


# ---------------------------------------------------------------------------
# Reading
# ---------------------------------------------------------------------------


def _decode(path: Path, mapping: LogMapping, notes: list[str]) -> str:
    data = read_bytes_limited(path, MAX_LOG_BYTES)
    if path.suffix == ".gz":
        try:
            with gzip.GzipFile(fileobj=io.BytesIO(data)) as fh:
                data = fh.read(MAX_TEXT_BYTES + 1)
        except (OSError, EOFError) as exc:
            raise BlendoptError(f"{path}: not a readable gzip file ({exc})") from None
        if len(data) > MAX_TEXT_BYTES:
            raise BlendoptError(f"{path}: expected at most {MAX_TEXT_BYTES / 1e6:.0f} MB of text once unpacked")
    if b"\x00" in data[:65536]:
        raise BlendoptError(f"{path}: not a text file (NUL bytes); an MDF4 log needs log.format = \"mdf4\" or a "
                            f".mf4 name")
    encoding = mapping.encoding
    if encoding == "auto":
        try:
            return data.decode("utf-8-sig")
        except UnicodeDecodeError:
            notes.append("not UTF-8: decoded as Latin-1")
            encoding = "latin-1"
    try:
        return data.decode(encoding)
    except UnicodeDecodeError as exc:
        raise BlendoptError(f"{path}: not {encoding} text (byte {exc.start}); set log.encoding in the mapping") from None


def _header_cells(path: Path, first: str, mapping: LogMapping, notes: list[str]) -> tuple[str, list[str]]:
    import csv

    delim = mapping.delimiter
    if delim == "auto":
        counts = {d: first.count(d) for d in (";", ",", "\t", "|")}
        delim = max(counts, key=lambda d: counts[d])
        if counts[delim] == 0:
            raise BlendoptError(f"{path}: line 1: expected a header of columns separated by ';', ',', tab or '|'")
    return delim, next(csv.reader([first], delimiter=delim))


def _columns(path: Path, cells: list[str], notes: list[str]) -> list[tuple[str, str | None]]:
    """(unique name, unit) per header cell; malformed and duplicated names reported."""
    out, seen = [], {}
    for i, cell in enumerate(cells):
        name, unit, problem = units.split_header(cell)
        if problem:
            notes.append(f"header column {i + 1} {cell!r}: {problem} (read as {name!r} [{unit or ''}])")
        if not name:
            name = f"column{i + 1}"
            notes.append(f"header column {i + 1}: empty name (read as {name!r})")
        if name in seen:
            seen[name] += 1
            new = f"{name}#{seen[name]}"
            first = [n for n, _ in out].index(name) + 1
            notes.append(f"header column {i + 1} {cell!r}: the name {name!r} of column {first} again "
                         f"(read as {new!r})")
            name = new
        else:
            seen[name] = 1
        out.append((name, unit))
    return out


def _read_csv(path: Path, mapping: LogMapping, notes: list[str]):
    """(column names, units, {column: values}, line of each row) of the mapped columns."""
    import pandas as pd

    text = _decode(path, mapping, notes)
    if "\r" in text:
        text = text.replace("\r\n", "\n").replace("\r", "\n")
    end = text.find("\n")
    first = text if end < 0 else text[:end]
    delim, cells = _header_cells(path, first, mapping, notes)
    cols = _columns(path, cells, notes)
    names = [n for n, _ in cols]
    body = "" if end < 0 else text[end + 1:]
    wanted = sorted({names.index(c) for qs in mapping.channels.values() for c in qs if c in names})
    missing = [(q, c) for q, qs in mapping.channels.items() for c in qs if c not in names]
    if missing:
        q, c = missing[0]
        close = [n for n in names if n.lower().startswith(c.lower()[:4])][:3]
        raise BlendoptError(f"{path}: channels.{q} = {c!r} ({mapping.file}): no such column in the header"
                            + (f" (similar: {', '.join(repr(x) for x in close)})" if close else ""))
    # ragged rows: the number of delimiters per line, counted in numpy
    raw = np.frombuffer(body.encode("utf-8", errors="replace"), dtype=np.uint8)
    newlines = np.flatnonzero(raw == 10)
    starts = np.concatenate([[0], newlines + 1])
    ends = np.concatenate([newlines, [raw.size]])
    keep = ends > starts  # blank lines (an empty last line) are not rows
    cum = np.concatenate([[0], np.cumsum(raw == ord(delim))])
    per_line = cum[ends] - cum[starts]
    bad = np.flatnonzero(keep & (per_line != len(names) - 1))
    if bad.size:
        k = int(bad[0])
        raise BlendoptError(f"{path}: line {k + 2}: expected {len(names)} columns like the header, got {per_line[k] + 1}")
    lines = np.flatnonzero(keep) + 2
    try:
        frame = pd.read_csv(io.StringIO(body), sep=delim, header=None, names=list(range(len(names))),
                            usecols=wanted, dtype=float, skip_blank_lines=True, engine="c")
    except ValueError:
        frame = None
    values = {}
    for i in wanted:
        if frame is not None:
            values[names[i]] = frame[i].to_numpy(dtype=float)
            continue
        col = pd.read_csv(io.StringIO(body), sep=delim, header=None, usecols=[i], dtype=str, keep_default_na=False,
                          skip_blank_lines=True, engine="c")[i].str.strip()
        num = pd.to_numeric(col.replace("", "nan"), errors="coerce").to_numpy(dtype=float)
        bad_cell = np.flatnonzero(np.isnan(num) & ~col.isin(["", "nan", "NaN", "NA"]).to_numpy())
        if bad_cell.size:
            k = int(bad_cell[0])
            raise BlendoptError(f"{path}: line {lines[k]}: column {names[i]!r}: expected a number, "
                                f"got {short(col.iloc[k], 20)}")
        values[names[i]] = num
    unit_of = {n: u for n, u in cols}
    return unit_of, values, lines


def _read_mdf(path: Path, mapping: LogMapping, notes: list[str]):
    try:
        from asammdf import MDF
    except ImportError:  # pragma: no cover - a declared dependency
        raise BlendoptError(f"{path}: reading MDF4 needs asammdf (pip install asammdf)") from None
    check_regular_file(path, MAX_LOG_BYTES)
    try:
        mdf = MDF(str(path))
    except Exception as exc:  # asammdf raises many kinds on a file that is not MDF
        raise BlendoptError(f"{path}: not a readable MDF file ({type(exc).__name__}: {short(str(exc), 80)})") from None
    signals, unit_of = {}, {}
    for q, names in mapping.channels.items():
        if q == "time":
            continue
        for name in names:
            where = mdf.whereis(name)
            if not where:
                raise BlendoptError(f"{path}: channels.{q} = {name!r} ({mapping.file}): no such channel in the file")
            if len(where) > 1:
                notes.append(f"channel {name!r} occurs {len(where)} times (groups "
                             f"{', '.join(str(g) for g, _ in where)}): the first is read")
            group, index = where[0]
            sig = mdf.get(name, group=group, index=index)
            if sig.samples.dtype.kind not in "iuf" or sig.samples.ndim != 1:
                raise BlendoptError(f"{path}: channel {name!r}: expected numeric samples, got {sig.samples.dtype}")
            signals[name] = sig
            unit_of[name] = sig.unit or None
    speed = signals[mapping.channels["speed"][0]]
    step = mapping.raster_s or float(np.median(np.diff(speed.timestamps)))
    lo = max(float(s.timestamps[0]) for s in signals.values())
    hi = min(float(s.timestamps[-1]) for s in signals.values())
    if not hi > lo + step:
        raise BlendoptError(f"{path}: the mapped channels share no common time span")
    t = np.arange(lo, hi + 0.5 * step, step)
    rates = sorted({round(float(np.median(np.diff(s.timestamps))), 6) for s in signals.values()})
    if len(rates) > 1 or not math.isclose(rates[0], step, rel_tol=1e-3):
        notes.append(f"channels at {', '.join(f'{r:g}' for r in rates)} s resampled (linear) to a {step:g} s raster")
    values = {name: np.interp(t, s.timestamps, s.samples.astype(float)) for name, s in signals.items()}
    values[mapping.channels["time"][0]] = t
    unit_of.setdefault(mapping.channels["time"][0], "s")
    return unit_of, values, None


# ---------------------------------------------------------------------------
# From columns to a Log
# ---------------------------------------------------------------------------


def _where(lines, k: int, t) -> str:
    return f"line {int(lines[k])}" if lines is not None else f"t = {float(t[k]):g} s"


def _quantity(path, mapping, q, unit_of, values, lines, t):
    dim = QUANTITIES[q][0]
    total = None
    for name in mapping.channels[q]:
        unit = unit_of.get(name) or mapping.units.get(name)
        if unit_of.get(name) and name in mapping.units and units.normalise(mapping.units[name]) != units.normalise(unit_of[name]):
            raise BlendoptError(f"{path}: units.{name} ({mapping.file}): the header says [{unit_of[name]}], "
                                f"the mapping {mapping.units[name]!r}")
        f = units.factor(dim, unit if unit is not None else ("s" if q == "time" else None))
        if f is None:
            got = f"[{unit}]" if unit is not None else "no unit (add it to the mapping's [units])"
            raise BlendoptError(f"{path}: column {name!r} ({q}): expected a unit of {dim} "
                                f"({units.expected(dim)}), got {got}")
        x = values[name]
        if f == "angle:rad":
            x = np.tan(x)
        elif f == "angle:deg":
            x = np.tan(np.radians(x))
        elif isinstance(f, str) and f.startswith("offset:"):
            x = x + float(f.split(":")[1])
        else:
            x = x * f
        total = x if total is None else total + x
    total = total * mapping.scale.get(q, 1.0)
    lo, hi = BOUNDS.get(dim, (-np.inf, np.inf))
    bad = np.flatnonzero(np.isfinite(total) & ((total < lo) | (total > hi)))
    if bad.size:
        k = int(bad[0])
        raise BlendoptError(f"{path}: {_where(lines, k, t)}: column {mapping.channels[q][0]!r} ({q}): "
                            f"{total[k]:g} {units.SI_UNIT[dim]} is not a possible value (expected {lo:g} to {hi:g})")
    return total


def _fill(x: np.ndarray, limit: int) -> tuple[np.ndarray, np.ndarray, int, int]:
    """Missing samples filled linearly (held at the ends); (filled, samples in runs longer than ``limit``,
    count missing, longest run [samples])."""
    miss = ~np.isfinite(x)
    long_run = np.zeros(x.size, dtype=bool)
    if not miss.any():
        return x, long_run, 0, 0
    edges = np.diff(np.concatenate([[0], miss.astype(int), [0]]))
    starts, stops = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    for a, b in zip(starts, stops, strict=True):
        if b - a > limit:
            long_run[a:b] = True
    idx = np.arange(x.size)
    good = ~miss
    filled = np.interp(idx, idx[good], x[good]) if good.any() else np.zeros_like(x)
    return filled, long_run, int(miss.sum()), int((stops - starts).max())


def read_log(path: str | Path, mapping: str | Path | LogMapping) -> Log:
    """Import a vehicle log (CSV or ASAM MDF4) through a mapping (the module's steps).

    Parameters
    ----------
    path : str or Path
        The log file: ``.csv``, ``.csv.gz`` or ``.mf4`` [-].
    mapping : str, Path or LogMapping
        A built-in mapping name (``bmw_i3``), a mapping TOML, or a parsed mapping [-].

    Returns
    -------
    Log
        Channels in SI on a uniform raster, smoothed speed [m/s], grade [rad],
        segments and the import's notes.

    Raises
    ------
    BlendoptError
        One line naming the file and the column, line or time that is wrong.
    """
    path = Path(path)
    mapping = load_mapping(mapping)
    if not path.exists():
        raise BlendoptError(f"{path}: no such log file")
    check_regular_file(path, MAX_LOG_BYTES)
    notes: list[str] = []
    fmt = mapping.format
    if fmt == "auto":
        fmt = "mdf4" if path.suffix.lower() in (".mf4", ".mdf") else "csv"
    unit_of, values, lines = (_read_mdf if fmt == "mdf4" else _read_csv)(path, mapping, notes)
    t_name = mapping.channels["time"][0]
    t = _quantity(path, mapping, "time", unit_of, values, lines, values[t_name])
    if t.size < 2:
        raise BlendoptError(f"{path}: expected at least two samples, got {t.size}")
    if not np.all(np.isfinite(t)):
        k = int(np.argmax(~np.isfinite(t)))
        raise BlendoptError(f"{path}: {_where(lines, k, t)}: column {t_name!r} (time): missing or not finite")
    back = np.flatnonzero(np.diff(t) <= 0)
    if back.size:
        k = int(back[0]) + 1
        raise BlendoptError(f"{path}: {_where(lines, k, t)}: column {t_name!r} (time): {t[k]:g} s after {t[k - 1]:g} s "
                            f"(expected strictly increasing time)")
    q_values = {q: _quantity(path, mapping, q, unit_of, values, lines, t) for q in mapping.channels if q != "time"}
    # the raster
    dt = np.diff(t)
    step = mapping.raster_s or float(np.median(dt))
    uniform = np.all(np.abs(dt[dt <= mapping.max_gap_s] - step) <= 0.01 * step)
    if mapping.raster_s or not uniform:
        grid = np.arange(t[0], t[-1] + 0.5 * step, step)
        if not mapping.raster_s:
            notes.append(f"time steps not uniform: resampled (linear) to the median step {step:g} s")
        # a sample of the grid inside a long gap must not be interpolated across it: marked missing
        gap_at = np.searchsorted(t, grid) - 1
        in_gap = (gap_at >= 0) & (gap_at < dt.size) & (dt[np.clip(gap_at, 0, dt.size - 1)] > mapping.max_gap_s)
        for q, x in q_values.items():
            ok = np.isfinite(x)
            y = np.interp(grid, t[ok], x[ok]) if ok.any() else np.full(grid.size, np.nan)
            y[in_gap] = np.nan
            q_values[q] = y
        t, lines = grid, None
        dt = np.diff(t)
    limit = max(int(round(mapping.max_gap_s / step)), 0)
    # segments: long steps, missing speed, splices
    v_raw = q_values["speed"]
    breaks = set((np.flatnonzero(dt > mapping.max_gap_s) + 1).tolist())
    for k in (np.flatnonzero(dt > mapping.max_gap_s) + 1)[:3]:
        notes.append(f"time steps {t[k] - t[k - 1]:g} s at {_where(lines, k, t)} (> max_gap_s {mapping.max_gap_s:g} s): "
                     f"the log is split there")
    v_fin = np.isfinite(v_raw)
    with np.errstate(invalid="ignore"):
        jump = np.abs(np.diff(v_raw)) / dt > mapping.splice_g * G
    for k in np.flatnonzero(jump) + 1:
        breaks.add(int(k))
        notes.append(f"speed jumps {v_raw[k - 1] * 3.6:.1f} -> {v_raw[k] * 3.6:.1f} km/h in {dt[k - 1]:g} s at "
                     f"{_where(lines, k, t)} (t = {t[k]:g} s; more than {mapping.splice_g:g} g: a splice of two recordings): split there")
    mask = v_fin.copy()
    if lines is not None:  # on the log's own raster (a resampled log is straight between samples by construction)
        for a, b in _interpolated_stretches(q_values, max(limit, int(math.ceil(MIN_FILL_S / step)))):
            mask[a:b] = False
            notes.append(f"{_where(lines, a, t)} to {_where(lines, b - 1, t)} (t = {t[a]:g} to {t[b - 1]:g} s, "
                         f"{t[b - 1] - t[a]:g} s): speed ({v_raw[a] * 3.6:.1f} -> {v_raw[b - 1] * 3.6:.1f} km/h) and "
                         f"every fast channel on one straight line within their resolution: samples interpolated "
                         f"across a recording gap, not measured: left out, the log split there")
    for q, x in q_values.items():
        if q == "speed":
            continue
        x, long_run, count, longest = _fill(x, limit)
        q_values[q] = x
        if count:
            name = mapping.channels[q][0]
            if longest > limit:
                notes.append(f"column {name!r} ({q}): {count} missing samples, the longest run {longest * step:g} s "
                             f"(> max_gap_s): the log is split around such runs")
                mask &= ~long_run
            else:
                notes.append(f"column {name!r} ({q}): {count} missing samples (runs of at most {longest * step:g} s) "
                             f"filled linearly, held at the ends")
    if (~v_fin).any():
        notes.append(f"column {mapping.channels['speed'][0]!r} (speed): {int((~v_fin).sum())} missing samples: "
                     f"the log is split around them")
    segments = _segments(mask, breaks, t, step)
    dropped = [(a, b) for a, b in _segments(mask, breaks, t, 0.0) if (a, b) not in segments]
    if dropped:
        notes.append(f"{len(dropped)} stretch(es) shorter than {MIN_SEGMENT_S:g} s dropped "
                     f"({sum(b - a for a, b in dropped) * step:g} s in all)")
    if not segments:
        raise BlendoptError(f"{path}: no continuous stretch of at least {MIN_SEGMENT_S:g} s with speed samples")
    # smoothing per segment
    speed = np.zeros_like(t)
    grade = np.zeros_like(t)
    smoothing = []
    clipped = 0
    for a, b in segments:
        sv = filters.smooth_speed(t[a:b], np.maximum(v_raw[a:b], 0.0))
        speed[a:b] = sv.values
        entry = {"segment": (int(a), int(b)), "speed_lam": sv.lam, "speed_cutoff_hz": sv.cutoff_hz,
                 "speed_residual_mps": sv.residual_rms}
        if "elevation" in q_values:
            g, sh, n_clip = filters.grade_from_elevation(t[a:b], sv.values, q_values["elevation"][a:b])
            grade[a:b] = g
            clipped += n_clip
            if sh is not None:
                entry.update(elevation_lam=sh.lam, elevation_cutoff_per_m=sh.cutoff_hz, elevation_step_m=sh.step,
                             elevation_residual_m=sh.residual_rms)
        elif "grade" in q_values:
            grade[a:b] = np.arctan(q_values["grade"][a:b])
        smoothing.append(entry)
    if clipped:
        notes.append(f"grade beyond +-{filters.MAX_GRADE * 100:g} % from the elevation at {clipped} raster points "
                     f"(elevation changing while the car crawls): bounded to +-{filters.MAX_GRADE * 100:g} %")
    channels = {CHANNEL_NAMES[q]: x for q, x in q_values.items()}
    source = f"{path}" + (f"; {mapping.source}" if mapping.source else "")
    name = path.name.split(".")[0]
    return Log(name=name, source=source, time_s=t, speed_mps=speed, grade_rad=grade, channels=channels,
               segments=tuple(segments), notes=tuple(notes), smoothing=tuple(smoothing), mapping=mapping.name,
               meta={"format": fmt, "step_s": step})


FAST_QUANTITIES = ("speed", "motor_torque", "battery_current", "battery_voltage")
MIN_FILL_S = 2.0  # [s] the shortest stretch taken for a fill (and at least MIN_FILL_SAMPLES samples), whatever max_gap_s
MIN_FILL_SAMPLES = 20


def _interpolated_stretches(q_values: dict, limit: int) -> list[tuple[int, int]]:
    """Sample ranges ``[a, b)`` a logger or publisher filled by linear interpolation across a gap in recording.

    A measured signal at 10 Hz is never a straight line for long: sensor noise and the driver move speed, motor
    torque and battery current off any line within a few samples. A stretch of more than ``limit`` samples (the
    mapping's ``max_gap_s``, at least :data:`MIN_FILL_S` and :data:`MIN_FILL_SAMPLES`) where speed *and* every
    other fast channel present (:data:`FAST_QUANTITIES`) lie on one straight line each within their resolution
    (the second difference at most two quanta, and every sample within 1.5 quanta of the line through the
    stretch's ends: what rounding an exact line to the log's digits gives; the quantum is the channel's smallest
    non-zero step in the log; a curve that bends slowly passes the first test, not the second), while speed and
    at least one other fast channel change, is such a fill: no data, so it is left out of the replay (both sides,
    measured and simulated). Standing still (speed constant) is never taken for one. The TU Munich
    TripB02 holds one: 39.3-199.1 s, speed 5.2 -> 35.2 km/h, motor torque 22 -> 153 N m and heating power 7.7 ->
    39.8 kW, all on straight lines.
    """
    fast = [q for q in FAST_QUANTITIES if q in q_values]
    limit = max(limit, MIN_FILL_SAMPLES)
    if len(fast) < 2 or q_values["speed"].size < limit + 3:
        return []
    straight = np.ones(q_values["speed"].size - 2, dtype=bool)
    quanta = {}
    for q in fast:
        x = q_values[q]
        d1 = np.diff(x)
        steps = np.abs(d1[np.isfinite(d1) & (d1 != 0)])
        quanta[q] = quantum = float(steps.min()) if steps.size else 0.0
        with np.errstate(invalid="ignore"):
            straight &= np.abs(np.diff(x, 2)) <= 2.0 * quantum * (1 + 1e-9)
    out = []
    edges = np.flatnonzero(np.diff(np.concatenate(([0], straight.astype(np.int8), [0]))))
    for i, j in zip(edges[::2], edges[1::2], strict=True):
        a, b = int(i), int(j) + 2  # interior points i..j-1 straight: samples i..j+1 on the line
        if b - a - 1 <= limit:
            continue
        moving = [q for q in fast if q_values[q][b - 1] != q_values[q][a]]
        if "speed" not in moving or len(moving) < 2:
            continue
        k = np.arange(b - a)
        on_line = all(np.max(np.abs(q_values[q][a:b] - (q_values[q][a] + (q_values[q][b - 1] - q_values[q][a])
                                                          * k / (b - a - 1)))) <= 1.5 * quanta[q] * (1 + 1e-9)
                      for q in fast)
        if on_line:
            out.append((a, b))
    return out


def _segments(mask: np.ndarray, breaks: set, t: np.ndarray, step: float) -> list[tuple[int, int]]:
    """Runs of ``mask`` cut at ``breaks``, at least MIN_SEGMENT_S long (``step`` 0: every run)."""
    cut = np.zeros(mask.size, dtype=bool)
    cut[sorted(b for b in breaks if 0 < b < mask.size)] = True
    out = []
    start = None
    for i in range(mask.size + 1):
        boundary = i == mask.size or not mask[i] or cut[i]
        if start is not None and boundary:
            out.append((start, i))
            start = None
        if i < mask.size and mask[i] and start is None:
            start = i
    if step:
        out = [(a, b) for a, b in out if (b - a - 1) * step >= MIN_SEGMENT_S]
    return out
