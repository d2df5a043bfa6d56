"""Cycle-level upper bound on the energy any blending strategy can put into the battery.

The speed trace is given (backward, as in the simulator's backward mode), so
every interval's brake demand D_k, speed v_k and the axle normal loads are
known numbers. A convex programme over the whole cycle (cvxpy, solved with
Clarabel) chooses, per braking interval, friction front/rear and the regen
force of every drive unit and maximises the energy into the battery
terminals, the simulator's ``regen_energy_kwh`` (integral of max(-U I, 0)).
Every model in it is a *relaxation*: the set of splits it lets through
contains every split any strategy could run under the same rules, and its
power model never gives less than the real one. Its optimum is therefore an
upper bound on what every strategy (heuristic, table, or one that knows the
whole cycle in advance) can recover. The argument for each part follows.

Notation: interval k has length dt_k [s], mean speed v_k [m/s], brake demand
D_k = -(m a_k + road load_k) > 0 [N] (the simulator's wheel force with the
sign turned) and physical normal loads F_z1, F_z2 at the deceleration
(D_k + road load)/m and that speed
(:meth:`~blendopt.physics.vehicle.VehicleModel.axle_loads_n`). ECE R13H is
read in its own frame (Annex 5, as the simulator checks it): braking rate
z_k = D_k/(m g) and loads N1, N2 = static + z h P/l. The option
``rate_basis='vehicle'`` reads R13H with the physical loads at the car's
deceleration instead (the simulator before the R13H rework); ``'either'``
takes the hull of the two (valid under both readings).

Constraints (exact, not relaxed)
--------------------------------
* Force balance: F_f + F_r + sum_u R_u = D_k; every force >= 0.
  Where D_k exceeds the grip of both axles, mu (F_z1 + F_z2), the brakes give
  that much and the rest is unmet (as the simulator's ABS does).
* Motor envelope with the low-speed fade: 0 <= R_u <= R_u,max(v_k), the
  drive unit's regen force limit (:func:`~blendopt.physics.powertrain.unit_regen_force_limit_n`).
  Each drive unit has its own variable; the simulator shares an axle's force
  between the units of that axle in proportion to their limits, which is one
  choice among those allowed here.
* Force-fade cap (option): sum_u R_u <= cap.
* Architecture: ``series`` leaves F_f, F_r free; ``parallel`` puts friction
  on the fixed K_b line, F_f (1 - phi) = phi F_r.

Axle force rules: one interval per step
---------------------------------------
With D_k fixed, every rule on the axle forces is a rule on the front axle
total F_1 = F_f + sum_front R_u alone (F_2 = D_k - F_1), and each is an
interval: grip F_1 <= mu F_z1 and D - F_1 <= mu F_z2; R13H's stability rule
(rear utilisation not above front, for z in the regulation's range)
F_1 >= D N1/(N1 + N2); its minimum-rate rule (eq. 1.13 for every k, as
:func:`~blendopt.physics.braking.ece_max_utilisation` states it: both axles'
utilisation at most k_allowed(z) up to the rule's last rate)
D - k_allowed N2 <= F_1 <= k_allowed N1. The option ``stability='every'``
adds the rear at or below its ideal share (physical loads) at every rate.
Their intersection is one interval, imposed exactly. Where it is empty (no
split meets every rule within grip, e.g. a demand near the grip limit), the
minimum-rate rule is dropped there and grip and stability kept (a superset;
:attr:`BoundResult.rule_relaxed_steps` counts those steps).

Stored power: the concave upper envelope of the map-based curve
--------------------------------------------------------------
At interval k the speed is known, so the DC power a unit sends for a regen
force R is one function of R alone: P_u(R) = v eta_t eta(T(R), n) R with
T = R r eta_t/(i n_motors) (:func:`~blendopt.physics.powertrain.unit_electrical_power_w`,
the simulator's own function). With the map bilinear in (speed, torque) and
the speed fixed, eta is linear in T between the map's torque nodes (constant
beyond the measured range, where the map is clamped), so P_u is a quadratic
on each cell of R between the nodes; this premise is checked at run time at
every cell's midpoint. The programme constrains the stored power s_u by
s_u <= env_u(R_u), the least concave function above the samples of P_u
(nodes, ``samples_per_cell`` points inside each cell, and R_max), plus a
margin: between two samples h apart, a quadratic with P'' < 0 can rise above
the chord by at most |P''| h^2 / 8, and where P'' >= 0 it lies below the
chord, so env_u + max |P''| h^2/8 >= P_u on [0, R_max]. Hence any real split
gives s_u = P_u(R_u) inside the feasible set. Losses on this side: gear and
motor/inverter losses enter through P_u, and the envelope can only
under-count them (a valid upper bound). The envelope is exact where the
optimum sits at R = 0 or R = R_max or on a concave stretch of the curve;
where the map's efficiency rises with torque (P_u convex) it lies above
P_u, and that is this relaxation's only gap (see :attr:`BoundResult.exact_energy_kwh`).

Battery terminals, the charge limit and the SoC
-----------------------------------------------
Energy into the terminals is max(P_dc - P_aux, 0) per braking interval (U I
at the terminals is the DC bus power less the auxiliary load; the R-int loss
R I^2 is inside the battery, behind the terminals, and is *not* subtracted:
``regen_energy_kwh`` counts terminal energy). The objective uses
w_k sum_u s_u with w_k = 1 - P_aux/Y_k, the chord of the convex
max(P - P_aux, 0) over [0, Y_k], Y_k an upper bound of the DC power at k; a
convex function lies below its chord, so this over-estimates (exact when
P_aux = 0).

The simulator limits the regen DC power to the pack's charge limit at the
SoC at the start of the interval, P_max(SoC) (cell current, cell voltage with
R-int, SoC taper, pack power: :func:`~blendopt.physics.battery.max_charge_power_w`;
the R-int loss sits here, on the side of the limit: the terminal power the
pack accepts includes it). The programme uses sum_u s_u <= g(sigma_k), g the
concave upper envelope, over the SoC range the cycle can reach, of an upper
bound of P_max on each of ``soc_cells`` cells (from the OCV's extremes on the
cell, exact for the piecewise-linear OCV, and the taper at the cell's low end):
g >= P_max on the whole range.

SoC dynamics are relaxed to two linear inequalities per interval that every
real trajectory satisfies. The real SoC rises by c dt/Q on a charging
interval, c = (-E + sqrt(E^2 + 4 R y))/(2 R) for terminal power y >= 0, and
falls by I dt/Q on a discharging one, I = (E - sqrt(E^2 - 4 R x))/(2 R). With
the OCV E inside [E_lo, E_hi] over the reachable SoC range, the increment
h(y) lies between the chord of h_min (h at E_hi for y >= 0, at E_lo for
y < 0; h_min is concave, so its chord is below it) and the line
y/E_lo + P_aux (1/E_lo - 1/E_hi) (c <= y/E: the R-int loss only slows the
SoC; I >= x/E). Traction intervals (power known in backward mode) give an
interval of SoC change. The reachable SoC range (a corridor at every step,
also imposed on sigma) follows from the same increments with no regen and
with the most regen, iterated with the OCV range it implies; each iteration
stays valid because the OCV range it uses contains every reachable SoC.

Optimum and certificate
-----------------------
The bound is the optimum of this programme, which contains every real
strategy: ``recoverable_energy_kwh`` >= any strategy's ``regen_energy_kwh``
(up to Clarabel's tolerances, 1e-8 relative). Its own split, evaluated with
the exact map and the pack's real SoC and limit (regen scaled down where the
limit binds), is a strategy too: ``exact_energy_kwh`` <= the best any
strategy can do <= ``recoverable_energy_kwh``. Their difference measures the
relaxations' gap on that cycle.

References: thesis eqs. 1.4-1.13, 3.1-3.4, 4.1; ECE R13H Annex 5.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from blendopt.cycles import Cycle, get_cycle
from blendopt.errors import BlendoptError
from blendopt.params import Battery, DriveUnit, SimulationParams
from blendopt.physics import battery as bat
from blendopt.physics import braking
from blendopt.physics import powertrain as ptm
from blendopt.physics.vehicle import VehicleModel
from blendopt.units import J_PER_KWH

ARCHITECTURES = ("series", "parallel")
STABILITY_RULES = ("regulation", "every")  # the names of [design] stability_margin
RATE_BASES = ("brakes", "vehicle", "either")
PROBLEM_CAP = "problem"  # fade cap as the problem defines it (see default_fade_cap_n)



def _stability_rule(stability: str) -> str:
    """The stability rule's name ('always', its name before 0.x, is read as 'every')."""
    stability = "every" if stability == "always" else stability
    if stability not in STABILITY_RULES:
        raise BlendoptError(f"stability: expected one of {', '.join(STABILITY_RULES)}, got {stability!r}")
    return stability


# numerical scaling of the programme's variables: forces in kN, powers in kW, SoC in 1e-3
_F = 1e3
_P = 1e3
_S = 1e-3


# ---------------------------------------------------------------------------
# The cycle's demand (backward)
# ---------------------------------------------------------------------------


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class CycleDemand:
    """Per-interval quantities of a speed trace a backward run fixes (arrays of length N-1).

    ``brake_force_n`` is the tyre brake force the cycle demands [N] (0 where
    the car pulls or stands), ``traction_dc_power_w`` the motors' DC power
    while pulling [W] (the simulator's traction split).
    """

    name: str
    dt_s: np.ndarray
    speed_mps: np.ndarray
    grade_rad: np.ndarray
    brake_force_n: np.ndarray
    traction_dc_power_w: np.ndarray

    @property
    def braking(self) -> np.ndarray:
        """Intervals in which the brakes act."""
        return self.brake_force_n > 0.0

    @property
    def braking_energy_kwh(self) -> float:
        """Energy the brakes must absorb at the wheels [kWh] (Table 2.1)."""
        return float(np.sum(self.brake_force_n * self.speed_mps * self.dt_s)) / J_PER_KWH


def traction_dc_power_w(powertrain, traction_n, speed_mps):
    """DC power [W] of the motors for a traction force [N] at speeds [m/s].

    The force is shared between the axles as the simulator shares it
    (:func:`blendopt.physics.powertrain.traction_split_n`).
    """
    v = np.asarray(speed_mps, dtype=float)
    f = np.asarray(traction_n, dtype=float)
    if powertrain is None:
        return np.zeros_like(f)
    tr_f, tr_r, _ = ptm.traction_split_n(powertrain, f, v)
    return ptm.axle_electrical_power_w(powertrain, "front", tr_f, v) + ptm.axle_electrical_power_w(powertrain, "rear", tr_r, v)


def cycle_demand(problem, cycle: Cycle, model: VehicleModel) -> CycleDemand:
    """Brake demand [N], speed [m/s] and traction DC power [W] per interval of a cycle.

    The wheel force of each interval is m a + road load at the mean speed
    and grade (eq. 3.1; the simulator's ``sim.analysis.wheel_force``, which the
    design stage may not import; a test holds the two equal), zero while the
    car stands.
    """
    t, v, grade = cycle.time_s, cycle.speed_mps, cycle.grade()
    dt = np.diff(t)
    vm = 0.5 * (v[1:] + v[:-1])
    gm = 0.5 * (grade[1:] + grade[:-1])
    a = np.diff(v) / dt
    force = np.where((v[1:] == 0) & (v[:-1] == 0), 0.0, model.mass_kg * a + model.road_load_n(vm, gm))
    traction = np.maximum(force, 0.0)
    return CycleDemand(name=cycle.name, dt_s=dt, speed_mps=vm, grade_rad=gm, brake_force_n=np.maximum(-force, 0.0),
                       traction_dc_power_w=traction_dc_power_w(problem.powertrain, traction, vm))


# ---------------------------------------------------------------------------
# Axle force rules -> one interval of the front axle force per step
# ---------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class AxleInterval:
    """Admissible front-axle brake force per step: [lo_n, hi_n] [N].

    ``exact`` is False where no split meets every rule within grip (there the
    interval keeps grip and stability only: larger than the empty allowed set); ``brake_force_n`` is the demand the brakes give (capped at grip,
    ``over_grip`` where it was); ``fz_front_n``, ``fz_rear_n`` the normal loads.
    """

    lo_n: np.ndarray
    hi_n: np.ndarray
    exact: np.ndarray
    brake_force_n: np.ndarray
    over_grip: np.ndarray
    fz_front_n: np.ndarray
    fz_rear_n: np.ndarray


def front_force_interval(model: VehicleModel, regulation, brake_force_n, speed_mps, grade_rad, mu,
                         stability: str = "regulation", rate_basis: str = "brakes") -> AxleInterval:
    """Grip, ECE R13H stability and minimum-rate rules as an interval of the front axle force [N].

    Grip is physics: mu times the normal loads at the deceleration the force
    produces, (D + road load)/m, with drag and downforce
    (:meth:`~blendopt.physics.vehicle.VehicleModel.axle_loads_n`, as the
    simulator's ABS layer applies it). R13H is stated in its own frame
    (Annex 5): braking rate z = D/(m g), loads N1, N2 = static + z h P/l
    (:func:`~blendopt.physics.braking.regulation_loads_n`). Its stability rule
    (rear utilisation not above front) is F_1 >= D N1/(N1 + N2); its minimum-
    rate rule (eq. 1.13 for every k, :func:`~blendopt.physics.braking.ece_max_utilisation`)
    caps the utilisation of both axles at k_allowed(z) for z up to its end:
    D - k N2 <= F_1 <= k N1. Each rule is an interval, so their intersection is one.

    Parameters
    ----------
    model : VehicleModel
    regulation : EceR13H or None
        Without one, only grip (and, with ``stability='every'``, the ideal share) applies.
    brake_force_n : array_like
        Tyre brake force demanded [N].
    speed_mps, grade_rad : array_like
        Speed [m/s] and grade [rad].
    mu : float
        Road grip [-].
    stability : {'regulation', 'every'}
        ``regulation``: R13H's stability rule on its range of braking rates.
        ``always``: in addition, the rear at or below its ideal share (physical
        loads) at every rate, as the series heuristics keep it.
    rate_basis : {'brakes', 'vehicle', 'either'}
        The frame of the R13H rules: ``brakes`` the regulation's (default, the
        simulator's); ``vehicle`` the physical loads at the car's deceleration
        (the simulator before the R13H rework); ``either`` the hull of both
        intervals (a superset valid under both readings).
    """
    if rate_basis not in RATE_BASES:
        raise BlendoptError(f"rate_basis: expected one of {', '.join(RATE_BASES)}, got {rate_basis!r}")
    stability = _stability_rule(stability)
    if rate_basis == "either":
        a = front_force_interval(model, regulation, brake_force_n, speed_mps, grade_rad, mu, stability, "brakes")
        b = front_force_interval(model, regulation, brake_force_n, speed_mps, grade_rad, mu, stability, "vehicle")
        lo, hi = np.minimum(a.lo_n, b.lo_n), np.maximum(a.hi_n, b.hi_n)
        return AxleInterval(lo, hi, a.exact & b.exact, a.brake_force_n, a.over_grip | b.over_grip,
                            a.fz_front_n, a.fz_rear_n)
    d = np.asarray(brake_force_n, dtype=float)
    v = np.asarray(speed_mps, dtype=float)
    g = np.asarray(grade_rad, dtype=float)
    road = model.road_load_n(v, g)

    def loads(force):
        return model.axle_loads_n((force + road) / model.mass_kg, v, g)

    fz1, fz2 = loads(d)
    over = d > mu * (fz1 + fz2) * (1 + 1e-12)
    if np.any(over):  # the total normal load does not depend on the rate: cap at the grip of both axles
        d = np.where(over, mu * (fz1 + fz2), d)
        fz1, fz2 = loads(d)
    lo = np.maximum(0.0, d - mu * fz2)
    hi = np.minimum(d, mu * fz1)
    grip_lo, grip_hi = lo, hi
    if stability == "every":
        lo = np.maximum(lo, d * fz1 / (fz1 + fz2))
    if regulation is None:
        return AxleInterval(lo, np.maximum(hi, lo), lo <= hi * (1 + 1e-12) + 1e-9, d, over, fz1, fz2)
    if rate_basis == "brakes":
        z = d / model.weight_n
        n1, n2 = braking.regulation_loads_n(model, z)
    else:
        z = (d + road) / model.weight_n
        n1, n2 = fz1, fz2
    zlo, zhi = regulation.stability_decel_range_g
    stab = (z >= zlo) & (z <= zhi)
    lo = np.where(stab, np.maximum(lo, d * n1 / (n1 + n2)), lo)
    stab_lo = lo
    k_allowed = braking.ece_max_utilisation(regulation, z)
    rule = np.isfinite(k_allowed)
    ka = np.where(rule, k_allowed, 0.0)
    lo = np.where(rule, np.maximum(lo, d - ka * n2), lo)
    hi = np.where(rule, np.minimum(hi, ka * n1), hi)
    tol = 1e-9 * np.maximum(d, 1.0)
    exact = lo <= hi + tol
    # where no split meets every rule within grip, keep grip and stability only (a superset), or grip alone
    lo = np.where(exact, lo, np.where(stab_lo <= grip_hi + tol, stab_lo, grip_lo))
    hi = np.where(exact, hi, grip_hi)
    return AxleInterval(lo, np.maximum(hi, lo), exact, d, over, fz1, fz2)


# ---------------------------------------------------------------------------
# Concave upper envelopes
# ---------------------------------------------------------------------------


def upper_hull(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Vertices of the least concave function above points sorted by ``x`` (monotone chain).

    Returns (x_vertices, y_vertices); equal abscissae keep the highest point.
    """
    hx: list[float] = []
    hy: list[float] = []
    for xi, yi in zip(x.tolist(), y.tolist(), strict=True):
        if hx and xi <= hx[-1]:
            if yi <= hy[-1]:
                continue
            hx.pop()
            hy.pop()
        while len(hx) >= 2 and (hx[-1] - hx[-2]) * (yi - hy[-2]) - (hy[-1] - hy[-2]) * (xi - hx[-2]) >= 0.0:
            hx.pop()
            hy.pop()
        hx.append(xi)
        hy.append(yi)
    return np.array(hx), np.array(hy)


def _segments(hx: np.ndarray, hy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Slopes and intercepts of a hull's segments (one flat segment for a single vertex)."""
    if hx.size < 2:
        return np.zeros(1), np.array([hy[0] if hy.size else 0.0])
    slope = np.diff(hy) / np.diff(hx)
    return slope, hy[:-1] - slope * hx[:-1]


@dataclass(frozen=True, slots=True)
class PowerEnvelope:
    """Concave upper envelope of one drive unit's stored DC power per step.

    ``s <= slope_w_per_n[k, j] * R + intercept_w[k, j]`` for every j, on
    0 <= R <= ``force_max_n[k]`` [N]; ``peak_w`` is the envelope's largest value
    and ``margin_w`` the sampling margin included in the intercepts [W].
    """

    slope_w_per_n: np.ndarray
    intercept_w: np.ndarray
    force_max_n: np.ndarray
    peak_w: np.ndarray
    margin_w: np.ndarray
    segments: np.ndarray

    def __call__(self, force_n) -> np.ndarray:
        """Envelope value [W] at a regen force per step [N]."""
        f = np.asarray(force_n, dtype=float)[:, None]
        return np.min(self.slope_w_per_n * f + self.intercept_w, axis=1)


@dataclass(frozen=True, slots=True)
class UnitCells:
    """A unit's stored DC power as a piecewise quadratic of its regen tyre force, per step.

    On cell j, ``lo_n[j] <= R <= hi_n[j]`` [N] (the last cell is unbounded: past
    the map's torque range the efficiency is held), the DC power is
    ``c1[k, j] R + c2[k, j] R^2`` [W] at step k (P = v eta_t eta R with eta
    linear in R on the cell).
    """

    lo_n: np.ndarray
    hi_n: np.ndarray
    c1: np.ndarray
    c2: np.ndarray


def unit_power_cells(unit: DriveUnit, speed_mps, wheel_radius_m: float) -> UnitCells:
    """The map-based DC power of a drive unit as exact quadratics between the map's torque nodes.

    Parameters
    ----------
    unit : DriveUnit
    speed_mps : array_like
        Vehicle speed of each step [m/s].
    wheel_radius_m : float
        Wheel radius [m].

    Raises
    ------
    BlendoptError
        When the efficiency at fixed speed is not linear in torque between the
        map's nodes and constant past them, the premise of the envelope, its
        margin and the per-step maximum (checked at every cell's midpoint).
    """
    v = np.asarray(speed_mps, dtype=float)
    emap = unit.motor.efficiency
    # regen tyre force at each torque node of the map (torque per motor T = R r eta_t / (i n))
    per_nm = unit.gear_ratio * unit.count / (wheel_radius_m * unit.transmission_efficiency)
    edges = np.concatenate([[0.0], np.sort(-emap.torque_nm[emap.torque_nm < 0]) * per_nm])
    n_rpm = ptm.motor_speed_rpm(unit, v, wheel_radius_m)[:, None]
    tq = edges / per_nm
    eta_nodes = ptm.efficiency(emap, -tq[None, :], n_rpm)
    eta_mid = ptm.efficiency(emap, -0.5 * (tq[None, 1:] + tq[None, :-1]), n_rpm)
    eta_far = ptm.efficiency(emap, -np.array([[2.0 * tq[-1] + 1.0]]), n_rpm)[:, 0]
    if (not np.allclose(eta_mid, 0.5 * (eta_nodes[:, 1:] + eta_nodes[:, :-1]), rtol=0.0, atol=1e-12)
            or not np.allclose(eta_far, eta_nodes[:, -1], rtol=0.0, atol=1e-12)):
        raise BlendoptError(f"motor {unit.motor.name}: the efficiency map is not piecewise linear in torque "
                            "at fixed speed (constant past its range); the bound's power model needs it")
    width = np.diff(edges)
    beta = np.concatenate([np.diff(eta_nodes, axis=1) / width[None, :], np.zeros((v.size, 1))], axis=1)
    alpha = eta_nodes - beta * edges[None, :]
    k = (v * unit.transmission_efficiency)[:, None]
    return UnitCells(edges, np.concatenate([edges[1:], [np.inf]]), k * alpha, k * beta)


def regen_power_envelope(unit: DriveUnit, speed_mps, force_max_n, wheel_radius_m: float,
                         samples_per_cell: int = 16) -> PowerEnvelope:
    """Concave upper envelope of the DC power [W] a unit stores against its regen tyre force [N].

    Parameters
    ----------
    unit : DriveUnit
    speed_mps : array_like
        Vehicle speed of each step [m/s].
    force_max_n : array_like
        Largest regen tyre force of the unit at each step [N]; the envelope
        covers [0, force_max_n].
    wheel_radius_m : float
        Wheel radius [m].
    samples_per_cell : int
        Sub-intervals per cell of the map's torque axis.
    """
    v = np.asarray(speed_mps, dtype=float)
    rmax = np.asarray(force_max_n, dtype=float)
    nstep = v.size
    cells = unit_power_cells(unit, v, wheel_radius_m)
    edges = cells.lo_n
    m = int(samples_per_cell)
    sub = np.linspace(0.0, 1.0, m + 1)[:-1]
    fixed = np.concatenate([(edges[:-1, None] + np.diff(edges)[:, None] * sub[None, :]).ravel(), edges[-1:]])
    x = np.minimum(fixed[None, :], rmax[:, None])
    x = np.concatenate([x, rmax[:, None]], axis=1)
    speed = np.broadcast_to(v[:, None], x.shape)
    y = -ptm.unit_electrical_power_w(unit, -x, speed, wheel_radius_m)
    # P'' = 2 c2 on a cell; between samples h apart a concave quadratic rises above the chord by <= |P''| h^2/8
    h = (np.diff(edges) / m)[None, :]
    c2 = cells.c2[:, :-1]
    sag = np.where(c2 < 0, np.abs(2.0 * c2) * h * h / 8.0, 0.0)
    margin = sag.max(axis=1) if sag.shape[1] else np.zeros(nstep)
    slopes, inters = [], []
    peak = np.zeros(nstep)
    for k in range(nstep):
        hx, hy = upper_hull(x[k], y[k])
        a, b = _segments(hx, hy)
        slopes.append(a)
        inters.append(b + margin[k])
        peak[k] = float(hy.max()) + margin[k] if hy.size else 0.0
    width = max(len(a) for a in slopes) if slopes else 1
    slope = np.zeros((nstep, width))
    inter = np.zeros((nstep, width))
    for k, (a, b) in enumerate(zip(slopes, inters, strict=True)):
        slope[k, : a.size], inter[k, : b.size] = a, b
        slope[k, a.size:], inter[k, b.size:] = a[-1], b[-1]  # repeat the last segment
    return PowerEnvelope(slope, inter, rmax, peak, margin, np.array([a.size for a in slopes], dtype=int))


def _quad_max(c0, c1, c2, lo, hi, tol):
    """Max of c0 + c1 t + c2 t^2 over [lo, hi] (-inf where empty) and its argument."""
    empty = ~(lo <= hi + tol)
    hi = np.maximum(hi, lo)
    f_lo = c0 + c1 * lo + c2 * lo * lo
    f_hi = c0 + c1 * hi + c2 * hi * hi
    best = np.where(f_hi > f_lo, f_hi, f_lo)
    arg = np.where(f_hi > f_lo, hi, lo)
    with np.errstate(divide="ignore", invalid="ignore"):
        ts = np.where(c2 < 0, -c1 / (2.0 * np.where(c2 < 0, c2, -1.0)), lo)
    inside = (c2 < 0) & (ts > lo) & (ts < hi)
    f_s = c0 + c1 * ts + c2 * ts * ts
    take = inside & (f_s > best)
    best = np.where(take, f_s, best)
    arg = np.where(take, ts, arg)
    return np.where(empty, -np.inf, best), arg


def step_power_max(front: UnitCells | None, rear: UnitCells | None, front_max_n, rear_max_n, total_max_n,
                   kb_line: tuple[float, np.ndarray, np.ndarray] | None = None):
    """Exact largest stored DC power [W] per step over the admissible regen forces of two drive units.

    Maximises P_x(x) + P_y(y) (front unit x, rear unit y, each a piecewise
    quadratic) over 0 <= x <= ``front_max_n``, 0 <= y <= ``rear_max_n``,
    x + y <= ``total_max_n`` and, for a parallel system with K_b front share
    phi, L <= (1 - phi) x - phi y <= H (``kb_line = (phi, L, H)``) [N]. On every
    pair of cells the feasible set is a polygon; the maximum of a continuous
    function on it lies at an interior stationary point or on an edge, and on
    each edge the function is a quadratic of one variable: every candidate is
    evaluated in closed form, so the result is the maximum, not a sample.

    Returns
    -------
    (power_w, front_n, rear_n) : arrays
        The maximum and a maximiser.
    """
    nb = np.asarray(total_max_n).size
    empty = UnitCells(np.zeros(1), np.zeros(1), np.zeros((nb, 1)), np.zeros((nb, 1)))
    fx, fy = front or empty, rear or empty
    ux = np.asarray(front_max_n, dtype=float) if front is not None else np.zeros(nb)
    uy = np.asarray(rear_max_n, dtype=float) if rear is not None else np.zeros(nb)
    tot = np.asarray(total_max_n, dtype=float)
    # broadcast (step, cell_x, cell_y)
    q1, q2 = fx.c1[:, :, None], fx.c2[:, :, None]
    p1, p2 = fy.c1[:, None, :], fy.c2[:, None, :]
    shape = np.broadcast_shapes(q1.shape, p1.shape)
    xlo = np.broadcast_to(fx.lo_n[None, :, None], shape)
    xhi = np.minimum(fx.hi_n[None, :, None], ux[:, None, None])
    ylo = np.broadcast_to(fy.lo_n[None, None, :], shape)
    yhi = np.minimum(fy.hi_n[None, None, :], uy[:, None, None])
    scale = np.maximum(tot, 1.0)[:, None, None]
    tol = 1e-9 * scale
    # half-planes a x + b y <= c
    planes = [(-1.0, 0.0, -xlo), (1.0, 0.0, xhi), (0.0, -1.0, -ylo), (0.0, 1.0, yhi), (1.0, 1.0, tot[:, None, None])]
    if kb_line is not None:
        phi, lo_l, hi_l = kb_line
        planes += [(-(1.0 - phi), phi, -np.asarray(lo_l)[:, None, None]), (1.0 - phi, -phi, np.asarray(hi_l)[:, None, None])]
    planes = [(a, b, np.broadcast_to(c, shape)) for a, b, c in planes]
    best = np.full(shape, -np.inf)
    bx = np.zeros(shape)
    by = np.zeros(shape)

    def consider(val, x, y):
        nonlocal best, bx, by
        take = val > best
        best = np.where(take, val, best)
        bx = np.where(take, x, bx)
        by = np.where(take, y, by)

    for i, (a, b, c) in enumerate(planes):
        # the line a x + b y = c, parametrised by t: x = x0 + x1 t, y = y0 + y1 t
        if abs(b) >= abs(a):
            x0, x1, y0, y1 = 0.0, 1.0, c / b, -a / b
        else:
            x0, x1, y0, y1 = c / a, -b / a, 0.0, 1.0
        t_lo = np.full(shape, -np.inf)
        t_hi = np.full(shape, np.inf)
        ok = np.ones(shape, dtype=bool)
        for j, (aj, bj, cj) in enumerate(planes):
            if j == i:
                continue
            kcoef = aj * x1 + bj * y1
            rhs = cj - aj * x0 - bj * y0 + tol
            if abs(kcoef) > 1e-12:
                bound = rhs / kcoef
                if kcoef > 0:
                    t_hi = np.minimum(t_hi, bound)
                else:
                    t_lo = np.maximum(t_lo, bound)
            else:
                ok &= rhs >= 0
        c0 = q1 * x0 + q2 * x0 * x0 + p1 * y0 + p2 * y0 * y0
        c1 = q1 * x1 + 2 * q2 * x0 * x1 + p1 * y1 + 2 * p2 * y0 * y1
        c2 = q2 * x1 * x1 + p2 * y1 * y1
        finite = np.isfinite(t_lo) & np.isfinite(t_hi)
        val, t = _quad_max(c0, c1, c2, np.where(finite, t_lo, 0.0), np.where(finite, t_hi, -1.0), tol)
        val = np.where(ok & finite, val, -np.inf)
        consider(val, x0 + x1 * t, y0 + y1 * t)
    # interior stationary point (both quadratics strictly concave)
    with np.errstate(divide="ignore", invalid="ignore"):
        xs = np.where(q2 < 0, -q1 / (2 * np.where(q2 < 0, q2, -1.0)), np.nan)
        ys = np.where(p2 < 0, -p1 / (2 * np.where(p2 < 0, p2, -1.0)), np.nan)
    inside = np.isfinite(xs) & np.isfinite(ys)
    for a, b, c in planes:
        inside &= a * np.nan_to_num(xs) + b * np.nan_to_num(ys) <= c + tol
    consider(np.where(inside, q1 * xs + q2 * xs * xs + p1 * ys + p2 * ys * ys, -np.inf), xs, ys)
    flat = best.reshape(nb, -1)
    k = np.argmax(flat, axis=1)
    rows = np.arange(nb)
    power = flat[rows, k]
    return power, bx.reshape(nb, -1)[rows, k], by.reshape(nb, -1)[rows, k]


@dataclass(frozen=True, slots=True)
class ChargeEnvelope:
    """Concave upper envelope g of the pack's charge power limit [W] over a SoC range [-].

    ``P <= slope_w[j] * soc + intercept_w[j]`` for every j, valid for
    ``soc_lo <= soc <= soc_hi``; ``peak_w`` is its largest value.
    """

    slope_w: np.ndarray
    intercept_w: np.ndarray
    soc_lo: float
    soc_hi: float
    peak_w: float

    def __call__(self, soc) -> np.ndarray:
        """Envelope value [W] at SoC [-]."""
        s = np.asarray(soc, dtype=float)[..., None]
        return np.min(self.slope_w * s + self.intercept_w, axis=-1)


def _ocv_range_v(battery: Battery, lo, hi):
    """Extremes of the pack OCV [V] on SoC intervals [lo, hi] (exact for the piecewise-linear curve)."""
    lo = np.atleast_1d(np.asarray(lo, dtype=float))
    hi = np.atleast_1d(np.asarray(hi, dtype=float))
    e_lo, e_hi = bat.ocv_v(battery, lo), bat.ocv_v(battery, hi)
    emin, emax = np.minimum(e_lo, e_hi), np.maximum(e_lo, e_hi)
    for s, e in zip(battery.ocv.soc, battery.ocv.ocv_v * battery.cells_series, strict=True):
        inside = (lo < s) & (s < hi)
        emin = np.where(inside, np.minimum(emin, e), emin)
        emax = np.where(inside, np.maximum(emax, e), emax)
    return emin, emax


def charge_power_envelope(battery: Battery, soc_lo: float, soc_hi: float, cells: int = 4000) -> ChargeEnvelope:
    """Concave upper envelope of :func:`~blendopt.physics.battery.max_charge_power_w` [W] on [soc_lo, soc_hi] [-].

    On each of ``cells`` SoC cells the limit is bounded above by the current
    limit min(I_max, (U_max - E_min)/R) times the taper at the cell's low end
    and the power (E_max + R i) i (capped by the pack limit), E_min/E_max the
    OCV's extremes on the cell; the envelope is the concave hull of that step
    function, so it lies above the limit at every SoC of the range.
    """
    lo, hi = float(soc_lo), float(soc_hi)
    if not hi > lo:
        hi = lo + 1e-9
    edges = np.linspace(lo, hi, int(cells) + 1)
    emin, emax = _ocv_range_v(battery, edges[:-1], edges[1:])
    r = battery.resistance_ohm
    umax = battery.cell_max_voltage_v * battery.cells_series
    i_hi = np.minimum(battery.max_charge_current_a, np.maximum(umax - emin, 0.0) / r)
    i_hi = i_hi * bat.regen_soc_factor(battery, edges[:-1])
    p_hi = np.minimum((emax + r * i_hi) * i_hi, battery.pack_max_charge_power_w)
    xs = np.repeat(edges, 2)[1:-1]
    ys = np.repeat(p_hi, 2)
    hx, hy = upper_hull(xs, ys)
    a, b = _segments(hx, hy)
    return ChargeEnvelope(a, b, lo, hi, float(hy.max()))


# ---------------------------------------------------------------------------
# SoC corridor and increments
# ---------------------------------------------------------------------------


def _charge_current_a(y, e, r):
    """Charge current magnitude [A] for terminal power y >= 0 [W] into a pack of OCV e [V], resistance r [ohm]."""
    y = np.asarray(y, dtype=float)
    return (-e + np.sqrt(e * e + 4.0 * r * y)) / (2.0 * r)


def _discharge_current_a(x, e, r):
    """Discharge current [A] for terminal power x >= 0 [W] (clipped like physics.battery.current_for_power_a)."""
    x = np.minimum(np.asarray(x, dtype=float), e * e / (4.0 * r))
    return (e - np.sqrt(np.maximum(e * e - 4.0 * r * x, 0.0))) / (2.0 * r)


def soc_increment(y_w, e_v, r_ohm):
    """SoC change rate [A] (charge current; negative while discharging) for net power into the terminals [W]."""
    y = np.asarray(y_w, dtype=float)
    return np.where(y >= 0, _charge_current_a(np.maximum(y, 0.0), e_v, r_ohm),
                    -_discharge_current_a(np.maximum(-y, 0.0), e_v, r_ohm))


@dataclass(frozen=True, slots=True)
class SocCorridor:
    """SoC range every strategy stays in at the start of each interval, and the OCV range it implies."""

    floor: np.ndarray
    ceil: np.ndarray
    ocv_lo_v: float
    ocv_hi_v: float


def soc_corridor(battery: Battery, demand: CycleDemand, power_cap_w, soc0: float, aux_w: float,
                 iterations: int = 3) -> SocCorridor:
    """Lowest and highest SoC [-] any strategy can have at each interval's start.

    Lowest: no regen anywhere, the largest discharge current the OCV range
    allows; highest: the DC power cap ``power_cap_w`` [W] on every braking
    interval at the smallest OCV, the smallest discharge current on the
    others. The OCV range starts as the whole curve's and shrinks to the
    corridor's (each pass uses a range holding every reachable SoC).
    """
    r = battery.resistance_ohm
    q = battery.capacity_as
    brk = demand.braking
    x_trac = np.where(brk, 0.0, demand.traction_dc_power_w + aux_w)
    cap = np.where(brk, np.asarray(power_cap_w, dtype=float), 0.0)
    e_lo = float(np.min(battery.ocv.ocv_v)) * battery.cells_series
    e_hi = float(np.max(battery.ocv.ocv_v)) * battery.cells_series
    floor = ceil = np.full(demand.dt_s.size + 1, soc0)
    for _ in range(iterations):
        down = np.where(brk, soc_increment(-aux_w, e_lo, r), -_discharge_current_a(x_trac, e_lo, r))
        up = np.where(brk, np.maximum(soc_increment(cap - aux_w, e_lo, r), soc_increment(cap - aux_w, e_hi, r)),
                      -_discharge_current_a(x_trac, e_hi, r))
        floor = soc0 + np.concatenate([[0.0], np.cumsum(down * demand.dt_s)]) / q
        ceil = soc0 + np.concatenate([[0.0], np.cumsum(up * demand.dt_s)]) / q
        lo, hi = float(np.clip(floor.min(), 0.0, 1.0)), float(np.clip(ceil.max(), 0.0, 1.0))
        emin, emax = _ocv_range_v(battery, lo, max(hi, lo))
        e_lo, e_hi = float(emin[0]), float(emax[0])
    return SocCorridor(floor, ceil, e_lo, e_hi)


# ---------------------------------------------------------------------------
# The programme
# ---------------------------------------------------------------------------


def default_fade_cap_n(problem, architecture: str = "parallel") -> float | None:
    """The force-fade cap [N] a problem sets for an architecture.

    Its ``[design]`` cap when it has one (lifted for ``series`` where
    ``[design] series_fade_cap = false``), else its parallel strategy's cap.
    """
    design = getattr(problem, "design", None)
    cap = getattr(design, "fade_cap_n", None)
    if cap is not None and architecture == "series" and getattr(design, "series_fade_cap", True) is False:
        return None
    if cap is None and "parallel" in problem.strategies:
        cap = getattr(problem.strategies["parallel"], "fade_cap_n", None)
    return None if cap is None or not math.isfinite(cap) else float(cap)


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class BoundResult:
    """The cycle-level bound and the programme's solution.

    Energies [kWh]; per-step arrays over the cycle's braking intervals
    (``step_index`` into the cycle's intervals).
    """

    problem: str
    cycle: str
    architecture: str
    fade_cap_n: float | None = field(metadata={"doc": "force-fade cap on total regen [N] (None: lifted)"})
    stability: str
    rate_basis: str
    step_cut: bool = field(metadata={"doc": "whether the exact per-step maximum of stored power was imposed"})
    mu: float = field(metadata={"doc": "road grip [-]"})
    recoverable_energy_kwh: float = field(metadata={"doc": "upper bound on energy into the battery terminals [kWh]"})
    braking_energy_kwh: float = field(metadata={"doc": "energy the brakes absorb at the wheels [kWh]"})
    exact_energy_kwh: float = field(metadata={"doc": "a strategy's energy: the per-step best split, exact map, real battery [kWh]"})
    exact_feasible: bool = field(metadata={"doc": "whether that split met every rule after the battery scaling"})
    solver_status: str
    setup_time_s: float = field(metadata={"doc": "envelopes, intervals, per-step maxima, SoC corridor [s]"})
    build_time_s: float = field(metadata={"doc": "cvxpy problem construction [s]"})
    solve_time_s: float = field(metadata={"doc": "cvxpy canonicalisation + Clarabel [s]"})
    clarabel_time_s: float = field(metadata={"doc": "Clarabel's own solve time [s]"})
    braking_steps: int
    rule_relaxed_steps: int = field(metadata={"doc": "steps where no split meets every R13H rule within grip, so the minimum-rate rule was dropped [-]"})
    over_grip_steps: int = field(metadata={"doc": "steps whose demand exceeds grip (the excess is unmet) [-]"})
    relaxed_steps: int = field(metadata={"doc": "steps where no split met every rule, so only grip and the architecture were kept [-]"})
    envelope_margin_max_w: float = field(metadata={"doc": "largest sampling margin in a power envelope [W]"})
    battery_binding_steps: int = field(metadata={"doc": "steps where the charge-limit envelope binds [-]"})
    variables: int = field(default=0, metadata={"doc": "scalar variables of the programme [-]"})
    constraints: int = field(default=0, metadata={"doc": "scalar constraint rows of the programme (equalities + inequalities) [-]"})
    step_index: np.ndarray = field(repr=False)
    dt_s: np.ndarray = field(repr=False)
    speed_mps: np.ndarray = field(repr=False)
    brake_force_n: np.ndarray = field(repr=False)
    friction_front_n: np.ndarray = field(repr=False)
    friction_rear_n: np.ndarray = field(repr=False)
    regen_n: np.ndarray = field(repr=False, metadata={"doc": "regen force per step and drive unit [N]"})
    stored_power_w: np.ndarray = field(repr=False, metadata={"doc": "the programme's DC power per step [W]"})
    step_max_power_w: np.ndarray = field(repr=False, metadata={"doc": "exact per-step maximum of DC power [W]"})
    exact_power_w: np.ndarray = field(repr=False, metadata={"doc": "DC power of the per-step best split after the battery [W]"})
    soc: np.ndarray | None = field(repr=False, default=None)

    @property
    def brake_work_efficiency_pct(self) -> float:
        """Recoverable energy over the brakes' work at the wheels [%] (the simulator's brake_work_efficiency_pct)."""
        return 100.0 * self.recoverable_energy_kwh / self.braking_energy_kwh if self.braking_energy_kwh > 0 else 0.0

    @property
    def relaxation_gap_kwh(self) -> float:
        """Bound less the energy of a strategy that reaches it where it can [kWh]: the most the bound can be loose."""
        return self.recoverable_energy_kwh - self.exact_energy_kwh

    def as_dict(self) -> dict:
        """Scalars of the result (JSON shape)."""
        keys = ("cycle", "architecture", "fade_cap_n", "stability", "rate_basis", "step_cut", "mu", "recoverable_energy_kwh",
                "braking_energy_kwh", "exact_energy_kwh", "exact_feasible", "solver_status", "setup_time_s",
                "build_time_s", "solve_time_s", "clarabel_time_s", "braking_steps", "rule_relaxed_steps",
                "over_grip_steps", "relaxed_steps", "envelope_margin_max_w", "battery_binding_steps", "variables",
                "constraints")
        out = {k: getattr(self, k) for k in keys}
        out["brake_work_efficiency_pct"] = self.brake_work_efficiency_pct
        out["relaxation_gap_kwh"] = self.relaxation_gap_kwh
        return out


def cycle_bound(problem, cycle, architecture: str = "series", fade_cap_n: float | str | None = PROBLEM_CAP,
                stability: str = "regulation", rate_basis: str = "brakes", settings: SimulationParams | None = None,
                load_state: str | None = None, step_cut: bool = True, samples_per_cell: int = 16,
                soc_cells: int = 4000) -> BoundResult:
    """Upper bound on the energy any strategy puts into the battery terminals on a cycle [kWh].

    Parameters
    ----------
    problem : Problem
    cycle : str, Path or Cycle
        A built-in name, a CSV path or a :class:`~blendopt.cycles.Cycle`.
    architecture : {'series', 'parallel'}
        ``parallel``: friction on the fixed K_b line, regen added.
    fade_cap_n : float, None or 'problem'
        Cap on the total regen force [N]; ``None`` lifts it; ``'problem'``
        (default): :func:`default_fade_cap_n`.
    stability : {'regulation', 'every'}
        Where the rear may not use more adhesion than the front: on the
        regulation's range of braking rates, or at every rate.
    rate_basis : {'brakes', 'vehicle', 'either'}
        Braking rate of the load transfer and the regulation
        (:func:`front_force_interval`); ``brakes`` is R13H Annex 5's.
    settings : SimulationParams, optional
        Initial SoC, road grip, auxiliary load (default: the problem's ``[simulation]``).
    load_state : str, optional
        Vehicle load state (default: the design load state).
    step_cut : bool
        Also impose the exact per-step maximum of stored power
        (:func:`step_power_max`; drive units at most one per axle). Without
        it the bound rests on the concave envelopes alone.
    samples_per_cell : int
        Samples of each map torque cell in the power envelopes.
    soc_cells : int
        Cells of the charge-limit envelope over the reachable SoC range.

    Returns
    -------
    BoundResult
        ``recoverable_energy_kwh`` [kWh] and the solution.
    """
    import cvxpy as cp
    import scipy.sparse as sp

    t0 = time.perf_counter()
    if architecture not in ARCHITECTURES:
        raise BlendoptError(f"architecture: expected one of {', '.join(ARCHITECTURES)}, got {architecture!r}")
    stability = _stability_rule(stability)
    settings = settings or problem.simulation
    if settings is None:
        raise BlendoptError(f"{problem.source_file}: simulation: missing ([simulation] sets the initial SoC and grip)")
    if isinstance(fade_cap_n, str):
        if fade_cap_n != PROBLEM_CAP:
            raise BlendoptError(f"fade_cap_n: expected a force [N], None or {PROBLEM_CAP!r}, got {fade_cap_n!r}")
        fade_cap_n = default_fade_cap_n(problem, architecture)
    cycle = get_cycle(cycle)
    model = VehicleModel.from_problem(problem, load_state)
    demand = cycle_demand(problem, cycle, model)
    pt, battery = problem.powertrain, problem.battery
    units = pt.units if pt is not None else ()
    mu, aux, soc0 = settings.road_grip, settings.auxiliary_power_w, settings.initial_soc
    idx = np.nonzero(demand.braking)[0]
    nb, nu = idx.size, len(units)
    v, dt = demand.speed_mps[idx], demand.dt_s[idx]
    axle = front_force_interval(model, problem.regulation, demand.brake_force_n[idx], v, demand.grade_rad[idx],
                                mu, stability, rate_basis)
    d = axle.brake_force_n
    lo_n, hi_n = axle.lo_n, axle.hi_n
    phi = problem.brakes.front_share
    relaxed = np.zeros(nb, dtype=bool)
    if architecture == "parallel":
        # friction on the K_b line: F_1 = phi (D - R) + R_front must still reach [lo, hi] with some regen;
        # where not even all-regen splits can (never on the reference cars), keep grip only (a superset)
        relaxed = ~_parallel_reachable(units, phi, d, lo_n, hi_n, v, pt, fade_cap_n)
        lo_n = np.where(relaxed, np.maximum(0.0, d - mu * axle.fz_rear_n), lo_n)
        hi_n = np.where(relaxed, np.minimum(d, mu * axle.fz_front_n), hi_n)
    t_max = d if fade_cap_n is None else np.minimum(d, fade_cap_n)
    r_wheel = pt.wheel_radius_m if pt is not None else 0.0
    # each unit's largest admissible regen at each step: its envelope (with the fade), its axle's share of the
    # axle interval (front <= hi, rear <= D - lo), the demand and the fade cap; the power envelope covers [0, that]
    rmax = [np.maximum(np.minimum(np.minimum(ptm.unit_regen_force_limit_n(u, v, r_wheel),
                                             hi_n if u.axle == "front" else d - lo_n), t_max), 0.0) for u in units]
    envs = [regen_power_envelope(u, v, rm, r_wheel, samples_per_cell) for u, rm in zip(units, rmax, strict=True)]
    peak = np.sum([e.peak_w for e in envs], axis=0) if envs else np.zeros(nb)
    smax = peak.copy()
    best_split = None
    front_units = [k for k, u in enumerate(units) if u.axle == "front"]
    rear_units = [k for k, u in enumerate(units) if u.axle == "rear"]
    use_cut = step_cut and nb > 0 and 0 < nu and len(front_units) <= 1 and len(rear_units) <= 1
    if use_cut:
        kf = front_units[0] if front_units else None
        kr = rear_units[0] if rear_units else None
        cells_f = unit_power_cells(units[kf], v, r_wheel) if kf is not None else None
        cells_r = unit_power_cells(units[kr], v, r_wheel) if kr is not None else None
        kb = (phi, lo_n - phi * d, hi_n - phi * d) if architecture == "parallel" else None
        smax, xf, xr = step_power_max(cells_f, cells_r, rmax[kf] if kf is not None else 0.0,
                                      rmax[kr] if kr is not None else 0.0, t_max, kb)
        smax = np.maximum(smax, 0.0)
        best_split = np.zeros((nb, nu))
        if kf is not None:
            best_split[:, kf] = np.clip(xf, 0.0, rmax[kf])
        if kr is not None:
            best_split[:, kr] = np.clip(xr, 0.0, rmax[kr])
        peak = np.minimum(peak, smax)
    charge = corridor = None
    if battery is not None and nb and nu:
        wide = soc_corridor(battery, demand, _full(demand, idx, peak), soc0, aux)
        charge = charge_power_envelope(battery, float(wide.floor.min()), float(wide.ceil.max()), soc_cells)
        corridor = soc_corridor(battery, demand, _full(demand, idx, np.minimum(peak, charge.peak_w)), soc0, aux)
        charge = charge_power_envelope(battery, float(corridor.floor.min()), float(corridor.ceil.max()), soc_cells)
    ycap = np.minimum(peak, charge.peak_w) if charge is not None else peak
    weight = np.where(ycap > aux, 1.0 - aux / np.where(ycap > 0, ycap, 1.0), 0.0)
    t1 = time.perf_counter()

    common = dict(problem=problem.name, cycle=cycle.name, architecture=architecture, fade_cap_n=fade_cap_n,
                  stability=stability, rate_basis=rate_basis, step_cut=use_cut, mu=mu, braking_energy_kwh=demand.braking_energy_kwh,
                  braking_steps=int(nb), rule_relaxed_steps=int(np.sum(~axle.exact)),
                  over_grip_steps=int(np.sum(axle.over_grip)), relaxed_steps=int(np.sum(relaxed)),
                  step_index=idx, dt_s=dt, speed_mps=v, brake_force_n=d)
    if nb == 0 or nu == 0:  # nothing can regenerate
        zeros = np.zeros(nb)
        ff = phi * d if architecture == "parallel" else np.clip(np.maximum(lo_n, phi * d), lo_n, hi_n)
        return BoundResult(**common, recoverable_energy_kwh=0.0, exact_energy_kwh=0.0, exact_feasible=True,
                           solver_status="trivial", setup_time_s=t1 - t0, build_time_s=0.0, solve_time_s=0.0,
                           clarabel_time_s=0.0, envelope_margin_max_w=0.0, battery_binding_steps=0,
                           friction_front_n=ff, friction_rear_n=d - ff, regen_n=np.zeros((nb, nu)),
                           stored_power_w=zeros, step_max_power_w=zeros, exact_power_w=zeros)

    # -- the programme (scaled: kN, kW, 1e-3 SoC) ------------------------------
    regen = [cp.Variable(nb, nonneg=True, name=f"regen_{k}") for k in range(nu)]
    stored = [cp.Variable(nb, nonneg=True, name=f"stored_{k}") for k in range(nu)]
    regen_front = sum((regen[k] for k in front_units), cp.Constant(np.zeros(nb)))
    regen_total = sum(regen[1:], regen[0])
    if architecture == "series":
        friction_front = cp.Variable(nb, nonneg=True, name="friction_front")
        friction_rear = cp.Variable(nb, nonneg=True, name="friction_rear")
    else:
        friction = cp.Variable(nb, nonneg=True, name="friction")
        friction_front, friction_rear = phi * friction, (1.0 - phi) * friction
    front_total = friction_front + regen_front
    cons = [friction_front + friction_rear + regen_total == d / _F,
            front_total >= lo_n / _F, front_total <= hi_n / _F]
    if fade_cap_n is not None:
        cons.append(regen_total <= fade_cap_n / _F)
    for k, env in enumerate(envs):
        cons.append(regen[k] <= rmax[k] / _F)
        # one row per distinct segment: s_k - a_kj R_k <= b_kj
        keep = np.arange(env.slope_w_per_n.shape[1])[None, :] < env.segments[:, None]
        step_of_row = np.nonzero(keep)[0]
        rows = np.arange(step_of_row.size)
        slope = env.slope_w_per_n[keep] * _F / _P
        pick = sp.csr_array((np.ones(rows.size), (rows, step_of_row)), shape=(rows.size, nb))
        scaled = sp.csr_array((slope, (rows, step_of_row)), shape=(rows.size, nb))
        cons.append(pick @ stored[k] - scaled @ regen[k] <= env.intercept_w[keep] / _P)
    stored_total = sum(stored[1:], stored[0])
    if use_cut:
        cons.append(stored_total <= smax / _P)
    sigma = None
    if charge is not None:
        sigma = cp.Variable(nb, name="soc")
        cons += [sigma >= corridor.floor[idx] / _S, sigma <= corridor.ceil[idx] / _S]
        for a, b in zip(charge.slope_w, charge.intercept_w, strict=True):
            cons.append(stored_total <= (a * _S / _P) * sigma + b / _P)
        cons += _soc_dynamics(battery, demand, idx, corridor, ycap, aux, soc0, sigma, stored_total)
    prob = cp.Problem(cp.Maximize(cp.sum(cp.multiply(weight * dt, stored_total))), cons)
    t2 = time.perf_counter()
    prob.solve(solver=cp.CLARABEL)
    t3 = time.perf_counter()
    status = str(prob.status)
    size = prob.size_metrics
    if prob.status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
        raise BlendoptError(f"cycle bound on {cycle.name}: Clarabel returned {status}")
    value_kwh = float(prob.value) * _P / J_PER_KWH
    r_sol = np.clip(np.column_stack([np.asarray(r.value) for r in regen]) * _F, 0.0, np.column_stack(rmax))
    s_sol = np.sum([np.asarray(x.value) for x in stored], axis=0) * _P
    ff_sol = np.maximum(np.asarray(friction_front.value, dtype=float) * _F, 0.0)
    fr_sol = np.maximum(np.asarray(friction_rear.value, dtype=float) * _F, 0.0)
    soc_sol = None if sigma is None else np.asarray(sigma.value) * _S
    binding = 0 if charge is None else int(np.sum(s_sol >= charge(soc_sol) * (1 - 1e-6) - 1.0))
    split = best_split if best_split is not None else r_sol
    exact_kwh, exact_ok, p_exact = _exact_energy(problem, units, architecture, demand, idx, d, lo_n, hi_n, split,
                                                 settings)
    return BoundResult(
        **common, recoverable_energy_kwh=value_kwh, exact_energy_kwh=exact_kwh, exact_feasible=exact_ok,
        solver_status=status, setup_time_s=t1 - t0, build_time_s=t2 - t1, solve_time_s=t3 - t2,
        clarabel_time_s=float(prob.solver_stats.solve_time or 0.0),
        envelope_margin_max_w=float(max(float(e.margin_w.max()) for e in envs)), battery_binding_steps=binding,
        friction_front_n=ff_sol, friction_rear_n=fr_sol, regen_n=r_sol, stored_power_w=s_sol,
        step_max_power_w=smax, exact_power_w=p_exact, soc=soc_sol,
        variables=int(size.num_scalar_variables),
        constraints=int(size.num_scalar_eq_constr + size.num_scalar_leq_constr),
    )


def _parallel_reachable(units, phi, d, lo, hi, v, pt, fade_cap_n):
    """Whether some regen within the units' limits puts F_1 = phi (D - R) + R_front inside [lo, hi].

    F_1 is linear in the regen forces, so its range over the box of limits
    (and the cap on their sum, conservatively ignored here: a superset) is
    [phi D - phi R_rear,max, phi D + (1 - phi) R_front,max].
    """
    if pt is None:
        f1 = phi * d
        return (f1 >= lo - 1e-6) & (f1 <= hi + 1e-6)
    r = pt.wheel_radius_m
    tot = d if fade_cap_n is None else np.minimum(d, fade_cap_n)
    rf = np.minimum(sum((ptm.unit_regen_force_limit_n(u, v, r) for u in units if u.axle == "front"),
                        np.zeros_like(d)), tot)
    rr = np.minimum(sum((ptm.unit_regen_force_limit_n(u, v, r) for u in units if u.axle == "rear"),
                        np.zeros_like(d)), tot)
    f1_lo, f1_hi = phi * d - phi * rr, phi * d + (1.0 - phi) * rf
    tol = 1e-9 * np.maximum(d, 1.0)
    return (f1_hi >= lo - tol) & (f1_lo <= hi + tol)


def _full(demand: CycleDemand, idx, values) -> np.ndarray:
    out = np.zeros(demand.dt_s.size)
    out[idx] = values
    return out


def _soc_dynamics(battery, demand, idx, corridor, ycap, aux, soc0, sigma, stored_total):
    """Linear inequalities that every real SoC trajectory meets between consecutive braking steps."""
    import cvxpy as cp

    r, q = battery.resistance_ohm, battery.capacity_as
    e_lo, e_hi = corridor.ocv_lo_v, corridor.ocv_hi_v
    brk = demand.braking
    x = demand.traction_dc_power_w + aux
    # SoC change over every non-braking interval: [fastest, slowest] discharge
    t_lo = np.where(brk, 0.0, -_discharge_current_a(x, e_lo, r) * demand.dt_s) / q
    t_hi = np.where(brk, 0.0, -_discharge_current_a(x, e_hi, r) * demand.dt_s) / q
    c_lo, c_hi = np.concatenate([[0.0], np.cumsum(t_lo)]), np.concatenate([[0.0], np.cumsum(t_hi)])
    # between the end of braking step j (interval idx[j]) and the start of the next one
    starts = np.concatenate([[0], idx[:-1] + 1])
    gap_lo, gap_hi = c_lo[idx] - c_lo[starts], c_hi[idx] - c_hi[starts]
    # increments of the braking steps themselves: chord below h_min, line above h
    y_lo, y_hi = -aux * np.ones_like(ycap), ycap - aux
    hmin = lambda y, e_pos, e_neg: np.where(y >= 0, _charge_current_a(np.maximum(y, 0), e_pos, r),  # noqa: E731
                                            -_discharge_current_a(np.maximum(-y, 0), e_neg, r))
    h_at_lo, h_at_hi = hmin(y_lo, e_hi, e_lo), hmin(y_hi, e_hi, e_lo)
    span = np.where(y_hi > y_lo, y_hi - y_lo, 1.0)
    chord_slope = np.where(y_hi > y_lo, (h_at_hi - h_at_lo) / span, 0.0)
    dt = demand.dt_s[idx]
    # increment [soc] = (slope * (P - aux - y_lo) + h_lo) dt/q,  P = stored_total * _P
    inc_lo_a = chord_slope * dt / q * _P / _S
    inc_lo_b = (h_at_lo + chord_slope * (-aux - y_lo)) * dt / q / _S
    inc_hi_a = np.full_like(dt, 1.0 / e_lo) * dt / q * _P / _S
    inc_hi_b = (-aux / e_lo + aux * (1.0 / e_lo - 1.0 / e_hi)) * dt / q / _S
    cons = []
    first_lo, first_hi = gap_lo[0], gap_hi[0]
    cons += [sigma[0] >= (soc0 + first_lo) / _S, sigma[0] <= (soc0 + first_hi) / _S]
    if idx.size > 1:
        diff = sigma[1:] - sigma[:-1]
        lo_a, lo_b = inc_lo_a[:-1], inc_lo_b[:-1] + gap_lo[1:] / _S
        hi_a, hi_b = inc_hi_a[:-1], inc_hi_b[:-1] + gap_hi[1:] / _S
        cons += [diff >= cp.multiply(lo_a, stored_total[:-1]) + lo_b, diff <= cp.multiply(hi_a, stored_total[:-1]) + hi_b]
    return cons


def _exact_energy(problem, units, architecture, demand, idx, d, lo_n, hi_n, split, settings):
    """Terminal energy [kWh] of a split per braking step with the exact map, the real SoC and charge limit.

    Regen is scaled down by one factor where the real limit binds. In a
    series system the friction of the same axle takes the difference (axle
    totals unchanged, so the split stays inside the rules); in a parallel
    system it goes on the K_b line, and the front axle force is checked
    against the axle interval again. Returns (energy_kwh, feasible, DC power
    per braking step [W]).
    """
    pt, battery = problem.powertrain, problem.battery
    r = pt.wheel_radius_m
    v = demand.speed_mps[idx]

    def dc(forces, speed):
        return -np.sum([ptm.unit_electrical_power_w(u, -forces[..., k], speed, r) for k, u in enumerate(units)], axis=0)

    p = dc(split, v)
    aux = settings.auxiliary_power_w
    scale = np.ones(idx.size)
    if battery is not None:
        pos = np.full(demand.dt_s.size, -1)
        pos[idx] = np.arange(idx.size)
        soc = settings.initial_soc
        q = battery.capacity_as
        for k in range(demand.dt_s.size):
            j = pos[k]
            if j >= 0:
                pmax = float(bat.max_charge_power_w(battery, soc))
                s = 1.0
                if p[j] > pmax:  # DC power is close to proportional to the force: fixed-point steps, both ways
                    for _ in range(100):
                        s = min(s * pmax / p[j], 1.0) if p[j] > 0 else 1.0
                        p[j] = float(dc(split[j] * s, v[j]))
                        if abs(p[j] - pmax) <= 1e-10 * pmax:
                            break
                    if p[j] > pmax:  # never above the limit
                        s *= pmax / p[j]
                        p[j] = float(dc(split[j] * s, v[j]))
                scale[j] = s
                power = -(p[j] - aux)
            else:
                power = demand.traction_dc_power_w[k] + aux
            soc -= float(bat.current_for_power_a(battery, soc, power)) * demand.dt_s[k] / q
    energy = float(np.sum(np.maximum(p - aux, 0.0) * demand.dt_s[idx])) / J_PER_KWH
    rs = split * scale[:, None]
    front = np.array([u.axle == "front" for u in units])
    tol = 1e-6 * np.maximum(d, 1.0)
    ok = bool(np.all(rs.sum(axis=1) <= d + tol))
    if architecture == "parallel":
        f1 = problem.brakes.front_share * (d - rs.sum(axis=1)) + rs[:, front].sum(axis=1)
        ok = ok and bool(np.all((f1 >= lo_n - tol) & (f1 <= hi_n + tol)))
    else:
        ok = ok and bool(np.all((rs[:, front].sum(axis=1) <= hi_n + tol) & (rs[:, ~front].sum(axis=1) <= d - lo_n + tol)))
    return energy, ok, p
