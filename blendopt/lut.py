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
        for arr in (self.values, self.fallback, self.gap_w, self.stored_power_w):
            h.update(np.ascontiguousarray(arr, dtype="<f8").tobytes())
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
        """A JSON-able dict (values as nested lists in C order, shortest round-trip floats)."""
        doc = self._header()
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
        return json.dumps(self.to_dict(), sort_keys=True, separators=(",", ":")) + "\n"

    @classmethod
    def from_dict(cls, doc: dict, where: str = "lookup table") -> LookupTable:
        """Rebuild a table from :meth:`to_dict` output (errors name ``where`` and the key)."""
        try:
            if doc.get("format") != FORMAT:
                raise BlendoptError(f"{where}: format: expected {FORMAT!r}, got {doc.get('format')!r}")
            axes = tuple(Axis(a["name"], a["unit"], np.asarray(a["values"], float), a.get("safe", "low")) for a in doc["axes"])
            outputs = tuple(Output(o["name"], o["unit"]) for o in doc["outputs"])
            return cls(axes=axes, outputs=outputs, values=np.asarray(doc["values"], float),
                       fallback=np.asarray(doc["fallback"], float), feasible=np.asarray(doc["feasible"], bool),
                       status=np.asarray(doc["status"], dtype=object),
                       gap_w=np.asarray(_none_to_nan(doc["gap_w"]), float),
                       stored_power_w=np.asarray(_none_to_nan(doc["stored_power_w"]), float),
                       meta=dict(doc.get("meta", {})))
        except (KeyError, TypeError, ValueError) as exc:
            raise BlendoptError(f"{where}: not a blendopt lookup table ({type(exc).__name__}: {str(exc)[:80]})") from None

    @classmethod
    def from_json(cls, path: str | Path) -> LookupTable:
        """Read a table written by :meth:`to_json` (a one-line error for a bad file)."""
        p = Path(path)
        name = str(path) if len(str(path)) <= 200 else str(path)[:197] + "..."  # never echo a whole text
        try:
            doc = json.loads(p.read_text(encoding="utf-8"))
        except OSError as exc:
            raise BlendoptError(f"{name}: cannot be read ({exc.strerror})") from None
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise BlendoptError(f"{name}: not a JSON lookup table ({str(exc)[:80]})") from None
        if not isinstance(doc, dict):
            raise BlendoptError(f"{name}: not a JSON lookup table")
        return cls.from_dict(doc, str(path))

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
