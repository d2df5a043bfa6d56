"""The blending-rate limit (issue 25, item 4) on a coarse urban_fwd series table.

Checked against what the limiter does not compute itself: the brakes' build-up rate from the problem file's
caliper data by hand (eq. 3.4), every friction step of the result measured here from the table's own values and
axes, the independent model of tests/independent at every cell, and the certified regen as an upper bound."""

from __future__ import annotations

import numpy as np
import pytest

import blendopt
from blendopt.design.axes import decel_switches
from blendopt.design.blending import friction_rates_n_per_s, rate_limit_table
from blendopt.design.grid import design_table
from blendopt.errors import BlendoptError
from tests.independent.checker import check_cells
from tests.independent.physics import Car
from tests.unit.test_design import coarse

G = 9.81


@pytest.fixture(scope="module")
def table(tmp_path_factory):
    pb = coarse(tmp_path_factory.mktemp("blend"), "urban_fwd", step=0.02,
                speeds="[0.0, 10.0, 20.0, 40.0, 100.0]", soc="[0.5, 0.78]", mu="[0.6, 1.0]")
    return pb, design_table(pb, "series", "grid", check_points=2000)


def _steps(table, jerk, rate_f, rate_r):
    """Per axle, the friction rises between neighbouring feasible cells over what the brakes build in the time
    the driver (decel, at the jerk) or the braking car (speed, at the cell's deceleration) takes [N]; and the
    decel rows over the limit as (lower node, upper node)."""
    z = table.axes[0].values
    v = table.axes[1].values / 3.6
    feas = table.feasible
    over_rows = set()
    worst = 0.0
    for name, rate in (("friction_front_n", rate_f), ("friction_rear_n", rate_r)):
        f = table.values[..., table.output_index(name)]
        lim_z = rate * np.diff(z)[:, None, None, None] * G / jerk
        ex_z = np.abs(np.diff(f, axis=0)) - lim_z
        ok = feas[1:] & feas[:-1]
        for i in np.argwhere(ok & (ex_z > 1.0))[:, 0]:
            over_rows.add((round(float(z[i]), 6), round(float(z[i + 1]), 6)))
        # along speed at the table's braking rate (a lower bound on the vehicle's deceleration: a longer time,
        # so this limit is looser than the limiter's and must hold)
        zz = np.maximum(z, 1e-9)[:, None, None, None]
        lim_v = rate * np.diff(v)[None, :, None, None] / (zz * G)
        ex_v = (f[:, :-1] - f[:, 1:]) - lim_v
        okv = feas[:, 1:] & feas[:, :-1] & (z[:, None, None, None] > 0)
        worst = max(worst, float(np.max(np.where(okv, ex_v, -np.inf), initial=0.0)))
    return over_rows, worst


def test_build_up_rate_from_the_calipers():
    """800 bar/s through eq. 3.4 by hand: 2 calipers x 2 pads x 0.4 x 2.552e-3 m2 x 0.105 m x 0.95 / 0.3 m
    (the urban car's file values), and the rear at the K_b split's share of one line pressure."""
    pb = blendopt.load_problem("urban_fwd")
    b = pb.brakes
    per_pa = 2 * 2 * b.pad_friction * b.front_piston_area_m2 * b.front_effective_radius_m * b.actuation_efficiency \
        / pb.vehicle.wheel_radius_m
    front, rear = friction_rates_n_per_s(pb)
    assert front == pytest.approx(800e5 * per_pa, rel=1e-12)
    share = b.front_share
    assert rear == pytest.approx(front * (1 - share) / share, rel=1e-12)
    assert 100e3 < front < 130e3  # the problem file's own figure: 117 kN/s at the front


def test_a_limited_table_asks_no_faster_build_up_than_the_brakes_give(table):
    """At 30 m/s^3 the optimal table asks for faster friction than the brakes build; the limited one does not,
    except across R13H's own jumps (node pairs 1e-4 g apart, where the regulation itself switches), and never
    along speed. It gives up no rule (independent model) and no cell stores more than its certified regen."""
    pb, t = table
    rf, rr = friction_rates_n_per_s(pb)
    before, _ = _steps(t, 30.0, rf, rr)
    lim = rate_limit_table(pb, t, 30.0, check_points=2000)
    after, worst_v = _steps(lim, 30.0, rf, rr)
    pairs = {(round(a, 6), round(b, 6)) for a, b in decel_switches(pb, None)[1]}
    assert len(before - pairs) > 0  # the limit binds on this table
    assert after <= pairs, sorted(after - pairs)
    assert worst_v <= 1.0
    for name in ("regen_front_n", "regen_rear_n"):
        k = t.output_index(name)
        assert np.all(lim.values[..., k] <= t.values[..., k] + 1e-6)
    worst = check_cells(Car(pb), lim, "series").worst()
    assert max(worst.values()) <= 1.0, worst
    br = lim.meta["blending_rate"]
    assert br["rows_over_after"] < br["rows_over_before"] and br["excess_sum_after_n"] < br["excess_sum_before_n"]
    assert lim.meta["check"]["over_1_n"] <= t.meta["check"]["over_1_n"]


def test_read_from_the_problem_file_and_applied_by_the_design(table):
    """``[design] blending_jerk_mps3`` (through the variant API, as a file key) makes design_table limit the
    series table; a problem without it keeps its digest and its table unchanged."""
    pb, t = table
    assert pb.design.blending_jerk_mps3 is None
    varied = blendopt.vary(pb, {"design.blending_jerk_mps3": 30.0})
    assert varied.design.blending_jerk_mps3 == 30.0 and varied.design_digest != pb.design_digest
    lim = design_table(varied, "series", "grid", check_points=500)
    assert lim.meta["blending_rate"]["jerk_mps3"] == 30.0
    assert "blending_rate" not in design_table(varied, "parallel", "grid", check_points=0).meta


def test_errors_are_one_line(table):
    """A jerk that is not > 0, a problem without the brakes' build-up rates, a parallel table: one line each."""
    import dataclasses

    pb, t = table
    with pytest.raises(BlendoptError, match="blending_jerk_mps3: expected a finite jerk > 0"):
        rate_limit_table(pb, t, 0.0)
    with pytest.raises(BlendoptError, match=r"expected \[actuators\] with finite pressure_rate"):
        rate_limit_table(dataclasses.replace(pb, actuators=None), t, 10.0)
    par = dataclasses.replace(t, meta={**t.meta, "architecture": "parallel"})
    with pytest.raises(BlendoptError, match="expected a series table"):
        rate_limit_table(pb, par, 10.0)


def test_the_limits_by_hand_and_the_direction_of_a_speed_step(table):
    """The limits of one deceleration row and one speed row by hand (R_a from the calipers, g = 9.81, the
    vehicle's deceleration with its road load at the higher speed), and the direction along speed: friction
    rising as the speed falls is a build-up (counted when over its limit), friction falling as it falls a
    release (never counted)."""
    import dataclasses

    from blendopt.design.blending import rate_excess_n, rate_limits
    from blendopt.physics.vehicle import VehicleModel

    pb, t = table
    rf, rr = friction_rates_n_per_s(pb)
    (ld_f, ld_r), (ls_f, ls_r) = rate_limits(t, pb, 10.0)
    z, v = t.axes[0].values, t.axes[1].values / 3.6
    i, j = 3, 2
    assert ld_f[i, 0, 0, 0] == pytest.approx(rf * (z[i + 1] - z[i]) * 9.81 / 10.0, rel=1e-12)
    assert ld_r[i, 0, 0, 0] == pytest.approx(rr * (z[i + 1] - z[i]) * 9.81 / 10.0, rel=1e-12)
    model = VehicleModel.from_problem(pb)
    zv = z[i] + float(model.road_load_n(np.array([v[j + 1]]))[0]) / (model.mass_kg * 9.81)
    assert ls_f[i, j, 0, 0] == pytest.approx(rf * (v[j + 1] - v[j]) / (zv * 9.81), rel=1e-9)
    # one speed row made to ask for a build-up 100 N over its limit, then the same step as a release
    k = t.output_index("friction_front_n")
    feas = t.feasible.copy()
    feas[:] = False
    feas[i, j:j + 2, 0, 0] = True
    for sign, over in ((+1, 1), (-1, 0)):
        vals = t.values.copy()
        vals[i, j + 1, 0, 0, k] = 1000.0
        vals[i, j, 0, 0, k] = 1000.0 + sign * (ls_f[i, j, 0, 0] + 100.0)
        edited = dataclasses.replace(t, values=vals, feasible=feas)
        got = rate_excess_n(edited, pb, 10.0)
        assert got["over"] == over and got["worst_n"] == pytest.approx(100.0 if over else 0.0, abs=1e-6)
