"""The axes follow the rules (issue 21): R13H's switches as exact node pairs on the braking-rate axis, the charge
limit's kinks on the SoC axis, no more cells than the listed grid; and in a corner the SC19's optimal moves regen
to the axle with room before it gives any up."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import brentq

import blendopt
from blendopt.design.axes import SWITCH_GAP_G, design_axes
from blendopt.design.reduce import DesignSpec
from blendopt.problem import load_problem

PROBLEMS = Path(blendopt.__file__).resolve().parent / "data" / "problems"


@pytest.mark.parametrize("name, kind", [("urban_fwd", "grid"), ("urban_awd", "grid"), ("sc19", "robust")])
def test_braking_rate_axis_holds_r13h_switches_within_the_listed_cells(name, kind):
    """Stability range 0.15-0.8 g and the minimum-rate rule's end c0 + c1 (k_hi - k0) = 0.1 + 0.85 x 0.6 =
    0.61 g (eq. 1.13, by hand): each a node with one SWITCH_GAP_G on the rule's open side; cells at most the
    listed grid's (0 .. decel_max by decel_step plus 0.15, the listed speeds, SoC and grips plus the motors'
    and the taper's nodes)."""
    pb = load_problem(name)
    spec = DesignSpec.from_problem(pb, "parallel", kind)
    axes = design_axes(pb, spec)
    z = axes[0].values
    for a, b in ((0.15 - SWITCH_GAP_G, 0.15), (0.8, 0.8 + SWITCH_GAP_G), (0.61 - SWITCH_GAP_G, 0.61)):
        assert np.min(np.abs(z - a)) < 1e-12 and np.min(np.abs(z - b)) < 1e-12, (a, b)
    d = pb.design
    listed_decel = int(math.floor(d.decel_max_g / d.decel_step_g + 1e-9)) + 1 + 1  # + the stability end before
    listed = listed_decel * axes[1].values.size * (len(d.soc) + 2) * (len(d.mu) if kind == "grid" else 1)
    assert math.prod(a.values.size for a in axes) <= listed
    assert spec.decel_axis == "brake_rate"


def test_soc_axis_holds_the_charge_limit_kink_found_from_the_battery():
    """SC19: the charge current is the cells' limit until the cell-voltage ceiling takes over, where
    n_s OCV(s) = n_s V_max - R I_max; solved here from the OCV table by brentq (0.973)."""
    pb = load_problem("sc19")
    b = pb.battery
    ocv = lambda s: b.cells_series * np.interp(s, b.ocv.soc, b.ocv.ocv_v)  # noqa: E731
    kink = brentq(lambda s: ocv(s) - (b.cells_series * b.cell_max_voltage_v - b.resistance_ohm
                                      * b.max_charge_current_a), 0.5, 0.999, xtol=1e-12)
    axes = design_axes(pb, DesignSpec.from_problem(pb, "parallel", "robust"))
    soc = axes[2].values
    assert np.min(np.abs(soc - kink)) < 1e-6, (kink, soc)
    assert set(np.round(pb.design.soc, 9)) <= set(np.round(soc, 9))  # no listed node is dropped


@pytest.fixture(scope="module")
def sc19_table(tmp_path_factory):
    from blendopt.design.grid import design_table

    tmp = tmp_path_factory.mktemp("sc19")
    path = tmp / "s.toml"
    path.write_text(f'[problem]\nname = "s"\nextends = "{(PROBLEMS / "sc19.toml").as_posix()}"\n[design]\n'
                    'decel_step_g = 0.1\ndecel_max_g = 1.8\nspeed_kmh = [0.0, 20.0, 40.0, 60.0, 90.0]\n'
                    'soc = [0.5, 0.9]\nmu = [1.0, 1.5]\ncheck_points = 500\n')
    pb = load_problem(str(path))
    return pb, design_table(pb, "parallel", "robust")


def test_corner_moves_regen_to_the_axle_with_room_before_giving_any_up(sc19_table):
    """A 0.9 g stop at 40 km/h in a 1.0 g corner on the dry track: the table's split puts the rear outside its
    friction ellipse sqrt((mu F_z2)^2 - F_y2^2), F_y2 = m a_y a / l (by hand from the axle loads). The corner
    move takes regen from the rear to the front motors, which have room: every axle ends inside its ellipse
    (within 1 N), the total regen is what the table gives in straight braking (nothing given up), and the
    friction on the 70:30 line is unchanged."""
    from blendopt.physics.vehicle import VehicleModel
    from blendopt.strategies import make_strategy

    pb, table = sc19_table
    s = make_strategy("optimal", pb, table=table)
    model = VehicleModel.from_problem(pb)
    v = np.array([40 / 3.6])
    demand = np.array([0.9 * model.weight_n])
    ay = np.array([1.0 * model.g])
    straight = s.split_force(demand, v, 0.6, 1.5)
    corner = s.split_force(demand, v, 0.6, 1.5, lateral_mps2=ay)
    road = model.road_load_n(v)
    fz1, fz2 = model.axle_loads_n((demand + road) / model.mass_kg, v)
    fy = model.mass_kg * ay
    room1 = np.sqrt((1.5 * fz1) ** 2 - (fy * model.b_m / model.l_m) ** 2)
    room2 = np.sqrt((1.5 * fz2) ** 2 - (fy * model.a_m / model.l_m) ** 2)
    rear0 = straight.friction_rear_n + straight.regen_rear_n
    assert rear0[0] > room2[0] + 10.0  # the table's own split leaves the rear ellipse
    f1 = corner.friction_front_n + corner.regen_front_n
    f2 = corner.friction_rear_n + corner.regen_rear_n
    assert f1[0] <= room1[0] + 1.0 and f2[0] <= room2[0] + 1.0
    total0 = straight.regen_front_n + straight.regen_rear_n
    assert corner.regen_front_n[0] + corner.regen_rear_n[0] == pytest.approx(total0[0], abs=1e-6)
    assert corner.regen_rear_n[0] < straight.regen_rear_n[0] - 10.0
    np.testing.assert_allclose(corner.friction_front_n + corner.friction_rear_n,
                               straight.friction_front_n + straight.friction_rear_n, atol=1e-6)


def test_speed_limit_inside_the_axis_is_a_node_pair():
    """A longer gear than the speed axis was written for (a sweep's variant: urban_fwd with gear 8 instead of 7)
    moves the motor's speed limit inside the axis: v_max = n_max 2 pi / 60 / gear x r = 10000 rpm -> 40.06 m/s
    (144.2 km/h) by hand, where the regen envelope steps to zero. The axis holds it as a pair (just below, at),
    so interpolation never spreads the zero above the limit into the speeds below it (the table stored 26 % less
    than series_max_regen on NEDC without it)."""
    from blendopt.design.axes import SPEED_LIMIT_GAP

    pb = blendopt.vary(load_problem("urban_fwd"), {"powertrain.drive_units[0].gear_ratio": 8.0})
    v_max_kmh = 10000.0 * 2.0 * math.pi / 60.0 / 8.0 * pb.vehicle.wheel_radius_m * 3.6
    assert v_max_kmh == pytest.approx(144.2, abs=0.05)
    speeds = design_axes(pb, DesignSpec.from_problem(pb, "series", "grid"))[1].values
    for v in (v_max_kmh * (1.0 - SPEED_LIMIT_GAP), v_max_kmh):
        assert np.min(np.abs(speeds - v)) < 1e-9 * v_max_kmh, v
    assert speeds[-1] == pytest.approx(pb.design.speed_mps[-1] * 3.6)  # the listed end stays


def _crossing_by_hand(k0, c0, c1, klo, share, sign, h_over_l):
    """z with z = k(z) (share + sign z h/l), k(z) = klo up to c0 + c1 (klo - k0), then k0 + (z - c0)/c1:
    the first piece linear in z, the second a quadratic (smaller positive root past the kink)."""
    z_kink = c0 + c1 * (klo - k0)
    z = klo * share / (1.0 - sign * klo * h_over_l)
    if z <= z_kink:
        return z
    alpha = k0 - c0 / c1  # k(z) = alpha + z/c1: z = (alpha + z/c1)(share + sign z h/l)
    a, b, c = sign * h_over_l / c1, alpha * sign * h_over_l + share / c1 - 1.0, alpha * share
    roots = sorted(r.real for r in np.roots([a, b, c]) if abs(r.imag) < 1e-12 and r.real > z_kink)
    return roots[0]


@pytest.mark.parametrize("name", ["urban_fwd", "urban_awd", "sc19"])
def test_min_rate_crossings_are_node_pairs_by_hand(name):
    """Where an axle's minimum-rate cap k(z) N_i(z) (Annex 5 loads N1 = P (b + z h)/l, N2 = P (a - z h)/l)
    equals the whole demand z P: front z = k (b/l) / (1 - k h/l), rear z = k (a/l) / (1 + k h/l) with k = 0.2
    below the rule's kink at 0.1 g, and the quadratic of k(z) = 0.2 + (z - 0.1)/0.85 above it (by hand, from
    the model's geometry). On a car driven on both axles each is a node with one SWITCH_GAP_G above it on the
    braking-rate axis (the SC19's optimum jumps there from all-front to all-rear regen); on the front-driven
    car neither (the front regen only kinks there)."""
    from blendopt.design.axes import min_rate_crossings
    from blendopt.physics.vehicle import VehicleModel

    pb = load_problem(name)
    m = VehicleModel.from_problem(pb)
    reg = pb.regulation
    args = (reg.min_rate_k_offset, reg.min_rate_intercept, reg.min_rate_slope, reg.min_rate_k_range[0])
    front = _crossing_by_hand(*args, m.b_m / m.l_m, +1.0, m.h_m / m.l_m)
    rear = _crossing_by_hand(*args, m.a_m / m.l_m, -1.0, m.h_m / m.l_m)
    assert min_rate_crossings(pb) == pytest.approx(sorted([front, rear]), abs=1e-12)
    kind = "robust" if name == "sc19" else "grid"
    z = design_axes(pb, DesignSpec.from_problem(pb, "parallel", kind))[0].values
    both_axles = name != "urban_fwd"  # a node pair only where regen can move to the other axle
    for zc in (front, rear):
        for node in (zc, zc + SWITCH_GAP_G):
            assert (np.min(np.abs(z - node)) < 1e-11) == both_axles, (zc, node)
    if name == "sc19":
        assert front == pytest.approx(0.0937, abs=5e-4)


def test_cutoff_without_fade_is_a_node_pair():
    """The SC19's motors stop regenerating at 1142.8 rpm with no fade (a step of the envelope): v_c = 1142.8 x
    2 pi / 60 / 14.5 x r = 7.0 km/h by hand; the speed axis holds v_c (no regen) and v_c (1 + 1e-6) (all of it),
    so no cell spans the step."""
    from blendopt.design.axes import SPEED_LIMIT_GAP

    pb = load_problem("sc19")
    u = pb.powertrain.units[0]
    v_c = u.motor.regen_cutoff_rpm * 2.0 * math.pi / 60.0 / u.gear_ratio * pb.powertrain.wheel_radius_m * 3.6
    assert v_c == pytest.approx(7.0, abs=0.01)
    speeds = design_axes(pb, DesignSpec.from_problem(pb, "parallel", "robust"))[1].values
    for v in (v_c, v_c * (1.0 + SPEED_LIMIT_GAP)):
        assert np.min(np.abs(speeds - v)) < 1e-9, v


def test_identical_axles_keep_one_allocation_below_the_crossing(sc19_table):
    """Below the front crossing (0.0937 g) the SC19's four identical motors store the most with all regen on one
    axle (the map's efficiency rises with torque there: at 157 N and 24 km/h all on one axle gives 849 W, half
    and half 745 W), and the two axles tie. Every node there with regen puts it all on one axle, the same axle
    at every node: never an all-rear node beside an all-front one (their straight line is the half-and-half
    split; before the tie rule and the crossing's node pair the table alternated, 90 % of the bound on NEDC)."""
    from blendopt.design.axes import min_rate_crossings

    pb, table = sc19_table
    z = table.axes[0].values
    low = (z > 0) & (z <= min_rate_crossings(pb)[0] + 1e-12)
    f, r = table.values[low, ..., 0], table.values[low, ..., 1]
    some = (f + r) > 1.0
    assert some.any()
    front_only = f[some] >= (1 - 1e-6) * (f[some] + r[some])
    rear_only = r[some] >= (1 - 1e-6) * (f[some] + r[some])
    assert front_only.all() or rear_only.all(), (int(front_only.sum()), int(rear_only.sum()), int(some.sum()))


@pytest.fixture(scope="module")
def sc19_full_table():
    from blendopt.design.grid import design_table

    pb = load_problem("sc19")
    return pb, design_table(pb, "parallel", "robust")


def test_simulator_splits_a_soc_table_at_the_soc_of_each_interval(sc19_full_table):
    """A table reads the SoC itself: the SC19 starts NEDC full (SoC 1.0, where the table stores nothing), so a
    split made once at the start SoC and redone only where the charge limit scales the motors' capacity kept
    zero regen at intervals the battery could take (NEDC: 17.13 Wh where the split at each interval's own SoC
    gives 17.41). Every braking interval's regen is the strategy's split at the SoC before that interval (the
    motors' capacity at its speed, scaled to the charge limit there as the simulator's battery pass does)."""
    from blendopt.physics import battery as bat
    from blendopt.sim.simulate import simulate
    from blendopt.strategies import make_strategy

    pb, table = sc19_full_table
    s = make_strategy("optimal", pb, table=table)
    assert s.soc_dependent
    assert pb.simulation.initial_soc == 1.0
    df = simulate(pb, s, "nedc").trace.to_dataframe()
    soc_before = df["soc"].to_numpy()
    regen = (df["regen_front_n"] + df["regen_rear_n"]).to_numpy()
    brake = (df["regen_front_n"] + df["regen_rear_n"] + df["friction_front_n"] + df["friction_rear_n"]).to_numpy()
    k = np.nonzero(brake > 1.0)[0]
    assert (regen[k] > 1.0).sum() > 50 and soc_before[k].max() < 1.0 - 1e-4
    v = df["v_mid_mps"].to_numpy()[k]
    cap = s.capacity.scale_to_battery(*s.capacity.motor_limits_n(v), v,
                                      np.minimum(bat.max_charge_power_w(pb.battery, soc_before[k]), np.inf))
    expect = s.split_force(brake[k], v, soc_before[k], pb.simulation.road_grip, df["grade_rad"].to_numpy()[k],
                           capacity=cap)
    np.testing.assert_allclose(df["regen_front_n"].to_numpy()[k], expect.regen_front_n, atol=1e-6)
    np.testing.assert_allclose(df["regen_rear_n"].to_numpy()[k], expect.regen_rear_n, atol=1e-6)


def test_a_soc_table_on_a_drive_without_braking(sc19_full_table):
    """A drive that never brakes (40 s from rest at 0.5 m/s^2, to 72 km/h): nothing to split, the battery only
    discharges (the SoC-reading table's pass crashed on the empty set of braking intervals, found on an i3 trip).
    The SoC falls at least by the wheel energy over Q V_max (the pack's charge at its ceiling voltage: the
    terminal voltage of a discharging pack is below it, and the drive's losses only add), by hand."""
    from blendopt.cycles import Cycle
    from blendopt.sim.simulate import simulate
    from blendopt.strategies import make_strategy

    pb, table = sc19_full_table
    s = make_strategy("optimal", pb, table=table)
    t = np.arange(0.0, 41.0)
    k = simulate(pb, s, Cycle(name="pull", time_s=t, speed_mps=0.5 * t, source="test")).kpis
    assert k.regen_energy_kwh == 0.0 and k.braking_energy_kwh == 0.0
    b = pb.battery
    drop = k.traction_energy_kwh * 3.6e6 / (b.capacity_as * b.cells_series * b.cell_max_voltage_v)
    assert drop > 1e-3
    assert k.soc_start - k.soc_end >= drop
