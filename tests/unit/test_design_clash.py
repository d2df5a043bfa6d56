"""Clashing back-off margins next to the grip edge: the cell goes to the reference its edge bands measure from.

Expected forces are hand calculations from the problem files' numbers (Table 5.1 for the SC19, Table 1.1 for
the urban car), written out here rather than taken from blendopt.physics.
"""

from __future__ import annotations

import numpy as np
import pytest

from blendopt.design.pipeline import solve_points
from blendopt.design.reduce import DesignSpec, Tightening, reduce_points
from blendopt.problem import load_problem

G, RHO = 9.81, 1.2


def sc19_grip_n(z, v_mps, mu):
    """SC19 (Table 5.1): axle grip (front, rear) [N] and demand [N] at braking rate z [g], speed, grip; the
    physical load transfer at (F + R)/m with downforce 2.72 q shared 50:50 and drag 0.96 q at ground level."""
    m, a, l, h = 253.0, 0.838, 1.525, 0.295
    b = l - a
    q = 0.5 * RHO * v_mps ** 2
    down, drag = 2.72 * q, 0.96 * q
    w = m * G
    f = w * z
    decel = (f + drag + 0.015 * (w + down)) / m
    n1 = (w * b + m * decel * h) / l + 0.5 * down
    n2 = (w * a - m * decel * h) / l + 0.5 * down
    return mu * n1, mu * n2, f


# a cell of the SC19 grid table 2 N below grip, where friction on the 70:30 K_b line alone over-brakes the rear
Z, V, MU = 1.383375, 55.0 / 3.6, 1.2


def test_hand_numbers_of_the_clash_cell():
    g1, g2, f = sc19_grip_n(Z, V, MU)
    assert g1 + g2 - f == pytest.approx(2.0, abs=0.3)  # the cell is within grip by 2 N
    assert 0.3 * f - g2 == pytest.approx(3.1, abs=0.3)  # ... and the K_b line puts 3.1 N too much on the rear


def one(x):
    return np.array([float(x)])


def test_clashing_margins_pin_a_parallel_cell_to_the_kb_line():
    pb = load_problem("sc19")
    spec = DesignSpec.from_problem(pb, "parallel", "grid")
    g1, g2, f = sc19_grip_n(Z, V, MU)
    units = len(pb.powertrain.units)

    def reduced(lo_n, hi_n):
        t = Tightening(one(lo_n), one(hi_n), np.zeros((units, 1)), one(0.0))
        return reduce_points(pb, spec, Z, V, 0.5, MU, t)

    red = reduced(1.0, 8.5)  # the back-off's margins at that cell: 1 N above the rear's floor, 8.5 N below grip
    assert bool(red.clash_pinned[0])
    # friction and regen on the 70:30 line: the rear's excess is the K_b line's own, which the checker allows
    assert red.f1_lo_n[0] == pytest.approx(0.7 * f, abs=1e-6)
    assert red.f1_hi_n[0] == pytest.approx(0.7 * f, abs=1e-6)
    # one margin alone (or two that leave a band) is not a clash: the old bounds, grip by hand
    red = reduced(5.0, 0.0)
    assert not bool(red.clash_pinned[0])
    assert red.f1_lo_n[0] == pytest.approx(g1, abs=1e-6) and red.f1_hi_n[0] == pytest.approx(g1, abs=1e-6)
    red = reduced(0.5, 0.5)
    assert not bool(red.clash_pinned[0])
    assert red.f1_lo_n[0] == pytest.approx(f - g2 + 0.5, abs=1e-6)
    assert red.f1_hi_n[0] == pytest.approx(g1 - 0.5, abs=1e-6)


def reg_ideal_front_n(z):
    """SC19 front force of the ideal split in R13H Annex 5's frame (static + z h P/l, no aero) [N] at rate z."""
    m, a, l, h = 253.0, 0.838, 1.525, 0.295
    return m * G * z * (l - a + z * h) / l


def test_a_clash_pins_to_the_nearer_cure_when_the_reference_is_outside_their_gap():
    """The pin is the front force nearest the K_b line within the gap between the two cures' demands (floor
    lo + margin, ceiling hi - margin), so a cell leaves grip only as far as the cures asked."""
    pb = load_problem("sc19")
    spec = DesignSpec.from_problem(pb, "parallel", "grid")
    units = len(pb.powertrain.units)

    def reduced(z, v, mu, lo_n, hi_n):
        t = Tightening(one(lo_n), one(hi_n), np.zeros((units, 1)), one(0.0))
        return reduce_points(pb, spec, z, v, 0.5, mu, t)

    # the 2 N cell: band [F - g2, g1] 2 N wide above the K_b line; cures 1 N up and 2.5 N down leave the gap
    # [g1 - 2.5, F - g2 + 1], whose lower end is nearest the K_b line (0.5 N below the rear's grip floor)
    g1, g2, f = sc19_grip_n(Z, V, MU)
    red = reduced(Z, V, MU, 1.0, 2.5)
    assert bool(red.clash_pinned[0]) and 0.7 * f < g1 - 2.5 < f - g2
    assert red.f1_lo_n[0] == pytest.approx(g1 - 2.5, abs=1e-6) and red.f1_hi_n[0] == pytest.approx(g1 - 2.5, abs=1e-6)
    # 0.5 g at 55 km/h on a wet track (mu 0.5): the K_b line over-brakes the front by ~77 N; R13H's stability
    # rule floors the front at the ideal split of Annex 5's loads; cures 150 N up from that floor and 10 N down
    # from grip: the gap's upper end (floor + 150 N) is nearest the K_b line
    z, v, mu = 0.5, 55.0 / 3.6, 0.5
    g1, g2, f = sc19_grip_n(z, v, mu)
    floor = max(f - g2, reg_ideal_front_n(z))
    assert 0.7 * f > g1 + 50.0 and floor == pytest.approx(reg_ideal_front_n(z))
    assert g1 - 10.0 < floor + 150.0 < 0.7 * f
    red = reduced(z, v, mu, 150.0, 10.0)
    assert bool(red.clash_pinned[0])
    assert red.f1_lo_n[0] == pytest.approx(floor + 150.0, abs=1e-6)
    assert red.f1_hi_n[0] == pytest.approx(floor + 150.0, abs=1e-6)
    # beyond grip (no split is safe: the fallback) nothing is pinned, whatever the margins
    red = reduced(1.6, V, MU, 5.0, 5.0)
    assert not bool(red.axles_feasible[0]) and not bool(red.clash_pinned[0])


def test_the_pinned_cell_is_solved_at_the_pin():
    """The pipeline's solution at a pinned cell keeps its front force on the K_b line (the NLP, whose margins
    leave it no point, does not replace it) and stores regen there."""
    pb = load_problem("sc19")
    spec = DesignSpec.from_problem(pb, "parallel", "grid")
    units = len(pb.powertrain.units)
    t = Tightening(one(1.0), one(8.5), np.zeros((units, 1)), one(0.0))
    _, _, f = sc19_grip_n(Z, V, MU)
    for solver in ("auto", "nlp"):  # 'nlp': every feasible point to the NLP, but a pinned one
        sol = solve_points(pb, spec, one(Z), one(V), one(0.5), one(MU), t, solver=solver)
        rf, rr, ff, fr = sol.forces_n[:, 0]
        assert bool(sol.feasible[0]) and rf + rr > 100.0
        assert ff + fr + rf + rr == pytest.approx(f, abs=1e-6)
        assert ff + rf == pytest.approx(0.7 * f, abs=1e-3)
        assert sol.counts["nlp"] == 0
    free = Tightening(one(0.0), one(0.0), np.zeros((units, 1)), one(0.0))
    assert solve_points(pb, spec, one(Z), one(V), one(0.5), one(MU), free, solver="nlp").counts["nlp"] == 1


def test_clashing_margins_pin_a_series_cell_to_the_ideal_split():
    """urban_fwd laden (Table 1.1: 1500 kg, a 1.25 m, h 0.6 m, l 2.7 m; drag 0.3 x 2.2 m^2 at the CG height,
    f0 0.01), series, 0.48 g at 50 km/h on mu 0.5: within grip by 0.02 W = 294 N, margins of 200 N each way
    clash; the pin is the ideal split of the real loads, whose front share is the larger of the two frames'
    (the physical rate adds the road load)."""
    pb = load_problem("urban_fwd")
    spec = DesignSpec.from_problem(pb, "series", "grid")
    m, a, l, h = 1500.0, 1.25, 2.7, 0.6
    z, v, mu = 0.48, 50.0 / 3.6, 0.5
    w = m * G
    f = w * z
    road = 0.5 * RHO * 0.3 * 2.2 * v * v + 0.01 * w
    assert mu * w - f == pytest.approx(0.02 * w, rel=1e-9)  # grip is mu W here: no downforce
    decel = (f + road) / m
    # drag acts at the CG height: its own pitching moment takes back what it adds to m decel h
    drag = 0.5 * RHO * 0.3 * 2.2 * v * v
    n1 = (w * (l - a) + m * decel * h - drag * h) / l
    ideal = f * n1 / w
    t = Tightening(one(200.0), one(200.0), np.zeros((1, 1)), one(0.0))
    red = reduce_points(pb, spec, z, v, 0.5, mu, t)
    assert bool(red.clash_pinned[0])
    assert red.f1_lo_n[0] == pytest.approx(ideal, abs=1e-6) and red.f1_hi_n[0] == pytest.approx(ideal, abs=1e-6)
