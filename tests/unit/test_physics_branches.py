"""Closed forms for physics branches that mutation testing (mutmut on blendopt/physics) found unchecked:
locking at speed (road load in the balance), the rear-first and front-first orders of a fixed line, the
regulation's utilisation of an unloaded axle, a step regen taper and the battery scaling of regen capacity."""

import dataclasses
import math

import numpy as np
import pytest

from blendopt import load_problem
from blendopt.physics import battery as bat
from blendopt.physics import braking
from blendopt.physics.limits import regen_capacity
from blendopt.physics.vehicle import VehicleModel

# the urban car of Table 1.1 (laden): CG 1.25 m behind the front axle, 1.45 m ahead of the rear, h 0.6 m
A, B, H, L = 1.25, 1.45, 0.6, 2.7


@pytest.mark.parametrize("phi, expected_first", [(0.737, "front"), (0.45, "rear")])
@pytest.mark.parametrize("v", [0.0, 30.0])
def test_lock_limited_decel_locks_the_named_axle_at_exactly_mu(urban, phi, expected_first, v):
    """At the returned deceleration d the car brakes F = m d - R(v) (eq. 1.4) and the axle said to lock
    has utilised adhesion exactly mu, the other less (checked with the axle loads' own function).
    At 30 m/s drag and rolling resistance are part of F, so a wrong sign of R is caught."""
    laden = VehicleModel.from_problem(urban, "laden")
    mu = 0.5 if expected_first == "front" else 0.9
    d, front_first = braking.lock_limited_decel(laden, phi, mu, v)
    force = laden.mass_kg * float(d) - float(laden.road_load_n(v))
    assert force > 0
    f1, f2, _ = braking.adhesion_utilisation(laden, phi * force, (1 - phi) * force, v)
    locking, other = (f1, f2) if bool(front_first) else (f2, f1)
    assert float(locking) == pytest.approx(mu, rel=1e-9)
    assert float(other) < mu
    assert ("front" if bool(front_first) else "rear") == expected_first


def test_lock_limited_decel_rear_closed_form_at_standstill(urban):
    """Rear first: (1 - phi) m g z = mu m g (a - h z)/l, z = mu a/((1 - phi) l + mu h) (no road load at v = 0)."""
    laden = VehicleModel.from_problem(urban, "laden")
    phi, mu = 0.45, 0.9
    d, front_first = braking.lock_limited_decel(laden, phi, mu)
    assert not bool(front_first)
    assert float(d) / 9.81 == pytest.approx(mu * A / ((1 - phi) * L + mu * H), rel=1e-12)
    # and the braking efficiency of eq. 1.11 at standstill is z/mu
    assert float(braking.braking_efficiency(laden, phi, mu)) == pytest.approx(float(d) / 9.81 / mu, rel=1e-12)


def test_lock_order_changes_at_the_ideal_crossing(urban):
    """A fixed front share phi meets the ideal curve where phi = (b + h z)/l, z* = (phi l - b)/h
    (0.900 g for the urban car's 0.737): front locks first below, rear above."""
    laden = VehicleModel.from_problem(urban, "laden")
    phi = 0.737
    z_star = (phi * L - B) / H
    assert z_star == pytest.approx(0.8998, abs=1e-4)
    below = braking.lock_order(laden, phi, np.linspace(0.05, z_star - 0.01, 12))
    above = braking.lock_order(laden, phi, np.linspace(z_star + 0.01, 1.3, 12))
    assert set(below) == {"front"} and set(above) == {"rear"}
    # exactly on the ideal split both axles use the same adhesion
    assert braking.lock_order(laden, (B + H * 0.5) / L, 0.5)[()] == "both"


def test_efficient_grip_range_ends_where_eq_1_11_is_the_threshold(urban):
    """At standstill eta(mu) = z(mu)/mu with z the lock-limited rate of the closed forms above; the
    returned range's ends sit where eta crosses 0.9 (to the function's mu grid step of 1e-4)."""
    laden = VehicleModel.from_problem(urban, "laden")
    phi = 0.737

    def eta(mu):
        z_front = mu * B / (phi * L - mu * H) if phi * L - mu * H > 0 else np.inf
        z_rear = mu * A / ((1 - phi) * L + mu * H)
        return min(z_front, z_rear) / mu

    lo, hi = braking.efficient_grip_range(laden, phi, 0.9)
    assert eta(lo) >= 0.9 - 1e-9 and eta(lo - 2e-4) < 0.9
    assert eta(hi) >= 0.9 - 1e-9 and eta(hi + 2e-4) < 0.9


def test_regulation_utilisation_of_an_unloaded_rear_axle(urban):
    """Annex 5 loads N2 = P (a - z h)/l vanish at z = a/h = 2.083: beyond, a rear force means infinite
    utilisation and no rear force means none; the front is T1/N1 with N1 = P (b + z h)/l."""
    laden = VehicleModel.from_problem(urban, "laden")
    w = laden.weight_n
    z = 2.5
    k1, k2, rate = braking.ece_utilisation(laden, np.array([z * w, z * w - 100.0]), np.array([0.0, 100.0]))
    np.testing.assert_allclose(rate, z)
    assert k2[0] == 0.0 and k2[1] == np.inf
    np.testing.assert_allclose(k1, np.array([z * w, z * w - 100.0]) / (w * (B + z * H) / L), rtol=1e-12)
    # a loaded rear at 0.5 g: T2/N2 by hand
    k1, k2, _ = braking.ece_utilisation(laden, 0.3 * w, 0.2 * w)
    assert float(k2) == pytest.approx(0.2 / ((A - 0.5 * H) / L), rel=1e-12)
    assert float(k1) == pytest.approx(0.3 / ((B + 0.5 * H) / L), rel=1e-12)


def test_ece_check_split_band_of_a_rear_biased_line(urban):
    """phi = 0.60 puts the rear above the front from z* = (phi l - b)/h = 0.283 g; the stability band runs
    from there to the range's end (0.8 g), its largest excess at 0.8 g by hand."""
    laden = VehicleModel.from_problem(urban, "laden")
    phi = 0.60
    verdict = braking.ece_check_line(laden, urban.regulation, phi, step_g=0.001)
    bands = [dict(b) for b in verdict.bands if dict(b)["rule"] == "stability"]
    assert len(bands) == 1
    z_star = (phi * L - B) / H
    assert bands[0]["from_g"] == pytest.approx(z_star, abs=0.0011)
    assert bands[0]["to_g"] == pytest.approx(0.8, abs=1e-9)
    z = 0.8
    excess = (1 - phi) * z / ((A - z * H) / L) - phi * z / ((B + z * H) / L)
    assert bands[0]["max_excess"] == pytest.approx(excess, rel=1e-9)
    assert bands[0]["at_g"] == pytest.approx(0.8)
    assert "0.80 g" in verdict.detail


def test_step_regen_taper(urban):
    """regen_full_below_soc = regen_max_soc: full regen below it, none at or above it."""
    b = dataclasses.replace(urban.battery, regen_full_below_soc=0.8, regen_max_soc=0.8)
    np.testing.assert_array_equal(bat.regen_soc_factor(b, np.array([0.2, 0.7999, 0.8, 0.9])), [1, 1, 0, 0])
    # linear taper of the urban pack: (0.80 - s)/0.05
    np.testing.assert_allclose(bat.regen_soc_factor(urban.battery, np.array([0.7, 0.76, 0.775, 0.85])),
                               [1.0, 0.8, 0.5, 0.0], rtol=1e-12)


def test_battery_scaling_fits_the_charge_power_and_keeps_the_axle_ratio():
    """Two axles with motors: where the motor-limited capacity draws more DC power than the battery
    takes, both axles are scaled by one factor so the DC power equals the limit (1e-9); elsewhere the
    capacity is unchanged."""
    cap = regen_capacity(load_problem("urban_awd"))
    v = np.array([5.0, 10.0, 20.0, 30.0, 40.0])
    front, rear = cap.motor_limits_n(v)
    assert np.all(rear > 0) and np.all(front > 0)
    p_need = -cap.dc_power_w(front, rear, v)
    p_max = np.array([0.3, 0.5, 0.7, 2.0, 0.9]) * p_need  # one point (30 m/s) not binding
    sf, sr = cap.scale_to_battery(front, rear, v, p_max)
    binding = p_need > p_max
    np.testing.assert_allclose(-cap.dc_power_w(sf, sr, v)[binding], p_max[binding], rtol=1e-9)
    np.testing.assert_allclose(sf / front, sr / rear, rtol=1e-12)
    assert sf[~binding][0] == front[~binding][0] and sr[~binding][0] == rear[~binding][0]
    assert np.all(sf[binding] < front[binding])


# --- two different drive units on one axle (the several-units branch of axle_electrical_power_w) -------------
# Synthetic: motor A (1 x, gear 10, eta_t 0.95, flat map 0.90) and motor B (2 x, gear 8, eta_t 0.90, flat map
# 0.80) on the front axle, r = 0.3 m. Flat maps make every DC power a closed form: a tyre force F_k on unit k
# at v gives P = F_k v / (eta_t eta_m) in traction and F_k v eta_t eta_m in regeneration.
R_W = 0.3


def _flat_map(eta):
    from blendopt.params import EfficiencyMap

    return EfficiencyMap(speed_rpm=np.array([0.0, 20000.0]), torque_nm=np.array([-400.0, 400.0]),
                         eta=np.full((2, 2), eta))


def _two_unit_axle(rear=False):
    from blendopt.params import DriveUnit, Motor, Powertrain

    ma = Motor(name="a", peak_torque_nm=200.0, peak_power_w=50e3, max_speed_rpm=12000.0, regen_peak_torque_nm=100.0,
               regen_peak_power_w=30e3, regen_cutoff_rpm=500.0, regen_fade_start_rpm=1500.0, efficiency=_flat_map(0.9))
    mb = Motor(name="b", peak_torque_nm=150.0, peak_power_w=36e3, max_speed_rpm=11000.0, regen_peak_torque_nm=80.0,
               regen_peak_power_w=20e3, regen_cutoff_rpm=500.0, regen_fade_start_rpm=1000.0, efficiency=_flat_map(0.8))
    units = (DriveUnit(axle="front", motor=ma, count=1, gear_ratio=10.0, transmission_efficiency=0.95),
             DriveUnit(axle="front", motor=mb, count=2, gear_ratio=8.0, transmission_efficiency=0.90))
    if rear:
        units = units + (DriveUnit(axle="rear", motor=ma, count=1, gear_ratio=10.0, transmission_efficiency=0.95),)
    return Powertrain(units=units, wheel_radius_m=R_W)


# at v = 10 m/s: motor A turns at 10/0.3*10 = 333.3 rad/s, motor B at 266.7 rad/s (both above the fade start)
# regen:    A min(100, 30e3/333.3 = 90) = 90 N m,   F_A = 1 x 90 x 10/(0.95 x 0.3) = 3157.89 N
#           B min(80, 20e3/266.7 = 75) = 75 N m,    F_B = 2 x 75 x 8/(0.90 x 0.3) = 4444.44 N
# traction: A min(200, 50e3/333.3 = 150) = 150 N m, F_A = 150 x 10 x 0.95/0.3 = 4750 N
#           B min(150, 36e3/266.7 = 135) = 135 N m, F_B = 2 x 135 x 8 x 0.90/0.3 = 6480 N
V10 = 10.0
REGEN_LIM = (90 * 10 / (0.95 * R_W), 2 * 75 * 8 / (0.90 * R_W))
TRACTION_LIM = (150 * 10 * 0.95 / R_W, 2 * 135 * 8 * 0.90 / R_W)


def test_two_units_force_limits_by_hand():
    """The axle's force limits are the sums of the two units' limits worked out above."""
    from blendopt.physics import powertrain as pt_mod

    pt = _two_unit_axle()
    assert float(pt_mod.regen_force_limit_n(pt, "front", V10)) == pytest.approx(sum(REGEN_LIM), rel=1e-12)
    assert float(pt_mod.traction_force_limit_n(pt, "front", V10)) == pytest.approx(sum(TRACTION_LIM), rel=1e-12)
    assert float(pt_mod.regen_force_limit_n(pt, "rear", V10)) == 0.0


def test_two_units_share_the_force_in_proportion_to_their_limits():
    """Regen and traction at 10 m/s, as an array with both signs: the force is shared F_k = F lim_k/sum(lim)
    with the regen limits for F < 0 and the traction limits for F > 0; the DC power is the units' closed
    forms summed (regen negative)."""
    from blendopt.physics import powertrain as pt_mod

    pt = _two_unit_axle()
    # 0.5 N and 0.01 N (0.1 W): still traction (traction limits, gear and motor losses added)
    f = np.array([-3000.0, 2000.0, -7000.0, 9000.0, 0.5, 0.01])
    got = pt_mod.axle_electrical_power_w(pt, "front", f, np.full(6, V10))

    def by_hand(force):
        lim = REGEN_LIM if force < 0 else TRACTION_LIM
        shares = [x / sum(lim) for x in lim]
        etas = (0.95 * 0.9, 0.90 * 0.8)
        if force < 0:
            return sum(force * s * V10 * e for s, e in zip(shares, etas, strict=True))
        return sum(force * s * V10 / e for s, e in zip(shares, etas, strict=True))

    np.testing.assert_allclose(got, [by_hand(x) for x in f], rtol=1e-12)
    assert got[0] < 0 < got[1]
    # a scalar force gives a scalar (0-d) power with the same value
    assert float(pt_mod.axle_electrical_power_w(pt, "front", -3000.0, V10)) == pytest.approx(by_hand(-3000.0),
                                                                                            rel=1e-12)
    # no unit on the rear axle: no power, in the broadcast shape of force and speed
    for force, speed, shape in ((f, V10, (6,)), (-3000.0, np.full(3, V10), (3,)), (f[:, None], np.ones(3), (6, 3))):
        zero = pt_mod.axle_electrical_power_w(pt, "rear", force, speed)
        assert zero.shape == shape and not np.any(zero)


def test_two_units_where_only_one_has_a_small_limit():
    """Just above A's cut-off (1.571 m/s: A at 500.06 rpm, fade (n - 500)/1000, B below its 500 rpm cut-off)
    A's regen limit is 100 N m x 10/(0.95 x 0.3) x fade, a fraction of a newton: A takes the whole force,
    P = F v eta_t eta_m of A."""
    from blendopt.physics import powertrain as pt_mod

    pt = _two_unit_axle()
    v = 1.571
    n_a = v / R_W * 10 * 60 / (2 * math.pi)
    lim_a = 100 * 10 / (0.95 * R_W) * (n_a - 500) / 1000
    assert 0 < lim_a < 1
    assert float(pt_mod.regen_force_limit_n(pt, "front", v)) == pytest.approx(lim_a, rel=1e-9)
    assert float(pt_mod.axle_electrical_power_w(pt, "front", -200.0, v)) == pytest.approx(-200.0 * v * 0.95 * 0.9,
                                                                                         rel=1e-12)


def test_two_units_share_equally_where_neither_has_a_limit():
    """Below both cut-offs (1 m/s: A at 318 rpm, B at 255 rpm, cut-off 500 rpm) neither unit can regenerate,
    and above both speed limits (45 m/s: A at 14324 > 12000 rpm, B at 11459 > 11000 rpm) neither can drive:
    a demanded force is then split equally (1/2 each), P = F/2 v (eta_A + eta_B) in regen and
    F/2 v (1/eta_A + 1/eta_B) in traction (eta_k = eta_t eta_m of unit k)."""
    from blendopt.physics import powertrain as pt_mod

    pt = _two_unit_axle(rear=True)
    assert float(pt_mod.regen_force_limit_n(pt, "front", 1.0)) == 0.0
    assert float(pt_mod.traction_force_limit_n(pt, "front", 45.0)) == 0.0
    ea, eb = 0.95 * 0.9, 0.90 * 0.8
    got = pt_mod.axle_electrical_power_w(pt, "front", np.array([-500.0, 800.0]), np.array([1.0, 45.0]))
    np.testing.assert_allclose(got, [-500.0 / 2 * 1.0 * (ea + eb), 800.0 / 2 * 45.0 * (1 / ea + 1 / eb)], rtol=1e-12)
    # the rear axle has one unit: its own closed form, F v eta_t eta_m (flat map), whatever the limits
    np.testing.assert_allclose(pt_mod.axle_electrical_power_w(pt, "rear", -500.0, 10.0), -500.0 * 10.0 * ea,
                               rtol=1e-12)


# --- road loads and axle loads with every aerodynamic term on, at speed and on a slope ----------------------
# The urban car (m 1500 kg, a 1.25, b 1.45, h 0.6, l 2.7) with C_x 0.4, S 2.0 m^2, C_z S 1.5 m^2 (30 % front),
# drag acting at 0.45 m, f = 0.012 + 4e-6 V^2; rho 1.2, g 9.81. At 20 m/s: q = 1/2 1.2 400 = 240 Pa, drag
# 240 x 0.4 x 2.0 = 192 N, downforce 240 x 1.5 = 360 N (108 front, 252 rear), f = 0.012 + 4e-6 x 400 = 0.0136.
def _aero_car(urban):
    veh = urban.vehicle
    aero = dataclasses.replace(veh.aero, drag_coefficient=0.4, frontal_area_m2=2.0, downforce_area_m2=1.5,
                               downforce_front_share=0.3, drag_height_m=0.45)
    rr = dataclasses.replace(veh.rolling_resistance, f0=0.012, k_s2pm2=4e-6)
    return VehicleModel(dataclasses.replace(veh, aero=aero, rolling_resistance=rr), urban.environment, "laden")


def test_road_loads_with_downforce_and_speed_dependent_rolling(urban):
    """Drag, downforce and road load at 20 m/s and 5 % uphill / downhill by hand (eqs. 1.4, 3.1-3.3):
    R = drag + f (W cos a + C_z q) + W sin a; at standstill only the grade remains."""
    m = _aero_car(urban)
    w = 1500 * 9.81
    assert float(m.dynamic_pressure_pa(20.0)) == pytest.approx(240.0, rel=1e-12)
    assert float(m.drag_n(20.0)) == pytest.approx(192.0, rel=1e-12)
    df, dr = m.downforce_n(20.0)
    assert (float(df), float(dr)) == (pytest.approx(108.0, rel=1e-12), pytest.approx(252.0, rel=1e-12))
    for slope in (0.05, -0.05):
        a = math.atan(slope)
        rolling = 0.0136 * (w * math.cos(a) + 360.0)
        assert float(m.rolling_resistance_n(20.0, a)) == pytest.approx(rolling, rel=1e-12)
        assert float(m.road_load_n(20.0, a)) == pytest.approx(192.0 + rolling + w * math.sin(a), rel=1e-12)
        assert float(m.road_load_n(0.0, a)) == pytest.approx(w * math.sin(a), rel=1e-12)
        assert float(m.rolling_resistance_n(0.0, a)) == pytest.approx(0.0, abs=1e-9)
        # creeping at 0.5 m/s rolls: f = 0.012 + 4e-6 x 0.25, C_z q = 0.225 N, drag 0.12 N
        creep = 0.5 * 1.2 * 0.25
        assert float(m.road_load_n(0.5, a)) == pytest.approx(
            creep * 0.8 + (0.012 + 1e-6) * (w * math.cos(a) + creep * 1.5) + w * math.sin(a), rel=1e-12)
        # a 2000 N tyre brake force decelerates by (F + R)/m (eq. 1.4)
        assert float(m.decel_from_brake_force(2000.0, 20.0, a)) == pytest.approx(
            (2000.0 + 192.0 + rolling + w * math.sin(a)) / 1500.0, rel=1e-12)


def test_axle_loads_with_downforce_drag_moment_and_grade(urban):
    """Moments about each contact patch at 20 m/s, 3 m/s^2, 5 % downhill: F_z1 = (W (b cos a - h sin a)
    + m d h - D h_D)/l + L_f (a < 0 downhill moves load forward) and F_z2 likewise; the two sum to
    W cos a + C_z q."""
    m = _aero_car(urban)
    w, d, a = 1500 * 9.81, 3.0, math.atan(-0.05)
    fz1, fz2 = m.axle_loads_n(d, 20.0, a)
    by_hand_1 = (w * (B * math.cos(a) - H * math.sin(a)) + 1500 * d * H - 192.0 * 0.45) / L + 108.0
    by_hand_2 = (w * (A * math.cos(a) + H * math.sin(a)) - 1500 * d * H + 192.0 * 0.45) / L + 252.0
    assert float(fz1) == pytest.approx(by_hand_1, rel=1e-12)
    assert float(fz2) == pytest.approx(by_hand_2, rel=1e-12)
    assert float(fz1 + fz2) == pytest.approx(w * math.cos(a) + 360.0, rel=1e-12)


def test_vehicle_defaults_are_standstill_on_the_level(urban):
    """Without speed and grade: F = m g z at rest, d = F/m, no rolling resistance at rest and f W (no grade)
    at speed, static axle loads."""
    m = VehicleModel.from_problem(urban, "laden")
    w = 1500 * 9.81
    assert float(m.brake_force_demand_n(0.3)) == pytest.approx(0.3 * w, rel=1e-12)
    assert float(m.decel_from_brake_force(3000.0)) == pytest.approx(2.0, rel=1e-12)
    assert float(m.rolling_resistance_n(10.0)) == pytest.approx(0.01 * w, rel=1e-12)
    assert float(m.road_load_n(10.0)) == pytest.approx(0.01 * w + 0.5 * 1.2 * 0.66 * 100, rel=1e-12)
    fz1, fz2 = m.axle_loads_n(0.0)
    assert (float(fz1), float(fz2)) == (pytest.approx(w * B / L, rel=1e-12), pytest.approx(w * A / L, rel=1e-12))


def test_brake_force_demand_on_a_slope_and_where_road_loads_suffice(urban):
    """The issue's steady 50 km/h down 6 % of the urban car needs W sin a - f W cos a - drag = 658 N of
    braking at z = 0; on the level at 0.3 g it is m g z - R; a demand the road loads exceed needs none."""
    m = VehicleModel.from_problem(urban, "laden")
    w, v, a = 1500 * 9.81, 50 / 3.6, math.atan(-0.06)
    drag = 0.5 * 1.2 * 0.3 * 2.2 * v * v
    need = -w * math.sin(a) - 0.01 * w * math.cos(a) - drag
    assert need == pytest.approx(658.0, abs=0.5)
    assert float(m.brake_force_demand_n(0.0, v, a)) == pytest.approx(need, rel=1e-12)
    assert float(m.brake_force_demand_n(0.3, v)) == pytest.approx(w * 0.3 - 0.01 * w - drag, rel=1e-12)
    # 0.005 g at 100 km/h: drag (510 N) + rolling (147 N) exceed m g z = 73.6 N: no brake force, exactly
    np.testing.assert_array_equal(m.brake_force_demand_n(np.array([0.005, 0.0]), 100 / 3.6), [0.0, 0.0])


# --- a toy R-int pack with every limit reachable, by hand -----------------------------------------------------
# 100 s x 2 p cells of 3 Ah, 0.05 ohm: pack R = 0.05 x 100/2 = 2.5 ohm, capacity 6 Ah = 21600 A s. Cell OCV
# 3.2 / 3.7 / 4.1 V at SoC 0.1 / 0.5 / 0.9 (pack 320 / 370 / 410 V, clamped outside). Cell window 3.0-4.2 V
# (pack 300-420 V); cell currents 16 A charge, 10 A discharge (pack 32 A, 20 A). Regen tapers 0.8 -> 0.9,
# no discharge at or below 0.2.
def _toy_pack(**over):
    from blendopt.params import Battery, OcvCurve

    kw = dict(cells_series=100, cells_parallel=2, cell_capacity_ah=3.0, cell_nominal_voltage_v=3.7,
              cell_resistance_ohm=0.05, cell_max_voltage_v=4.2, cell_min_voltage_v=3.0,
              cell_max_charge_current_a=16.0, cell_max_discharge_current_a=10.0,
              ocv=OcvCurve(soc=np.array([0.1, 0.5, 0.9]), ocv_v=np.array([3.2, 3.7, 4.1])),
              regen_full_below_soc=0.8, regen_max_soc=0.9, discharge_min_soc=0.2)
    kw.update(over)
    return Battery(**kw)


# SoC:             0.05 (clamped) 0.3      0.5      0.85               0.95 (clamped)
# E [V]:           320            345      370      405                410
# charge: i [A]    32 (current)   30 (V)   20 (V)   6 (V) x taper 0.5  0 (taper)
#         P=(E+Ri)i 12800         12600    8400     3 x 412.5=1237.5   0
TOY_SOC = np.array([0.05, 0.3, 0.5, 0.85, 0.95])
TOY_OCV = np.array([320.0, 345.0, 370.0, 405.0, 410.0])
TOY_CHARGE_W = np.array([12800.0, 12600.0, 8400.0, 1237.5, 0.0])


def test_toy_pack_ocv_and_charge_limits_by_hand():
    """Pack OCV (linear between nodes, clamped outside) and the charge power at the current, voltage and
    taper limits, vectorised and per SoC (ScalarPack); a pack charge-power limit of 10 kW cuts the first two."""
    b = _toy_pack()
    pack = bat.ScalarPack(b)
    np.testing.assert_allclose(bat.ocv_v(b, TOY_SOC), TOY_OCV, rtol=1e-12)
    np.testing.assert_allclose([pack.ocv_v(s) for s in TOY_SOC], TOY_OCV, rtol=1e-12)
    assert pack.ocv_v(0.1) == pytest.approx(320.0) and pack.ocv_v(0.9) == pytest.approx(410.0)
    np.testing.assert_allclose(bat.max_charge_current_a(b, TOY_SOC), [32.0, 30.0, 20.0, 3.0, 0.0], rtol=1e-12,
                               atol=1e-12)
    np.testing.assert_allclose(bat.max_charge_power_w(b, TOY_SOC), TOY_CHARGE_W, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose([pack.max_charge_power_w(s) for s in TOY_SOC], TOY_CHARGE_W, rtol=1e-12, atol=1e-9)
    capped = _toy_pack(pack_max_charge_power_w=10e3)
    expect = np.minimum(TOY_CHARGE_W, 10e3)
    np.testing.assert_allclose(bat.max_charge_power_w(capped, TOY_SOC), expect, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose([bat.ScalarPack(capped).max_charge_power_w(s) for s in TOY_SOC], expect, rtol=1e-12,
                               atol=1e-9)
    # a step taper at 0.9: full current (6 A at the voltage limit) at 0.85, P = (405 + 15) 6 = 2520 W; none at 0.9
    step = _toy_pack(regen_full_below_soc=0.9)
    np.testing.assert_allclose(bat.max_charge_power_w(step, np.array([0.85, 0.9])), [2520.0, 0.0], rtol=1e-12)
    assert bat.ScalarPack(step).max_charge_power_w(0.85) == pytest.approx(2520.0, rel=1e-12)
    assert bat.ScalarPack(step).max_charge_power_w(0.9) == 0.0


def test_toy_pack_discharge_limits_by_hand():
    """Discharge: at 0.3 the voltage floor binds, i = (345 - 300)/2.5 = 18 A, P = 300 x 18 = 5400 W; at 0.8
    (E 400 V) the 20 A current limit, P = (400 - 50) 20 = 7000 W; none at or below 0.2. With a 1.0 V cell
    floor and 1000 A cells the power maximum binds: i = E/(2R) = 80 A, P = E^2/(4R) = 16000 W; a 6 kW pack
    limit caps the 7000 W."""
    b = _toy_pack()
    pack = bat.ScalarPack(b)
    soc = np.array([0.15, 0.2, 0.3, 0.8])
    expect = np.array([0.0, 0.0, 5400.0, 7000.0])
    np.testing.assert_allclose(bat.max_discharge_power_w(b, soc), expect, rtol=1e-12)
    np.testing.assert_allclose([pack.max_discharge_power_w(s) for s in soc], expect, rtol=1e-12)
    assert pack.max_discharge_power_w(0.2001) > 0.0 and float(bat.max_discharge_power_w(b, 0.2001)) > 0.0
    wide = _toy_pack(cell_min_voltage_v=1.0, cell_max_discharge_current_a=1000.0)
    assert float(bat.max_discharge_power_w(wide, 0.8)) == pytest.approx(16000.0, rel=1e-12)
    assert bat.ScalarPack(wide).max_discharge_power_w(0.8) == pytest.approx(16000.0, rel=1e-12)
    capped = _toy_pack(pack_max_discharge_power_w=6e3)
    np.testing.assert_allclose(bat.max_discharge_power_w(capped, soc), [0.0, 0.0, 5400.0, 6000.0], rtol=1e-12)
    assert bat.ScalarPack(capped).max_discharge_power_w(0.8) == pytest.approx(6000.0, rel=1e-12)


def test_toy_pack_current_for_power_and_step_by_hand():
    """At SoC 0.5 (E 370 V, R 2.5 ohm) P = (E - R I) I: 6400 W discharge is I = (370 - 270)/5 = 20 A; 8400 W
    charge is I = (370 - 470)/5 = -20 A; 20 kW exceeds E^2/(4R) = 13690 W and gives I = E/(2R) = 74 A.
    A 10 s step at 20 A takes 200 A s of 21600 A s, terminal 370 - 50 = 320 V, chemical power 370 x 20 W."""
    b = _toy_pack()
    pack = bat.ScalarPack(b)
    for p, i in ((6400.0, 20.0), (-8400.0, -20.0), (20e3, 74.0), (0.0, 0.0)):
        assert float(bat.current_for_power_a(b, 0.5, p)) == pytest.approx(i, rel=1e-12, abs=1e-12)
        assert pack.current_for_power_a(0.5, p) == pytest.approx(i, rel=1e-12, abs=1e-12)
    assert float(bat.terminal_voltage_v(b, 0.5, -20.0)) == pytest.approx(420.0, rel=1e-12)
    soc_next, i, u, chem = bat.step(b, 0.5, 6400.0, 10.0)
    assert float(soc_next) == pytest.approx(0.5 - 200.0 / 21600.0, rel=1e-12)
    assert (float(i), float(u), float(chem)) == (pytest.approx(20.0), pytest.approx(320.0), pytest.approx(7400.0))


def test_design_capacity_is_unlimited_on_driven_axles_only():
    """inf on each driven axle, 0 on the other, in the broadcast shape of speed and SoC."""
    from blendopt.physics.limits import DesignCapacity

    for axles, expect in ((("front",), (np.inf, 0.0)), (("rear",), (0.0, np.inf)), (("front", "rear"), (np.inf,) * 2)):
        f, r = DesignCapacity(axles)(np.array([1.0, 2.0, 3.0]), 0.5)
        assert f.shape == r.shape == (3,)
        assert np.all(f == expect[0]) and np.all(r == expect[1])
    f, _ = DesignCapacity(("front",))(np.zeros((2, 1)), np.zeros(4))
    assert f.shape == (2, 4)


def test_regen_limits_of_the_two_unit_axle_and_the_toy_pack_by_hand():
    """Front: units A and B above, rear: a unit A. At 10 m/s the motor limits are 7602.3 N front and 3157.9 N
    rear; their DC power is F_k v eta_t eta_m summed: A 3157.9 x 10 x 0.855 = 27000 W, B 4444.4 x 10 x 0.72 =
    32000 W, rear 27000 W, 86000 W in all. The toy pack at SoC 0.5 accepts 8400 W, so (flat maps: power
    linear in force) both axles are scaled by 8400/86000; at 0.95 it accepts nothing; without a battery the
    motor limits stand; at 1 m/s (below the cut-offs) there is nothing to scale."""
    from blendopt.physics.limits import RegenLimits

    pt = _two_unit_axle(rear=True)
    front, rear = sum(REGEN_LIM), REGEN_LIM[0]
    free = RegenLimits(pt, None)
    np.testing.assert_allclose(free.motor_limits_n(V10), (front, rear), rtol=1e-12)
    assert float(free.dc_power_w(front, rear, V10)) == pytest.approx(-86000.0, rel=1e-12)
    # half the front limit: each unit runs at half its own, -(27000 + 32000)/2 W; the rear brakes 1000 N
    assert float(free.dc_power_w(front / 2, 1000.0, V10)) == pytest.approx(-29500.0 - 1000.0 * 10 * 0.855, rel=1e-12)
    unlimited = free.battery_limit_w(np.array([0.5, 0.9]))
    assert unlimited.shape == (2,) and np.all(unlimited == np.inf)
    f, r = free(np.array([V10, V10]), 0.5)
    np.testing.assert_allclose(f, front, rtol=1e-12)
    np.testing.assert_allclose(r, rear, rtol=1e-12)
    limited = RegenLimits(pt, _toy_pack())
    np.testing.assert_allclose(limited.battery_limit_w(np.array([0.5, 0.95])), [8400.0, 0.0], atol=1e-9)
    f, r = limited(np.array([V10, V10, 1.0]), np.array([0.5, 0.95, 0.5]))
    np.testing.assert_allclose(f, [front * 8400 / 86000, 0.0, 0.0], rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(r, [rear * 8400 / 86000, 0.0, 0.0], rtol=1e-9, atol=1e-9)
    assert float(limited.total_n(V10, 0.5)) == pytest.approx((front + rear) * 8400 / 86000, rel=1e-9)
    assert float(limited.total_n(V10)) == pytest.approx((front + rear) * 8400 / 86000, rel=1e-9)  # SoC 0.5


def test_battery_scaling_of_a_sub_watt_regen():
    """At 1.571 m/s only unit A of each axle regenerates, a fraction of a newton (fade just above its cut-off),
    P = 2 F_A v 0.855, under a watt; the toy pack at SoC 0.9 - 1e-5 (taper 1e-4, E = 410 - 0.001 V, voltage
    limit (420 - E)/2.5 A) accepts (E + R i) i, less still: both axles scale by that ratio."""
    from blendopt.physics.limits import RegenLimits

    pt = _two_unit_axle(rear=True)
    v = 1.571
    lim_a = 100 * 10 / (0.95 * R_W) * (v / R_W * 10 * 60 / (2 * math.pi) - 500) / 1000
    p_need = 2 * lim_a * v * 0.95 * 0.9
    s = 0.9 - 1e-5
    e = 410.0 - 0.001
    i = (420.0 - e) / 2.5 * 1e-4
    p_max = (e + 2.5 * i) * i
    assert p_max < p_need < 1.0
    f, r = RegenLimits(pt, _toy_pack())(v, s)
    np.testing.assert_allclose([float(f), float(r)], [lim_a * p_max / p_need] * 2, rtol=1e-6)


# --- braking at speed and the regulation's line, by hand (urban car laden; drag 0.5 x 1.2 x 0.66 v^2 at 0.6 m,
# rolling 0.01 W) ----------------------------------------------------------------------------------------------
W_URBAN = 1500 * 9.81


def _drag(v):
    return 0.5 * 1.2 * 0.3 * 2.2 * v * v


def test_ideal_curve_at_speed_by_hand(urban):
    """At 20 m/s and 0.5 g the brakes supply F = m g z - drag - f W and the loads are those at d = g z with
    the drag moment: F_x1 = F (W b + m g z h - D h_D)/(l W); a 0.01 g demand at 30 m/s is met by the road
    loads alone (0 N on both axles)."""
    laden = VehicleModel.from_problem(urban, "laden")
    v, z = 20.0, 0.5
    force = W_URBAN * z - _drag(v) - 0.01 * W_URBAN
    share = (W_URBAN * B + 1500 * 9.81 * z * H - _drag(v) * 0.6) / L / W_URBAN
    f1, f2 = braking.ideal_curve_n(laden, np.array([z, 0.01]), np.array([v, 30.0]))
    np.testing.assert_allclose(f1, [force * share, 0.0], rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(f2, [force * (1 - share), 0.0], rtol=1e-12, atol=1e-9)


def test_ideal_crossing_and_braking_efficiency_at_speed_by_hand(urban):
    """Point A of a fixed share phi: phi W = F_z1(d) = (W b - D h_D)/l + m h d/l (loads sum to W without
    downforce), so z* = (phi l - b + D h_D/W)/h; at standstill 0.900 g for the design 0.737; a share below
    b/l = 0.537 never meets the ideal curve (NaN). Braking efficiency at 30 m/s on mu 0.5, front locking
    first: phi (m d - R) = mu (A1 + m h d/l) with A1 = (W b - D h_D)/l, eta = (m d - R)/(mu W)."""
    laden = VehicleModel.from_problem(urban, "laden")
    phi, v = 0.737, 30.0
    assert float(braking.ideal_crossing_decel_g(laden, phi)) == pytest.approx((phi * L - B) / H, rel=1e-12)
    d_h = _drag(v) * 0.6
    assert float(braking.ideal_crossing_decel_g(laden, phi, v)) == pytest.approx(
        (phi * L - B + d_h / W_URBAN) / H, rel=1e-12)
    assert np.isnan(braking.ideal_crossing_decel_g(laden, 0.5))
    mu, r = 0.5, _drag(v) + 0.01 * W_URBAN
    a1, slope = (W_URBAN * B - d_h) / L, 1500 * H / L
    d = (mu * a1 + phi * r) / (phi * 1500 - mu * slope)
    assert float(braking.braking_efficiency(laden, phi, mu, v)) == pytest.approx((1500 * d - r) / (mu * W_URBAN),
                                                                                rel=1e-12)


def test_lock_order_at_speed(urban):
    """At 40 m/s the drag moment (D h_D/W = 0.0258) moves point A of the 0.737 line from 0.8998 g to
    z* = (phi l - b + D h_D/W)/h = 0.9431 g (in demanded deceleration, road loads included): at 0.92 g the
    front locks first at speed and the rear at rest; at 0.948 g the rear in both."""
    laden = VehicleModel.from_problem(urban, "laden")
    z_star = (0.737 * L - B + _drag(40.0) * 0.6 / W_URBAN) / H
    assert 0.92 < z_star < 0.948
    assert list(braking.lock_order(laden, 0.737, np.array([0.92, 0.948]), 40.0)) == ["front", "rear"]
    assert list(braking.lock_order(laden, 0.737, np.array([0.92, 0.948]))) == ["rear", "rear"]


def test_lock_limited_decel_where_the_front_never_locks(urban):
    """phi = 0.2 on mu = 1.0: phi m < mu m h/l (the front's load grows faster than its force), so only the rear
    can lock: z = mu a/((1 - phi) l + mu h) = 1.25/2.76 at rest."""
    laden = VehicleModel.from_problem(urban, "laden")
    assert 0.2 < 1.0 * H / L
    d, front_first = braking.lock_limited_decel(laden, np.array([0.2, 0.737]), np.array([1.0, 0.5]))
    assert float(d[0]) / 9.81 == pytest.approx(1.0 * A / (0.8 * L + 1.0 * H), rel=1e-12)
    assert not bool(front_first[0]) and bool(front_first[1])
    assert float(d[1]) / 9.81 == pytest.approx(0.5 * B / (0.737 * L - 0.5 * H), rel=1e-12)


def test_efficient_grip_range_defaults_and_grid_ends(urban):
    """Default threshold 0.9: the same range as asked for explicitly; at threshold 0.5 every mu of the grid
    0.01..1.5 qualifies (front-first eta = b/(phi l - mu h) >= 0.73, rear-first a/((1 - phi) l + mu h) >= 0.77),
    so the range is the grid's ends exactly. At 30 m/s the range ends where eta of the closed form at speed
    (front lock phi (m d - R) = mu (A1 + m h d/l), rear lock (1 - phi)(m d - R) = mu (A2 - m h d/l)) crosses 0.9."""
    laden = VehicleModel.from_problem(urban, "laden")
    phi = 0.737
    assert braking.efficient_grip_range(laden, phi) == braking.efficient_grip_range(laden, phi, 0.9)
    assert braking.efficient_grip_range(laden, phi, 0.5) == (0.01, 1.5)
    v = 30.0
    r, dh = _drag(v) + 0.01 * W_URBAN, _drag(v) * 0.6
    a1, a2, slope = (W_URBAN * B - dh) / L, (W_URBAN * A + dh) / L, 1500 * H / L

    def eta(mu):
        d_front = (mu * a1 + phi * r) / (phi * 1500 - mu * slope)
        d_rear = (mu * a2 + (1 - phi) * r) / ((1 - phi) * 1500 + mu * slope)
        return (1500 * min(d_front, d_rear) - r) / (mu * W_URBAN)

    lo, hi = braking.efficient_grip_range(laden, phi, 0.9, speed_mps=v)
    assert eta(lo) >= 0.9 - 1e-9 and eta(lo - 2e-4) < 0.9
    assert eta(hi) >= 0.9 - 1e-9 and eta(hi + 2e-4) < 0.9
    assert (lo, hi) != braking.efficient_grip_range(laden, phi, 0.9)


def test_ideal_curve_default_speed_is_standstill(urban):
    """At rest 0.5 g needs F = m g z, split (b + z h)/l to the front."""
    laden = VehicleModel.from_problem(urban, "laden")
    f1, f2 = braking.ideal_curve_n(laden, 0.5)
    assert float(f1) == pytest.approx(0.5 * W_URBAN * (B + 0.5 * H) / L, rel=1e-12)
    assert float(f2) == pytest.approx(0.5 * W_URBAN * (A - 0.5 * H) / L, rel=1e-12)


def test_ece_limit_line_by_hand(urban):
    """The minimum-rate line k(z) = 0.2 + (z - 0.1)/0.85 up to z_hi = 0.1 + 0.85 x 0.6 = 0.61: front force
    k N1 with N1 = W (b + z h)/l, the rear the rest of z W; at 0.12 g k N1 exceeds z W (front takes all);
    below 0.1 g (k at its floor 0.2) and above 0.61 g the line is not drawn (NaN)."""
    laden = VehicleModel.from_problem(urban, "laden")
    z = np.array([0.05, 0.12, 0.3, 0.6, 0.62])
    f1, f2 = braking.ece_limit_line_n(laden, urban.regulation, z)
    k = 0.2 + (z - 0.1) / 0.85
    n1 = W_URBAN * (B + z * H) / L
    assert k[1] * n1[1] > z[1] * W_URBAN
    np.testing.assert_allclose(f1[1:4], [z[1] * W_URBAN, k[2] * n1[2], k[3] * n1[3]], rtol=1e-12)
    np.testing.assert_allclose(f2[1:4], z[1:4] * W_URBAN - f1[1:4], rtol=1e-12, atol=1e-9)
    assert np.isnan(f1[0]) and np.isnan(f1[4]) and np.isnan(f2[0]) and np.isnan(f2[4])


def test_bands_of_an_excess_profile():
    """Runs of excess above tol, each with its first and last rate and its largest excess: a run at the start,
    one in the middle, one at the end; a point at exactly tol is not a violation."""
    z = np.round(np.arange(1, 10) * 0.1, 12)
    excess = np.array([0.2, 0.1, 0.0, 0.05, 0.3, 0.2, 1e-3, 0.01, 0.02])
    bands = braking._bands(z, excess, 1e-3)
    assert bands == [
        {"from_g": 0.1, "to_g": 0.2, "max_excess": 0.2, "at_g": 0.1},
        {"from_g": 0.4, "to_g": 0.6, "max_excess": 0.3, "at_g": 0.5},
        {"from_g": 0.8, "to_g": 0.9, "max_excess": 0.02, "at_g": 0.9},
    ]
    assert braking._bands(z, np.zeros(9), 1e-6) == []


def test_ece_check_line_reaches_1_g(urban):
    """With the stability rule extended to 1 g, a rear-biased line (phi 0.45, rear above front from 0 g on:
    phi < b/l) is flagged from the grid's first rate, the step 0.001 g, to exactly 1.000 g, its largest excess
    at 1 g: (1 - phi) z l/(a - z h) - phi z l/(b + z h) at z = 1."""
    laden = VehicleModel.from_problem(urban, "laden")
    reg = dataclasses.replace(urban.regulation, stability_decel_range_g=(0.0, 1.0))
    phi = 0.45
    verdict = braking.ece_check_line(laden, reg, phi)
    band = next(dict(b) for b in verdict.bands if dict(b)["rule"] == "stability")
    assert band["from_g"] == pytest.approx(0.001, rel=1e-9) and band["to_g"] == pytest.approx(1.0, rel=1e-12)
    excess = (1 - phi) * L / (A - H) - phi * L / (B + H)
    assert band["max_excess"] == pytest.approx(excess, rel=1e-9) and band["at_g"] == pytest.approx(1.0)
    assert verdict.compliant is False and verdict.rule == "stability" and verdict.decel_g == pytest.approx(0.001)
    # the message: each broken rule's band, largest excess and where; the rear-first line also uses more than
    # the minimum-rate rule allows (rear k = 0.55 z l/(a - z h) reaches 0.78 at 0.5 g, allowed 0.67)
    first, second = verdict.detail.split("; ")
    assert first == f"rear utilised adhesion above front for 0.001-1.000 g, at most +{excess:.3f} at 1.00 g"
    assert second.startswith("utilised adhesion above the minimum-rate limit (eq. 1.13) for 0.")
    coarse = braking.ece_check_line(laden, reg, phi, step_g=0.01)
    assert dict(coarse.bands[0])["from_g"] == pytest.approx(0.01, rel=1e-9)
    # the check covers 0 < z <= 1 g even where the regulation's range goes on (stability to 1.5 g)
    wide = braking.ece_check_line(laden, dataclasses.replace(reg, stability_decel_range_g=(0.0, 1.5)), phi)
    assert dict(wide.bands[0])["to_g"] == pytest.approx(1.0, rel=1e-12)


def test_design_line_is_compliant(urban):
    """The laden design line (0.737, crossing at 0.9 g) keeps the front above the rear below 0.9 g and, at
    the minimum-rate rule's end 0.61 g, uses k1 = 0.737 z l/(b + z h) = 0.668 < 0.8: compliant."""
    laden = VehicleModel.from_problem(urban, "laden")
    z = 0.61
    assert 0.737 * z * L / (B + z * H) < 0.2 + (z - 0.1) / 0.85
    verdict = braking.ece_check_line(laden, urban.regulation, 0.737)
    assert verdict.compliant is True and verdict.bands == () and verdict.detail is None


# --- the PMSM + inverter loss model (physics/machine.py) against its closed forms -----------------------------
# Round constants: K_t 0.5 N m/A, R_ph 0.1 ohm, back-EMF 0.05 V/rpm (line rms), 4 pole pairs, L_d 0.1 mH,
# L_q 0.2 mH, 100 W speed loss at 10000 rpm (40 % ~ n), V_0 1 V, r_0 0.01 ohm, f_sw t_sw 0.01, V_dc 400 V.
def _pmsm(**over):
    from blendopt.physics.machine import PmsmLossModel

    kw = dict(torque_constant_nm_per_a=0.5, phase_resistance_ohm=0.1, back_emf_v_per_rpm=0.05, pole_pairs=4,
              d_inductance_h=1e-4, q_inductance_h=2e-4, speed_loss_at_rated_w=100.0, rated_speed_rpm=10000.0,
              speed_loss_linear_share=0.4, inverter_on_voltage_v=1.0, inverter_on_resistance_ohm=0.01,
              inverter_switching_fraction=0.01, dc_voltage_v=400.0)
    kw.update(over)
    return PmsmLossModel(**kw)


def test_pmsm_flux_linkage_gives_the_back_emf():
    """psi_m omega_e is the phase peak back-EMF: x sqrt(3/2) it is the line rms, 0.05 V/rpm x n."""
    from blendopt.physics import machine

    psi = machine.flux_linkage_wb(_pmsm())
    for n in (1000.0, 7000.0):
        omega_e = n * 2 * math.pi / 60 * 4
        assert psi * omega_e * math.sqrt(1.5) == pytest.approx(0.05 * n, rel=1e-12)
    assert machine.flux_linkage_wb(_pmsm(pole_pairs=2)) == pytest.approx(2 * psi, rel=1e-12)


def test_pmsm_phase_current_with_and_without_field_weakening():
    """Below the voltage limit I = |T|/K_t, no d-current (1000 rpm: psi_lim = 400/sqrt(3)/omega_e = 0.551 Wb
    against psi_m = 0.097 Wb). At 8000 rpm (psi_lim 0.0689 Wb < psi_m) the d-current puts the flux exactly on
    the limit, (psi_m + L_d i_d)^2 + (L_q i_q)^2 = psi_lim^2 (peak values), and I^2 = I_q^2 + I_d^2. Past the
    envelope (300 N m: L_q i_q alone exceeds psi_lim) i_d cancels the magnet flux, i_d = -psi_m/L_d."""
    from blendopt.physics import machine

    m = _pmsm()
    psi_m = machine.flux_linkage_wb(m)
    i, i_d = machine.phase_current_a(m, np.array([10.0, -10.0, 0.0]), 1000.0)
    np.testing.assert_allclose(i, [20.0, 20.0, 0.0], rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(i_d, [0.0, 0.0, 0.0])
    omega_e = 8000 * 2 * math.pi / 60 * 4
    psi_lim = 400 / math.sqrt(3) / omega_e
    assert psi_lim < psi_m
    for torque in (10.0, -10.0, 0.0):
        i, i_d = machine.phase_current_a(m, torque, -8000.0)
        iq_peak = abs(torque) / 0.5 * math.sqrt(2)
        id_peak = -float(i_d) * math.sqrt(2)
        assert (psi_m + 1e-4 * id_peak) ** 2 + (2e-4 * iq_peak) ** 2 == pytest.approx(psi_lim ** 2, rel=1e-9)
        assert float(i) ** 2 == pytest.approx((abs(torque) / 0.5) ** 2 + float(i_d) ** 2, rel=1e-12)
        assert 0 < psi_m + 1e-4 * id_peak < psi_m  # the smaller of the two d-currents on the limit
    i, i_d = machine.phase_current_a(m, 300.0, 8000.0)
    assert 2e-4 * 600 * math.sqrt(2) > psi_lim
    assert float(i_d) == pytest.approx(psi_m / 1e-4 / math.sqrt(2), rel=1e-12)
    assert float(i) == pytest.approx(math.hypot(600.0, float(i_d)), rel=1e-12)


def test_pmsm_losses_with_field_weakening():
    """At 8000 rpm the current includes the field-weakening d-current (on the voltage limit, checked above):
    the losses are 3 R I^2 + 100 (0.4 x 0.8 + 0.6 x 0.64) W + the inverter's at that I, far above those of
    I_q alone."""
    from blendopt.physics import machine

    m = _pmsm()
    for torque in (10.0, -10.0, 0.0):
        i = float(machine.phase_current_a(m, torque, 8000.0)[0])
        assert i > 100.0 > abs(torque) / 0.5
        mean_abs = 2 * math.sqrt(2) / math.pi * i
        loss = 0.3 * i * i + 100 * (0.4 * 0.8 + 0.6 * 0.64) + 3 * (mean_abs + 0.01 * i * i) + 12 * mean_abs
        assert float(machine.total_loss_w(m, torque, 8000.0)) == pytest.approx(loss, rel=1e-12)


def test_pmsm_losses_by_hand():
    """Copper 3 R I^2; speed loss 100 (0.4 x + 0.6 x^2), x = n/10000 (35 W at +-5000 rpm, 100 W at 10000);
    inverter 3 (V_0 <|i|> + r_0 I^2) + 3 f_sw t_sw V_dc <|i|>, <|i|> = 2 sqrt(2)/pi I; the S1 heat budget
    3 R (I_0^2 - I_r^2)."""
    from blendopt.physics import machine

    m = _pmsm()
    assert float(machine.copper_loss_w(m, 20.0)) == pytest.approx(3 * 0.1 * 400, rel=1e-12)
    np.testing.assert_allclose(machine.speed_loss_w(m, np.array([5000.0, -5000.0, 10000.0, 0.0])),
                               [35.0, 35.0, 100.0, 0.0], rtol=1e-12)
    mean_abs = 2 * math.sqrt(2) / math.pi * 20
    expect = 3 * (1.0 * mean_abs + 0.01 * 400) + 3 * 0.01 * 400 * mean_abs
    assert float(machine.inverter_loss_w(m, 20.0)) == pytest.approx(expect, rel=1e-12)
    assert float(machine.total_loss_w(m, 10.0, 1000.0)) == pytest.approx(120.0 + 100 * (0.04 + 0.006) + expect,
                                                                        rel=1e-12)
    assert machine.speed_loss_from_thermal_rating_w(0.1, 50.0, 40.0) == pytest.approx(3 * 0.1 * (2500 - 1600))


def test_pmsm_efficiency_motoring_generating_and_floor():
    """At 10 N m and 1000 rpm P = 10 x 104.72 W and the losses L are the sum above: motoring P/(P + L),
    generating (P - L)/P; where L exceeds P while generating (0.5 N m at 100 rpm), at zero speed and at zero
    torque the value is the floor (0.01, or the one given). The grid has rows of speed, columns of torque."""
    from blendopt.physics import machine

    m = _pmsm()
    p = 10 * 1000 * 2 * math.pi / 60
    loss = float(machine.total_loss_w(m, 10.0, 1000.0))
    eta = machine.efficiency(m, np.array([10.0, -10.0]), 1000.0)
    np.testing.assert_allclose(eta, [p / (p + loss), (p - loss) / p], rtol=1e-12)
    assert float(machine.efficiency(m, -10.0, -1000.0)) == pytest.approx((p - loss) / p, rel=1e-12)
    # small motoring points: 0.5 N m at 1000 rpm (52 W) and 0.01 N m at 500 rpm (0.52 W) are P/(P + L)
    for t_small, n_small in ((0.5, 1000.0), (0.01, 500.0)):
        p_small = t_small * n_small * 2 * math.pi / 60
        i_small, x = t_small / 0.5, n_small / 10000  # no field weakening this slow
        mean_abs = 2 * math.sqrt(2) / math.pi * i_small
        loss_small = (0.3 * i_small ** 2 + 100 * (0.4 * x + 0.6 * x * x) + 3 * (mean_abs + 0.01 * i_small ** 2)
                      + 12 * mean_abs)
        assert float(machine.efficiency(m, t_small, n_small)) == pytest.approx(p_small / (p_small + loss_small),
                                                                              rel=1e-12)
    assert float(machine.total_loss_w(m, -0.5, 100.0)) > 0.5 * 100 * 2 * math.pi / 60
    np.testing.assert_array_equal(machine.efficiency(m, np.array([-0.5, 10.0, 0.0]), np.array([100.0, 0.0, 500.0])),
                                  [0.01, 0.01, 0.01])
    assert float(machine.efficiency(m, -0.5, 100.0, floor=0.05)) == 0.05
    grid = machine.efficiency_grid(m, [100.0, 1000.0, 3000.0], [-10.0, 10.0])
    assert grid.shape == (3, 2)
    np.testing.assert_allclose(grid[1], eta[::-1], rtol=1e-12)  # columns -10, +10 N m
    assert float(grid[0, 0]) == pytest.approx(float(machine.efficiency(m, -10.0, 100.0)), rel=1e-12)
    assert machine.efficiency_grid(m, [100.0], [-0.5], floor=0.2)[0, 0] == 0.2


def test_pmsm_constants_are_range_checked():
    from blendopt.errors import ParameterError

    with pytest.raises(ParameterError, match="pole_pairs"):
        _pmsm(pole_pairs=0)


def test_fade_speeds_of_the_two_unit_axle():
    """v = n 2 pi/60 / i r: fade start A 1500 rpm / 10 x 0.3 = 4.712 m/s, B 1000 rpm / 8 x 0.3 = 3.927 m/s;
    cut-off A 500 rpm -> 1.571 m/s, B -> 1.963 m/s. The highest of each: (4.712, 1.963) m/s, from different
    units; motor and vehicle speed are inverse (10 m/s is 3183.1 rpm on unit A)."""
    from blendopt.physics import powertrain as pt_mod

    pt = _two_unit_axle()
    start, cut = pt_mod.regen_fade_speeds_mps(pt)
    assert start == pytest.approx(1500 * 2 * math.pi / 60 / 10 * R_W, rel=1e-12)
    assert cut == pytest.approx(500 * 2 * math.pi / 60 / 8 * R_W, rel=1e-12)
    ua = pt.units[0]
    assert float(pt_mod.motor_speed_rpm(ua, 10.0, R_W)) == pytest.approx(10 / R_W * 10 * 60 / (2 * math.pi), rel=1e-12)
    assert float(pt_mod.vehicle_speed_mps(ua, 10 / R_W * 10 * 60 / (2 * math.pi), R_W)) == pytest.approx(10.0, rel=1e-12)


def test_design_shares_and_the_minimum_rate_limit_by_hand(urban):
    """Eq. 1.10: the line through point A at 0.9 g has front share (b + h z*)/l = (1.45 + 0.54)/2.7 = 0.737.
    Eq. 1.8: the ideal front share is F_z1/(F_z1 + F_z2): (b + z h)/l at rest, with the drag moment at
    20 m/s, and on a 10 % downhill (W cos a in the sum, W sin a h/l more on the front). The minimum-rate limit
    k(z) = 0.2 + (z - 0.1)/0.85, floored at 0.2, none (inf) above z_hi = 0.61."""
    laden = VehicleModel.from_problem(urban, "laden")
    state = urban.vehicle.load_states["laden"]
    assert braking.kb_front_share_for_crossing(state, L, 0.9) == pytest.approx((B + H * 0.9) / L, rel=1e-12)
    assert float(braking.ideal_front_share(laden, 0.5)) == pytest.approx((B + 0.5 * H) / L, rel=1e-12)
    share_v = (W_URBAN * B + W_URBAN * 0.5 * H - _drag(20.0) * 0.6) / L / W_URBAN
    assert float(braking.ideal_front_share(laden, 0.5, 20.0)) == pytest.approx(share_v, rel=1e-12)
    a = math.atan(-0.1)
    fz1 = (W_URBAN * (B * math.cos(a) - H * math.sin(a)) + W_URBAN * 0.5 * H) / L
    assert float(braking.ideal_front_share(laden, 0.5, 0.0, a)) == pytest.approx(fz1 / (W_URBAN * math.cos(a)),
                                                                               rel=1e-12)
    lim = braking.ece_front_utilisation_limit(urban.regulation, np.array([0.05, 0.3, 0.61, 0.7]))
    np.testing.assert_allclose(lim[:3], [0.2, 0.2 + 0.2 / 0.85, 0.8], rtol=1e-12)
    assert lim[3] == np.inf


def test_ece_verdict_as_dict():
    v = braking.EceVerdict(False, "stability", 0.3, "rear above front",
                           ((("at_g", 0.8), ("from_g", 0.3), ("rule", "stability")),))
    assert v.as_dict() == {"ece_compliant": False, "rule": "stability", "decel_g": 0.3, "detail": "rear above front",
                           "bands": [{"at_g": 0.8, "from_g": 0.3, "rule": "stability"}]}
    assert braking.EceVerdict(True).as_dict() == {"ece_compliant": True, "rule": None, "decel_g": None,
                                                  "detail": None, "bands": []}


def test_regen_fade_step_and_narrow_ramp():
    """A step fade (start = cut-off = 500 rpm) regenerates above the cut-off only, none at it; a ramp of
    0.5 rpm is still a ramp: (n - 500)/0.5 = 0.5 at 500.25 rpm."""
    from blendopt.physics import powertrain as pt_mod

    motor = _two_unit_axle().units[0].motor
    step = dataclasses.replace(motor, regen_fade_start_rpm=500.0)
    np.testing.assert_array_equal(pt_mod.regen_fade(step, np.array([499.0, 500.0, 501.0, -501.0])), [0, 0, 1, 1])
    narrow = dataclasses.replace(motor, regen_fade_start_rpm=500.5)
    np.testing.assert_allclose(pt_mod.regen_fade(narrow, np.array([500.0, 500.25, 501.0])), [0.0, 0.5, 1.0],
                               rtol=1e-9)


def test_bilinear_map_inside_its_cells_and_clamped_outside():
    """A 3 x 4 map with kinks along both axes, evaluated by hand: bilinear in the cell holding the point,
    the edge value past either axis (speed sign ignored)."""
    from blendopt.params import EfficiencyMap
    from blendopt.physics import powertrain as pt_mod

    eta = np.array([[0.50, 0.60, 0.70, 0.75],    # 0 rpm
                    [0.80, 0.70, 0.90, 0.95],    # 1000 rpm
                    [0.85, 0.75, 0.92, 0.96]])   # 3000 rpm; columns -100, 0, 50, 100 N m
    emap = EfficiencyMap(speed_rpm=np.array([0.0, 1000.0, 3000.0]), torque_nm=np.array([-100.0, 0.0, 50.0, 100.0]),
                         eta=eta)
    cases = [  # (torque, speed, by hand)
        (25.0, 2000.0, 0.5 * (0.5 * 0.70 + 0.5 * 0.90) + 0.5 * (0.5 * 0.75 + 0.5 * 0.92)),
        (-50.0, 500.0, 0.5 * (0.5 * 0.50 + 0.5 * 0.60) + 0.5 * (0.5 * 0.80 + 0.5 * 0.70)),
        (75.0, 3000.0, 0.5 * 0.92 + 0.5 * 0.96),
        (75.0, -2500.0, 0.25 * (0.5 * 0.90 + 0.5 * 0.95) + 0.75 * (0.5 * 0.92 + 0.5 * 0.96)),
        (-150.0, -4000.0, 0.85), (200.0, 5000.0, 0.96), (-100.0, 0.0, 0.50), (-100.0, 250.0, 0.575),
    ]
    t, n, expect = (np.array(c) for c in zip(*cases, strict=True))
    np.testing.assert_allclose(pt_mod.efficiency(emap, t, n), expect, rtol=1e-12)


def test_regen_envelope_capped_to_the_measured_map_and_zero_at_the_speed_limit():
    """beyond = 'cap' limits regen to the measured torque range (-80 N m of a map drawn to -100 N m), so
    motor A regenerates 80 N m, not its 100 N m, below its power corner; traction and regen are zero at and
    above the speed limit (12000 rpm)."""
    from blendopt.params import EfficiencyMap
    from blendopt.physics import powertrain as pt_mod

    motor = _two_unit_axle().units[0].motor
    capped = dataclasses.replace(motor, efficiency=EfficiencyMap(
        speed_rpm=np.array([0.0, 20000.0]), torque_nm=np.array([-100.0, 400.0]), eta=np.full((2, 2), 0.9),
        beyond="cap", measured_torque_nm=(-80.0, 400.0)))
    np.testing.assert_allclose(pt_mod.max_regen_torque_nm(capped, np.array([2000.0, -2000.0])), [80.0, 80.0])
    assert float(pt_mod.max_regen_torque_nm(motor, 2000.0)) == pytest.approx(100.0)
    for fn in (pt_mod.max_regen_torque_nm, pt_mod.max_torque_nm):
        np.testing.assert_array_equal(fn(motor, np.array([12000.0, 15000.0])), [0.0, 0.0])
    # below the limit: constant power, 30 kW / (11000 rpm) regen and 50 kW traction
    assert float(pt_mod.max_regen_torque_nm(motor, 11000.0)) == pytest.approx(30e3 / (11000 * math.pi / 30), rel=1e-12)
    assert float(pt_mod.max_torque_nm(motor, 11000.0)) == pytest.approx(50e3 / (11000 * math.pi / 30), rel=1e-12)


def test_split_and_utilisation_defaults_are_standstill_on_the_level(urban):
    """At rest on the level a total force F brakes at z = F/W and the ideal split is F (b + z h)/l front;
    the utilisations are F_xi over the loads at that z (both equal on the ideal split)."""
    laden = VehicleModel.from_problem(urban, "laden")
    force = 0.4 * W_URBAN
    f1, f2 = braking.ideal_split_n(laden, force)
    assert float(f1) == pytest.approx(force * (B + 0.4 * H) / L, rel=1e-12)
    assert float(f2) == pytest.approx(force * (A - 0.4 * H) / L, rel=1e-12)
    u1, u2, z = braking.adhesion_utilisation(laden, 0.3 * force, 0.7 * force)
    assert float(z) == pytest.approx(0.4, rel=1e-12)
    assert float(u1) == pytest.approx(0.3 * 0.4 * L / (B + 0.4 * H), rel=1e-12)
    assert float(u2) == pytest.approx(0.7 * 0.4 * L / (A - 0.4 * H), rel=1e-12)


def test_toy_pack_within_a_volt_of_its_voltage_limits():
    """Discharge with the cell floor at 3.385 V (pack 338.5 V) at SoC 0.25 (E = 338.75 V): i = 0.25/2.5 =
    0.1 A, P = 338.5 x 0.1 = 33.85 W; with the floor at 3.39 V (339 V > E) nothing. Charge with the cell
    ceiling at 4.1025 V (410.25 V) at SoC 0.9 (E 410 V, taper moved to 0.95-0.99): i = 0.1 A, P = 41.025 W."""
    for b, s, discharge in ((_toy_pack(cell_min_voltage_v=3.385), 0.25, 33.85), (_toy_pack(cell_min_voltage_v=3.39), 0.25, 0.0)):
        assert float(bat.max_discharge_power_w(b, s)) == pytest.approx(discharge, rel=1e-9, abs=1e-9)
        assert bat.ScalarPack(b).max_discharge_power_w(s) == pytest.approx(discharge, rel=1e-9, abs=1e-9)
    high = _toy_pack(cell_max_voltage_v=4.1025, regen_full_below_soc=0.95, regen_max_soc=0.99)
    assert float(bat.max_charge_current_a(high, 0.9)) == pytest.approx(0.1, rel=1e-9)
    assert float(bat.max_charge_power_w(high, 0.9)) == pytest.approx(41.025, rel=1e-9)
    assert bat.ScalarPack(high).max_charge_power_w(0.9) == pytest.approx(41.025, rel=1e-9)
    # a ceiling 0.1 V below E: no charge at all
    full = _toy_pack(cell_max_voltage_v=4.099, regen_full_below_soc=0.95, regen_max_soc=0.99)
    assert bat.ScalarPack(full).max_charge_power_w(0.9) == 0.0 and float(bat.max_charge_power_w(full, 0.9)) == 0.0
