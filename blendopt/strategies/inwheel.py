"""``optimal`` for a car with in-wheel motors (the SC19, issue 12): the certified table and braking in corners.

The table (:class:`~blendopt.strategies.optimal.OptimalTable`) gives regen per axle; each axle's pair of motors
shares it equally. In a corner (a cycle that records lateral acceleration) an axle whose longitudinal force
would leave its friction ellipse first moves regen to the other axle within the table's rules
(:func:`rule_band_n`), and gives up only what cannot move (:class:`OptimalInWheel`).
"""

from __future__ import annotations

import numpy as np

from blendopt.physics.braking import ece_max_utilisation, ellipse_room_n, regulation_loads_n
from blendopt.physics.limits import RegenLimits
from blendopt.strategies.base import BrakeSplit, OperatingPoint, enforce_grip
from blendopt.strategies.optimal import OptimalTable, _same_factor

CORNER_PASSES = 8  # alternating front/rear regen cuts; each pass sheds what the other axle's last cut added


def rule_band_n(model, regulation, table_meta: dict, demand_n, speed_mps, grade_rad=0.0):
    """(lowest, highest) front axle force [N] the rules a table was designed to allow at a brake force [N].

    ECE R13H in the regulation's frame (Annex 5 loads at the brakes' rate z = F/(m g)): the stability rule on
    its range (front at or above the ideal split) and the minimum-rate rule (each axle's utilisation at most
    k_allowed(z)); in the physical frame as well where the table's rules hold it (``meta['design']['frames']``);
    with stability ``every`` also the real loads' ideal split at every rate. Grip is left to the friction ellipse.
    """
    d = np.asarray(demand_n, float)
    design = table_meta.get("design", {})
    frames = tuple(design.get("frames", ("regulation", "physical")))
    lo, hi = np.zeros_like(d), d.copy()
    z = d / model.weight_n
    decel = (d + model.road_load_n(speed_mps, grade_rad)) / model.mass_kg
    held = [(regulation_loads_n(model, z), z)]
    if "physical" in frames:
        held.append((model.axle_loads_n(decel, speed_mps, grade_rad), decel / model.g))
    if regulation is not None:
        s_lo, s_hi = regulation.stability_decel_range_g
        for (n1, n2), rate in held:
            k = ece_max_utilisation(regulation, rate)
            rule = np.isfinite(k)
            ka = np.where(rule, k, 0.0)
            hi = np.where(rule, np.minimum(hi, ka * n1), hi)
            lo = np.where(rule, np.maximum(lo, d - ka * n2), lo)
            stab = (rate >= s_lo) & (rate <= s_hi)
            lo = np.where(stab, np.maximum(lo, d * n1 / (n1 + n2)), lo)
    if design.get("stability_margin") == "every":
        f1, f2 = model.axle_loads_n(decel, speed_mps, grade_rad)
        lo = np.maximum(lo, d * f1 / (f1 + f2))
    return lo, np.maximum(hi, lo)


class OptimalInWheel(OptimalTable):
    """``optimal``: the certified table of a car with in-wheel motors (the SC19, issue 12).

    The table gives regen per axle; each axle's pair of motors shares it equally
    (left/right symmetric: unequal brake forces left and right would yaw the car
    in straight braking; :mod:`blendopt.design.multi` certifies the four-motor
    allocation under that symmetry). With ``corner_grip`` and a cycle that
    records lateral acceleration, an axle whose longitudinal force would leave
    the friction ellipse beside the lateral force it carries
    (:func:`ellipse_room_n`) first moves regen to the other axle, as far as that
    axle's ellipse, its motors' capacity and the table's rules
    (:func:`rule_band_n`) let it (the total regen, the friction and so the
    battery's power stay); a series table moves friction the same way; only what
    cannot move is given up (parallel tables: the regen given up goes to the
    friction line, so the axle sheds 1 - its friction share of it, and the
    other axle takes that), as far as the declared rules let the front force
    go (:func:`rule_band_n`): the ellipse is not a declared rule, so a rule is
    never broken for it, and an axle still outside it is what the study's
    corner summary counts (:func:`blendopt.sim.corners.corner_braking_summary`); where no
    regen is left the ABS/EBD layer takes over as for every strategy. A table
    with a lateral-acceleration axis has the ellipse designed in and reads the
    lateral acceleration instead.
    """

    name = "optimal"
    description = "certified optimal table, four in-wheel motors"

    def __init__(self, model, brakes, capacity=None, driven_axles=("front",), regulation=None, table=None,
                 params=None):
        self.architecture = params.architecture if params is not None else "parallel"
        super().__init__(model, brakes, capacity, driven_axles, regulation, table)
        self.corner_aware = bool(params.corner_grip) if params is not None else False
        valid = table.meta.get("design", {}).get("valid_for_mu_at_least") if "mu" not in table.axis_names else None
        self.min_mu = float(valid) if valid is not None else 0.0  # a robust table holds for mu >= its design grip

    def _split(self, point: OperatingPoint, demand_n, cap_front_n, cap_rear_n, lateral_g=None) -> BrakeSplit:
        below = np.asarray(point.mu, float) < self.min_mu
        if np.any(below):  # a road below the robust table's design grip: no regen (friction on the line)
            cap_front_n = np.where(below, 0.0, np.inf if cap_front_n is None else cap_front_n)
            cap_rear_n = np.where(below, 0.0, np.inf if cap_rear_n is None else cap_rear_n)
        return super()._split(point, demand_n, cap_front_n, cap_rear_n, lateral_g)

    def split_force(self, demand_n, speed_mps=0.0, soc=0.5, mu=1.0, grade_rad=0.0, capacity=None, loads=None,
                    lateral_mps2=None) -> BrakeSplit:
        """As :meth:`Strategy.split_force`; with ``lateral_mps2`` [m/s^2] per point, regen yields to the ellipse."""
        if lateral_mps2 is None or not self.corner_aware:
            return super().split_force(demand_n, speed_mps, soc, mu, grade_rad, capacity, loads)
        if "lateral_g" in self.table.axis_names:  # the ellipse is in the table
            return super().split_force(demand_n, speed_mps, soc, mu, grade_rad, capacity, loads, lateral_mps2)
        # the table's own split (before the ABS/EBD layer), as Strategy.split_force builds it
        point, demand, cap_front, cap_rear, road = self._corner_point(demand_n, speed_mps, soc, mu, grade_rad,
                                                                      capacity, loads)
        base = self._split(point, demand, cap_front, cap_rear)
        room_f, room_r = ellipse_room_n(self.model, point.mu, lateral_mps2, (demand + road) / self.model.mass_kg,
                                        point.speed_mps, point.grade_rad)
        ff, fr = np.array(base.friction_front_n, float), np.array(base.friction_rear_n, float)
        rf, rr = np.array(base.regen_front_n, float), np.array(base.regen_rear_n, float)
        cap_f, cap_r = np.broadcast_to(cap_front, rf.shape), np.broadcast_to(cap_rear, rr.shape)
        if isinstance(self.capacity, RegenLimits):
            # the battery-scaled capacities are a joint DC-power budget (see _fit_limits): regen may move up to the
            # receiving motors' own limit, and the result is fitted into the budget again
            m_f, m_r = (np.broadcast_to(m, rf.shape) for m in self.capacity.motor_limits_n(point.speed_mps))
            ff, fr, rf, rr = self._move_to_room(point, demand, ff, fr, rf, rr, room_f, room_r, m_f, m_r)
            if _same_factor(cap_f, m_f, cap_r, m_r).all():
                ff, fr, rf, rr = self._fit_limits(point.speed_mps, ff, fr, rf, rr, cap_f, cap_r)
            else:
                ff, fr, rf, rr = self._per_axle(ff, fr, rf, rr, cap_f, cap_r)
        else:
            ff, fr, rf, rr = self._move_to_room(point, demand, ff, fr, rf, rr, room_f, room_r, cap_f, cap_r)
        phi = self.brakes.front_share if self.architecture == "parallel" else None
        # a cut moves force to the other axle (parallel: the friction line takes the regen given up), within the
        # band the declared rules allow the front force: the ellipse is kept only as far as the rules let it
        lo, hi = rule_band_n(self.model, self.regulation, self.table.meta, demand, point.speed_mps, point.grade_rad)
        for _ in range(CORNER_PASSES):  # regen one axle sheds loads the other's friction (parallel): repeat
            changed = False
            for axle in ("front", "rear"):
                fx = ff + rf if axle == "front" else fr + rr
                room = room_f if axle == "front" else room_r
                regen = rf if axle == "front" else rr
                keep = 1.0 - (phi if axle == "front" else 1.0 - phi) if phi is not None else 0.0
                if keep <= 0:  # series: the axle's own friction would take it back; the ABS layer acts
                    continue
                # front cut: the front falls by keep x (to the floor lo); rear cut: the front rises by keep x (to hi)
                band = np.maximum((ff + rf - lo) if axle == "front" else (hi - ff - rf), 0.0) / keep
                cut = np.minimum(np.minimum(regen, np.maximum(fx - room, 0.0) / keep), band)
                if not np.any(cut > 1e-9):
                    continue
                changed = True
                if axle == "front":
                    rf = rf - cut
                else:
                    rr = rr - cut
                ff, fr = ff + phi * cut, fr + (1.0 - phi) * cut
            if not changed:
                break
        return enforce_grip(self.model, BrakeSplit(ff, fr, rf, rr), demand, point.mu, point.speed_mps,
                            point.grade_rad, loads)

    def _move_to_room(self, point, demand, ff, fr, rf, rr, room_f, room_r, cap_f, cap_r):
        """Move longitudinal force from an axle outside its friction ellipse to the other axle [N].

        Regen moves first (the total regen stays, and so do the friction and the battery's power), as far as
        the receiving axle's ellipse room, its motors' capacity and the table's rules (:func:`rule_band_n`: the
        front force stays within the band R13H and the stability rule allow) let it; a series table then moves
        friction the same way (its brakes are by wire). Returns the forces (friction front, rear, regen front,
        rear) [N].
        """
        lo, hi = rule_band_n(self.model, self.regulation, self.table.meta, demand, point.speed_mps, point.grade_rad)
        for kind in ("regen", "friction") if self.architecture == "series" else ("regen",):
            for source in ("front", "rear"):
                f1, f2 = ff + rf, fr + rr
                if source == "front":
                    excess = np.maximum(f1 - room_f, 0.0)
                    have = rf if kind == "regen" else ff
                    space = np.maximum(room_r - f2, 0.0)
                    head = np.maximum(cap_r - rr, 0.0) if kind == "regen" else np.inf
                    rule = np.maximum(f1 - lo, 0.0)  # the front may fall to the rules' floor
                else:
                    excess = np.maximum(f2 - room_r, 0.0)
                    have = rr if kind == "regen" else fr
                    space = np.maximum(room_f - f1, 0.0)
                    head = np.maximum(cap_f - rf, 0.0) if kind == "regen" else np.inf
                    rule = np.maximum(hi - f1, 0.0)  # the front may rise to the rules' ceiling
                move = np.minimum(np.minimum(excess, have), np.minimum(np.minimum(space, head), rule))
                if not np.any(move > 1e-9):
                    continue
                sign = 1.0 if source == "front" else -1.0  # + moves front -> rear
                if kind == "regen":
                    rf, rr = rf - sign * move, rr + sign * move
                else:
                    ff, fr = ff - sign * move, fr + sign * move
        return ff, fr, rf, rr
