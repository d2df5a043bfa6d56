"""Braking physics: ideal curve, fixed distribution line, adhesion utilisation,
braking efficiency, lock order and the ECE R13H checks (thesis chapter 1).

All forces are tyre brake forces in N (positive when braking); decelerations
are given in g where the thesis does (``decel_g``) and in m/s^2 otherwise.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from blendopt.params import EceR13H, LoadState
from blendopt.physics.vehicle import VehicleModel


def kb_front_share_for_crossing(state: LoadState, wheelbase_m: float, decel_g: float) -> float:
    """Front share of a fixed distribution meeting the ideal curve at ``decel_g`` (eq. 1.10).

    K_b = (b + h z*)/(a - h z*), so the front share K_b/(1+K_b) = (b + h z*)/l
    (static, no aerodynamics: the design case of the thesis).

    Parameters
    ----------
    state : LoadState
        Load state the line is designed for.
    wheelbase_m : float
        Wheelbase l [m].
    decel_g : float
        Deceleration z* where the line meets the ideal curve [g].
    """
    b = wheelbase_m - state.cg_to_front_axle_m
    return (b + state.cg_height_m * decel_g) / wheelbase_m


def ideal_front_share(model: VehicleModel, decel_g, speed_mps=0.0, grade_rad=0.0):
    """Front share F_z1/(F_z1+F_z2) [-] of the ideal distribution at a vehicle deceleration [g],
    speed [m/s] and grade [rad] (eq. 1.8)."""
    fz1, fz2 = model.axle_loads_n(np.asarray(decel_g, dtype=float) * model.g, speed_mps, grade_rad)
    return fz1 / (fz1 + fz2)


def ideal_split_n(model: VehicleModel, brake_force_n, speed_mps=0.0, grade_rad=0.0):
    """Split a total tyre brake force [N] so both axles use the same adhesion (eq. 1.8).

    Parameters
    ----------
    brake_force_n : array_like
        Total tyre brake force [N].
    speed_mps : array_like
        Speed [m/s].
    grade_rad : array_like
        Road grade, positive uphill [rad].

    Returns
    -------
    (front_n, rear_n) : arrays
        F_x1 = F F_z1/(F_z1+F_z2), F_x2 = F F_z2/(F_z1+F_z2) with the loads at the
        deceleration that force produces [N].
    """
    force = np.asarray(brake_force_n, dtype=float)
    d = model.decel_from_brake_force(force, speed_mps, grade_rad)
    fz1, fz2 = model.axle_loads_n(d, speed_mps, grade_rad)
    share = fz1 / (fz1 + fz2)
    return force * share, force * (1.0 - share)


def ideal_curve_n(model: VehicleModel, decel_g, speed_mps=0.0):
    """Ideal front and rear brake forces [N] at demanded decelerations (Fig. 1.2-1.3)."""
    return ideal_split_n(model, model.brake_force_demand_n(decel_g, speed_mps), speed_mps)


def adhesion_utilisation(model: VehicleModel, front_n, rear_n, speed_mps=0.0, grade_rad=0.0):
    """Adhesion utilisation f_i = F_xi/F_zi of each axle (eq. 1.20).

    The deceleration that loads the axles follows from the total force and the
    road loads.

    Parameters
    ----------
    model : VehicleModel
    front_n, rear_n : array_like
        Tyre brake force on each axle [N].
    speed_mps : array_like
        Speed [m/s].
    grade_rad : array_like
        Road grade, positive uphill [rad].

    Returns
    -------
    (f_front, f_rear, decel_g)
        Utilisations [-] and the vehicle deceleration [g].
    """
    f1 = np.asarray(front_n, dtype=float)
    f2 = np.asarray(rear_n, dtype=float)
    d = model.decel_from_brake_force(f1 + f2, speed_mps, grade_rad)
    fz1, fz2 = model.axle_loads_n(d, speed_mps, grade_rad)
    return f1 / fz1, f2 / fz2, d / model.g


def _load_coefficients(model: VehicleModel, speed_mps):
    """F_z1 = A1 + B d, F_z2 = A2 - B d and road load R (all at ``speed_mps``)."""
    fz1_0, fz2_0 = model.axle_loads_n(0.0, speed_mps)
    slope = model.mass_kg * model.h_m / model.l_m
    return fz1_0, fz2_0, slope, model.road_load_n(speed_mps)


def ideal_crossing_decel_g(model: VehicleModel, front_share, speed_mps=0.0):
    """Deceleration [g] where a fixed front share meets the ideal curve (point A, Fig. 1.3).

    Solves front_share = F_z1(d)/(F_z1+F_z2), linear in d; NaN where the line
    never meets the ideal curve at a positive deceleration.
    """
    a1, a2, slope, _ = _load_coefficients(model, speed_mps)
    d = (np.asarray(front_share, dtype=float) * (a1 + a2) - a1) / slope
    z = d / model.g
    return np.where(z > 0.0, z, np.nan)


def lock_limited_decel(model: VehicleModel, front_share, mu, speed_mps=0.0):
    """Highest deceleration before an axle locks on grip ``mu`` with a fixed share.

    Front locks when phi F = mu F_z1, rear when (1-phi) F = mu F_z2, with
    F = m d - R (eq. 1.4) and F_z linear in d (eqs. 1.6-1.7).

    Parameters
    ----------
    front_share : array_like
        Front share phi of the brake force [-].
    mu : array_like
        Road grip [-].
    speed_mps : float
        Speed [m/s].

    Returns
    -------
    (decel_mps2, front_locks_first) : arrays
        Deceleration [m/s^2] and whether the front axle is the one that locks.
    """
    phi = np.asarray(front_share, dtype=float)
    mu = np.asarray(mu, dtype=float)
    a1, a2, slope, r = _load_coefficients(model, speed_mps)
    m = model.mass_kg
    den_f = phi * m - mu * slope
    d_front = np.where(den_f > 0.0, (mu * a1 + phi * r) / np.where(den_f > 0, den_f, 1.0), np.inf)
    d_rear = (mu * a2 + (1.0 - phi) * r) / ((1.0 - phi) * m + mu * slope)
    front_first = d_front <= d_rear
    return np.minimum(d_front, d_rear), front_first


def braking_efficiency(model: VehicleModel, front_share, mu, speed_mps=0.0):
    """Braking efficiency of a fixed distribution on grip ``mu`` (eq. 1.11, Fig. 1.4).

    Ratio [-] of the brake force reachable before the first axle locks to the
    ideal one, mu (F_z1 + F_z2); at zero speed this is z_actual/mu. ``front_share``
    [-], ``mu`` [-], ``speed_mps`` [m/s].
    """
    d, _ = lock_limited_decel(model, front_share, mu, speed_mps)
    a1, a2, _, r = _load_coefficients(model, speed_mps)
    achieved = model.mass_kg * d - r
    return achieved / (np.asarray(mu, dtype=float) * (a1 + a2))


def lock_order(model: VehicleModel, front_share, decel_g, speed_mps=0.0):
    """Which axle locks first ('front', 'rear' or 'both') at each deceleration [g] with a fixed front share [-]."""
    force = model.brake_force_demand_n(decel_g, speed_mps)
    f1, f2, _ = adhesion_utilisation(model, front_share * force, (1.0 - front_share) * force, speed_mps)
    tol = 1e-9
    return np.where(f1 > f2 + tol, "front", np.where(f2 > f1 + tol, "rear", "both"))


# ---------------------------------------------------------------------------
# ECE R13H (thesis section 1.5; R13H Annex 5)
# ---------------------------------------------------------------------------
#
# The regulation states its rules in its own frame: the braking rate z is the
# brakes' force over the vehicle weight, z = (T1 + T2)/(m g), and the axle loads
# are the static loads plus the load transfer at that rate, N1 = P (b + z h)/l,
# N2 = P (a - z h)/l (Annex 5, para. 1.1.4.2 and Appendix). Drag, rolling
# resistance and downforce are not part of it. The utilised adhesion of an axle is
# f_i = T_i/N_i.
#
# Minimum braking rate (para. 3.1.1, eq. 1.13): for every road adhesion k in
# [k_lo, k_hi] the car must reach z >= c0 + c1 (k - k0) before an axle locks.
# Pointwise in z this is: for z up to z_hi = c0 + c1 (k_hi - k0), the axle
# locking first may use at most k_allowed(z) = k0 + (z - c0)/c1, and not less
# than k_lo (the road of adhesion k_lo must reach c0 + c1 (k_lo - k0)). Above
# z_hi the rule asks nothing. This holds for every k of the range, so a split
# needing k = 0.87 at z = 0.58 is as much a violation as one needing 0.79.


def regulation_loads_n(model: VehicleModel, braking_rate):
    """Axle loads (N1, N2) [N] of R13H Annex 5 at the brakes' braking rate z [-]: static + z h P/l."""
    z = np.asarray(braking_rate, dtype=float)
    w, h, l = model.weight_n, model.h_m, model.l_m
    return w * (model.b_m + z * h) / l, w * (model.a_m - z * h) / l


def ece_utilisation(model: VehicleModel, front_n, rear_n):
    """Utilised adhesion of each axle in the regulation's frame (R13H Annex 5).

    Parameters
    ----------
    front_n, rear_n : array_like
        Tyre brake force of each axle [N].

    Returns
    -------
    (k_front, k_rear, braking_rate)
        f_i = T_i/N_i [-] with the loads of :func:`regulation_loads_n`, and
        z = (T1 + T2)/(m g) [-].
    """
    f1 = np.asarray(front_n, dtype=float)
    f2 = np.asarray(rear_n, dtype=float)
    z = (f1 + f2) / model.weight_n
    n1, n2 = regulation_loads_n(model, z)
    with np.errstate(divide="ignore", invalid="ignore"):
        k1 = np.where(n1 > 0, f1 / np.where(n1 > 0, n1, 1.0), np.inf)
        k2 = np.where(n2 > 0, f2 / np.where(n2 > 0, n2, 1.0), np.where(f2 > 0, np.inf, 0.0))
    return k1, k2, z


def ece_max_utilisation(reg: EceR13H, braking_rate):
    """Largest adhesion [-] the axle locking first may use at braking rate z [-] (eq. 1.13 for every k).

    ``k_lo`` below ``c0 + c1 (k_lo - k0)``, ``k0 + (z - c0)/c1`` up to
    ``c0 + c1 (k_hi - k0)``, and +inf above (the rule asks nothing there).
    """
    z = np.asarray(braking_rate, dtype=float)
    klo, khi = reg.min_rate_k_range
    k = reg.min_rate_k_offset + (z - reg.min_rate_intercept) / reg.min_rate_slope
    z_hi = reg.min_rate_intercept + reg.min_rate_slope * (khi - reg.min_rate_k_offset)
    return np.where(z <= z_hi, np.maximum(k, klo), np.inf)


def ece_front_utilisation_limit(reg: EceR13H, decel_g):
    """Alias of :func:`ece_max_utilisation` [-] at braking rate ``decel_g`` [g] (kept for callers)."""
    return ece_max_utilisation(reg, decel_g)


def ece_excess(reg: EceR13H, k_front, k_rear, braking_rate):
    """By how much each rule is broken at each point (positive = violation).

    Parameters
    ----------
    k_front, k_rear : array_like
        Utilised adhesion of each axle [-] (regulation frame).
    braking_rate : array_like
        z = (T1 + T2)/(m g) [-].

    Returns
    -------
    (stability, min_rate) : float arrays
        ``k_rear - k_front`` where z is in the stability range (-inf outside);
        ``max(k) - k_allowed(z)`` (-inf where the rule asks nothing).
    """
    k1 = np.asarray(k_front, dtype=float)
    k2 = np.asarray(k_rear, dtype=float)
    z = np.asarray(braking_rate, dtype=float)
    lo, hi = reg.stability_decel_range_g
    stability = np.where((z >= lo) & (z <= hi), k2 - k1, -np.inf)
    allowed = ece_max_utilisation(reg, z)
    with np.errstate(invalid="ignore"):
        rate = np.where(np.isfinite(allowed), np.maximum(k1, k2) - allowed, -np.inf)
    return stability, rate


def ece_violations(reg: EceR13H, k_front, k_rear, braking_rate, tol: float = 1e-6):
    """Point-wise ECE R13H violations: (stability, min_rate) bool arrays.

    Utilisations [-] in the regulation's frame at braking rates z [-]
    (:func:`ece_utilisation`); ``tol`` [-] absorbs round-off.
    """
    stab, rate = ece_excess(reg, k_front, k_rear, braking_rate)
    return stab > tol, rate > tol


def ece_limit_line_n(model: VehicleModel, reg: EceR13H, decel_g, speed_mps=0.0):
    """The ECE minimum-rate line in the force plane [N] at braking rates [g] (purple in Fig. 1.3).

    The largest front force the rule allows at each braking rate, the rear
    making up the total z m g; NaN where the rule asks nothing (above z_hi).
    """
    z = np.asarray(decel_g, dtype=float)
    force = z * model.weight_n
    n1, _ = regulation_loads_n(model, z)
    k = ece_max_utilisation(reg, z)
    klo = reg.min_rate_k_range[0]
    k = np.where(k > klo, k, np.nan)  # below the rule's first rate the line is the k_lo floor: not drawn
    front = np.where(np.isfinite(k), np.minimum(k * n1, force), np.nan)
    return front, force - front


@dataclass(frozen=True, slots=True)
class EceVerdict:
    """Outcome of an ECE R13H check over a range of braking rates.

    ``bands`` lists, per broken rule, the braking-rate intervals [g] where it is
    broken and the largest excess of utilised adhesion there.
    """

    compliant: bool
    rule: str | None = None
    decel_g: float | None = None
    detail: str | None = None
    bands: tuple = ()

    def as_dict(self) -> dict:
        """The verdict as a JSON-able dict."""
        return {"ece_compliant": self.compliant, "rule": self.rule, "decel_g": self.decel_g, "detail": self.detail,
                "bands": [dict(b) for b in self.bands]}


def _bands(z: np.ndarray, excess: np.ndarray, tol: float) -> list[dict]:
    bad = excess > tol
    out = []
    edges = np.diff(np.concatenate([[0], bad.astype(int), [0]]))
    for a, b in zip(np.nonzero(edges == 1)[0], np.nonzero(edges == -1)[0], strict=True):
        i = a + int(np.argmax(excess[a:b]))
        out.append({"from_g": float(z[a]), "to_g": float(z[b - 1]), "max_excess": float(excess[i]),
                    "at_g": float(z[i])})
    return out


def ece_check_split(model: VehicleModel, reg: EceR13H, front_n, rear_n, tol: float = 1e-6) -> EceVerdict:
    """ECE R13H verdict for force pairs [N] ordered by braking rate: the broken bands and largest excess.

    The message reads e.g. "rear above front for 0.719-0.800 g, at most +0.079 at 0.80 g".
    """
    k1, k2, z = ece_utilisation(model, front_n, rear_n)
    stab, rate = ece_excess(reg, k1, k2, z)
    found = []
    for rule, excess, what in (("stability", stab, "rear utilised adhesion above front"),
                               ("min_braking_rate", rate, "utilised adhesion above the minimum-rate limit (eq. 1.13)")):
        for band in _bands(z, excess, tol):
            found.append((rule, what, band))
    if not found:
        return EceVerdict(True)
    rule, what, first = found[0]
    parts = [f"{w} for {b['from_g']:.3f}-{b['to_g']:.3f} g, at most +{b['max_excess']:.3f} at {b['at_g']:.2f} g"
             for _, w, b in found]
    return EceVerdict(False, rule, first["from_g"], "; ".join(parts),
                      tuple(tuple(sorted({"rule": r, **b}.items())) for r, _, b in found))


def ece_check_line(model: VehicleModel, reg: EceR13H, front_share, step_g=0.001) -> EceVerdict:
    """ECE R13H verdict for a fixed distribution line (front share [-]) over 0 < z <= 1, grid step [g]."""
    z = np.arange(step_g, 1.0 + step_g / 2, step_g)
    force = z * model.weight_n
    return ece_check_split(model, reg, front_share * force, (1.0 - front_share) * force)


def efficient_grip_range(model: VehicleModel, front_share, threshold=0.9, speed_mps=0.0, mu_max=1.5):
    """Grip range [mu_lo, mu_hi] over which braking efficiency >= ``threshold`` (Fig. 1.4)."""
    mu = np.linspace(0.01, mu_max, 14991)
    eff = braking_efficiency(model, front_share, mu, speed_mps)
    ok = eff >= threshold
    if not ok.any():
        return None
    return float(mu[ok][0]), float(mu[ok][-1])


# ---------------------------------------------------------------------------
# Braking in corners (thesis section 1.6.3)
# ---------------------------------------------------------------------------


def axle_lateral_forces_n(model: VehicleModel, lateral_mps2):
    """(front, rear) lateral tyre force [N] carrying ``m a_y`` in steady cornering (yaw balance).

    F_y1 = m |a_y| b/l, F_y2 = m |a_y| a/l.
    """
    f = model.mass_kg * np.abs(np.asarray(lateral_mps2, dtype=float))
    return f * model.b_m / model.l_m, f * model.a_m / model.l_m


def ellipse_room_n(model: VehicleModel, mu, lateral_mps2, decel_mps2, speed_mps, grade_rad=0.0):
    """(front, rear) longitudinal force [N] the friction ellipse leaves each axle in a corner (section 1.6.3).

    An axle with normal load F_z (load transfer at ``decel_mps2`` [m/s^2], aero at
    ``speed_mps``) carrying the lateral force of :func:`axle_lateral_forces_n` may
    brake with at most sqrt((mu F_z)^2 - F_y^2) (0 where the lateral force alone
    saturates it).
    """
    fz1, fz2 = model.axle_loads_n(decel_mps2, speed_mps, grade_rad)
    fy1, fy2 = axle_lateral_forces_n(model, lateral_mps2)
    out = []
    for fy, fz in ((fy1, fz1), (fy2, fz2)):
        cap = np.asarray(mu, dtype=float) * np.maximum(fz, 0.0)
        out.append(np.sqrt(np.maximum(cap * cap - fy * fy, 0.0)))
    return out[0], out[1]
