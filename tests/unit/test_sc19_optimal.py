"""The SC19's ``optimal`` strategy (issue 12, items 3-4): the certified four-motor table and corners.

Checks against hand calculations (wheel torques through the 14.5:1 reduction, the friction ellipse per axle,
the battery's charge limit where it binds) and against an independent dense search over the front share; the
table is designed on a coarse grid to keep the file within seconds.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import blendopt
from blendopt.design import multi
from blendopt.design.certify import certify_table, table_stored_power_w
from blendopt.design.grid import design_table
from blendopt.design.reduce import tightening_from_meta
from blendopt.physics import battery as bat
from blendopt.physics.braking import ellipse_room_n
from blendopt.problem import load_problem
from blendopt.strategies import make_strategy, strategy_names
from blendopt.strategies.inwheel import OptimalInWheel

PROBLEMS = Path(blendopt.__file__).resolve().parent / "data" / "problems"
M, G, WB, A_CG, H = 253.0, 9.81, 1.525, 0.838, 0.295   # Table 5.1
B_CG = WB - A_CG
I_GEAR, R_WHEEL, ETA_T = 14.5, 0.2356, 0.97            # Table 5.2, sc19.toml
RHO, CZ_S = 1.2, 2.72

COARSE = """
[problem]
name = "coarse_sc19"
extends = "{parent}"
[design]
decel_step_g = 0.3
decel_max_g = 1.8
speed_kmh = [0.0, 20.0, 50.0, 90.0]
soc = [0.5, 0.95]
mu = [1.0, 1.5]
check_points = 500
"""


@pytest.fixture(scope="module")
def coarse(tmp_path_factory):
    path = tmp_path_factory.mktemp("sc19") / "coarse_sc19.toml"
    path.write_text(COARSE.format(parent=(PROBLEMS / "sc19.toml").as_posix()))
    return load_problem(str(path))


@pytest.fixture(scope="module")
def table(coarse):
    return design_table(coarse, coarse.strategies["optimal"].architecture, coarse.strategies["optimal"].kind)


def test_robust_table_gives_no_regen_below_its_design_grip(coarse, table):
    s = make_strategy("optimal", coarse, table=table)
    wet = s.split_force(np.array([1000.0]), np.array([15.0]), 0.5, 1.2)
    dry = s.split_force(np.array([1000.0]), np.array([15.0]), 0.5, 1.5)
    assert float(wet.regen_front_n[0] + wet.regen_rear_n[0]) == 0.0
    assert float(dry.regen_front_n[0] + dry.regen_rear_n[0]) > 100.0
    assert float(wet.friction_front_n[0]) == pytest.approx(0.7 * 1000.0)   # all on the 70:30 line


def test_optimal_is_listed_for_the_sc19_only(sc19, urban):
    assert "optimal" in strategy_names(sc19)           # "all" includes it: sc19.toml defines [strategies.optimal]
    assert "optimal" not in strategy_names(urban)
    assert sc19.strategies["optimal"].architecture == "parallel"   # balance bar, no brake-by-wire (section 5.2)


def test_wheel_torques_share_each_axle_equally(sc19):
    t = multi.wheel_torques_nm(sc19, np.array([1000.0]), np.array([500.0]))
    # 1000 N at the front tyres, two motors: 500 N x 0.2356 m x 0.97 / 14.5 = 7.880 N m each, generating
    assert float(t["front_left"][0]) == pytest.approx(-500.0 * R_WHEEL * ETA_T / I_GEAR, rel=1e-12)
    assert float(t["front_right"][0]) == float(t["front_left"][0])
    assert float(t["rear_left"][0]) == pytest.approx(-250.0 * R_WHEEL * ETA_T / I_GEAR, rel=1e-12)


def test_table_is_certified_cell_by_cell(coarse, table):
    cert = table.meta["certification"]
    assert cert["feasible"] > 0 and cert["certified"] == cert["feasible"]
    again = certify_table(coarse, table)
    assert again.ok and again.summary()["certified"] == cert["certified"]


def test_dense_front_share_search_never_beats_the_table_nor_its_bound(coarse, table):
    res = multi.cross_check(coarse, table, sample=60, shares=41, totals=81)
    assert res["cells"] > 20
    assert res["search_beats_table"] == 0
    assert res["search_above_bound"] == 0


def test_battery_charge_limit_binds_in_hard_braking(coarse, table):
    # a braking rate of 0.6099 g (the node below the minimum-rate rule's end on the braking-rate axis: the brakes'
    # force / (m g)) at 83.6 km/h (the motors' corner, a node) asks the brakes for 253 x 9.81 x 0.6099 = 1,514 N:
    # x 23.2 m/s = 35.1 kW at the wheels (more than 0.8 of it reaches the bus); the pack takes 20.4 kW at 50 % SoC (40 A through 132 cells at their OCV + R I): the table regenerates
    # exactly up to that limit less its margin, friction does the rest
    def node(k, x):
        return int(np.argmin(np.abs(table.axes[k].values - x)))

    assert table.axis_names == ("decel_g", "speed_kmh", "soc")   # the robust table (sc19.toml), valid at mu >= 1.5
    idx = (node(0, 0.6), node(1, 83.56), node(2, 0.5))
    z = float(table.axes[0].values[idx[0]])
    assert z == pytest.approx(0.6099) and table.axes[1].values[idx[1]] == pytest.approx(83.5626)
    assert M * G * z * 83.5626 / 3.6 * 0.8 > float(bat.max_charge_power_w(coarse.battery, 0.5))
    vals = table.values[idx]
    rf, rr = vals[table.output_index("regen_front_n")], vals[table.output_index("regen_rear_n")]
    v = float(table.axes[1].values[idx[1]]) / 3.6
    stored = float(table_stored_power_w(coarse, np.array([rf]), np.array([rr]), v, 0.5)[0])
    p_max = float(bat.max_charge_power_w(coarse.battery, 0.5))
    # less the margin the design recorded for the cell (1 % or 150 W, grown by the back-off where it had to)
    tight = tightening_from_meta(table.meta, int(np.prod(table.values.shape[:-1])), 2)
    margin = float(tight.battery_w[np.ravel_multi_index(idx, table.values.shape[:-1])])
    assert margin >= max(0.01 * p_max, 150.0) - 1e-6
    p_table = p_max - margin
    e = float(bat.ocv_v(coarse.battery, 0.5))
    stored_limit = e * float(bat.current_for_power_a(coarse.battery, 0.5, -p_table)) * -1.0
    assert stored == pytest.approx(stored_limit, rel=1e-6)
    assert vals[table.output_index("friction_front_n")] + vals[table.output_index("friction_rear_n")] > 100.0


def test_ellipse_room_hand_calculation(sc19):
    model = make_strategy("brake_0p8g", sc19).model
    v, d, ay = 15.0, 6.0, 9.0
    down = 0.5 * RHO * CZ_S * v * v / 2
    fz1 = (M * G * B_CG + M * d * H) / WB + down
    fz2 = (M * G * A_CG - M * d * H) / WB + down
    fy1, fy2 = M * ay * B_CG / WB, M * ay * A_CG / WB
    rf, rr = ellipse_room_n(model, 1.5, np.array([ay]), np.array([d]), np.array([v]))
    assert float(rf[0]) == pytest.approx(math.sqrt((1.5 * fz1) ** 2 - fy1 ** 2), rel=1e-9)
    assert float(rr[0]) == pytest.approx(math.sqrt((1.5 * fz2) ** 2 - fy2 ** 2), rel=1e-9)


def test_corner_grip_moves_regen_to_the_axle_with_room(coarse, table):
    s = make_strategy("optimal", coarse, table=table)
    assert isinstance(s, OptimalInWheel) and s.corner_aware
    demand, v, soc, mu = np.array([1500.0]), np.array([15.0]), 0.5, 1.5
    straight = s.split_force(demand, v, soc, mu)
    same = s.split_force(demand, v, soc, mu, lateral_mps2=np.array([0.0]))
    assert float(same.regen_rear_n[0]) == pytest.approx(float(straight.regen_rear_n[0]), abs=1e-9)
    # a lateral acceleration that leaves the rear axle less room than the straight-line split uses
    decel = (demand + s.model.road_load_n(v)) / s.model.mass_kg
    fx2 = float(straight.friction_rear_n[0] + straight.regen_rear_n[0])
    assert float(straight.regen_rear_n[0]) > 100.0
    lo, hi = 0.0, 30.0
    for _ in range(60):  # the lateral acceleration at which the rear's room equals fx2 less 60 N
        mid = 0.5 * (lo + hi)
        room = float(ellipse_room_n(s.model, mu, np.array([mid]), decel, v)[1][0])
        lo, hi = (mid, hi) if room > fx2 - 60.0 else (lo, mid)
    ay = np.array([hi])
    bent = s.split_force(demand, v, soc, mu, lateral_mps2=ay)
    room_f, room_r = ellipse_room_n(s.model, mu, ay, decel, v)
    assert float(bent.friction_rear_n[0] + bent.regen_rear_n[0]) <= float(room_r[0]) + 1e-6
    assert float(bent.friction_front_n[0] + bent.regen_front_n[0]) <= float(room_f[0]) + 1e-6
    total = bent.friction_front_n + bent.friction_rear_n + bent.regen_front_n + bent.regen_rear_n
    assert float(total[0]) == pytest.approx(1500.0, rel=1e-12)
    # the front motors have room in their ellipse and envelope: the 60 N the rear must shed move to them as regen
    # (issue 21: moved before any is given up), the total regen and the friction on the 70:30 line stay
    assert float(straight.regen_rear_n[0] - bent.regen_rear_n[0]) == pytest.approx(60.0, rel=1e-6)
    assert float(bent.regen_front_n[0] - straight.regen_front_n[0]) == pytest.approx(60.0, rel=1e-6)
    assert float(bent.friction_front_n[0] + bent.friction_rear_n[0]) == pytest.approx(
        float(straight.friction_front_n[0] + straight.friction_rear_n[0]), abs=1e-9)


def test_endurance_order_of_table_5_5_holds_with_optimal_last(sc19):
    # thesis Table 5.5: eta_b 40 < 50 < 58 % for accel_pedal, brake_0p6g, brake_0p8g; the optimal table (the
    # problem's full [design] grid) must not fall below the best pedal strategy, and it stays inside every
    # axle's friction ellipse on the lap
    from blendopt.cycles import get_cycle
    from blendopt.sim import corners
    from blendopt.sim.simulate import simulate

    cycle = get_cycle("fsae_endurance")
    table = design_table(sc19, "parallel", sc19.strategies["optimal"].kind)
    assert table.meta["certification"]["certified"] == table.meta["certification"]["feasible"]
    eta = {name: simulate(sc19, name, cycle).kpis.braking_efficiency_pct
           for name in ("accel_pedal", "brake_0p6g", "brake_0p8g")}
    run = simulate(sc19, make_strategy("optimal", sc19, table=table), cycle)
    assert eta["accel_pedal"] < eta["brake_0p6g"] < eta["brake_0p8g"] <= run.kpis.braking_efficiency_pct
    s = corners.corner_braking_summary(sc19, run.trace, corners.interval_lateral_mps2(cycle))
    assert s["front"]["intervals"] == 0 and s["rear"]["intervals"] == 0
    # the certified table breaks no rule on the lap, also near a full battery where the charge limit binds
    # (before the joint battery cut: 23 ECE and 33 stability events in the first laps, SoC 0.99)
    assert (run.kpis.violations.grip, run.kpis.violations.ece, run.kpis.violations.stability) == (0, 0, 0)


def test_battery_cut_keeps_every_axle_force_and_fits_the_charge_limit(coarse, table):
    # near a full battery the simulator passes the motor limits scaled by one factor to the charge power; the
    # table's own front/rear regen ratio may exceed one axle's scaled share while the total fits. The cut must
    # (1) keep the DC power within what the battery accepts, (2) keep each axle's total force (the rules act on
    # those), (3) keep friction on the 70:30 line, (4) store the charge limit's power where it binds.
    strat = make_strategy("optimal", coarse, table=table)
    cap = strat.capacity
    v = np.array([8.0, 10.0, 12.0, 15.0])
    soc = np.full(4, 0.993)
    demand = np.array([1500.0, 1650.0, 1700.0, 1400.0])
    free = strat.split_force(demand, v, soc, 2.0, capacity=cap.motor_limits_n(v))
    p_free = -cap.dc_power_w(free.regen_front_n, free.regen_rear_n, v)
    assert np.all(p_free > 5e3)
    # a charge limit 25 % below what the table's split draws at three points (as the simulator's battery pass
    # at a SoC between two table nodes), above it at the fourth
    p_max = p_free * np.array([0.75, 0.75, 0.75, 1.2])
    m_f, m_r = cap.motor_limits_n(v)
    scaled = cap.scale_to_battery(m_f, m_r, v, p_max)
    cut = strat.split_force(demand, v, soc, 2.0, capacity=scaled)
    p_cut = -cap.dc_power_w(cut.regen_front_n, cut.regen_rear_n, v)
    binding = p_free > p_max
    assert np.all(p_cut <= p_max * (1 + 1e-9) + 1e-6)
    np.testing.assert_allclose(p_cut[binding], p_max[binding], rtol=1e-6)
    f1 = lambda x: np.asarray(x.friction_front_n) + np.asarray(x.regen_front_n)  # noqa: E731
    f2 = lambda x: np.asarray(x.friction_rear_n) + np.asarray(x.regen_rear_n)  # noqa: E731
    np.testing.assert_allclose(f1(cut), f1(free), atol=1e-6)
    np.testing.assert_allclose(f2(cut), f2(free), atol=1e-6)
    fric = np.asarray(cut.friction_front_n) + np.asarray(cut.friction_rear_n)
    np.testing.assert_allclose(np.asarray(cut.friction_front_n), 0.7 * fric, atol=1e-6)


def test_per_axle_capacities_are_honoured(coarse, table):
    # capacities that are not the motor limits scaled by one factor (a derated or disabled axle) are per-axle
    # limits: a disabled rear gives no rear regen, the excess goes to the 70:30 line (parallel)
    strat = make_strategy("optimal", coarse, table=table)
    v = np.array([8.0, 10.0, 12.0, 15.0])
    demand = np.array([1500.0, 1650.0, 1700.0, 1400.0])
    m_f, m_r = strat.capacity.motor_limits_n(v)
    free = strat.split_force(demand, v, 0.5, 2.0, capacity=(m_f, m_r))
    assert np.all(np.asarray(free.regen_rear_n) > 50.0)
    cut = strat.split_force(demand, v, 0.5, 2.0, capacity=(m_f, np.zeros(4)))
    assert np.all(np.asarray(cut.regen_rear_n) == 0.0)
    # the front keeps the table's own regen (no room to turn friction into regen: along the 70:30 line that
    # would need rear regen too)
    raw = table.evaluate(np.stack([demand / (M * G), v * 3.6, np.full(4, 0.5)], axis=-1))
    np.testing.assert_allclose(cut.regen_front_n, raw[:, table.output_index("regen_front_n")], atol=1e-9)
    fric = np.asarray(cut.friction_front_n) + np.asarray(cut.friction_rear_n)
    np.testing.assert_allclose(np.asarray(cut.friction_front_n), 0.7 * fric, atol=1e-6)
    total = fric + np.asarray(cut.regen_front_n)
    np.testing.assert_allclose(total, demand, rtol=1e-9)


def test_friction_the_battery_could_take_becomes_regen_on_the_same_axles(coarse, table):
    # Between the 20 and 50 km/h nodes the optimum bends: at 20 km/h a 1 g stop is all regen (the demand
    # limits it), at 50 km/h the battery's charge power does (F = P / v). Linear interpolation between the two
    # gives less regen than the battery takes at 35 km/h. At run time the strategy turns the friction left
    # into regen on the same axles: hand check that (1) the DC power is the battery's charge limit at that SoC,
    # (2) each axle's total force is what the table's own regen plus the 70:30 friction line give (the rules act
    # on those), (3) friction stays on the 70:30 line, (4) the table alone would have stored less.
    strat = make_strategy("optimal", coarse, table=table)
    cap = strat.capacity
    v = np.array([35.0, 38.0, 42.0]) / 3.6
    soc = np.full(3, 0.5)
    demand = np.array([1.0, 1.05, 0.95]) * M * G
    p_ch = bat.max_charge_power_w(coarse.battery, soc)
    sp = strat.split_force(demand, v, soc, 1.5, capacity=cap(v, soc))
    rf, rr = np.asarray(sp.regen_front_n), np.asarray(sp.regen_rear_n)
    ff, fr = np.asarray(sp.friction_front_n), np.asarray(sp.friction_rear_n)
    np.testing.assert_allclose(-cap.dc_power_w(rf, rr, v), p_ch, rtol=1e-6)
    # the table's own outputs at the braking rate F/(m g), speed [km/h], SoC
    raw = table.evaluate(np.stack([demand / (M * G), v * 3.6, soc], axis=-1))
    t_rf, t_rr = raw[:, table.output_index("regen_front_n")], raw[:, table.output_index("regen_rear_n")]
    need = demand - t_rf - t_rr
    assert np.all(need > 50.0)  # the table leaves friction here
    np.testing.assert_allclose(ff + rf, t_rf + 0.7 * need, rtol=1e-9)
    np.testing.assert_allclose(fr + rr, t_rr + 0.3 * need, rtol=1e-9)
    np.testing.assert_allclose(ff, 0.7 * (ff + fr), atol=1e-6)
    assert np.all(-cap.dc_power_w(t_rf, t_rr, v) < 0.97 * p_ch)


def test_a_corner_cut_never_breaks_r13h_for_the_ellipse(coarse, table):
    # At 0.55 g in a 1.4 g corner the rear axle has almost no room beside its lateral force: the strategy moves
    # rear regen to the front and cuts the rest (the regen given up goes to the 70:30 friction line, which also
    # raises the front). The ellipse is not a declared rule: the front force may rise only to R13H's cap, by hand
    # k(z) N1 with k = 0.2 + (z - 0.1)/0.85 (z >= 0.1 + 0.85 (k - 0.2)) and N1 = W (b + z h)/L; the rear keeps
    # the rest, outside its ellipse (what the study's corner summary counts), and the demand is met.
    s = make_strategy("optimal", coarse, table=table)
    w = M * G
    z = 0.55
    demand, v, soc, mu = np.array([z * w]), np.array([10.0]), 0.5, 1.5
    ay = np.array([1.4 * G])
    straight = s.split_force(demand, v, soc, mu)
    assert float(straight.regen_rear_n[0]) > 300.0  # regen on the rear to move or cut
    bent = s.split_force(demand, v, soc, mu, lateral_mps2=ay)
    front = float(bent.friction_front_n[0] + bent.regen_front_n[0])
    rear = float(bent.friction_rear_n[0] + bent.regen_rear_n[0])
    cap = (0.2 + (z - 0.1) / 0.85) * w * (B_CG + z * H) / WB
    assert front == pytest.approx(cap, rel=1e-6)
    assert front + rear == pytest.approx(z * w, rel=1e-12)
    decel = (demand + s.model.road_load_n(v)) / M
    room_r = float(ellipse_room_n(s.model, mu, ay, decel, v)[1][0])
    assert rear > room_r + 100.0
    fric = float(bent.friction_front_n[0] + bent.friction_rear_n[0])
    assert float(bent.friction_front_n[0]) == pytest.approx(0.7 * fric, abs=1e-6)


def test_the_top_up_on_a_series_table_and_where_it_must_not_act(coarse):
    # the same hand check on a series (brake-by-wire) table of the car: each axle's friction becomes that axle's
    # regen, so the axle totals are the table's own (its regen plus the demand's rest split as its friction is);
    # a scalar point gives what the same point in an array gives; capacities that are not the battery's scaling
    # of the motor limits (the fault simulator's "unlimited" capacity for the pedal's line) get no top-up
    pb = blendopt.vary(coarse, {"strategies.optimal.architecture": "series"})
    table = design_table(pb, "series", "robust")
    strat = make_strategy("optimal", pb, table=table)
    cap = strat.capacity
    v = np.array([35.0, 38.0, 42.0]) / 3.6
    soc = np.full(3, 0.5)
    demand = np.array([1.0, 1.05, 0.95]) * M * G
    sp = strat.split_force(demand, v, soc, 1.5, capacity=cap(v, soc))
    rf, rr = np.asarray(sp.regen_front_n), np.asarray(sp.regen_rear_n)
    ff, fr = np.asarray(sp.friction_front_n), np.asarray(sp.friction_rear_n)
    np.testing.assert_allclose(-cap.dc_power_w(rf, rr, v), bat.max_charge_power_w(pb.battery, soc), rtol=1e-6)
    raw = table.evaluate(np.stack([demand / (M * G), v * 3.6, soc], axis=-1))
    t_rf, t_rr = raw[:, table.output_index("regen_front_n")], raw[:, table.output_index("regen_rear_n")]
    t_ff, t_fr = raw[:, table.output_index("friction_front_n")], raw[:, table.output_index("friction_rear_n")]
    need = demand - t_rf - t_rr
    assert np.all(need > 50.0)
    share = t_ff / (t_ff + t_fr)
    np.testing.assert_allclose(ff + rf, t_rf + share * need, rtol=1e-9)
    np.testing.assert_allclose(fr + rr, t_rr + (1 - share) * need, rtol=1e-9)
    assert np.all(ff >= 0.0) and np.all(fr >= 0.0)
    one = strat.split_force(float(demand[1]), float(v[1]), 0.5, 1.5)
    assert float(one.regen_front_n) == pytest.approx(float(rf[1]), rel=1e-8)  # (the battery scaling's tolerance)
    unlimited = strat.split_force(demand, v, soc, 1.5, capacity=(np.full(3, 1e12), np.full(3, 1e12)))
    np.testing.assert_allclose(unlimited.regen_front_n, t_rf, rtol=1e-12)
    np.testing.assert_allclose(unlimited.regen_rear_n, t_rr, rtol=1e-12)
