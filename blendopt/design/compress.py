"""Compress a designed table to a controller's byte budget, then certify it again (issue 23).

:func:`compress_table` takes a designed :class:`~blendopt.lut.LookupTable` and returns one
whose constant data (:func:`storage_bytes`, what the compact C export holds) fits
``max_bytes``:

1. **Breakpoints where the optimum bends.** Each axis keeps a subset of its nodes, chosen
   greedily: the node whose removal changes the table least (the largest difference, over
   every output and every node of the full table, between the full table and the straight
   line across the gap it would leave along that axis) goes first, until the budget holds.
   Flat stretches lose their nodes, bends, kinks and the feasibility edge keep theirs, on
   each axis separately (not a uniform grid). ``drop_mu`` first removes the grip axis: the
   table becomes the robust one (valid for every grip >= ``[design] robust_min_mu``).
2. **Breakpoints exact in the controller.** The chosen nodes are moved to the nearest
   multiple of 2^-16 (:data:`INPUT_FRAC_BITS`): exact in float32 and in Q16 integers, so a
   controller's breakpoints are the table's own.
3. **Designed again, not interpolated.** The table is designed on the new axes by the
   design's own pipeline (the solvers, the 1 N margins, the back-off rounds against the
   checker between the nodes of the coarse grid), so its cells are certified optima of the
   same problem at those nodes.
4. **Storage type.** float32, or int16/uint16 with per-output scaling: a scale of 2^-e N per
   LSB (the finest power of two that holds the output's largest value; Q-format, so a
   controller without floating point shifts instead of multiplying) and an offset (uint16: 0;
   int16: 32768 LSB, the same resolution). Regen outputs are rounded *down* (rounding can
   only lower regen, never push a motor, battery or fade limit), friction outputs to nearest.
5. **Re-certified.** :func:`blendopt.design.check.check_table` at every cell, every box
   centre and ``check_points`` (default 100,000) random points; wherever a point is over
   1 N, the cells of its box move a quarter of the way to the fallback split (no regen,
   friction on the ideal split) and are rounded again, until no point is over 1 N. A
   compressed table gives up energy, never a rule; if it cannot be certified it is refused.

The values the returned table holds are the stored numbers decoded (``offset + scale * q``,
exact in double); ``meta["storage"]`` holds the dtype, scales and offsets, and
``meta["compression"]`` what was done and what it cost (stored power lost per cell of the
full table, the check). Energy over drive cycles is the simulator's
(:func:`blendopt.sim.compare.table_energy`).
"""

from __future__ import annotations

import math

import numpy as np

from blendopt.errors import BlendoptError
from blendopt.lut import Axis, LookupTable

STORAGE = ("float32", "int16", "uint16")
INPUT_FRAC_BITS = 16  # breakpoints on multiples of 2^-16 (Q16 integers; float32-exact below 256)
CHECK_TOL_N = 1.0  # the design's own threshold: no checker point over 1 N
BLEND_STEP = 0.25  # a violating box's cells move this far towards the fallback per round
MAX_ROUNDS = 12
ERROR_BASIS = "regen_power"  # what node selection measures: 'regen_power' [W] or 'forces' (every output [N])
REFINE_ROUNDS = 4  # designs on refined axes where the checker finds a straight line across removed nodes
REFINE_AXES = ("decel_g", "speed_kmh")  # the axes along which the rules bend (the ideal curve, aero)
COMPRESS_SEED = 23


def storage_bytes(shape, n_out: int, dtype: str, fallback_shape, stored_out: int | None = None,
                  stored_fallback: int | None = None) -> int:
    """Bytes of constant data of a compressed table in the compact C export [byte].

    Breakpoints and safe ends at 4 bytes (float32 or Q16 int32); the designed table
    (``prod(shape) x stored_out``: the outputs that are not zero everywhere) and the
    fallback on its own grid (``prod(fallback_shape) x stored_fallback``: the fallback
    depends on neither SoC nor grip, and its regen is zero) at the storage type's size; for
    integer storage a scale and an offset for each of the ``n_out`` outputs (4 bytes each).
    :func:`blendopt.export.c_compact.c_compact_sources` writes exactly these arrays.
    """
    if dtype not in STORAGE:
        raise BlendoptError(f"--dtype: expected one of {', '.join(STORAGE)}, got {dtype!r}")
    n_v = n_out if stored_out is None else stored_out
    n_fb = n_out if stored_fallback is None else stored_fallback
    item = 4 if dtype == "float32" else 2
    cells, fb = int(np.prod(shape)), int(np.prod(fallback_shape))
    scaling = 0 if dtype == "float32" else 8 * n_out
    return 4 * (int(sum(shape)) + len(shape)) + item * (n_v * cells + n_fb * fb) + scaling


def table_storage_bytes(table: LookupTable, dtype: str) -> int:
    """:func:`storage_bytes` of a table as it stands (its axes, its non-zero outputs, its fallback)."""
    sizes = list(table.shape)
    varies = fallback_axes(table)
    return storage_bytes(sizes, len(table.outputs), dtype, [n for n, v in zip(sizes, varies, strict=True) if v],
                         len(nonzero_outputs(table)), len(nonzero_outputs(table, "fallback")))


def nonzero_outputs(table: LookupTable, which: str = "values") -> list[int]:
    """Indices of the outputs that are not zero at every cell (the others are not stored)."""
    data = getattr(table, which)
    return [i for i in range(data.shape[-1]) if np.any(data[..., i] != 0)]


def fallback_axes(table: LookupTable) -> tuple[bool, ...]:
    """For each axis, whether the fallback varies along it (it is stored only along those)."""
    fb = table.fallback
    return tuple(bool(not np.array_equal(fb, np.take(fb, [0], axis=k).repeat(fb.shape[k], axis=k)))
                 for k in range(len(table.axes)))


def snap(values, bits: int = INPUT_FRAC_BITS) -> np.ndarray:
    """Breakpoints moved to the nearest multiple of 2^-bits, duplicates dropped (increasing)."""
    q = np.unique(np.round(np.asarray(values, float) * 2.0 ** bits))
    return q / 2.0 ** bits


# ---------------------------------------------------------------------------
# 1. breakpoint selection
# ---------------------------------------------------------------------------


def _slab_error(data: np.ndarray, x: np.ndarray, p: int, q: int) -> float:
    """Sum of |data - straight line between nodes p and q| over the nodes strictly between them.

    ``data`` has the axis first (shape (n, ...)); ``x`` the axis' breakpoints. A sum (the
    error's integral over the table's nodes), not a maximum: the jump at the edge of the
    feasible region cannot be interpolated by any node, and a maximum would keep every
    node beside it at the cost of the smooth regions.
    """
    if q - p < 2:
        return 0.0
    t = ((x[p + 1:q] - x[p]) / (x[q] - x[p])).reshape(-1, *([1] * (data.ndim - 1)))
    line = data[p] * (1.0 - t) + data[q] * t
    return float(np.sum(np.abs(data[p + 1:q] - line)))


def switch_nodes(problem, table: LookupTable) -> list[np.ndarray]:
    """Per axis, the indices of the nodes the design put where a rule switches (kept always).

    The design puts on its axes, besides the ``[design]`` grid, R13H's kinks and jump pairs on the
    braking-rate axis (the stability range's lower end only on an older flat-road axis), each motor's regen
    cut-off, fade start, constant-power corner and speed-limit pair, and the battery's charge-limit kinks
    (:func:`blendopt.design.axes.switch_points`); a straight line across one of them would cut a corner of a
    rule, and dropping one node of a pair spreads a jump over a whole interval. Found as the nodes within
    1e-9 of those points (the fade band's subdivisions are left to the selection).
    """
    from blendopt.design.axes import switch_points

    rate = (table.meta.get("design") or {}).get("decel_basis") == "brake_rate"
    points = switch_points(problem, brake_rate=rate)
    out = []
    for a in table.axes:
        want = np.asarray(points.get(a.name, []), float)
        hit = [i for i, x in enumerate(a.values) if want.size and np.min(np.abs(want - x)) <= 1e-9 * max(1.0, abs(x))]
        out.append(np.asarray(hit, int))
    return out


def select_nodes(table: LookupTable, fits, min_nodes: int = 2, keep=None, max_gap=None) -> list[np.ndarray]:
    """Indices of the nodes each axis keeps (see the module docstring, step 1).

    ``fits(sizes)`` says whether a grid of those sizes meets the budget; ``keep`` (one index
    array per axis) are nodes never removed (:func:`switch_nodes`). The error is measured on
    every output: the regen (what the battery receives) and the friction (whose split near
    grip follows the ideal curve, quadratic in the deceleration). Returns one sorted index array per axis;
    raises when even ``min_nodes`` per axis (plus ``keep``) does not fit. ``max_gap`` (per axis ``None`` or
    ``(lo, hi, gap)``): no removal leaves two neighbours more than ``gap`` apart where their interval meets
    [lo, hi] (:func:`ideal_split_max_gap_g`); those nodes count as kept in the least-size check.
    """
    if ERROR_BASIS == "regen_power" and "speed_kmh" in table.axis_names and any(_is_regen(o.name) for o in table.outputs):
        # regen force x speed: the power a straight line gives away (what the battery misses); the friction's
        # curvature is the rules' business (the spacing limit and the checker's put-back)
        cols = [i for i, o in enumerate(table.outputs) if _is_regen(o.name)]
        k = table.axis_names.index("speed_kmh")
        shape = [1] * len(table.axes) + [1]
        shape[k] = -1
        data = np.asarray(table.values, float)[..., cols] * (table.axes[k].values / 3.6).reshape(shape)
    else:
        data = np.asarray(table.values, float)
    fixed = [set(int(i) for i in k) for k in (keep or [[] for _ in table.axes])]
    moved = [np.moveaxis(data, k, 0) for k in range(len(table.axes))]
    xs = [a.values for a in table.axes]
    kept = [list(range(a.values.size)) for a in table.axes]
    least = [min(a.values.size, max(min_nodes, len(f | {0, a.values.size - 1}))) for a, f in zip(table.axes, fixed,
                                                                                               strict=True)]
    max_gap = list(max_gap) if max_gap is not None else [None] * len(table.axes)
    for k, mg in enumerate(max_gap):  # the nodes a spacing limit needs at the least
        if mg is not None:
            least[k] = max(least[k], len(_spaced(xs[k], fixed[k] | {0, xs[k].size - 1}, *mg)))
    if not fits(least):
        raise BlendoptError(f"--max-bytes: even {' x '.join(map(str, least))} nodes (the axis ends, the rules' "
                            "switch points and the nodes the checker needed) do not fit; expected a larger budget "
                            "(or --drop-axis mu)")
    cost = {}

    def refresh(k: int, pos: int) -> None:
        if 0 < pos < len(kept[k]) - 1:
            cost[(k, kept[k][pos])] = _slab_error(moved[k], xs[k], kept[k][pos - 1], kept[k][pos + 1])

    for k in range(len(kept)):
        for pos in range(1, len(kept[k]) - 1):
            refresh(k, pos)
    while not fits([len(n) for n in kept]):
        candidates = [(c, -len(kept[k]), k, j) for (k, j), c in cost.items()
                      if len(kept[k]) > min_nodes and j not in fixed[k] and _gap_ok(xs[k], kept[k], j, max_gap[k])]
        if not candidates:  # pragma: no cover - fits(min_nodes) was checked above
            raise BlendoptError("--max-bytes: no node left to remove")
        _, _, k, j = min(candidates)
        pos = kept[k].index(j)
        kept[k].pop(pos)
        del cost[(k, j)]
        refresh(k, pos - 1)
        refresh(k, pos)
    return [np.asarray(n) for n in kept]


def _gap_ok(x, kept: list, j: int, mg) -> bool:
    """Whether removing node ``j`` keeps its neighbours within the spacing limit ``mg`` = (lo, hi, gap)."""
    if mg is None:
        return True
    lo, hi, gap = mg
    pos = kept.index(j)
    a, b = x[kept[pos - 1]], x[kept[pos + 1]]
    return b - a <= gap or b <= lo or a >= hi


def _spaced(x, fixed: set, lo: float, hi: float, gap: float) -> list[int]:
    """Fewest nodes of ``x`` (sorted) including ``fixed`` with no gap over ``gap`` where an interval meets
    [lo, hi]: from each kept node, the farthest node the next interval may reach (an interval wholly below ``lo``
    or above ``hi`` is free), the classic greedy cover, which is optimal for intervals on a line."""
    chosen = set(fixed) | {0, x.size - 1}

    def ok(a: int, b: int) -> bool:
        return x[b] - x[a] <= gap or x[b] <= lo or x[a] >= hi

    i = 0
    while i < x.size - 1:
        nxt = min(f for f in chosen if f > i)
        if ok(i, nxt):
            i = nxt
            continue
        far = max((m for m in range(i + 1, nxt) if ok(i, m)), default=i + 1)
        chosen.add(far)
        i = far
    return sorted(chosen)


def ideal_split_max_gap_g(problem, tol_n: float) -> float:
    """Largest deceleration step [g] over which a straight line stays within ``tol_n`` of the ideal split.

    The ideal front force on a flat road, F1 = m g z (l_r + h z) / L, is quadratic in z, F1'' = 2 m g h / L; a
    straight line between nodes dz apart misses it by at most F1'' dz^2 / 8 = m g h dz^2 / (4 L). Where a cell's
    neighbour is beyond grip the table holds the ideal split (the fallback), and a point just inside grip between
    them has no margin for that miss: the checker finds it (front or rear grip by a few newtons on a 0.095 g
    step of the urban car). So on [lowest grip, top of the axis] the deceleration nodes stay within
    dz = sqrt(4 L tol / (m g h)) of each other (the design load state's, which the table and its checker use).
    """
    from blendopt.physics.vehicle import VehicleModel

    model = VehicleModel.from_problem(problem)
    return float(np.sqrt(4.0 * model.l_m * tol_n / (model.mass_kg * model.g * model.h_m)))


# ---------------------------------------------------------------------------
# 3-5. design on the new axes, store, certify
# ---------------------------------------------------------------------------


def _design_on(problem, architecture: str, kind: str, axes, check_points: int, progress=None):
    """:func:`blendopt.design.grid.design_table` on given axes (no smoothing): the same pipeline, margins,
    edge bands and back-off as a full design, so a compressed table is designed, not interpolated."""
    from blendopt.design.grid import design_table
    from blendopt.design.reduce import DesignSpec

    spec = DesignSpec.from_problem(problem, architecture, kind)
    table = design_table(problem, architecture, kind, check_points=check_points, progress=progress,
                         smoothing_w_per_n2=0.0, blending_jerk_mps3=0.0, axes=axes)
    return table, spec


def _is_regen(name: str) -> bool:
    return name.startswith("regen")


def storage_scales(table: LookupTable, dtype: str) -> tuple[list[float], list[float]]:
    """(scale [unit/LSB], offset [unit]) per output for integer storage: scale a power of two."""
    scales, offsets = [], []
    for i, o in enumerate(table.outputs):
        both = np.concatenate([table.values[..., i].ravel(), table.fallback[..., i].ravel()])
        if both.min() < 0:
            raise BlendoptError(f"compress: output {o.name}: negative values ({both.min():g}); expected forces >= 0")
        top = float(both.max())
        e = math.floor(math.log2(65535.0 / top)) if top > 0 else 0
        scale = 2.0 ** -e
        scales.append(scale)
        offsets.append(0.0 if dtype == "uint16" else 32768.0 * scale)
    return scales, offsets


def quantize(values: np.ndarray, outputs, dtype: str, scales=None, offsets=None) -> np.ndarray:
    """The stored numbers decoded: regen outputs rounded down, the others to nearest (see step 4)."""
    out = np.array(values, float, copy=True)
    for i, o in enumerate(outputs):
        col = out[..., i]
        if dtype == "float32":
            f = col.astype(np.float32)
            if _is_regen(o.name):
                f = np.where(f.astype(float) > col, np.nextafter(f, np.float32(-np.inf)), f)
            out[..., i] = f.astype(float)
        else:
            lo, hi = (-32768, 32767) if dtype == "int16" else (0, 65535)
            q = (col - offsets[i]) / scales[i]
            q = np.floor(q + 1e-9) if _is_regen(o.name) else np.round(q)
            out[..., i] = offsets[i] + scales[i] * np.clip(q, lo, hi)
    return out


def stored_integers(table: LookupTable, which: str = "values") -> np.ndarray:
    """The integers an int16/uint16 table stores, ``(value - offset) / scale`` (exact), per output."""
    st = table.meta.get("storage") or {}
    if st.get("dtype") not in ("int16", "uint16"):
        raise BlendoptError("compress: not an integer-storage table (meta.storage.dtype int16 or uint16)")
    data = getattr(table, which)
    q = (data - np.asarray(st["offset"], float)) / np.asarray(st["scale"], float)
    if not np.array_equal(q, np.round(q)):
        raise BlendoptError("compress: the table's values are not offset + scale x integer")
    return np.round(q).astype(np.int64)


def _box_corners(axes, points: np.ndarray) -> np.ndarray:
    """Flat C-order indices of the 2^d cells around each point (clamped to the grid)."""
    idx = []
    for k, a in enumerate(axes):
        i = np.clip(np.searchsorted(a.values, points[:, k], side="right") - 1, 0, a.values.size - 2)
        idx.append(i)
    shape = tuple(a.values.size for a in axes)
    out = []
    for corner in range(1 << len(axes)):
        out.append(np.ravel_multi_index(tuple(idx[k] + ((corner >> k) & 1) for k in range(len(axes))), shape))
    return np.unique(np.concatenate(out))


def _nodes_between(source: LookupTable, kept, points: np.ndarray) -> list[np.ndarray]:
    """Per axis, the removed source nodes to put back: on the decel and speed axes, for every
    point, the removed node nearest to it between the two kept nodes around it."""
    out = []
    for k, a in enumerate(source.axes):
        if a.name not in REFINE_AXES:
            out.append(np.zeros(0, int))
            continue
        kv = a.values[kept[k]]
        x = points[:, k]
        hi = np.clip(np.searchsorted(kv, x, side="right"), 1, kv.size - 1)
        add = set()
        for xi, h in zip(x.tolist(), hi.tolist(), strict=True):
            p, q = kept[k][h - 1], kept[k][h]
            if q - p >= 2:
                inner = np.arange(p + 1, q)
                add.add(int(inner[np.argmin(np.abs(a.values[inner] - xi))]))
        out.append(np.asarray(sorted(add), int))
    return out


def _point_matrix(res, table) -> np.ndarray:
    cols = [res.decel_g, res.speed_mps * 3.6, res.soc] + ([res.mu] if "mu" in table.axis_names else [])
    return np.stack(cols, axis=1)


def _with_values(table: LookupTable, values, fallback, stored, gap, meta) -> LookupTable:
    return LookupTable(axes=table.axes, outputs=table.outputs, values=values, fallback=fallback,
                       feasible=table.feasible, status=table.status, gap_w=gap, stored_power_w=stored, meta=meta)


def compress_table(problem, table: LookupTable, max_bytes: int, dtype: str = "float32", drop_mu: bool = False,
                   check_points: int = 100_000, progress=None) -> LookupTable:
    """The table fitting ``max_bytes`` of constant data, designed again and re-certified.

    Parameters
    ----------
    problem : Problem
        The problem the table was designed for (its design digest must match).
    table : LookupTable
        A designed table (``blendopt design``'s ``lut.json``).
    max_bytes : int
        Budget of constant data [byte] (:func:`storage_bytes`).
    dtype : {'float32', 'int16', 'uint16'}
        Storage type of the outputs.
    drop_mu : bool
        Remove the grip axis (the robust form, valid for every grip >= ``robust_min_mu``).
    check_points : int
        Random off-grid points of the final checks (and of the design's back-off rounds).
    progress : callable, optional
        ``progress(k)`` as points are solved.

    Returns
    -------
    LookupTable
        ``meta["storage"]`` (dtype, per-output scale [N/LSB] and offset [N]) and
        ``meta["compression"]`` (budget, bytes, nodes, the check, the stored power given up).

    Raises
    ------
    BlendoptError
        A table of another problem, a budget too small for two nodes per axis, or a table
        that no back-off could certify.
    """
    from blendopt.design.certify import table_stored_power_w
    from blendopt.design.check import check_table

    storage_bytes((2,), 1, dtype, (2,))  # validates dtype
    if not isinstance(max_bytes, int) or max_bytes <= 0:
        raise BlendoptError(f"--max-bytes: expected a positive whole number of bytes, got {max_bytes!r}")
    if not isinstance(check_points, int) or check_points < 0:
        raise BlendoptError(f"--check-points: expected a whole number >= 0, got {check_points!r}")
    meta = table.meta
    if meta.get("design_digest") != problem.design_digest:
        raise BlendoptError(f"compress: the table was designed for {meta.get('problem')!r} (design digest "
                            f"{str(meta.get('design_digest'))[:12]}), not {problem.name!r} ({problem.design_digest[:12]})")
    architecture = meta.get("architecture")
    kind = "robust" if (drop_mu or meta.get("kind") == "robust") else "grid"
    source = table
    if drop_mu and "mu" in table.axis_names:
        source = _robust_slice(problem, table)
    n_v, n_fb = len(nonzero_outputs(source)), len(nonzero_outputs(source, "fallback"))
    varies = fallback_axes(source)

    def fits(sizes) -> bool:
        fb = [n for n, v in zip(sizes, varies, strict=True) if v]
        return storage_bytes(sizes, len(source.outputs), dtype, fb, n_v, n_fb) <= max_bytes

    keep = switch_nodes(problem, source)
    d = problem.design
    # half the checker's tolerance: the straight line's miss of the ideal split where grip leaves no margin, on
    # the grip a table holds (a grid table: every grip between its nodes; a robust one: its design grip, the one
    # it is certified at)
    top = float(source.axes[0].values[-1])
    edge = (float(min(d.mu)), min(float(max(d.mu)), top)) if kind == "grid" else (float(d.robust_min_mu),) * 2
    spacing = [(*edge, ideal_split_max_gap_g(problem, 0.5 * CHECK_TOL_N))] + [None] * (len(source.axes) - 1)
    refine = []
    kept = select_nodes(source, fits, keep=keep, max_gap=spacing)
    for _ in range(REFINE_ROUNDS + 1):
        axes = tuple(Axis(a.name, a.unit, snap(a.values[k]), a.safe) for a, k in zip(source.axes, kept, strict=True))
        designed, spec = _design_on(problem, architecture, kind, axes, check_points, progress)
        res = check_table(problem, designed, check_points, seed=COMPRESS_SEED)
        over = res.worst_n > CHECK_TOL_N
        refine.append({"nodes": [int(a.values.size) for a in axes], "over_1_n": int(over.sum()),
                       "worst_n": float(res.worst_n.max(initial=0.0))})
        if not over.any():
            break
        added = _nodes_between(source, kept, _point_matrix(res, designed)[over])
        if not any(len(a) for a in added):
            break
        wider_kept = None
        # the nodes the checker asks for on every axis, else on the deceleration axis alone (where the rules'
        # edges and the ideal split's curvature are)
        for ask in (added, [added[0]] + [np.zeros(0, int)] * (len(added) - 1)):
            if not any(len(a) for a in ask):
                continue
            wider = [np.union1d(k, a).astype(int) for k, a in zip(keep, ask, strict=True)]
            try:
                trial = select_nodes(source, fits, keep=wider, max_gap=spacing)
            except BlendoptError:
                continue
            if all(len(w) >= len(k) for w, k in zip(trial, kept, strict=True)):
                wider_kept = trial
                break
        if wider_kept is None:
            # the nodes the checker asks for do not fit the budget without taking nodes from another axis (which
            # only moves the violations there): keep this design and let the back-off below move the violating
            # boxes toward the fallback (energy given up, never a rule)
            refine[-1]["nodes_not_added"] = "over the budget: the back-off takes the rest"
            break
        keep, kept = wider, wider_kept
    bound = designed.stored_power_w + designed.gap_w
    scales = offsets = None
    if dtype != "float32":
        scales, offsets = storage_scales(designed, dtype)
    storage = {"dtype": dtype, "scale": scales, "offset": offsets, "input_frac_bits": INPUT_FRAC_BITS}
    blend = np.zeros(designed.feasible.size)
    grids = np.meshgrid(*(a.values for a in axes), indexing="ij")
    v_mps = grids[1].ravel() / 3.6
    soc = grids[2].ravel()
    rounds = []
    for _ in range(MAX_ROUNDS + 1):
        lam = blend.reshape(*designed.feasible.shape, 1)
        vals = quantize((1 - lam) * designed.values + lam * designed.fallback, designed.outputs, dtype, scales, offsets)
        fb = quantize(designed.fallback, designed.outputs, dtype, scales, offsets)
        rf = vals[..., designed.output_index("regen_front_n")].ravel()
        rr = vals[..., designed.output_index("regen_rear_n")].ravel()
        stored = np.where(designed.feasible.ravel(), table_stored_power_w(problem, rf, rr, v_mps, soc), 0.0)
        stored = stored.reshape(designed.feasible.shape)
        new_meta = dict(designed.meta, storage=storage)
        candidate = _with_values(designed, vals, fb, stored, bound - stored, new_meta)
        res = check_table(problem, candidate, check_points, seed=COMPRESS_SEED)
        over = res.worst_n > CHECK_TOL_N
        rounds.append({"over_1_n": int(over.sum()), "worst_n": float(res.worst_n.max(initial=0.0))})
        if not over.any():
            break
        cells = _box_corners(axes, _point_matrix(res, candidate)[over])
        blend[cells] = np.minimum(blend[cells] + BLEND_STEP, 1.0)
    else:
        raise BlendoptError(f"compress: {rounds[-1]['over_1_n']} checker points still over 1 N after {MAX_ROUNDS} "
                            f"rounds of back-off (worst {rounds[-1]['worst_n']:.3g} N); expected a larger budget")
    summary = res.summary()
    nbytes = table_storage_bytes(candidate, dtype)
    if nbytes > max_bytes:  # a designed output non-zero where the source's was zero (never seen)
        raise BlendoptError(f"compress: the table needs {nbytes} bytes, over --max-bytes {max_bytes}")
    candidate.meta["check"] = {**summary, "seed": COMPRESS_SEED, "includes": "every cell, every box centre, random points"}
    candidate.meta["certification"] = candidate.certification(spec.gap_tol_w, spec.gap_tol_rel)
    candidate.meta["compression"] = {
        "source_table_digest": table.digest(), "source_shape": list(table.shape), "max_bytes": max_bytes,
        "const_bytes": nbytes, "dtype": dtype, "dropped_axes": ["mu"] if (drop_mu and "mu" in table.axis_names) else [],
        "nodes": {a.name: int(a.values.size) for a in axes}, "fallback_axes": [a.name for a, v in zip(axes, varies,
                                                                                                       strict=True) if v],
        "refine_rounds": refine, "backoff_rounds": rounds, "cells_moved_to_fallback": int((blend > 0).sum()),
        "stored_power_loss": stored_power_loss(problem, table, candidate),
    }
    return candidate


def _robust_slice(problem, table: LookupTable) -> LookupTable:
    """The grid table's slice at the grip node nearest ``robust_min_mu`` (for choosing nodes only)."""
    k = table.axis_names.index("mu")
    mu = table.axes[k].values
    j = int(np.argmin(np.abs(mu - problem.design.robust_min_mu)))
    axes = tuple(a for i, a in enumerate(table.axes) if i != k)
    take = {n: np.take(getattr(table, n), j, axis=k) for n in ("values", "fallback", "feasible", "status", "gap_w",
                                                                 "stored_power_w")}
    return LookupTable(axes=axes, outputs=table.outputs, meta=dict(table.meta), **take)


def stored_power_loss(problem, full: LookupTable, small: LookupTable) -> dict:
    """Stored power the small table gives up at the full table's feasible cells [W].

    The small table is evaluated at every node of the full one (regen capped at the demand,
    as the strategy does); the stored power is the simulator's power model's.
    """
    from blendopt.design.certify import table_stored_power_w
    from blendopt.physics.vehicle import VehicleModel

    grids = np.meshgrid(*(a.values for a in full.axes), indexing="ij")
    names = full.axis_names
    pts = np.stack([grids[names.index(n)].ravel() for n in small.axis_names], axis=1)
    feas = full.feasible.ravel()
    z, v = pts[:, 0], pts[:, 1] / 3.6
    demand = VehicleModel.from_problem(problem).brake_force_demand_n(z, v)
    out = small.evaluate(pts)
    rf = np.maximum(out[:, small.output_index("regen_front_n")], 0.0)
    rr = np.maximum(out[:, small.output_index("regen_rear_n")], 0.0)
    scale = np.where(rf + rr > demand, demand / np.where(rf + rr > 0, rf + rr, 1.0), 1.0)
    got = table_stored_power_w(problem, rf * scale, rr * scale, v, pts[:, 2])
    ref = full.stored_power_w.ravel()
    loss = np.where(feas, ref - got, 0.0)
    total = float(ref[feas].sum())
    return {"cells": int(feas.sum()), "mean_w": float(loss[feas].mean()) if feas.any() else 0.0,
            "max_w": float(loss[feas].max(initial=0.0)), "min_w": float(loss[feas].min(initial=0.0)),
            "total_pct": 100.0 * float(loss[feas].sum()) / total if total > 0 else 0.0}
