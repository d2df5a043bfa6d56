"""The design's per-point pipeline and the table it fills (one module the grid, the back-off and smoothing use).

Per point: reduce to bounds (:mod:`~blendopt.design.reduce`), certify
(:mod:`~blendopt.design.certify`: an upper bound on stored power and the best
point of its search), take the fast path where its premise is proved
(:mod:`~blendopt.design.fast`), solve the NLP (:mod:`~blendopt.design.nlp`)
from the search's best point everywhere else, keeping the better of the two
and IPOPT's return status; then the friction split of the secondary
objective, the stored power through the simulator's power model, and the gap
to the certificate. Infeasible points (demand above grip, or no split meeting
every rule) keep the safe fallback: no regen, friction on the ideal split.

:class:`PointPipeline` holds one problem and spec and builds the CasADi NLP
once, on first need, for every batch of points the design solves (the first
pass, the grip-edge margins, each back-off round), as do-mpc's optimizer
builds ``nlpsol`` once.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from blendopt._version import __version__
from blendopt.design.axes import grid_points
from blendopt.design.certify import TIE_REL, axle_units, certify_points, table_stored_power_w
from blendopt.design.fast import fast_path, friction_split
from blendopt.design.reduce import (
    DesignSpec,
    Reduced,
    Tightening,
    ideal_fallback_n,
    reduce_points,
    stored_power_w,
    unit_infos,
)
from blendopt.lut import FORCE_OUTPUTS, LookupTable, Output

STATUS_FAST = "fast_path"
STATUS_INFEASIBLE = "infeasible"
FINAL_SEED = 1_000_003  # the final check draws points the back-off never saw


@dataclass(frozen=True, slots=True, eq=False)
class PointSolutions:
    """Designed forces and their certificate at N points.

    ``forces_n`` (4, N) in :data:`blendopt.lut.FORCE_OUTPUTS` order, ``regen_unit_n`` (U, N),
    ``stored_w`` the stored power of the forces [W], ``upper_w`` the certificate's bound [W]
    (NaN without one), ``gap_w`` = upper - stored, ``status`` per point.
    """

    forces_n: np.ndarray
    regen_unit_n: np.ndarray
    stored_w: np.ndarray
    upper_w: np.ndarray
    gap_w: np.ndarray
    feasible: np.ndarray
    status: np.ndarray
    counts: dict = field(default_factory=dict)


class PointPipeline:
    """The per-point pipeline of one problem and spec, its NLP built once and reused.

    Parameters
    ----------
    problem : Problem
    spec : DesignSpec
    solver : {'auto', 'nlp'}
        ``auto``: the fast path where its premise holds, the NLP elsewhere;
        ``nlp``: the NLP at every feasible point (from the search's best point).
    progress : callable, optional
        ``progress(k)`` after every k NLP solves (a progress bar's update).
    nlp : PointNLP, optional
        A built NLP to use (built on first need otherwise).
    """

    def __init__(self, problem, spec: DesignSpec, solver: str = "auto", progress=None, nlp=None):
        self.problem = problem
        self.spec = spec
        self.solver = solver
        self.progress = progress
        self._nlp = nlp
        self.nlp_builds = 0

    @property
    def nlp(self):
        """The NLP (built on first access, once)."""
        if self._nlp is None:
            from blendopt.design.nlp import PointNLP

            self._nlp = PointNLP(self.problem, self.spec)
            self.nlp_builds += 1
        return self._nlp

    def solve(self, decel_g, speed_mps, soc, mu, tightening: Tightening | None = None, lateral_g=0.0
              ) -> PointSolutions:
        """The pipeline at points (see the module docstring).

        Parameters
        ----------
        decel_g, speed_mps, soc, mu : array_like
            Points [g, m/s, -, -] (``decel_g``: the spec's deceleration input).
        tightening : Tightening, optional
            Back-off margins.
        lateral_g : array_like
            Lateral acceleration [g] (a table with a lateral axis).
        """
        problem, spec = self.problem, self.spec
        red = reduce_points(problem, spec, decel_g, speed_mps, soc, mu, tightening, lateral_g)
        n = red.size
        infos = unit_infos(problem)
        cert = certify_points(problem, red)
        fp = fast_path(problem, red, cert)
        feasible = cert.feasible if cert.supported else fp.feasible
        regen = np.where(feasible[None, :], fp.regen_n, 0.0) if infos else np.zeros((0, n))
        status = np.full(n, STATUS_FAST, dtype=object)
        use_nlp = feasible & (~fp.applies if self.solver == "auto" else np.ones(n, bool))
        if red.clash_pinned is not None and cert.supported:
            # a front force pinned between clashing margins (reduce_points): the margins leave the NLP no point;
            # the fast path's or the search's point (feasible at the pinned force) stands
            use_nlp &= ~red.clash_pinned
        if not infos:
            use_nlp[:] = False
        counts = {"fast_path": int((feasible & ~use_nlp).sum()), "nlp": int(use_nlp.sum()), "nlp_kept_search": 0,
                  "infeasible": int((~feasible).sum())}
        stage2 = {}
        if np.any(use_nlp):
            lat = np.broadcast_to(np.asarray(lateral_g, float), (n,)) if np.ndim(lateral_g) else np.full(n, lateral_g)
            regen, status, stage2, kept = _nlp_points(problem, spec, red, cert, regen, status, np.nonzero(use_nlp)[0],
                                                      tightening, self.nlp, self.progress, lat)
            counts["nlp_kept_search"] = kept
        ff, fr, rf, rr = friction_split(red, problem, regen)
        for i, x in stage2.items():  # the NLP's own lexicographic second stage
            ff[i], fr[i] = x[0], x[1]
        fb_f, fb_r = ideal_fallback_n(problem, red.decel_g, red.speed_mps, spec)
        ff = np.where(feasible, ff, fb_f)
        fr = np.where(feasible, fr, fb_r)
        rf = np.where(feasible, rf, 0.0)
        rr = np.where(feasible, rr, 0.0)
        status = np.where(feasible, status, STATUS_INFEASIBLE)
        stored = np.where(feasible, table_stored_power_w(problem, rf, rr, red.speed_mps, red.soc), 0.0)
        upper = np.where(feasible, cert.upper_w, np.nan)
        gap = upper - stored
        forces = np.stack([rf, rr, ff, fr])
        return PointSolutions(forces, np.where(feasible[None, :], regen, 0.0), stored, upper, gap, feasible, status,
                              counts)


def solve_points(problem, spec: DesignSpec, decel_g, speed_mps, soc, mu, tightening: Tightening | None = None,
                 solver: str = "auto", nlp=None, progress=None, lateral_g=0.0) -> PointSolutions:
    """The design pipeline at points, once (:meth:`PointPipeline.solve`; ``nlp`` a built NLP to reuse).

    Parameters
    ----------
    problem : Problem
    spec : DesignSpec
    decel_g, speed_mps, soc, mu : array_like
        Points [g, m/s, -, -].
    tightening : Tightening, optional
        Back-off margins.
    solver : {'auto', 'nlp'}
    nlp : PointNLP or PointPipeline, optional
        A built NLP (or a pipeline whose NLP) to reuse.
    progress : callable, optional
        ``progress(k)`` after every k NLP solves.
    lateral_g : array_like
        Lateral acceleration [g].
    """
    if isinstance(nlp, PointPipeline):
        nlp = nlp.nlp if nlp._nlp is not None else None
    return PointPipeline(problem, spec, solver, progress, nlp).solve(decel_g, speed_mps, soc, mu, tightening,
                                                                     lateral_g)


def _nlp_points(problem, spec, red: Reduced, cert, regen, status, idx, tightening, nlp, progress, lateral_g):
    """NLP at points ``idx``: stage 1 from the search's point (the better of the two kept), then stage 2."""
    regen = regen.copy()
    status = status.copy()
    stage2: dict[int, np.ndarray] = {}
    kept = 0
    nu = len(nlp.units)
    lam = (None, None)
    for count, i in enumerate(idx):
        t = tightening
        p = nlp.params(red.decel_g[i], red.speed_mps[i], red.soc[i], red.mu[i],
                       0.0 if t is None else t.lo_n[i], 0.0 if t is None else t.hi_n[i],
                       None if t is None else t.cap_n[:, i], 0.0 if t is None else t.battery_w[i], lateral_g[i])
        search = cert.regen_n[:, i]
        rest = max(red.demand_n[i] - search.sum(), 0.0)
        x0 = np.concatenate([[red.front_share * rest, (1 - red.front_share) * rest], search])
        sol = nlp.solve(p, x0, *lam)
        lam = (sol.lam_x, sol.lam_g) if sol.success else (None, None)
        s_search = float(stored_power_w(problem.battery, red.soc[i], cert.bus_w[i])) if cert.supported else -np.inf
        ok = sol.success and nlp.violation_n(p, sol.x_n) <= 1e-4
        # the search's point unless the NLP stores more beyond a tie (TIE_REL: two allocations that store
        # the same keep the search's, whose ties go to the front the same way at every node)
        # (no search where the certificate does not support the car: s_search is -inf, the NLP's point is taken)
        beyond_tie = s_search + TIE_REL * abs(s_search) if np.isfinite(s_search) else s_search
        best_x = sol.x_n if ok and sol.stored_w > beyond_tie else x0
        if best_x is x0:
            kept += 1
        best_s = nlp.evaluate(p, best_x)["stored_w"]
        regen[:, i] = best_x[2:2 + nu]
        status[i] = sol.status
        tol2 = max(1e-3, 1e-7 * abs(best_s))
        if spec.architecture == "series" and best_s > 0:
            s2 = nlp.solve_stage2(p, best_x, best_s - tol2)
            if s2.success and nlp.violation_n(p, s2.x_n) <= 1e-4 and s2.stored_w >= best_s - 2 * tol2:
                regen[:, i] = s2.x_n[2:2 + nu]
                stage2[int(i)] = s2.x_n[:2]
        if progress is not None and (count + 1) % 50 == 0:
            progress(50)
    if progress is not None and len(idx) % 50:
        progress(len(idx) % 50)
    return regen, status, stage2, kept


def merge_solutions(sol: PointSolutions, idx, sub: PointSolutions, key: str = "backoff_resolved") -> PointSolutions:
    """``sol`` with the points ``idx`` replaced by ``sub``'s solutions (``counts[key]`` counts them)."""
    forces = sol.forces_n.copy()
    forces[:, idx] = sub.forces_n
    regen = sol.regen_unit_n.copy()
    regen[:, idx] = sub.regen_unit_n
    out = []
    for name in ("stored_w", "upper_w", "gap_w", "feasible", "status"):
        arr = getattr(sol, name).copy()
        arr[idx] = getattr(sub, name)
        out.append(arr)
    counts = dict(sol.counts)
    counts[key] = counts.get(key, 0) + int(idx.size)
    return PointSolutions(forces, regen, *out, counts=counts)


# ---------------------------------------------------------------------------
# The table of a grid's solutions
# ---------------------------------------------------------------------------


def outputs_for(problem) -> tuple[Output, ...]:
    """Table outputs: the four forces, and each unit's regen where an axle has several units."""
    outs = [Output(name, "N") for name in FORCE_OUTPUTS]
    _, _, one_per_axle = axle_units(problem)
    if not one_per_axle:
        outs += [Output(f"regen_unit{i.index}_n", "N") for i in unit_infos(problem)]
    return tuple(outs)


DECEL_AXIS_TEXT = {"brake_rate": "braking rate of the brakes, total tyre brake force / (m g) [g]",
                   "flat_road": "demanded deceleration on a flat road [g]"}


def table_from_solutions(problem, spec: DesignSpec, axes, sol: PointSolutions, extra_meta: dict | None = None
                         ) -> LookupTable:
    """A :class:`LookupTable` from the solutions at every grid point (C order)."""
    shape = tuple(a.values.size for a in axes)
    outs = outputs_for(problem)
    cols = [sol.forces_n[k] for k in range(4)]
    if len(outs) > 4:
        cols += [sol.regen_unit_n[i] for i in range(sol.regen_unit_n.shape[0])]
    values = np.stack(cols, axis=-1).reshape(*shape, len(outs))
    z, v, _, _ = grid_points(axes, spec)
    fb_f, fb_r = ideal_fallback_n(problem, z, v, spec)
    fb_cols = [np.zeros_like(fb_f), np.zeros_like(fb_f), fb_f, fb_r] + [np.zeros_like(fb_f)] * (len(outs) - 4)
    fallback = np.stack(fb_cols, axis=-1).reshape(*shape, len(outs))
    d = problem.design
    meta = {
        "problem": problem.name,
        "problem_digest": problem.digest,
        "design_digest": problem.design_digest,
        "parameters": problem.resolved,
        "architecture": spec.architecture,
        "kind": spec.kind,
        "design": {**spec.as_dict(), "decel_step_g": d.decel_step_g, "decel_max_g": d.decel_max_g,
                   "valid_for_mu_at_least": spec.robust_min_mu if spec.kind == "robust" else None,
                   "decel_axis": DECEL_AXIS_TEXT[spec.decel_axis]},
        "blendopt_version": __version__,
        "counts": sol.counts,
    }
    meta.update(extra_meta or {})
    return LookupTable(axes=axes, outputs=outs, values=values, fallback=fallback,
                       feasible=sol.feasible.reshape(shape), status=sol.status.reshape(shape),
                       gap_w=sol.gap_w.reshape(shape), stored_power_w=sol.stored_w.reshape(shape), meta=meta)
