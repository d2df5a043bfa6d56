"""The optimal table's axes: nodes placed where the optimum bends, found from the problem (issue 21).

A multilinear table is exact where the optimum is (multi)linear between its
nodes; where the optimum kinks or jumps between two nodes, the straight line
gives regen away (the checker's back-off then pulls the line under the rules).
The switches of the rules sit at fixed places on the axes, so the builder puts
nodes on them, within the node count ``[design]`` asks for:

* deceleration, the brakes' braking rate z_b = F/(m g): the ends of R13H's
  stability range (a jump of the optimum: below it the rear may brake beyond its
  ideal share, inside it not) as a pair of nodes :data:`SWITCH_GAP_G` apart, the
  first on the rule's open side; the minimum-rate rule's kink (where its
  utilisation limit leaves k_lo) and its end (where the limit is lifted, a jump:
  a pair); between them nodes are spread evenly, as many as ``decel_max_g /
  decel_step_g + 1`` allows in all. On the rate the regulation states
  (Annex 5), these switches do not move with speed, which they do on the
  flat-road deceleration the tables used before (z_b + R(v)/(m g));
* speed: the listed speeds plus each motor's regen cut-off, fade start (with
  :data:`FADE_SUBINTERVALS` between them), constant-power corner and, where it lies
  inside the listed axis, its speed limit as a pair of nodes (the envelope steps
  to zero there; the standstill cells hold the rules of the rolling car as well, see
  :func:`blendopt.design.reduce.reduce_points`); the table keeps at most the
  cells the listed axes give;
* SoC: the listed nodes and the kinks of the battery's charge limit found from
  its parameters (both ends of the regen taper, the SoC where the cell-voltage
  ceiling takes over from the current limit, where the pack's power limit
  starts or stops binding): the optimum depends on SoC only through the charge
  limit and the OCV;
* grip: the listed values; lateral acceleration (optional): the listed values.
"""

from __future__ import annotations

import math

import numpy as np

from blendopt.errors import BlendoptError
from blendopt.lut import Axis
from blendopt.physics import battery as bat
from blendopt.physics import powertrain as ptm
from blendopt.units import KMH_PER_MPS

# Speed nodes between each motor's regen cut-off and fade start (sub-intervals). Not in the thesis, chosen once:
# there the regen a point can take is min(demand, the fading envelope), whose kink moves with the demand; a
# straight line between two nodes lies below it (safe, but it gives regen away). With the urban car's band of
# 13.2-19.8 km/h in one interval the tables lost 1.3-2.0 points of eta_b on NEDC/WLTC against series_max_regen;
# 12 sub-intervals (0.55 km/h) confine the loss to one narrow interval per demand.
FADE_SUBINTERVALS = 12
# Width of the box between the two nodes of a jump on the deceleration axis [g]: a straight line across it gives
# regen away on 1e-4 g only (0.01 % of the urban car's 0-1 g axis), and a float32 export keeps both nodes apart
SWITCH_GAP_G = 1e-4
SOC_SAMPLES = 4001  # fine SoC sampling of the charge limit where its kinks are looked for
# Width of the SoC box where the charge limit steps to zero without a taper (regen_full_below = regen_max): the
# SC19's pack takes 14 kW at SoC 0.9999 and nothing at 1.0, where its endurance starts (without the node the
# first lap's regen followed the chord from 16 kW at 0.995 to 0 at 1.0: 0.47 points of eta_b over 10 laps)
SWITCH_GAP_SOC = 1e-4
# The largest grid a design takes, checked from the [design] keys before anything is allocated. The reference
# grids have 134,532 cells (urban_fwd); measured (`python benchmarks/bench_design_memory.py`), a design holds
# about 2.2 kB per cell on top of ~120 MB: 1,000,000 cells is some 2.6 GB and a 190 MB lut.json
# (blendopt.lut.MAX_TABLE_BYTES reads it), and a few minutes of CPU.
MAX_CELLS = 1_000_000
BYTES_PER_CELL = 2_500  # (rounded up from the 2.2 kB measured)
BASE_BYTES = 150_000_000


SPEED_LIMIT_GAP = 1e-6  # relative gap of the node pair at a motor's speed limit (inside the speed axis)


def _merge_nodes(values, extra, lo, hi) -> np.ndarray:
    nodes = np.concatenate([np.asarray(values, float), [e for e in extra if lo < e < hi]])
    nodes = np.unique(np.round(nodes, 12))
    return nodes[np.concatenate([[True], np.diff(nodes) > 1e-9])]


def decel_switches(problem, spec) -> tuple[list[float], list[tuple[float, float]]]:
    """R13H's switches on the braking-rate axis [g]: (kinks, jumps as (last node before, first after)).

    The stability range's ends (the rule applies on the closed range), the
    minimum-rate rule's kink and its end (eq. 1.13: the utilisation limit
    k0 + (z - c0)/c1 leaves k_lo at z = c0 + c1 (k_lo - k0) and the rule ends at
    c0 + c1 (k_hi - k0)).
    """
    reg = problem.regulation
    klo, khi = reg.min_rate_k_range
    kinks = [reg.min_rate_intercept + reg.min_rate_slope * (klo - reg.min_rate_k_offset)]
    z_top = reg.min_rate_intercept + reg.min_rate_slope * (khi - reg.min_rate_k_offset)
    jumps = [(z_top - SWITCH_GAP_G, z_top)]  # the rule holds below z_top (k < k_hi), not at it
    lo, hi = reg.stability_decel_range_g
    jumps += [(lo - SWITCH_GAP_G, lo), (hi, hi + SWITCH_GAP_G)]
    # where one axle may no longer take the whole braking (at the crossing it still may): a jump of the optimum
    # where regen can move to the other axle (drive units on both); on a car driven on one axle the driven
    # axle's regen only kinks there (min(D, k N)), and the node pair would coarsen the rest of the axis
    pt = problem.powertrain
    if pt is not None and {u.axle for u in pt.units} >= {"front", "rear"}:
        jumps += [(z, z + SWITCH_GAP_G) for z in min_rate_crossings(problem) if 0.0 < z < z_top - SWITCH_GAP_G]
    return kinks, jumps


def min_rate_crossings(problem) -> list[float]:
    """Braking rates [g] where the minimum-rate rule's cap on an axle, k(z) N_i(z) in the regulation's frame
    (Annex 5 loads, :func:`~blendopt.physics.braking.ece_max_utilisation`), crosses the whole demand z m g.

    Below such a rate that axle may take all the braking, above it not: where concentrating regen on one
    axle stores the most (two identical axles at low torque, the SC19's in-wheel motors, whose efficiency
    rises with torque), the optimum jumps there from all on that axle to all on the other (the SC19 at
    0.094 g: without the node the table interpolated between an all-front and an all-rear node, a split
    with 12 % less power); on a car with one driven axle it is a kink (its regen becomes the cap), and
    :func:`decel_switches` puts nodes there only on a car driven on both axles. Found as
    the sign changes of the difference on 2,000 intervals of (0, the rule's end), each refined by
    :func:`scipy.optimize.brentq` to 1e-14 g.
    """
    from scipy.optimize import brentq

    from blendopt.physics.braking import ece_max_utilisation, regulation_loads_n
    from blendopt.physics.vehicle import VehicleModel

    reg = problem.regulation
    if problem.vehicle is None or reg is None:
        return []
    model = VehicleModel.from_problem(problem)
    z_top = reg.min_rate_intercept + reg.min_rate_slope * (reg.min_rate_k_range[1] - reg.min_rate_k_offset)
    zs = np.linspace(0.0, z_top, 2001)[1:-1]
    out = []
    for axle in (0, 1):
        def room(z, axle=axle):
            return float(ece_max_utilisation(reg, z) * regulation_loads_n(model, z)[axle] - z * model.weight_n)

        values = np.array([room(z) for z in zs])
        for i in np.nonzero(np.sign(values[:-1]) * np.sign(values[1:]) < 0)[0]:
            out.append(float(brentq(room, zs[i], zs[i + 1], xtol=1e-14)))
    return sorted(out)


def listed_decel_count(problem, spec) -> int:
    """The deceleration nodes ``[design]`` asks for: 0 .. ``decel_max_g`` by ``decel_step_g`` (and the end)."""
    d = problem.design
    count = int(math.floor(d.decel_max_g / d.decel_step_g + 1e-9)) + 1
    if d.decel_max_g - (count - 1) * d.decel_step_g > 1e-12:
        count += 1  # the axis end is a node even where the step does not divide it
    return count


def decel_nodes(problem, spec, budget: int | None = None) -> np.ndarray:
    """The braking-rate axis [g]: 0, ``decel_max_g``, R13H's switches, and nodes spread evenly between them,
    ``budget`` in all (default :func:`listed_decel_count`; at least the switches and one node between each two)."""
    d = problem.design
    top = d.decel_max_g
    budget = listed_decel_count(problem, spec) if budget is None else int(budget)
    kinks, jumps = decel_switches(problem, spec)
    fixed = {0.0, top}
    fixed.update(k for k in kinks if 0.0 < k < top)
    pairs = [(a, b) for a, b in jumps if 0.0 < a and b < top]
    for a, b in pairs:
        fixed.update((a, b))
    fixed = sorted(fixed)
    pair_gaps = {(a, b) for a, b in pairs}
    segments = [(a, b) for a, b in zip(fixed[:-1], fixed[1:], strict=True) if (a, b) not in pair_gaps]
    # at least one node inside every interval between the switches (a coarse grid gets more nodes than it lists,
    # else a straight line would span two switches)
    free = max(budget - len(fixed), len(segments))
    lengths = np.array([b - a for a, b in segments])
    # largest remainder: each segment gets interior nodes in proportion to its length (evenly spaced inside)
    share = lengths / lengths.sum() * (free + len(segments))
    count = np.maximum(np.floor(share).astype(int) - 1, 0)
    while count.sum() < free:
        gap = lengths / (count + 1)
        count[int(np.argmax(gap))] += 1
    while count.sum() > free:
        gap = lengths / np.maximum(count, 1)
        gap[count == 0] = np.inf
        count[int(np.argmin(gap))] -= 1
    nodes = list(fixed)
    for (a, b), c in zip(segments, count, strict=True):
        nodes += [a + (b - a) * k / (c + 1) for k in range(1, c + 1)]
    return np.unique(np.round(np.asarray(nodes, float), 12))


def soc_kinks(battery, lo: float, hi: float) -> list[float]:
    """SoC values [-] in (lo, hi) where the battery's charge limit kinks: both ends of the regen taper (a node
    :data:`SWITCH_GAP_SOC` below its end where there is no taper and the limit steps to zero), where the
    cell-voltage ceiling takes over from the current limit, where the pack's power limit starts or stops binding."""
    out = [battery.regen_full_below_soc, battery.regen_max_soc]
    if battery.regen_full_below_soc >= battery.regen_max_soc:  # no taper: the limit steps to 0 there, a node pair
        out.append(battery.regen_max_soc - SWITCH_GAP_SOC)
    s = np.linspace(lo, hi, SOC_SAMPLES)
    e = bat.ocv_v(battery, s)
    r = battery.resistance_ohm
    by_v = np.maximum(battery.cell_max_voltage_v * battery.cells_series - e, 0.0) / r
    sign = np.sign(by_v - battery.max_charge_current_a)
    for k in np.nonzero(np.diff(sign) != 0)[0]:  # the ceiling crossing the current limit (bisection on the OCV)
        a, b = s[k], s[k + 1]
        for _ in range(60):
            m = 0.5 * (a + b)
            em = float(bat.ocv_v(battery, m))
            if np.sign((battery.cell_max_voltage_v * battery.cells_series - em) / r - battery.max_charge_current_a) \
                    == sign[k]:
                a = m
            else:
                b = m
        out.append(0.5 * (a + b))
    if math.isfinite(battery.pack_max_charge_power_w):
        p = bat.max_charge_power_w(battery, s)
        flat = p >= battery.pack_max_charge_power_w * (1 - 1e-12)
        out += [float(s[k + 1]) for k in np.nonzero(np.diff(flat.astype(int)) != 0)[0]]
    return sorted(x for x in out if lo < x < hi)


def soc_nodes(problem) -> np.ndarray:
    """The SoC axis [-]: the listed nodes, both ends of the regen taper and the charge limit's other kinks
    (:func:`soc_kinks`: where the cell-voltage ceiling takes over from the current limit, where the pack's
    power limit starts or stops binding). A listed node is never dropped (a table holds its problem's
    ``[design]`` nodes: :func:`blendopt.strategies.optimal.check_table`)."""
    d = problem.design
    lo, hi = d.soc[0], d.soc[-1]
    batt = problem.battery
    if batt is None:
        return np.asarray(d.soc, float)
    return _merge_nodes(d.soc, [batt.regen_full_below_soc, batt.regen_max_soc, *soc_kinks(batt, lo, hi)], lo, hi)


def design_axes(problem, spec) -> tuple[Axis, ...]:
    """The table's axes: ``[design]``'s lists with the nodes the problem's rules and parameters fix (see the
    module docstring).

    Parameters
    ----------
    problem : Problem
        With a ``[design]`` section.
    spec : DesignSpec
        The table's spec (``kind``: a grip axis for ``grid``; ``decel_axis``; ``lateral``).

    Returns
    -------
    tuple of Axis
        decel_g [g], speed_kmh [km/h], soc [-], mu [-] (grid tables), lateral_g [g] (with ``[design] lateral_g``).
    """
    d = problem.design
    if d is None:
        raise BlendoptError(f"{problem.source_file}: design: missing ([design] is needed to design tables)")
    check_grid(problem, spec.kind, getattr(spec, "lateral", False))
    steps = int(math.floor(d.decel_max_g / d.decel_step_g + 1e-9))
    values = [round(k * d.decel_step_g, 12) for k in range(steps + 1)]
    if values[-1] < d.decel_max_g - 1e-12:
        values.append(d.decel_max_g)
    extra_z = [problem.regulation.stability_decel_range_g[0]] if spec.stability_margin == "regulation" else []
    flat_decel = _merge_nodes(values, extra_z, 0.0, d.decel_max_g)  # the flat-road axis before issue 21
    speeds = np.asarray(d.speed_mps, float)
    extra_v = []
    units = problem.powertrain.units if problem.powertrain is not None else ()
    for u, (corners, v_max) in zip(units, motor_speeds_mps(problem), strict=True):
        extra_v += corners
        # the speed limit: the envelope steps to zero there, a jump no single node represents; where it lies
        # inside the listed axis (a longer gear than the axis was written for) it is a pair of nodes, the first
        # just below it, so that interpolation never spreads the zero beyond the limit into the speeds below it
        if v_max < speeds[-1] * (1.0 - 1e-6):
            extra_v += [v_max * (1.0 - SPEED_LIMIT_GAP), v_max]
        m = u.motor
        if m.regen_fade_start_rpm > m.regen_cutoff_rpm:
            for rpm in np.linspace(m.regen_cutoff_rpm, m.regen_fade_start_rpm, FADE_SUBINTERVALS + 1)[1:-1]:
                extra_v.append(float(ptm.vehicle_speed_mps(u, rpm, problem.powertrain.wheel_radius_m)))
    listed_speed = _merge_nodes(speeds * KMH_PER_MPS, [x * KMH_PER_MPS for x in extra_v], speeds[0] * KMH_PER_MPS,
                                speeds[-1] * KMH_PER_MPS)
    extra_s = [problem.battery.regen_full_below_soc, problem.battery.regen_max_soc] if problem.battery else []
    listed_soc = _merge_nodes(d.soc, extra_s, d.soc[0], d.soc[-1])
    rest = [np.asarray(d.mu, float)] if spec.kind == "grid" else []
    if getattr(spec, "lateral", False):
        if d.lateral_g is None:
            raise BlendoptError(f"{problem.source_file}: design.lateral_g: missing (a lateral axis needs its nodes)")
        rest.append(np.asarray(d.lateral_g, float))
    if spec.decel_axis == "brake_rate":
        speed_kmh = listed_speed
        soc = soc_nodes(problem)
        # within the cell count the listed axes give (the same or fewer cells)
        cells = flat_decel.size * listed_speed.size * listed_soc.size * int(np.prod([r.size for r in rest]))
        budget = min(listed_decel_count(problem, spec),
                     cells // (speed_kmh.size * soc.size * int(np.prod([r.size for r in rest]))))
        decel = decel_nodes(problem, spec, budget)
    else:
        decel, speed_kmh, soc = flat_decel, listed_speed, listed_soc
    axes = [Axis("decel_g", "g", decel, "low"), Axis("speed_kmh", "km/h", speed_kmh, "low"),
            Axis("soc", "-", soc, "high")]
    if spec.kind == "grid":
        axes.append(Axis("mu", "-", np.asarray(d.mu, float), "low"))
    if getattr(spec, "lateral", False):
        axes.append(Axis("lateral_g", "g", np.asarray(d.lateral_g, float), "high"))
    return tuple(axes)



def motor_speeds_mps(problem) -> list[tuple[list[float], float]]:
    """Per drive unit, the vehicle speeds [m/s] where its regen envelope kinks (cut-off, fade start,
    constant-power corner) and its speed limit.

    A cut-off without a fade (fade start = cut-off: the envelope steps from nothing at the cut-off speed to
    the full torque above it) is a pair, the cut-off and a node :data:`SPEED_LIMIT_GAP` (relative) above it: with
    the cut-off alone the straight line from its zero to the next listed speed gave regen away over the whole
    cell (the SC19, 7.0-10 km/h: 0.3 of its NEDC regen's 1.9 Wh gap to the bound)."""
    if problem.powertrain is None:
        return []
    r = problem.powertrain.wheel_radius_m
    out = []
    for u in problem.powertrain.units:
        m = u.motor
        corners = [float(ptm.vehicle_speed_mps(u, rpm, r))
                   for rpm in (m.regen_cutoff_rpm, m.regen_fade_start_rpm, m.regen_base_speed_rpm)]
        if m.regen_fade_start_rpm <= m.regen_cutoff_rpm and m.regen_cutoff_rpm > 0:
            corners.append(corners[0] * (1.0 + SPEED_LIMIT_GAP))
        out.append((corners, float(ptm.vehicle_speed_mps(u, m.max_speed_rpm, r))))
    return out


def switch_points(problem, brake_rate: bool = True) -> dict[str, list[float]]:
    """Per axis name, the places where a rule or a limit switches (what :func:`design_axes` puts nodes on,
    pairs included; the fade band's subdivisions and the listed nodes are not switches).

    A table that loses one of these nodes interpolates across a jump or a kink of the optimum (the
    compressor keeps them: :func:`blendopt.design.compress.switch_nodes`). ``brake_rate``: the table's
    deceleration axis is the braking rate (issue 21: R13H's kinks and jump pairs); otherwise the flat-road
    axis of older tables, with the stability range's lower end only.
    """
    if brake_rate:
        kinks, jumps = decel_switches(problem, None)
        decel = list(kinks) + [x for pair in jumps for x in pair]
    else:
        decel = list(problem.regulation.stability_decel_range_g[:1])
    speed = []
    for corners, v_max in motor_speeds_mps(problem):
        speed += [x * KMH_PER_MPS for x in corners] + [v_max * (1.0 - SPEED_LIMIT_GAP) * KMH_PER_MPS,
                                                     v_max * KMH_PER_MPS]
    soc = []
    if problem.battery is not None:
        b = problem.battery
        soc = [b.regen_full_below_soc, b.regen_max_soc]
        if problem.design is not None:
            soc += soc_kinks(b, problem.design.soc[0], problem.design.soc[-1])
    return {"decel_g": decel, "speed_kmh": speed, "soc": soc, "mu": [], "lateral_g": []}


def grid_bound(problem, kind: str = "grid", lateral: bool = False) -> dict[str, tuple[str, int]]:
    """An upper bound on each axis' node count, computed from the ``[design]`` keys alone (nothing allocated).

    Parameters
    ----------
    problem : Problem
    kind : {'grid', 'robust'}
    lateral : bool
        With the lateral-acceleration axis (``[design] lateral_g``).

    Returns
    -------
    dict
        ``{axis: (the key that sets it, largest node count)}``: the listed nodes plus every node
        :func:`design_axes` may add (each motor's switch speeds, the battery's taper ends, the stability
        range's end).
    """
    d = problem.design
    units = len(problem.powertrain.units) if problem.powertrain is not None else 0
    # per unit: cut-off, fade start, corner, the fade's inner nodes, the speed limit's pair (a cut-off without a
    # fade has its pair instead of the fade's nodes)
    out = {"decel_g": ("decel_step_g", int(min(d.decel_max_g / d.decel_step_g, 1e18)) + 3),
           "speed_kmh": ("speed_kmh", len(d.speed_mps) + units * (4 + FADE_SUBINTERVALS)),
           "soc": ("soc", len(d.soc) + 2)}
    if kind == "grid":
        out["mu"] = ("mu", len(d.mu))
    if lateral and d.lateral_g is not None:
        out["lateral_g"] = ("lateral_g", len(d.lateral_g))
    return out


def check_grid(problem, kind: str = "grid", lateral: bool = False) -> None:
    """Refuse a ``[design]`` grid over :data:`MAX_CELLS` cells before anything is allocated (names the key).

    Raises
    ------
    BlendoptError
        One line: the file, the key of the largest axis, the grid's size and memory estimate, the limit.
    """
    bound = grid_bound(problem, kind, lateral)
    cells = math.prod(n for _, n in bound.values())
    if cells <= MAX_CELLS:
        return
    axis, (key, _) = max(bound.items(), key=lambda item: item[1][1])
    sizes = " x ".join(f"{n:,} {a}" for a, (_, n) in bound.items())
    raise BlendoptError(f"{problem.source_file}: design.{key}: expected a grid of at most {MAX_CELLS:,} cells "
                        f"(about {_gb(MAX_CELLS)} while designing), got up to {cells:,.0f} ({sizes}; about "
                        f"{_gb(cells)}); the {axis} axis is the largest: use fewer nodes")


def _gb(cells: float) -> str:
    return f"{(BASE_BYTES + BYTES_PER_CELL * cells) / 1e9:.3g} GB"


def grid_size(problem, architecture: str, kind: str = "grid") -> int:
    """The number of cells of the table :func:`blendopt.design.grid.design_table` builds (the grid checked
    first)."""
    from blendopt.design.reduce import DesignSpec

    spec = DesignSpec.from_problem(problem, architecture, kind)
    return math.prod(a.values.size for a in design_axes(problem, spec))


def grid_points(axes: tuple[Axis, ...], spec):
    """(decel_g, speed_mps, soc, mu) flat arrays of every grid point in C order (robust tables: the design grip)."""
    grids = np.meshgrid(*(a.values for a in axes), indexing="ij")
    names = [a.name for a in axes]
    z, v_kmh, s = (g.ravel() for g in grids[:3])
    mu = grids[names.index("mu")].ravel() if "mu" in names else np.full(z.size, spec.robust_min_mu)
    return z, v_kmh / KMH_PER_MPS, s, mu


def grid_lateral_g(axes: tuple[Axis, ...]) -> np.ndarray:
    """The lateral acceleration [g] of every grid point in C order (zeros without a lateral axis)."""
    names = [a.name for a in axes]
    shape = tuple(a.values.size for a in axes)
    if "lateral_g" not in names:
        return np.zeros(int(np.prod(shape)))
    grids = np.meshgrid(*(a.values for a in axes), indexing="ij")
    return grids[names.index("lateral_g")].ravel()
