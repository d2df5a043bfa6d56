"""The certified optimal :class:`~blendopt.lut.LookupTable` of a problem: axes, pipeline, margins, back-off.

:func:`design_table` puts the pieces together: the axes that follow the
optimum (:mod:`~blendopt.design.axes`), the per-point pipeline at every grid
point (:mod:`~blendopt.design.pipeline`: reduce, certify, fast path, NLP; one
:class:`~blendopt.design.pipeline.PointPipeline`, its CasADi NLP built once and
reused by every batch), the initial margins and the back-off
(:mod:`~blendopt.design.backoff`), the final independent check
(:mod:`~blendopt.design.check`) and, for series tables with a drivability
weight, the smoothing (:mod:`~blendopt.design.smooth`).

Tables: ``kind="grid"`` over (decel_g, speed_kmh, soc, mu); ``kind="robust"``
over (decel_g, speed_kmh, soc), designed at the problem's
``robust_min_mu``: grip enters only as upper bounds on the axle forces, so a
split meeting them at the design minimum meets them on every better road. With
``[design] lateral_g`` a last axis, the lateral acceleration (each axle's
friction ellipse in the design). The deceleration axis is the brakes' braking
rate F/(m g) (:mod:`~blendopt.design.reduce`).

The names this module exported before the split (``design_axes``,
``grid_points``, ``grid_size``, ``check_grid``, ``MAX_CELLS``, ``solve_points``,
``PointSolutions``, ``table_from_solutions``, ``outputs_for``, ``STATUS_*``,
``FADE_SUBINTERVALS``) stay importable from here.
"""

from __future__ import annotations

import numpy as np

from blendopt.design.axes import (  # noqa: F401
    BASE_BYTES,
    BYTES_PER_CELL,
    FADE_SUBINTERVALS,
    MAX_CELLS,
    check_grid,
    design_axes,
    grid_bound,
    grid_lateral_g,
    grid_points,
    grid_size,
)
from blendopt.design.backoff import (
    BATTERY_MARGIN_REL,
    BATTERY_MARGIN_W,
    RULE_MARGIN_N,
    back_off,
    grip_edge_tightening,
    tightening_meta,
)
from blendopt.design.check import check_table
from blendopt.design.pipeline import (  # noqa: F401
    FINAL_SEED,
    STATUS_FAST,
    STATUS_INFEASIBLE,
    PointPipeline,
    PointSolutions,
    merge_solutions,
    outputs_for,
    solve_points,
    table_from_solutions,
)
from blendopt.design.reduce import DesignSpec
from blendopt.lut import LookupTable

# A final check over 1 N sends its points back to the back-off (as the first of further rounds, whose own points
# are drawn from seeds RETRY_SEED_STEP * k + round) at most FINAL_RETRIES times.
FINAL_RETRIES = 3
RETRY_SEED_STEP = 1000


def design_table(problem, architecture: str, kind: str = "grid", *, solver: str = "auto", backoff: bool | None = None,
                 check_points: int | None = None, progress=None, smoothing_w_per_n2: float | None = None,
                 axes: tuple | None = None, blending_jerk_mps3: float | None = None,
                 **spec_overrides) -> LookupTable:
    """Design, certify and check the optimal table of ``problem`` for an architecture.

    Parameters
    ----------
    problem : Problem
        With a ``[design]`` section.
    architecture : {'series', 'parallel'}
    kind : {'grid', 'robust'}
        With a grip axis, or the robust table valid for every grip >= ``robust_min_mu``.
    solver : {'auto', 'nlp'}
        See :func:`solve_points`.
    backoff : bool, optional
        Back the table off where the checker finds violations (default: ``[design] backoff``).
    check_points : int, optional
        Random off-grid points of the checker (default: ``[design] check_points``).
    progress : callable, optional
        ``progress(k)`` as NLP points are solved.
    smoothing_w_per_n2 : float, optional
        Drivability smoothing weight [W/N^2] (series only; 0: none): the certified table's regen
        surfaces are smoothed afterwards by :func:`blendopt.design.smooth.smooth_table`. Default:
        ``[design] drivability_weight_w_per_n2`` for a series table, none for a parallel one.
    blending_jerk_mps3 : float, optional
        Pedal jerk [m/s^3] of the blending-rate limit (series only; 0: none): the friction steps between cells
        are brought within what the brakes build up (:func:`blendopt.design.blending.rate_limit_table`).
        Default: ``[design] blending_jerk_mps3`` for a series table, none for a parallel one.
    axes : tuple of Axis, optional
        The table's axes instead of :func:`design_axes`'s (the compressor's fewer nodes:
        :func:`blendopt.design.compress.compress_table`); the same names and order.
    **spec_overrides
        Fields of :class:`~blendopt.design.reduce.DesignSpec` (``stability_margin``, ``series_fade_cap``...).

    Returns
    -------
    LookupTable
        ``meta`` holds the certification summary, the back-off report and the final check.
    """
    spec = DesignSpec.from_problem(problem, architecture, kind, **spec_overrides)
    d = problem.design
    backoff = d.backoff if backoff is None else backoff
    check_points = d.check_points if check_points is None else check_points
    if smoothing_w_per_n2 is None:
        smoothing_w_per_n2 = d.drivability_weight_w_per_n2 if architecture == "series" else 0.0
    if axes is None:
        axes = design_axes(problem, spec)
    elif [a.name for a in axes] != [a.name for a in design_axes(problem, spec)]:
        raise ValueError(f"design_table: axes {[a.name for a in axes]} are not the design's")
    z, v, s, mu = grid_points(axes, spec)
    lat = grid_lateral_g(axes)
    pipeline = PointPipeline(problem, spec, solver, progress)  # one NLP for every batch below
    sol0 = pipeline.solve(z, v, s, mu, lateral_g=lat)
    pin, edge = grip_edge_tightening(problem, spec, axes, feasible=sol0.feasible)
    idx = np.nonzero(sol0.feasible)[0]
    sol = merge_solutions(sol0, idx, pipeline.solve(z[idx], v[idx], s[idx], mu[idx], pin.take(idx), lat[idx]),
                          key="with_margins")
    feas = sol0.feasible
    total0 = float(sol0.stored_w[feas].sum())
    extra_pin = {"pinned_cells": int(edge.sum()), "rule_margin_n": RULE_MARGIN_N,
                 "battery_margin_rel": BATTERY_MARGIN_REL, "battery_margin_w": BATTERY_MARGIN_W,
                 "stored_power_cost_pct": 100.0 * float((sol0.stored_w - sol.stored_w)[feas].sum()) / total0
                 if total0 > 0 else 0.0}
    extra: dict = {"margins": extra_pin, "backoff_margins": tightening_meta(pin)}
    if backoff:
        sol, tight, report = back_off(problem, spec, axes, sol, check_points, initial=pin, pipeline=pipeline)
        extra["backoff"] = {**report, "final_retries": 0}
        extra["backoff_margins"] = tightening_meta(tight)
    extra["nlp_builds"] = pipeline.nlp_builds
    table = table_from_solutions(problem, spec, axes, sol, extra)
    seed = FINAL_SEED
    final = check_table(problem, table, check_points, seed=seed)
    retries = 0
    while backoff and final.summary()["over_1_n"] and retries < FINAL_RETRIES:
        # the final check's points found what the back-off's rounds missed (a narrow band near grip): they are
        # cured as a further back-off (its first round), and the table is checked again at points of a new seed
        retries += 1
        sol, tight, more = back_off(problem, spec, axes, sol, check_points, initial=tight, pipeline=pipeline,
                                    first_check=final, seed0=RETRY_SEED_STEP * retries)
        prev = extra["backoff"]
        # rounds: the retry's first round cures the final check's points (no fresh check of its own); the
        # stored-power cost adds the retry's (each relative to the table before it: a close upper estimate)
        extra["backoff"] = {**prev, "final_retries": retries, "after": more["after"],
                            "rounds": prev["rounds"] + more["rounds"], "converged": more["converged"],
                            "cells_tightened": more["cells_tightened"],
                            "cells_made_fallback": prev["cells_made_fallback"] + more["cells_made_fallback"],
                            "stored_power_cost_pct": prev["stored_power_cost_pct"] + more["stored_power_cost_pct"],
                            "stored_power_cost_max_w": max(prev["stored_power_cost_max_w"],
                                                           more["stored_power_cost_max_w"])}
        extra["backoff_margins"] = tightening_meta(tight)
        table = table_from_solutions(problem, spec, axes, sol, extra)
        seed = FINAL_SEED + 100 * retries  # (+1, +2: the smoothing's and blending's final checks)
        final = check_table(problem, table, check_points, seed=seed)
    table.meta["check"] = {**final.summary(), "seed": seed, "includes": "every cell, every box centre, random points"}
    table.meta["certification"] = table.certification(spec.gap_tol_w, spec.gap_tol_rel)
    if smoothing_w_per_n2:
        from blendopt.design.smooth import smooth_table

        table = smooth_table(problem, table, smoothing_w_per_n2, check_points)
    if blending_jerk_mps3 is None:
        blending_jerk_mps3 = getattr(d, "blending_jerk_mps3", None) if architecture == "series" else None
    if blending_jerk_mps3:
        from blendopt.design.blending import rate_limit_table

        table = rate_limit_table(problem, table, blending_jerk_mps3, check_points, progress=progress)
    return table
