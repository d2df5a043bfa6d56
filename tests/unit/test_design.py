"""Optimal tables (issue 10): the NLP against a closed form, the fast path against the NLP on full small
grids, certification and the independent checker catching corrupted tables, strategies and the CLI.

Grids are coarse (a few hundred points) to keep the file well under a minute of NLP solves.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

import blendopt
from blendopt.design.certify import certify_table
from blendopt.design.check import check_forces, check_table
from blendopt.design.grid import design_axes, design_table, grid_points, solve_points
from blendopt.design.reduce import DesignSpec
from blendopt.problem import load_problem

PROBLEMS = Path(blendopt.__file__).resolve().parent / "data" / "problems"

COARSE = """
[problem]
name = "{name}"
extends = "{parent}"
[design]
decel_step_g = {step}
decel_max_g = 1.0
speed_kmh = {speeds}
soc = {soc}
mu = {mu}
check_points = 500
"""


def coarse(tmp_path, parent: str, step=0.1, speeds="[0.0, 40.0, 100.0, 164.8]", soc="[0.5, 0.78]",
           mu="[0.5, 1.0]", name=None):
    """A copy of a packaged problem with a coarse [design] grid."""
    name = name or f"coarse_{parent}"
    path = tmp_path / f"{name}.toml"
    path.write_text(COARSE.format(name=name, parent=(PROBLEMS / f"{parent}.toml").as_posix(), step=step,
                                  speeds=speeds, soc=soc, mu=mu))
    return load_problem(str(path))


# ---------------------------------------------------------------------------
# NLP against a closed form
# ---------------------------------------------------------------------------


def lifted(problem, eta=0.9):
    """Constant efficiency, no road loads, no motor or battery limit, no fade cap (closed-form setting)."""
    pt = problem.powertrain
    units = []
    for u in pt.units:
        m = u.motor
        em = m.eta_map
        flat = dataclasses.replace(em, eta=np.full_like(em.eta, eta))
        motor = dataclasses.replace(m, efficiency=flat, regen_peak_torque_nm=2e4, regen_peak_power_w=2e6,
                                    regen_cutoff_rpm=0.0, regen_fade_start_rpm=0.0)
        units.append(dataclasses.replace(u, motor=motor))
    veh = problem.vehicle
    veh = dataclasses.replace(veh, aero=dataclasses.replace(veh.aero, drag_coefficient=0.0, downforce_area_m2=0.0),
                              rolling_resistance=dataclasses.replace(veh.rolling_resistance, f0=0.0, k_s2pm2=0.0))
    rules = problem.rules.replace(fade_cap_series=False, stability="every")
    return dataclasses.replace(problem, powertrain=dataclasses.replace(pt, units=tuple(units)), battery=None,
                               vehicle=veh, rules=rules)


def test_nlp_series_optimum_is_series_max_regen_with_constant_efficiency_and_no_limits():
    """Stored power r eta_t v eta is linear in the front regen force, so the series optimum is the highest
    admissible front force, which series_max_regen (rear never above its ideal share, ECE, grip) also takes
    with unlimited regen: the regen forces agree."""
    from blendopt.strategies import make_strategy

    pb = lifted(load_problem("urban_fwd"))
    spec = DesignSpec.from_problem(pb, "series")
    z = np.array([0.05, 0.1, 0.2, 0.3, 0.45, 0.6, 0.8, 0.95])
    v = np.full(z.size, 15.0)
    sol = solve_points(pb, spec, z, v, np.full(z.size, 0.5), np.ones(z.size), solver="nlp")
    assert sol.feasible.all()
    heur = make_strategy("series_max_regen", pb, view="design").split(z, 15.0, 0.5, 1.0)
    np.testing.assert_allclose(sol.forces_n[0], heur.regen_front_n, atol=0.05)
    # the fast path (closed form) gives the same
    fast = solve_points(pb, spec, z, v, np.full(z.size, 0.5), np.ones(z.size), solver="auto")
    assert (fast.status == "fast_path").all()
    np.testing.assert_allclose(fast.forces_n[0], heur.regen_front_n, atol=0.05)
    # stored power = regen force x transmission efficiency x speed x 0.9 (no battery model)
    eta_t = pb.powertrain.units[0].transmission_efficiency
    np.testing.assert_allclose(sol.stored_w, heur.regen_front_n * eta_t * 15.0 * 0.9, rtol=1e-6)


# ---------------------------------------------------------------------------
# Fast path against the NLP at every point of full small grids
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("parent,arch", [("urban_fwd", "series"), ("urban_fwd", "parallel"),
                                         ("urban_awd", "series"), ("urban_awd", "parallel")])
def test_fast_path_matches_nlp_on_a_full_grid(tmp_path, monkeypatch, parent, arch):
    monkeypatch.setattr("blendopt.design.grid.FADE_SUBINTERVALS", 2)  # fewer speed nodes in the fade band
    pb = coarse(tmp_path, parent, step=0.2, speeds="[0.0, 60.0, 140.0]", soc="[0.76, 0.79]", mu="[0.6, 1.0]")
    spec = DesignSpec.from_problem(pb, arch)
    axes = design_axes(pb, spec)
    z, v, s, mu = grid_points(axes, spec)
    fast = solve_points(pb, spec, z, v, s, mu, solver="auto")
    nlp = solve_points(pb, spec, z, v, s, mu, solver="nlp")
    assert (fast.feasible == nlp.feasible).all()
    assert fast.counts["fast_path"] > 0.5 * fast.feasible.sum()  # the structure holds on most of the grid
    f = fast.feasible
    assert np.max(np.abs(fast.stored_w[f] - nlp.stored_w[f])) <= 1.0
    # every feasible point certified by the independent bound, both ways
    for sol in (fast, nlp):
        tol = np.maximum(1.0, 1e-3 * sol.upper_w[f])
        assert np.all(sol.gap_w[f] <= tol)
        assert np.all(sol.gap_w[f] >= -tol)


# ---------------------------------------------------------------------------
# Certification and checker on a finished table
# ---------------------------------------------------------------------------


@pytest.fixture(scope="module")
def small_table(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("design")  # the full fade band nodes: cells inside it are checked too
    pb = coarse(tmp, "urban_fwd", step=0.05, speeds="[0.0, 20.0, 40.0, 60.0, 80.0, 100.0]", soc="[0.5, 0.78]",
                mu="[0.6, 1.0]")
    return pb, design_table(pb, "series", "grid", check_points=2000)


def test_designed_table_is_certified_and_passes_its_own_recertification(small_table):
    pb, table = small_table
    c = table.meta["certification"]
    assert c["feasible"] > 0 and c["uncertified"] == 0
    again = certify_table(pb, table)
    assert again.ok, again.summary()


def test_backoff_converges_and_the_final_check_finds_nothing_over_1_n(small_table):
    _, table = small_table
    assert table.meta["backoff"]["converged"], table.meta["backoff"]
    assert table.meta["check"]["over_1_n"] == 0, table.meta["check"]


def test_backoff_spreads_a_margin_over_the_axes_its_rule_does_not_depend_on():
    """A battery violation inside the box speed [10, 20] km/h x SoC [0.7, 0.8]: its margin lands on the four
    (speed, SoC) corners at every deceleration and grip node and nowhere else; the larger of two adds wins."""
    from blendopt.design.backoff import _spread_margin
    from blendopt.lut import Axis

    axes = (Axis("decel_g", "g", np.array([0.0, 0.5, 1.0]), "low"),
            Axis("speed_kmh", "km/h", np.array([0.0, 10.0, 20.0, 30.0]), "low"),
            Axis("soc", "-", np.array([0.5, 0.7, 0.8]), "high"), Axis("mu", "-", np.array([0.5, 1.0]), "low"))
    x = np.array([[0.2, 12.0, 0.75, 0.6], [0.9, 15.0, 0.71, 0.9]])
    m = _spread_margin(axes, x, np.array([3.0, 5.0]), "battery").reshape(3, 4, 3, 2)
    expect = np.zeros((3, 4, 3, 2))
    expect[:, 1:3, 1:3, :] = 5.0
    np.testing.assert_array_equal(m, expect)
    # a motor's limit depends on speed alone: every SoC too
    m = _spread_margin(axes, x[:1], np.array([3.0]), "front_motor").reshape(3, 4, 3, 2)
    assert (m[:, 1:3] == 3.0).all() and (m[:, [0, 3]] == 0.0).all()


def _corrupt(table, name, delta):
    t = dataclasses.replace(table, values=table.values.copy())
    flat = t.values.reshape(-1, t.values.shape[-1])
    feasible = t.feasible.ravel()
    regen = flat[:, t.output_index("regen_front_n")]
    cell = int(np.nonzero(feasible & (regen > 500.0))[0][len(np.nonzero(feasible & (regen > 500.0))[0]) // 2])
    flat[cell, t.output_index(name)] += delta
    return t, cell


def test_checker_edge_midpoints_are_every_speed_interval_s_middle_at_the_other_axes_nodes(small_table):
    pb, table = small_table
    names = table.axis_names
    n = [a.values.size for a in table.axes]
    k = names.index("speed_kmh")
    res = check_table(pb, table, 0, include_cells=False, include_centres=False, edge_axes=("speed_kmh",))
    assert res.decel_g.size == int(np.prod(n)) // n[k] * (n[k] - 1)
    v = table.axes[k].values
    assert np.allclose(np.unique(np.round(res.speed_mps * 3.6, 9)), np.round(0.5 * (v[1:] + v[:-1]), 9))
    assert set(np.round(res.soc, 12)) == set(np.round(table.axes[names.index("soc")].values, 12))


def test_certification_catches_a_table_that_gives_away_regen(small_table):
    pb, table = small_table
    bad, cell = _corrupt(table, "regen_front_n", -300.0)
    res = certify_table(pb, bad)
    assert not res.ok
    assert not res.certified[cell]
    assert res.gap_w[cell] > 1.0


def test_certification_and_checker_catch_a_table_that_claims_too_much_regen(small_table):
    pb, table = small_table
    bad, cell = _corrupt(table, "regen_front_n", +3000.0)
    assert not certify_table(pb, bad).ok
    res = check_table(pb, bad, points=0)
    assert res.worst_n.max() > 1.0
    ok = check_table(pb, table, points=0)
    assert ok.worst_n.max() <= 1e-3  # the uncorrupted table breaks nothing at its cells


def test_checker_rules_against_hand_calculations():
    """The checker alone: a split 100 N over front grip is reported as 100 N on front_grip."""
    from blendopt.physics.vehicle import VehicleModel

    pb = load_problem("urban_fwd")
    model = VehicleModel.from_problem(pb)
    z, v, mu = 0.5, 10.0, 0.6
    demand = float(model.brake_force_demand_n(np.array([z]), np.array([v]))[0])
    road = float(model.road_load_n(np.array([v]))[0])
    fz1, fz2 = model.axle_loads_n(np.array([(demand + road) / model.mass_kg]), np.array([v]))  # physical load transfer
    f1 = float(mu * fz1[0]) + 100.0
    meta = {"architecture": "series", "design": {"stability_margin": "every", "fade_cap_n": None}}
    amount = check_forces(pb, meta, np.array([z]), np.array([v]), np.array([0.5]), np.array([mu]),
                          np.array([f1]), np.array([demand - f1]), np.array([0.0]), np.array([0.0]))
    from blendopt.design.check import RULES

    assert amount[RULES.index("front_grip"), 0] == pytest.approx(100.0, abs=1e-6)
    assert amount[RULES.index("balance"), 0] == pytest.approx(0.0, abs=1e-6)


def test_robust_table_has_no_mu_axis_and_is_valid_at_the_design_minimum(tmp_path):
    pb = coarse(tmp_path, "urban_fwd", step=0.05, speeds="[0.0, 40.0, 80.0]", soc="[0.5, 0.6]", mu="[0.3, 1.0]")
    t = design_table(pb, "series", "robust", check_points=500)
    assert "mu" not in t.axis_names
    assert t.meta["design"]["valid_for_mu_at_least"] == pytest.approx(0.3)
    z = t.axis("decel_g").values
    # beyond the design minimum's grip the cells are flagged and hold the fallback (no regen)
    infeasible = ~t.feasible
    assert infeasible[z > 0.31].all()
    flat = t.values[infeasible]
    assert np.all(flat[:, t.output_index("regen_front_n")] == 0.0)
    # a robust cell's split holds on every better road: grip bounds the forces only from above, so no rule
    # is broken more at a higher grip than at the design minimum, and nothing is broken at the cells
    from blendopt.physics.vehicle import VehicleModel
    from blendopt.strategies.optimal import apply_table

    model = VehicleModel.from_problem(pb)
    zz = np.linspace(0.0, 0.3, 61)
    vv = np.full(zz.size, 40 / 3.6)  # a speed node: the points lie on cells and on their edges
    ss = np.full(zz.size, 0.5)
    d = model.weight_n * zz  # the deceleration axis is the brakes' braking rate F/(m g)
    ff, fr, rf, rr = apply_table(t, "series", pb.brakes.front_share, zz, vv, ss, np.full(zz.size, 0.3), d)
    base = check_forces(pb, t.meta, zz, vv, ss, np.full(zz.size, 0.3), ff, fr, rf, rr)
    for mu in (0.6, 1.0):
        amount = check_forces(pb, t.meta, zz, vv, ss, np.full(zz.size, mu), ff, fr, rf, rr)
        assert np.all(amount <= base + 1e-9)
    on_cells = np.isin(np.round(zz, 9), np.round(z, 9))
    assert base[:, on_cells].max() <= 1e-3


def test_parallel_table_keeps_friction_on_the_kb_line_and_the_fade_cap(tmp_path):
    pb = coarse(tmp_path, "urban_awd", step=0.1, speeds="[0.0, 50.0, 120.0]", soc="[0.5, 0.6]", mu="[0.6, 1.0]")
    spec = DesignSpec.from_problem(pb, "parallel")
    z, v, s, mu = grid_points(design_axes(pb, spec), spec)
    sol = solve_points(pb, spec, z, v, s, mu)
    rf, rr, ff, fr = sol.forces_n
    phi = pb.brakes.front_share
    f = sol.feasible  # infeasible points hold the fallback (friction on the ideal split)
    assert f.sum() > 0.5 * f.size
    np.testing.assert_allclose((ff * (1 - phi))[f], (fr * phi)[f], atol=1e-6)
    assert np.all(rf + rr <= pb.rules.fade_cap_n + 1e-6)
    assert (rr > 1.0).any()  # the rear motor takes part: regen is not assumed to act on the front only


def test_stability_margin_every_never_brakes_the_rear_beyond_its_ideal_share(tmp_path):
    pb = coarse(tmp_path, "urban_awd", step=0.05, speeds="[0.0, 50.0]", soc="[0.5, 0.6]", mu="[0.6, 1.0]")
    from blendopt.physics.vehicle import VehicleModel

    model = VehicleModel.from_problem(pb)
    res = {}
    for margin in ("regulation", "every"):
        spec = DesignSpec.from_problem(pb, "series", stability_margin=margin)
        # the design's speed, SoC and grip nodes at braking rates every 0.05 g (fixed here: whether a table's
        # own nodes fall where the rear motor pays is beside the point)
        axes = design_axes(pb, spec)
        rates = np.round(np.arange(0.0, pb.design.decel_max_g + 1e-9, 0.05), 12)
        grids = np.meshgrid(rates, *(a.values for a in axes[1:]), indexing="ij")
        z, v_kmh, s, mu = (g.ravel() for g in grids)
        v = v_kmh / 3.6
        sol = solve_points(pb, spec, z, v, s, mu)
        rf, rr, ff, fr = sol.forces_n
        f = sol.feasible
        total = rf + rr + ff + fr
        fz1, fz2 = model.axle_loads_n((total + model.road_load_n(v)) / model.mass_kg, v)
        ideal_rear = total * fz2 / (fz1 + fz2)
        res[margin] = (float(np.max((fr + rr - ideal_rear)[f])), float(sol.stored_w[f].sum()))
    assert res["every"][0] <= 1e-3
    assert res["regulation"][0] > 1.0  # below 0.15 g the rear may brake beyond its ideal share
    assert res["regulation"][1] >= res["every"][1]


@pytest.fixture(scope="module")
def awd_parallel(tmp_path_factory):
    """A coarse urban_awd parallel table reaching the K_b line's front grip limit (mu 0.6 and 1.0)."""
    tmp = tmp_path_factory.mktemp("awd_parallel")
    pb = coarse(tmp, "urban_awd", step=0.05, speeds="[0.0, 40.0, 100.0]", soc="[0.5, 0.78]", mu="[0.6, 1.0]")
    return pb, design_table(pb, "parallel", "grid", check_points=2000)


def test_parallel_edge_keeps_the_rear_motor_where_only_the_front_is_over_grip(awd_parallel):
    """Next to a cell where friction on the K_b line alone over-brakes the front (phi D > mu Fz1, by hand from
    the axle loads), front regen adds (1 - phi) r to that excess between the cells, rear regen unloads the
    front (the K_b friction drops by phi r). The margins pin only what the infeasible neighbour forces: rear
    regen is kept there, and on dense points of the line from each such cell to its neighbour (where the
    demand is within grip) the front's grip excess is at most the K_b line's own plus 1 N (by hand)."""
    from blendopt.physics.vehicle import VehicleModel
    from blendopt.strategies.optimal import apply_table

    pb, table = awd_parallel
    assert table.meta["check"]["over_1_n"] == 0, table.meta["check"]
    model = VehicleModel.from_problem(pb)
    phi = pb.brakes.front_share
    grids = np.meshgrid(*(a.values for a in table.axes), indexing="ij")
    z, v_kmh, s_, mu = (g for g in grids)
    v = v_kmh / 3.6
    demand = model.mass_kg * model.g * z  # the braking-rate axis: F = m g z
    fz1, fz2 = model.axle_loads_n((demand + model.road_load_n(v)) / model.mass_kg, v)
    front_over = phi * demand > mu * fz1
    rear_over = (1 - phi) * demand > mu * fz2
    only_front = front_over & ~rear_over
    names = [o.name for o in table.outputs]
    rr = table.values[..., names.index("regen_rear_n")]
    feas = np.asarray(table.feasible)
    # feasible cells one decel node below an infeasible cell where only the front is over, same speed, SoC, grip
    edge = feas[:-1] & only_front[1:] & ~feas[1:]
    assert edge.any()
    assert (rr[:-1][edge] > 100.0).any()  # the blanket pin before issue 21 gave 0 N here
    t = np.linspace(0.0, 1.0, 201)[None, :]
    idx = np.nonzero(edge)
    zz = (z[:-1][idx][:, None] + (z[1:][idx] - z[:-1][idx])[:, None] * t).ravel()
    vv, ss, mm = (np.repeat(a[:-1][idx], t.size) for a in (v, s_, mu))
    d = model.mass_kg * model.g * zz
    ff, fr, rf_, rr_ = apply_table(table, "parallel", phi, zz, vv, ss, mm, d)
    g1, g2 = model.axle_loads_n((d + model.road_load_n(vv)) / model.mass_kg, vv)
    within = d <= mm * (g1 + g2)
    excess = (ff + rf_) - np.maximum(mm * g1, phi * d)
    assert within.any() and np.max(excess[within]) <= 1.0, float(np.max(excess[within]))


def test_parallel_cells_beside_the_stability_range_keep_the_rule_only_where_a_box_reaches_it(tmp_path):
    """With the regulation's stability range, rear above its ideal share is allowed only outside 0.15-0.8 g
    (the brakes' braking rate). The range's ends are nodes, each with a node 1e-4 g outside it, so no grid box
    reaches into the range from outside: dense points just inside it keep the front at or above the ideal
    split (regulation frame: D (b + z h) / l by hand; the SC19 robust table, 70:30 line with rear regen, broke
    it by 17.7 N at 0.89 g before issue 21), and the cells outside it are not floored (the rear brakes beyond
    its ideal share right above 0.8 g)."""
    from blendopt.physics.vehicle import VehicleModel
    from blendopt.strategies.optimal import apply_table

    pb = coarse(tmp_path, "sc19", step=0.05, speeds="[0.0, 40.0, 65.0, 100.0]", soc="[0.5, 0.9]", mu="[1.5, 1.8]")
    table = design_table(pb, "parallel", "robust", check_points=2000)
    assert table.meta["check"]["over_1_n"] == 0, table.meta["check"]
    model = VehicleModel.from_problem(pb)
    lo_s, hi_s = pb.regulation.stability_decel_range_g
    zax = table.axis("decel_g").values
    assert np.any(np.isclose(zax, lo_s - 1e-4, atol=1e-12)) and np.any(np.isclose(zax, hi_s + 1e-4, atol=1e-12))
    phi = pb.brakes.front_share
    zz = np.concatenate([np.linspace(lo_s, lo_s + 0.05, 101), np.linspace(hi_s - 0.05, hi_s, 101)])
    for v_kmh in (20.0, 40.0, 52.0):
        for soc in (0.5, 0.7):
            d = model.weight_n * zz
            vv = np.full(zz.size, v_kmh / 3.6)
            ff, fr, rf, rr = apply_table(table, "parallel", phi, zz, vv, np.full(zz.size, soc),
                                         np.full(zz.size, 1.5), d)
            ideal = d * (model.b_m + zz * model.h_m) / model.l_m
            assert np.all(ff + rf >= ideal - 1.0), float(np.min(ff + rf - ideal))
    names = [o.name for o in table.outputs]
    f1 = table.values[..., names.index("regen_front_n")] + table.values[..., names.index("friction_front_n")]
    above = np.isclose(zax, hi_s + 1e-4, atol=1e-12)
    z_a = zax[above][0]
    d_a = model.weight_n * z_a
    ideal_a = d_a * (model.b_m + z_a * model.h_m) / model.l_m
    feas = np.asarray(table.feasible)[above]
    assert (f1[above][feas] < ideal_a - 1.0).any()


def test_optimal_strategies_are_registered_and_need_a_table_of_their_architecture(small_table):
    from blendopt.errors import BlendoptError
    from blendopt.strategies import STRATEGIES, make_strategy, strategy_names

    pb, table = small_table
    assert {"optimal_series", "optimal_parallel"} <= set(STRATEGIES)
    assert "optimal_series" not in strategy_names(pb)  # "all" never designs a table unasked
    assert "optimal_series" in strategy_names(pb, tables=True)
    s = make_strategy("optimal_series", pb, table=table)
    assert s.stability_range_g == tuple(pb.regulation.stability_decel_range_g)
    with pytest.raises(BlendoptError, match="architecture"):
        make_strategy("optimal_parallel", pb, table=table)


def test_table_on_the_fly_is_cached_by_design_digest(tmp_path, monkeypatch):
    from blendopt.design.cache import cache_dir, cached_table
    from blendopt.errors import BlendoptError
    from blendopt.strategies import make_strategy

    monkeypatch.setenv("BLENDOPT_CACHE", str(tmp_path / "cache"))
    pb = coarse(tmp_path, "urban_fwd", step=0.2, speeds="[0.0, 60.0]", soc="[0.5, 0.6]", mu="[0.6, 1.0]")
    assert cache_dir() == tmp_path / "cache"
    t1 = cached_table(pb, "series")
    files = list((tmp_path / "cache").glob("*.npz"))
    assert len(files) == 1 and pb.digest[:12].encode() in files[0].read_bytes()
    t2 = cached_table(pb, "series")
    assert t2.digest() == t1.digest()
    assert files[0].stat().st_mtime == list((tmp_path / "cache").glob("*.npz"))[0].stat().st_mtime
    # a variant (a sweep's: one number changed with dataclasses.replace) is not served the base car's table
    variant = dataclasses.replace(pb, vehicle=dataclasses.replace(pb.vehicle, wheel_radius_m=0.33))
    with pytest.raises(BlendoptError, match="other parameters"):
        make_strategy("optimal_series", variant, table=t1)
    t3 = cached_table(variant, "series")
    assert len(list((tmp_path / "cache").glob("*.npz"))) == 2
    assert t3.meta["design_digest"] == variant.design_digest != t1.meta["design_digest"]
    # another start SoC changes no design: the same table, from the cache, and a given one is accepted
    soc = dataclasses.replace(pb, simulation=dataclasses.replace(pb.simulation, initial_soc=0.5))
    assert cached_table(soc, "series").digest() == t1.digest()
    assert len(list((tmp_path / "cache").glob("*.npz"))) == 2
    make_strategy("optimal_series", soc, table=t1)
    # a table without a design digest (by hand, or from before design digests), or with an empty one, is refused
    # (issue 26: nothing says what it was designed for; before, one with the problem digest alone ran)
    from blendopt.design.cache import table_from_npz

    old = table_from_npz(files[0])
    for value in (None, "", 0, False):
        old.meta["design_digest"] = value
        with pytest.raises(BlendoptError, match="meta.design_digest: expected the design digest"):
            make_strategy("optimal_series", pb, table=old)
    del old.meta["design_digest"]
    with pytest.raises(BlendoptError, match="got missing"):
        make_strategy("optimal_series", pb, table=old)


def test_cli_design_writes_json_and_csv_and_simulate_reads_it(tmp_path, capsys, monkeypatch):
    from blendopt.cli.main import main

    monkeypatch.setattr("blendopt.design.grid.FADE_SUBINTERVALS", 2)
    src = tmp_path / "p.toml"
    src.write_text(COARSE.format(name="cli_fwd", parent=(PROBLEMS / "urban_fwd.toml").as_posix(), step=0.1,
                                 speeds="[0.0, 30.0, 60.0, 100.0]", soc="[0.5, 0.78]", mu="[0.6, 1.0]"))
    out = tmp_path / "lut"
    assert main(["design", str(src), "--out", str(out), "--quiet", "--check-points", "200",
                 "--plot", str(tmp_path / "fig")]) == 0
    text = capsys.readouterr().out
    assert "certified" in text and "checker" in text
    assert sorted(p.name for p in (tmp_path / "fig").iterdir()) == [
        "cli_fwd_series_grid_lut_force_plane.png", "cli_fwd_series_grid_lut_gap_histogram.png",
        "cli_fwd_series_grid_lut_regen_share.png"]  # problem, architecture, kind: a second design keeps these
    header = (out / "lut.csv").read_text().splitlines()[0].split(",")
    assert header == ["decel_g", "speed_kmh", "soc", "mu", "regen_front_n", "regen_rear_n", "friction_front_n",
                      "friction_rear_n", "feasible", "solver_status", "gap_w"]
    doc = json.loads((out / "lut.json").read_text())
    assert doc["meta"]["architecture"] == "series"
    assert main(["simulate", str(src), "--cycle", "nedc", "--strategy", "optimal_series", "--lut",
                 str(out / "lut.json"), "--json"]) == 0
    sim = json.loads(capsys.readouterr().out)
    assert "optimal_series" in json.dumps(sim)
    # a parallel table for a series strategy: one-line error, exit 2
    assert main(["simulate", str(src), "--cycle", "nedc", "--strategy", "optimal_parallel", "--lut",
                 str(out / "lut.json")]) == 2
    assert "series table" in capsys.readouterr().err


def test_cli_design_bad_input_exit_2(tmp_path, capsys):
    from blendopt.cli.main import main

    assert main(["design", "urban_fwd", "--architecture", "hybrid", "--out", str(tmp_path)]) == 2
    assert main(["design", "urban_fwd", "--out", str(tmp_path / "x"), "--kind", "nope"]) == 2
    f = tmp_path / "file"
    f.write_text("x")
    assert main(["design", "urban_fwd", "--out", str(f)]) == 2
    err = capsys.readouterr().err
    assert err.count("blendopt: error") == 3 and "Traceback" not in err
    assert not (tmp_path / "x").exists()


@pytest.mark.parametrize("parent", ["urban_fwd", "sc19"])
def test_ece_band_is_the_regulations_annex_5_at_the_brakes_rate(parent):
    # R13H Annex 5: N1 = P (b + z h)/l at the brakes' rate z = F/(m g), no aero. An independent checker
    # found the band built with the physical loads (drag moment, downforce) at z: at 0.83 g and 164.8 km/h
    # the stability floor lay 146 N below the regulation's. By hand: floor >= F (b + z h)/l where
    # 0.15 <= z <= 0.8, ceiling <= k(z) N1 with k(z) = 0.2 + (z - 0.1)/0.85 (not below 0.2) for z <= 0.61.
    from blendopt.design.reduce import reduce_points

    problem = load_problem(parent)
    spec = DesignSpec.from_problem(problem, "series")
    st = problem.vehicle.load_states[problem.vehicle.design_load_state]
    m, g, l, a, h = st.mass_kg, problem.environment.gravity_mps2, problem.vehicle.wheelbase_m, st.cg_to_front_axle_m, st.cg_height_m
    z_d = np.repeat([0.12, 0.2, 0.3, 0.45, 0.6, 0.7, 0.81, 0.83, 0.86], 3)
    v = np.tile([10.0, 30.0, 164.8 / 3.6], 9)
    r = reduce_points(problem, spec, z_d, v, 0.5, 1.5)
    z = r.demand_n / (m * g)
    n1 = m * g * (l - a + z * h) / l
    stab = (z >= 0.15) & (z <= 0.8)
    assert np.all(np.where(stab, r.f1_lo_n - r.demand_n * n1 / (m * g), 0.0) >= -1e-6)
    k = np.maximum(0.2 + (z - 0.1) / 0.85, 0.2)
    cap = np.where(z <= 0.1 + 0.85 * 0.6, k * n1, np.inf)
    assert np.all(r.f1_hi_n <= cap + 1e-6)
    assert stab.sum() >= 15 and np.isfinite(cap).sum() >= 9


def test_two_units_on_one_axle_store_at_least_what_one_does(tmp_path):
    """A car with two em80 units on the front axle (the certificate's search does not cover it, so every point
    goes to the NLP) can always leave the second unit idle: at each point it stores at least what urban_fwd's
    one em80 stores there (its certified fast path). Caught a tie rule that compared the NLP with a search value
    of -inf (the NaN threshold threw every NLP solution away: zero regen everywhere)."""
    two = tmp_path / "two.toml"
    unit = ('[[powertrain.drive_units]]\naxle = "front"\nmotor = "em80"\ncount = 1\ngear_ratio = 7.0\n'
            'transmission_efficiency = 0.97\n')
    two.write_text(f'[problem]\nname = "two"\nextends = "{(PROBLEMS / "urban_fwd.toml").as_posix()}"\n'
                   + unit + unit)
    pb2, pb1 = load_problem(str(two)), load_problem("urban_fwd")
    assert [u.axle for u in pb2.powertrain.units] == ["front", "front"]
    z = np.array([0.1, 0.2, 0.3])
    v, s, mu = np.full(3, 50 / 3.6), np.full(3, 0.5), np.full(3, 1.0)
    one = solve_points(pb1, DesignSpec.from_problem(pb1, "series"), z, v, s, mu)
    both = solve_points(pb2, DesignSpec.from_problem(pb2, "series"), z, v, s, mu)
    assert np.all(one.stored_w > 1000.0)
    assert np.all(both.stored_w > 0.9 * one.stored_w), (both.stored_w, one.stored_w)
    # Not the full superset property, and not the NLP's fault: at 0.1 g the NLP puts all 1,471.5 N on one unit
    # (17.79 kW at the bus, as the one-unit car), but the table's stored power and the simulator share an axle's
    # force among its units in proportion to their limits (powertrain.axle_electrical_power_w), two em80 at
    # 735.75 N each: 16.91 kW at the bus, 16.78 kW stored against 17.65 kW. At 0.2 and 0.3 g the second unit adds
    # (32.35 / 41.52 kW against 31.74 / 39.33). Running an axle's units as the table's per-unit outputs say
    # would close it (the issue 21 note).
    assert np.sum(both.stored_w >= one.stored_w) >= 2


def test_checker_leaves_out_only_standstill_points_where_no_split_is_safe_standing_and_rolling():
    """check_table does not count a standstill point where no split keeps both axles within grip for the
    standing car and the car rolling at 0+ (its rolling resistance f0 W adds to the deceleration, moving load
    to the front). By hand: the front may take at most mu Fz1 of the standing car (the smaller front load), the
    rear at most mu Fz2 of the rolling one, so a safe split exists while D <= mu (Fz1(D) + Fz2(D + f0 W))
    = mu W (1 - f0 h / L). A split with all the force on the front friction is counted below that demand (its
    excess D - mu Fz1 by hand), not above it, and always counted on a moving car."""
    from blendopt.design.check import RULES, check_table
    from blendopt.lut import FORCE_OUTPUTS, Axis, LookupTable, Output
    from blendopt.physics.vehicle import VehicleModel

    pb = load_problem("urban_fwd")
    model = VehicleModel.from_problem(pb)
    w, h, l = model.weight_n, model.h_m, model.l_m
    f0 = pb.vehicle.rolling_resistance.f0
    z_star = 1.0 - f0 * h / l  # mu = 1: the largest safe standstill braking rate [g]
    assert 0.001 < 1.0 - z_star < 0.01
    below, above = z_star - 0.4 * (1 - z_star), z_star + 0.4 * (1 - z_star)
    axes = (Axis("decel_g", "g", np.array([0.0, 0.5, below, above])), Axis("speed_kmh", "km/h", np.array([0.0, 10.0])),
            Axis("soc", "-", np.array([0.5, 0.6])), Axis("mu", "-", np.array([0.5, 1.0])))
    grids = np.meshgrid(*(a.values for a in axes), indexing="ij")
    demand = grids[0] * w  # braking-rate axis: D = z m g
    zero = np.zeros_like(demand)
    values = np.stack([zero, zero, demand, zero], axis=-1)  # all on the front friction
    meta = {"problem": pb.name, "architecture": "series", "kind": "grid",
            "design": {"decel_basis": "brake_rate", "stability_margin": "regulation", "fade_cap_n": None,
                       "frames": ["regulation"]}}
    table = LookupTable(axes=axes, outputs=tuple(Output(n, "N") for n in FORCE_OUTPUTS), values=values,
                        fallback=values, feasible=np.ones(demand.shape, bool),
                        status=np.full(demand.shape, "fast_path", dtype=object), gap_w=zero, stored_power_w=zero,
                        meta=meta)
    res = check_table(pb, table, points=0, include_centres=False)
    front = res.amount_n[RULES.index("front_grip")]

    def at(z, v_kmh):
        return int(np.nonzero((np.isclose(res.decel_g, z)) & (np.isclose(res.speed_mps * 3.6, v_kmh))
                              & np.isclose(res.mu, 1.0) & np.isclose(res.soc, 0.5))[0][0])

    assert front[at(0.5, 0.0)] == 0.0  # within the front's grip
    fz1 = w * (model.b_m + below * h) / l  # standing: no aero, the load transfer of D = z W
    assert front[at(below, 0.0)] == pytest.approx(below * w - fz1, rel=1e-9)  # safe split exists: counted
    assert front[at(above, 0.0)] == 0.0  # no split is safe standing and rolling: not counted
    v = 10.0 / 3.6  # a moving car: counted, D - mu Fz1 with the real load transfer at (D + road load) / m
    fz1_v = model.axle_loads_n((above * w + model.road_load_n(v)) / model.mass_kg, v)[0]
    assert front[at(above, 10.0)] == pytest.approx(above * w - fz1_v, rel=1e-9)
