"""Lookup tables: the designed brake split as a controller runs it.

A :class:`LookupTable` holds axes (each with a name, a unit and strictly
increasing breakpoints), outputs (name and unit), the output values on the
full grid, a *fallback* table (no regen, friction on the ideal split: what a
controller applies where the table has no certified answer or an input is not
finite), per-cell status (feasible, solver status, certificate gap) and its
provenance (problem name, parameters and digest, blendopt version, design
options).

Evaluation is multilinear interpolation on the grid with every input clamped
to its axis ends, exactly what the exported C code does
(:mod:`blendopt.export.c99`). An input that is NaN or infinite makes the whole
query return the fallback table's value with the non-finite inputs replaced by
their axis' *safe* end (``Axis.safe``): the lowest deceleration (no demand
known: no force, the hydraulic backup acts), the lowest speed, the highest SoC
(no regen) and the lowest grip.

Axis values and outputs are in the units their names carry (``decel_g`` [g],
``speed_kmh`` [km/h], ``soc`` [-], ``mu`` [-]; forces in N): a table is a
controller artefact and speaks the controller's units.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from blendopt._version import __version__
from blendopt.errors import BlendoptError

FORMAT = "blendopt-lut/1"
FORCE_OUTPUTS = ("regen_front_n", "regen_rear_n", "friction_front_n", "friction_rear_n")
# Reading a table file (every table read is bounded and verified, :func:`verify_table`). The reference tables
# are 25.6 MB (urban_fwd, 134,532 cells); the designer refuses grids over 1,000,000 cells
# (blendopt.design.grid.MAX_CELLS), some 190 MB as JSON: a file over MAX_TABLE_BYTES is not a designed table.
MAX_TABLE_BYTES = 250_000_000
MAX_JSON_DEPTH = 32  # a table nests 6 deep (values: axes + outputs), its meta a few more
MAX_INT_DIGITS = 30  # no count in a table has more; a 400-digit integer is refused before it is converted
MAX_FORCE_N = 1.0e7  # no road vehicle brakes with 10 MN (1000 t at 1 g): a larger "force" is not one
# the units the design axes carry, and the values each can take
AXIS_UNITS = {"decel_g": "g", "speed_kmh": "km/h", "soc": "-", "mu": "-"}
AXIS_RANGES = {"decel_g": (0.0, 3.0), "speed_kmh": (0.0, 720.0), "soc": (0.0, 1.0), "mu": (0.0, 3.0)}
TABLE_KINDS = ("grid", "robust")


@dataclass(frozen=True, slots=True, eq=False)
class Axis:
    """One input axis: ``name`` (with its unit as suffix), ``unit``, breakpoints and its safe end.

    ``safe`` is ``"low"`` or ``"high"``: the end a non-finite input is replaced by.
    """

    name: str
    unit: str
    values: np.ndarray
    safe: str = "low"

    def __post_init__(self) -> None:
        v = np.asarray(self.values, dtype=float)
        if v.ndim != 1 or v.size < 2 or not np.all(np.isfinite(v)) or np.any(np.diff(v) <= 0):
            raise BlendoptError(f"axis {self.name}: expected at least 2 finite, strictly increasing breakpoints")
        if self.safe not in ("low", "high"):
            raise BlendoptError(f"axis {self.name}: safe end must be 'low' or 'high', got {self.safe!r}")
        object.__setattr__(self, "values", v)

    @property
    def safe_value(self) -> float:
        """The breakpoint a non-finite input is replaced by."""
        return float(self.values[0] if self.safe == "low" else self.values[-1])


@dataclass(frozen=True, slots=True)
class Output:
    """One output: name (with its unit as suffix) and unit."""

    name: str
    unit: str


@dataclass(frozen=True, eq=False)
class LookupTable:
    """A brake-split table on a full grid (see the module docstring).

    Attributes
    ----------
    axes : tuple of Axis
        Input axes, in evaluation order (the CSV's axis columns).
    outputs : tuple of Output
        Outputs, in the order of the last dimension of ``values``.
    values : ndarray, shape (*axis sizes, n_outputs)
        The designed outputs at every grid point.
    fallback : ndarray, same shape
        The safe outputs (no regen, friction on the ideal split).
    feasible : ndarray of bool, shape (*axis sizes)
        Whether the grid point's demand can be met inside every rule.
    status : ndarray of str, shape (*axis sizes)
        Solver status per grid point ("fast_path", "Solve_Succeeded", "infeasible", ...).
    gap_w : ndarray, shape (*axis sizes)
        Certificate gap: certified upper bound on stored power less the table's [W].
    stored_power_w : ndarray, shape (*axis sizes)
        Power into the battery the table's split gives at the point [W].
    meta : dict
        Provenance: ``problem``, ``problem_digest``, ``parameters``, ``architecture``,
        ``kind`` ("grid" or "robust"), ``design`` options, ``blendopt_version``.
    """

    axes: tuple[Axis, ...]
    outputs: tuple[Output, ...]
    values: np.ndarray
    fallback: np.ndarray
    feasible: np.ndarray
    status: np.ndarray
    gap_w: np.ndarray
    stored_power_w: np.ndarray
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        shape = tuple(a.values.size for a in self.axes)
        full = (*shape, len(self.outputs))
        for name in ("values", "fallback"):
            arr = np.asarray(getattr(self, name), dtype=float)
            if arr.shape != full:
                raise BlendoptError(f"lookup table {name}: expected shape {full}, got {arr.shape}")
            object.__setattr__(self, name, arr)
        for name, dtype in (("feasible", bool), ("gap_w", float), ("stored_power_w", float)):
            arr = np.asarray(getattr(self, name), dtype=dtype)
            if arr.shape != shape:
                raise BlendoptError(f"lookup table {name}: expected shape {shape}, got {arr.shape}")
            object.__setattr__(self, name, arr)
        status = np.asarray(self.status, dtype=object)
        if status.shape != shape:
            raise BlendoptError(f"lookup table status: expected shape {shape}, got {status.shape}")
        object.__setattr__(self, "status", status)
        names = [a.name for a in self.axes] + [o.name for o in self.outputs]
        if len(set(names)) != len(names):
            raise BlendoptError("lookup table: axis and output names must be unique")

    # -- shape ----------------------------------------------------------------
    @property
    def shape(self) -> tuple[int, ...]:
        """Grid shape (one size per axis)."""
        return tuple(a.values.size for a in self.axes)

    @property
    def axis_names(self) -> tuple[str, ...]:
        """Axis names in evaluation order."""
        return tuple(a.name for a in self.axes)

    @property
    def output_names(self) -> tuple[str, ...]:
        """Output names in order."""
        return tuple(o.name for o in self.outputs)

    def axis(self, name: str) -> Axis:
        """The axis called ``name``."""
        for a in self.axes:
            if a.name == name:
                return a
        raise KeyError(name)

    def output_index(self, name: str) -> int:
        """Index of output ``name`` in the last dimension of ``values``."""
        return self.output_names.index(name)

    # -- evaluation -------------------------------------------------------------
    def evaluate(self, points, table: str = "values") -> np.ndarray:
        """Multilinear interpolation at query points, inputs clamped to the axes.

        Parameters
        ----------
        points : array_like, shape (..., n_axes)
            Inputs in axis order and axis units.
        table : {'values', 'fallback'}
            Which table to interpolate.

        Returns
        -------
        ndarray, shape (..., n_outputs)
            Outputs in output units; rows with a non-finite input give the
            fallback at the safe ends (see the module docstring).
        """
        x = np.asarray(points, dtype=float)
        if x.shape[-1] != len(self.axes):
            raise BlendoptError(f"lookup table: expected {len(self.axes)} inputs ({', '.join(self.axis_names)}), "
                                f"got {x.shape[-1]}")
        lead = x.shape[:-1]
        x = x.reshape(-1, len(self.axes))
        bad = ~np.all(np.isfinite(x), axis=1)
        if np.any(bad):
            safe = np.array([a.safe_value for a in self.axes])
            x = np.where(np.isfinite(x), x, safe)
        data = self.values if table == "values" else self.fallback
        out = _multilinear(self.axes, data, x)
        if np.any(bad):
            out[bad] = _multilinear(self.axes, self.fallback, x[bad])
        return out.reshape(*lead, len(self.outputs))

    def __call__(self, **inputs) -> dict[str, np.ndarray]:
        """Evaluate with named inputs (arrays broadcast): ``lut(decel_g=0.3, speed_kmh=50, soc=0.6, mu=1)``."""
        missing = [a for a in self.axis_names if a not in inputs]
        extra = [k for k in inputs if k not in self.axis_names]
        if missing or extra:
            raise BlendoptError(f"lookup table: expected inputs {', '.join(self.axis_names)}"
                                + (f"; missing {', '.join(missing)}" if missing else "")
                                + (f"; unknown {', '.join(extra)}" if extra else ""))
        arrays = np.broadcast_arrays(*(np.asarray(inputs[a], dtype=float) for a in self.axis_names))
        out = self.evaluate(np.stack(arrays, axis=-1))
        return {o: out[..., i] for i, o in enumerate(self.output_names)}

    # -- summary ----------------------------------------------------------------
    def certification(self, tol_w: float = 1.0, tol_rel: float = 1e-3) -> dict:
        """Certificate summary: feasible cells, cells within the gap tolerance, the worst gap.

        A cell is certified when its gap is at most ``max(tol_w, tol_rel * bound)`` [W].
        """
        feas = self.feasible
        bound = self.stored_power_w + self.gap_w
        tol = np.maximum(tol_w, tol_rel * np.abs(bound))
        ok = feas & (self.gap_w <= tol)
        worst = float(np.max(np.where(feas, self.gap_w, -np.inf))) if feas.any() else 0.0
        return {"cells": int(feas.size), "feasible": int(feas.sum()), "certified": int(ok.sum()),
                "uncertified": int((feas & ~ok).sum()), "worst_gap_w": worst,
                "tolerance": f"max({tol_w:g} W, {tol_rel * 100:g} % of the bound)"}

    def digest(self) -> str:
        """SHA-256 of the table's content (axes, outputs, values, status), for provenance."""
        return self._cached("digest", self._digest)

    def _digest(self) -> str:
        h = hashlib.sha256()
        h.update(json.dumps(self._header(), sort_keys=True).encode())
        for arr in (self.values, self.fallback, self.gap_w, self.stored_power_w):  # (every NaN hashed alike)
            h.update(np.ascontiguousarray(np.where(np.isnan(arr), np.nan, arr), dtype="<f8").tobytes())
        h.update(np.ascontiguousarray(self.feasible).tobytes())
        h.update("\x00".join(map(str, self.status.ravel())).encode())
        return h.hexdigest()

    def _cached(self, name: str, compute):
        """``compute()``, remembered while ``meta``'s top-level entries stay the same objects.

        The arrays are never modified after construction; ``meta`` gets entries added after
        construction (the design's final check), so a cached value is keyed on the identity of
        every top-level entry (held, so an identity cannot be reused) and recomputed when one
        changes. A back-off table's ``meta`` holds ~640,000 numbers: walking it once per export
        format instead of once per call took the study's export from ~25 s to ~2 s a table.
        """
        items = tuple(self.meta.items())
        cache = self.__dict__.setdefault("_cache", {})
        hit = cache.get(name)
        if hit is not None and len(hit[0]) == len(items) and all(
                k1 == k2 and v1 is v2 for (k1, v1), (k2, v2) in zip(hit[0], items, strict=True)):
            return hit[1]
        value = compute()
        cache[name] = (items, value)
        return value

    def __getstate__(self) -> dict:
        """Pickle state without the cache (tables travel to worker processes; the cache is derived)."""
        return {k: v for k, v in self.__dict__.items() if k != "_cache"}

    # -- serialisation ----------------------------------------------------------
    def _header(self) -> dict:
        """Axes, outputs and JSON-able meta (a new top-level dict; its ``meta`` is shared: read only)."""
        return {
            "format": FORMAT,
            "axes": [{"name": a.name, "unit": a.unit, "safe": a.safe, "values": a.values.tolist()} for a in self.axes],
            "outputs": [{"name": o.name, "unit": o.unit} for o in self.outputs],
            "meta": self._cached("meta_json", lambda: _jsonable(self.meta)),
        }

    def to_dict(self) -> dict:
        """A JSON-able dict (values as nested lists in C order, shortest round-trip floats) with ``table_digest``.

        The table is verified first (:func:`verify_table`): a table with a non-finite or impossible value is
        never written (a one-line error names the cell).
        """
        verify_table(self, "lookup table")
        doc = self._header()
        doc["table_digest"] = self.digest()
        doc["blendopt_version"] = self.meta.get("blendopt_version", __version__)
        doc["values"] = self.values.tolist()
        doc["fallback"] = self.fallback.tolist()
        doc["feasible"] = self.feasible.tolist()
        doc["status"] = self.status.tolist()
        doc["gap_w"] = _nan_to_none(self.gap_w.tolist())
        doc["stored_power_w"] = _nan_to_none(self.stored_power_w.tolist())
        return doc

    def to_json(self) -> str:
        """Deterministic JSON text (sorted keys, no timestamps): the same table gives the same bytes."""
        return json.dumps(self.to_dict(), sort_keys=True, separators=(",", ":"), allow_nan=False) + "\n"

    @classmethod
    def from_dict(cls, doc: dict, where: str = "lookup table", require_digest: bool = False) -> LookupTable:
        """Rebuild a table from :meth:`to_dict` output, verified (:func:`verify_table`).

        Errors name ``where`` and the key. ``table_digest``, when the document has one (every table blendopt
        writes does), must be the digest of the content read (:meth:`digest`, recomputed); with
        ``require_digest`` a document without one is refused too.
        """
        if not isinstance(doc, dict):
            raise BlendoptError(f"{where}: expected a JSON object (a blendopt lookup table), got {_kind(doc)}")
        if doc.get("format") != FORMAT:
            raise BlendoptError(f"{where}: format: expected {FORMAT!r}, got {_short(doc.get('format'))}")
        meta = doc.get("meta", {})
        if not isinstance(meta, dict):
            raise BlendoptError(f"{where}: meta: expected a JSON object, got {_kind(meta)}")
        try:
            axes = tuple(Axis(_text(a, "name"), _text(a, "unit"), _numbers(a["values"], f"axis {a.get('name')}"),
                              a.get("safe", "low"))
                         for a in _items(doc, "axes"))
            outputs = tuple(Output(_text(o, "name"), _text(o, "unit")) for o in _items(doc, "outputs"))
            status = np.asarray(doc["status"], dtype=object)
            if not all(isinstance(x, str) for x in status.ravel().tolist()):
                raise BlendoptError("status: expected a solver status (a string) per cell")
            feasible = np.asarray(doc["feasible"])
            if feasible.dtype != bool:
                raise BlendoptError("feasible: expected true or false per cell")
            table = cls(axes=axes, outputs=outputs, values=_numbers(doc["values"], "values"),
                        fallback=_numbers(doc["fallback"], "fallback"),
                        feasible=feasible, status=status, gap_w=_numbers(_none_to_nan(doc["gap_w"]), "gap_w"),
                        stored_power_w=_numbers(_none_to_nan(doc["stored_power_w"]), "stored_power_w"),
                        meta=dict(meta))
        except BlendoptError as exc:
            raise BlendoptError(f"{where}: {str(exc).removeprefix('lookup table ').removeprefix('lookup table: ')}"
                                ) from None
        except KeyError as exc:
            raise BlendoptError(f"{where}: {exc.args[0]}: missing (a blendopt lookup table has it)") from None
        except (TypeError, ValueError, AttributeError, OverflowError, RecursionError) as exc:
            raise BlendoptError(f"{where}: not a blendopt lookup table ({type(exc).__name__}: {str(exc)[:80]})") from None
        verify_table(table, where)
        written = doc.get("table_digest")
        if ("table_digest" in doc or require_digest) and written != table.digest():
            got = "missing" if "table_digest" not in doc else _short(written, 19)
            raise BlendoptError(f"{where}: table_digest: expected the SHA-256 of the table's content "
                                    f"({table.digest()[:16]}...), got {got}: the file was changed after it was "
                                    f"written, or not written by blendopt")
        return table

    @classmethod
    def from_json(cls, path: str | Path) -> LookupTable:
        """Read and verify a table written by :meth:`to_json` (a one-line error for a bad file).

        The file must be a regular file of at most :data:`MAX_TABLE_BYTES` (checked before it is read),
        JSON nested at most :data:`MAX_JSON_DEPTH` deep without integers of more than
        :data:`MAX_INT_DIGITS` digits, hold a table that passes :func:`verify_table`, and carry the
        ``table_digest`` of its content.
        """
        from blendopt.io import FileLimitError, read_bytes_limited

        name = str(path) if len(str(path)) <= 200 else str(path)[:197] + "..."  # never echo a whole text
        try:
            raw = read_bytes_limited(path, MAX_TABLE_BYTES)
        except FileLimitError as exc:
            raise BlendoptError(f"{name}: {exc.reason}") from None
        try:
            doc = json.loads(raw.decode("utf-8"), parse_int=_bounded_int)
        except UnicodeDecodeError:
            raise BlendoptError(f"{name}: not a JSON lookup table (not UTF-8 text)") from None
        except RecursionError:
            raise BlendoptError(f"{name}: not a JSON lookup table (nested more than {MAX_JSON_DEPTH} deep)") from None
        except ValueError as exc:  # json.JSONDecodeError, and _bounded_int's refusal
            raise BlendoptError(f"{name}: not a JSON lookup table ({str(exc)[:80]})") from None
        if not isinstance(doc, dict):
            raise BlendoptError(f"{name}: not a JSON lookup table (expected an object, got {_kind(doc)})")
        # (the arrays are left to numpy, which refuses ragged or over-deep lists; the rest is walked)
        if _depth({k: v for k, v in doc.items() if k not in _ARRAYS}, MAX_JSON_DEPTH) > MAX_JSON_DEPTH:
            raise BlendoptError(f"{name}: not a JSON lookup table (nested more than {MAX_JSON_DEPTH} deep)")
        return cls.from_dict(doc, name, require_digest=True)

    def long_rows(self) -> tuple[list[str], list[list[Any]]]:
        """(header, rows) of the long format: one row per grid point in C order.

        Columns: the axes, the outputs, ``feasible``, ``solver_status``, ``gap_w``.
        """
        header = [*self.axis_names, *self.output_names, "feasible", "solver_status", "gap_w"]
        grids = np.meshgrid(*(a.values for a in self.axes), indexing="ij")
        flat_axes = [g.ravel() for g in grids]
        vals = self.values.reshape(-1, len(self.outputs))
        feas, status, gap = self.feasible.ravel(), self.status.ravel(), self.gap_w.ravel()
        rows = []
        for i in range(vals.shape[0]):
            rows.append([*(float(ax[i]) for ax in flat_axes), *(float(v) for v in vals[i]),
                         bool(feas[i]), str(status[i]), float(gap[i])])
        return header, rows

    def to_xarray(self):
        """An ``xarray.Dataset`` (outputs as variables over the axes; optional extra ``xarray``)."""
        try:
            import xarray as xr
        except ImportError:
            raise BlendoptError("to_xarray needs xarray: pip install 'blendopt[xarray]'") from None
        coords = {a.name: (a.name, a.values, {"units": a.unit}) for a in self.axes}
        dims = self.axis_names
        data = {o.name: (dims, self.values[..., i], {"units": o.unit}) for i, o in enumerate(self.outputs)}
        data["feasible"] = (dims, self.feasible)
        data["gap_w"] = (dims, self.gap_w, {"units": "W"})
        data["stored_power_w"] = (dims, self.stored_power_w, {"units": "W"})
        data["solver_status"] = (dims, self.status.astype(str))
        attrs = {k: json.dumps(_jsonable(v)) if not isinstance(v, (str, int, float)) else v for k, v in self.meta.items()}
        return xr.Dataset(data, coords=coords, attrs=attrs)


def _multilinear(axes: tuple[Axis, ...], data: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Multilinear interpolation of ``data`` (shape (*sizes, n_out)) at rows of ``x``, clamped."""
    n, d = x.shape
    idx = []
    wts = []
    for k, a in enumerate(axes):
        v = a.values
        xk = np.clip(x[:, k], v[0], v[-1])
        i = np.clip(np.searchsorted(v, xk, side="right") - 1, 0, v.size - 2)
        idx.append(i)
        wts.append((xk - v[i]) / (v[i + 1] - v[i]))
    out = np.zeros((n, data.shape[-1]))
    for corner in range(1 << d):
        w = np.ones(n)
        sel = []
        for k in range(d):
            bit = (corner >> k) & 1
            w = w * (wts[k] if bit else 1.0 - wts[k])
            sel.append(idx[k] + bit)
        out += w[:, None] * data[tuple(sel)]
    return out


def _jsonable(obj):
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        if all(type(v) is float for v in obj):  # fast path: a flat list of floats (back-off margins)
            return [v if math.isfinite(v) else None for v in obj]
        return [_jsonable(v) for v in obj]
    if isinstance(obj, (np.floating, float)):
        return None if not math.isfinite(float(obj)) else float(obj)
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (np.bool_,)):
        return bool(obj)
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, (str, int, bool)) or obj is None:
        return obj
    return str(obj)


def _nan_to_none(obj):
    if isinstance(obj, list):
        return [_nan_to_none(v) for v in obj]
    return None if isinstance(obj, float) and not math.isfinite(obj) else obj


def _none_to_nan(obj):
    if isinstance(obj, list):
        return [_none_to_nan(v) for v in obj]
    return math.nan if obj is None else obj


# ---------------------------------------------------------------------------
# Verification of a table read (or written)
# ---------------------------------------------------------------------------


def verify_table(table: LookupTable, where: str = "lookup table") -> None:
    """Refuse a table whose content no designed table can have (one-line error naming ``where`` and the cell).

    Checks what holds for every table, whatever problem it belongs to: designed and fallback outputs
    finite; forces (outputs in N) in [0, :data:`MAX_FORCE_N`]; no regen in the fallback (its outputs
    ``regen_*``: the safe split is friction alone); ``stored_power_w`` finite and ``gap_w`` finite or
    missing (NaN: no certificate); the design axes (``decel_g``, ``speed_kmh``, ``soc``, ``mu``) in their
    units and ranges (:data:`AXIS_UNITS`, :data:`AXIS_RANGES`); ``meta``'s ``kind`` one of
    :data:`TABLE_KINDS` and matching the axes (a grid table has the ``mu`` axis, a robust one not),
    ``architecture`` a name and ``design`` a table. What a table must be for one problem (its design
    digest, the axes of its grid, regen only where a motor is, the force balance) is checked by
    :func:`blendopt.strategies.optimal.check_table`.

    Parameters
    ----------
    table : LookupTable
        The table [-].
    where : str
        The file (or "lookup table") messages start with [-]; a BlendoptError names the first thing wrong.
    """
    for a in table.axes:
        unit = AXIS_UNITS.get(a.name)
        if unit is not None and a.unit != unit:
            raise BlendoptError(f"{where}: axis {a.name}: expected the unit {unit!r}, got {_short(a.unit)}")
        lo, hi = AXIS_RANGES.get(a.name, (-math.inf, math.inf))
        if a.values[0] < lo or a.values[-1] > hi:
            raise BlendoptError(f"{where}: axis {a.name}: expected breakpoints in [{lo:g}, {hi:g}] [{a.unit}], "
                                f"got {a.values[0]:g} .. {a.values[-1]:g}")
    for o in table.outputs:
        if o.name.endswith("_n") and o.unit != "N":
            raise BlendoptError(f"{where}: output {o.name}: expected the unit 'N', got {_short(o.unit)}")
    forces = [i for i, o in enumerate(table.outputs) if o.unit == "N"]
    regen = [i for i, o in enumerate(table.outputs) if o.name.startswith("regen_")]
    for name in ("values", "fallback"):
        arr = getattr(table, name)
        _first_bad(table, where, name, ~np.isfinite(arr), arr, "a finite number")
        if forces:
            f = arr[..., forces]
            bad = np.zeros(arr.shape, bool)
            bad[..., forces] = (f < 0.0) | (f > MAX_FORCE_N)
            _first_bad(table, where, name, bad, arr, f"a force in [0, {MAX_FORCE_N:g}] N")
    if regen:
        bad = np.zeros(table.fallback.shape, bool)
        bad[..., regen] = table.fallback[..., regen] != 0.0
        _first_bad(table, where, "fallback", bad, table.fallback, "0 (the fallback is friction alone, no regen)")
    _first_bad(table, where, "stored_power_w", ~np.isfinite(table.stored_power_w), table.stored_power_w,
               "a finite power [W]")
    _first_bad(table, where, "gap_w", np.isinf(table.gap_w), table.gap_w, "a finite gap [W] (or null: no certificate)")
    meta = table.meta
    if not isinstance(meta, dict):
        raise BlendoptError(f"{where}: meta: expected a table, got {_kind(meta)}")
    if "design" in meta and not isinstance(meta["design"], dict):
        raise BlendoptError(f"{where}: meta.design: expected a table of design options, got {_kind(meta['design'])}")
    if "architecture" in meta and not isinstance(meta["architecture"], str):
        raise BlendoptError(f"{where}: meta.architecture: expected a name, got {_kind(meta['architecture'])}")
    if "kind" in meta:
        kind = meta["kind"]
        if kind not in TABLE_KINDS:
            raise BlendoptError(f"{where}: meta.kind: expected one of {', '.join(TABLE_KINDS)}, got {_short(kind)}")
        if table.axis_names[:1] == ("decel_g",) and (kind == "grid") != ("mu" in table.axis_names):
            raise BlendoptError(f"{where}: meta.kind: a {kind} table has {'a' if kind == 'grid' else 'no'} mu axis, "
                                f"got axes {', '.join(table.axis_names)}")


def _first_bad(table: LookupTable, where: str, name: str, bad: np.ndarray, arr: np.ndarray, expected: str) -> None:
    """Raise naming the first cell where ``bad`` (shape of ``arr``: per cell, or per cell and output)."""
    if not bad.any():
        return
    idx = tuple(int(i) for i in np.argwhere(bad)[0])
    point = ", ".join(f"{a.name}={a.values[i]:g}" for a, i in zip(table.axes, idx, strict=False))
    out = f", output {table.output_names[idx[-1]]}" if len(idx) > len(table.axes) else ""
    raise BlendoptError(f"{where}: {name} at {point}{out}: expected {expected}, got {float(arr[idx])!r}")


def _bounded_int(text: str) -> int:
    """``int(text)`` for JSON's ``parse_int``, refusing more than :data:`MAX_INT_DIGITS` digits."""
    if len(text.lstrip("-")) > MAX_INT_DIGITS:
        raise ValueError(f"an integer of {len(text.lstrip('-'))} digits; expected at most {MAX_INT_DIGITS}")
    return int(text)


def _depth(obj, limit: int) -> int:
    """Nesting depth of a parsed JSON value (stops counting past ``limit``)."""
    stack, deepest = [(obj, 0)], 0
    while stack:
        item, d = stack.pop()
        deepest = max(deepest, d)
        if deepest > limit:
            break
        if isinstance(item, dict):
            stack.extend((v, d + 1) for v in item.values() if isinstance(v, (dict, list)))
        elif isinstance(item, list):
            stack.extend((v, d + 1) for v in item if isinstance(v, (dict, list)))
    return deepest


def _kind(value) -> str:
    """A JSON value's kind in words (messages never echo a whole value)."""
    names = {bool: "a boolean", int: "a number", float: "a number", str: "a string", list: "a list", dict: "an object"}
    scalar = isinstance(value, (str, int, float)) and not isinstance(value, bool)
    return "null" if value is None else names.get(type(value), type(value).__name__) + (f" {_short(value)}" * scalar)


def _short(value, limit: int = 40) -> str:
    text = "null" if value is None else repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _items(doc: dict, key: str) -> list:
    if not isinstance(doc[key], list) or not all(isinstance(v, dict) for v in doc[key]):
        raise BlendoptError(f"{key}: expected a list of objects, got {_kind(doc[key])}")
    return doc[key]


def _text(obj: dict, key: str) -> str:
    if not isinstance(obj[key], str):
        raise BlendoptError(f"{key}: expected a string, got {_kind(obj[key])}")
    return obj[key]


_ARRAYS = ("values", "fallback", "feasible", "status", "gap_w", "stored_power_w")


def _numbers(value, key: str) -> np.ndarray:
    """A float array of a JSON list of numbers (booleans, strings and huge integers refused, not converted)."""
    arr = np.asarray(value)
    if arr.dtype.kind not in "fiu":
        what = "booleans" if arr.dtype.kind == "b" else "strings" if arr.dtype.kind in "US" else "other values"
        raise BlendoptError(f"{key}: expected numbers, got {what}")
    return arr.astype(float)
