"""The simulator's compiled preparation, ABS/EBD layer and braking flags (issue 9) against their numpy paths.

Each compiled kernel runs the formulas of a numpy function the rest of the package uses (and the
other tests check against closed forms); here the two must agree on real runs where every branch
acts: grade, downforce, a grip-limited demand, ECE and stability events, a battery near full.
"""

import dataclasses
import pickle

import numpy as np
import pytest

from blendopt import get_cycle, load_problem, make_strategy, simulate, strategy_names
from blendopt.cycles import Cycle
from blendopt.sim import kernels
from blendopt.sim import simulate as sim
from blendopt.strategies.base import BrakeSplit, braking_loads, enforce_grip

pytestmark = pytest.mark.skipif(not kernels.jit_enabled(), reason="numba not installed or BLENDOPT_NO_JIT set")


def _graded(cycle: Cycle) -> Cycle:
    """The cycle on a rolling road, -5 % to +8 % (every grade term of the road and axle loads acts)."""
    t = cycle.time_s
    grade = np.arctan(0.065 * np.sin(t / 60.0) + 0.015)
    return Cycle(name=cycle.name + "_graded", time_s=t, speed_mps=cycle.speed_mps, grade_rad=grade)


def _motion(problem, cycle, mu, monkeypatch, compiled):
    model = make_strategy("friction", problem).model
    if not compiled:
        monkeypatch.setenv("BLENDOPT_NO_JIT", "1")
    try:
        return sim._Motion(problem, model, cycle.time_s, cycle.speed_mps, cycle.grade(), mu)
    finally:
        monkeypatch.delenv("BLENDOPT_NO_JIT", raising=False)


@pytest.mark.parametrize("name,cycle,mu", [("urban_fwd", "wltc3b", 1.0), ("urban_awd", "us06", 0.2),
                                           ("sc19", "fsae_endurance", 1.5)])
@pytest.mark.parametrize("graded", [False, True])
def test_compiled_preparation_is_the_numpy_one(name, cycle, mu, graded, monkeypatch):
    """Every array of the prepared motion (wheel force, traction split and power, braking points and
    their loads, grip capacity) the same as numpy's to 1e-12 relative; on the low-grip US06 the
    grip capacity binds (a met demand below the demand) and its branch is compared too."""
    problem = load_problem(name)
    cyc = get_cycle(cycle)
    if graded:
        cyc = _graded(cyc)
    calls = []
    real = kernels.compiled

    def spy(kernel_name):
        calls.append(kernel_name)
        return real(kernel_name)

    monkeypatch.setattr(kernels, "compiled", spy)
    fast = _motion(problem, cyc, mu, monkeypatch, compiled=True)
    monkeypatch.setattr(kernels, "compiled", real)
    assert "motion_intervals" in calls and "braking_point_loads" in calls  # the compiled path ran
    ref = _motion(problem, cyc, mu, monkeypatch, compiled=False)
    arrays = {k: v for k, v in vars(ref).items() if isinstance(v, np.ndarray)}
    arrays.update({f"loads.{f.name}": getattr(ref.loads, f.name) for f in dataclasses.fields(ref.loads)})
    assert len(arrays) > 25
    for key, want in arrays.items():
        got = getattr(fast.loads, key[6:]) if key.startswith("loads.") else getattr(fast, key)
        assert got.shape == want.shape and got.dtype == want.dtype, key
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-9, err_msg=key)
    if mu < 1.0:
        assert np.any(ref.loads.unmet_n > 1.0)  # the grip capacity's branch was exercised


def _split_arrays(rng, n, scale):
    ff, fr, rf, rr = (rng.uniform(0.0, scale, n) for _ in range(4))
    return BrakeSplit(ff, fr, rf, rr)


@pytest.mark.parametrize("mu", [1.0, 0.25])
def test_compiled_grip_layer_is_enforce_grip_in_numpy(urban, mu, monkeypatch):
    """Random splits, many over one axle's grip (and, at mu = 0.25, demands beyond total grip): the
    compiled ABS/EBD layer gives numpy's forces, flags and shortfall; and where nothing is over grip,
    the split comes back unchanged with no shortfall."""
    rng = np.random.default_rng(9)
    model = make_strategy("friction", urban).model
    n = 400
    v = rng.uniform(0.0, 40.0, n)
    for scale in (500.0, 4000.0):
        split = _split_arrays(rng, n, scale)
        demand = np.asarray(split.total_n)
        loads = braking_loads(model, demand, mu, v, 0.0)
        fast = enforce_grip(model, split, demand, mu, v, loads=loads)
        monkeypatch.setenv("BLENDOPT_NO_JIT", "1")
        ref = enforce_grip(model, split, demand, mu, v, loads=loads)
        monkeypatch.delenv("BLENDOPT_NO_JIT")
        for f in ("friction_front_n", "friction_rear_n", "regen_front_n", "regen_rear_n", "unmet_n"):
            np.testing.assert_allclose(getattr(fast, f), getattr(ref, f), rtol=1e-13, atol=1e-9, err_msg=f)
        np.testing.assert_array_equal(fast.grip_limited, ref.grip_limited)
        if scale == 4000.0:
            assert ref.grip_limited.sum() > 20  # the layer acted at many points
            assert (mu < 1.0) == bool(np.any(ref.unmet_n > 1.0))  # beyond total grip only on the wet road
    small = _split_arrays(rng, n, 100.0)
    demand = np.asarray(small.total_n)
    out = enforce_grip(model, small, demand, 1.0, v, loads=braking_loads(model, demand, 1.0, v, 0.0))
    np.testing.assert_array_equal(out.regen_front_n, small.regen_front_n)
    assert not out.grip_limited.any() and not np.any(out.unmet_n)


def _kpis(result):
    k = result.kpis
    return {"eta_b": k.braking_efficiency_pct, "regen": k.regen_energy_kwh, "soc_end": k.soc_end,
            "grip": k.violations.grip, "ece": k.violations.ece, "stability": k.violations.stability,
            "grip_s": k.violation_duration_s.grip, "ece_s": k.violation_duration_s.ece,
            "stability_s": k.violation_duration_s.stability, "pedal": k.pedal_compensation_mean_g,
            "unmet": k.unmet_braking_kwh}


def _same_traces(fast, ref, label):
    """Every array of two traces the same, interval by interval (floats to 1e-12 relative, flags exactly)."""
    for f in dataclasses.fields(fast):
        got, want = getattr(fast, f.name), getattr(ref, f.name)
        if isinstance(want, np.ndarray):
            if want.dtype == bool:
                np.testing.assert_array_equal(got, want, err_msg=f"{label} {f.name}")
            else:
                np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-9, err_msg=f"{label} {f.name}")


@pytest.mark.parametrize("mu,soc0", [(1.0, None), (0.3, None), (1.0, 0.79)])
def test_every_strategy_gives_the_same_kpis_compiled_or_not(urban, monkeypatch, mu, soc0):
    """All six heuristics on a graded US06: on dry road, on mu = 0.3 (grip-limited demands, ABS acting,
    flags raised) and at the regen taper (battery-bound re-splits); every KPI and event count the same
    with and without the compiled kernels, and every array of the trace interval by interval (the
    parallel systems' pedal compensation, the flags, the battery); the compiled runs through the one
    compiled call (``braking_run``: split, ABS/EBD, pedal and the backward chain)."""
    cycle = _graded(get_cycle("us06"))
    settings = dataclasses.replace(urban.simulation, road_grip=mu,
                                   initial_soc=urban.simulation.initial_soc if soc0 is None else soc0)
    events = 0
    resumed = []  # the compiled chain stopped at a battery-bound interval and the re-split loop took over
    chains = []  # the compiled kernels each strategy's run called
    real, real_compiled = kernels.kernel, kernels.compiled

    def spy(kernel_name):
        resumed.append(kernel_name)
        return real(kernel_name)

    def spy_compiled(kernel_name):
        chains.append(kernel_name)
        return real_compiled(kernel_name)

    for name in strategy_names(urban):
        monkeypatch.setattr(kernels, "kernel", spy)
        monkeypatch.setattr(kernels, "compiled", spy_compiled)
        chains.clear()
        fast_run = simulate(urban, name, cycle, settings=settings)
        fast = _kpis(fast_run)
        assert "braking_run" in chains, name  # the heuristic's split ran inside the one compiled run
        monkeypatch.setattr(kernels, "kernel", real)
        monkeypatch.setattr(kernels, "compiled", real_compiled)
        monkeypatch.setenv("BLENDOPT_NO_JIT", "1")
        ref_run = simulate(urban, name, cycle, settings=settings)
        ref = _kpis(ref_run)
        monkeypatch.delenv("BLENDOPT_NO_JIT")
        for key in ref:
            assert fast[key] == pytest.approx(ref[key], rel=1e-9, abs=1e-12), (name, key)
        _same_traces(fast_run.trace, ref_run.trace, name)
        events += ref["grip"] + ref["ece"] + ref["stability"]
    if mu < 1.0:
        assert events > 0  # the flags' branches were compared, not only their off state
    assert ("battery_recursion" in resumed) == (soc0 is not None)  # the taper: re-splits, compiled and not


def test_a_cycle_keeps_its_own_read_only_copy():
    """The simulator recognises a cycle by its arrays' identity, so a Cycle must not change: it copies
    what it is given and its arrays refuse writes."""
    t = np.arange(0.0, 60.0)
    v = np.minimum(t, 59.0 - t).clip(0.0) * 0.5
    cyc = Cycle(name="tri", time_s=t, speed_mps=v)
    v[:] = 0.0  # the caller's array changes ...
    assert cyc.speed_mps.max() == pytest.approx(14.5)  # ... the cycle's does not
    with pytest.raises(ValueError):
        cyc.speed_mps[3] = 1.0
    with pytest.raises(ValueError):  # nor made writable again (the simulator knows a cycle by identity)
        cyc.speed_mps.setflags(write=True)
    assert cyc.grade() is cyc.grade() and not cyc.grade().flags.writeable
    back = pickle.loads(pickle.dumps(cyc))  # a sweep's workers get cycles pickled: still read-only
    assert not back.speed_mps.flags.writeable and not back.time_s.flags.writeable
    np.testing.assert_array_equal(back.speed_mps, cyc.speed_mps)


@pytest.mark.parametrize("name", ["parallel", "parallel_basic"])
def test_compiled_pedal_compensation_is_numpys(urban, name, monkeypatch):
    """The parallel systems' extra pedal, compiled (np.interp's arithmetic, the bracket found without
    bisection on the pedal grid) against numpy's np.interp: on random points, on the grid's own nodes
    and beyond its ends; many points need the driver to press more."""
    s = make_strategy(name, urban)
    rng = np.random.default_rng(4)
    z = np.concatenate([rng.uniform(0.0, 1.2, 300), s._pedal_grid[::97], [0.0, 2.0, 2.5]])
    need = np.concatenate([rng.uniform(0.0, 1.3, z.size - 3) * z[:-3] * s.model.weight_n, [10.0, 3e4, 4e4]])
    fast = s.pedal_compensation_g(z, need)
    monkeypatch.setenv("BLENDOPT_NO_JIT", "1")
    ref = s.pedal_compensation_g(z, need)
    np.testing.assert_allclose(fast, ref, rtol=1e-13, atol=1e-15)
    assert np.count_nonzero(ref) > 50


def test_interp_kernels_are_np_interp():
    """interp_uniform / interp_sorted give np.interp's numbers, nodes and ends included."""
    from blendopt.strategies import kernels as sk

    xp = np.linspace(0.0, 2.0, 401)
    fp = np.cumsum(np.random.default_rng(1).uniform(0.0, 1.0, xp.size))
    xs = np.concatenate([np.random.default_rng(2).uniform(-0.5, 2.5, 500), xp, [np.nextafter(2.0, 0.0)]])
    np.testing.assert_array_equal([sk.interp_uniform(x, xp, fp) for x in xs], np.interp(xs, xp, fp))
    inv = np.array([sk.interp_sorted(y, fp, xp, 7) for y in np.concatenate([fp, fp + 0.3])])
    np.testing.assert_array_equal(inv, np.interp(np.concatenate([fp, fp + 0.3]), fp[7:], xp[7:]))


@pytest.mark.parametrize("problem_name", ["urban_fwd", "urban_awd"])
def test_compiled_heuristic_splits_are_their_numpy_splits(problem_name, monkeypatch):
    """Each heuristic with a compiled split (friction, parallel, parallel_basic, series_ideal, series_fwd,
    series_max_regen) against its numpy ``_split`` through ``split_force`` at 600 random points: demand
    0-1.1 g, speed, grade, grip 0.3-1.2 and capacities from none to more than the demand, on both the
    front-driven and the all-wheel-drive car. And a subclass that does not name its own kernel uses numpy."""
    problem = load_problem(problem_name)
    rng = np.random.default_rng(11)
    n = 600
    for name in ("friction", "parallel", "parallel_basic", "series_ideal", "series_fwd", "series_max_regen"):
        s = make_strategy(name, problem)
        assert type(s).__dict__.get("split_kernel") is not None, name
        w = s.model.weight_n
        d = rng.uniform(0.0, 1.1, n) * w
        v = rng.uniform(0.0, 45.0, n)
        grade = rng.uniform(-0.06, 0.06, n)
        mu = rng.uniform(0.3, 1.2, n)
        caps = (rng.uniform(-100.0, 6000.0, n) * (rng.uniform(size=n) > 0.1),
                rng.uniform(-100.0, 6000.0, n) * (rng.uniform(size=n) > 0.1))
        loads = braking_loads(s.model, d, mu, v, grade)
        fast = s.split_force(d, v, 0.6, mu, grade, capacity=caps, loads=loads)
        monkeypatch.setenv("BLENDOPT_NO_JIT", "1")
        ref = s.split_force(d, v, 0.6, mu, grade, capacity=caps, loads=loads)
        monkeypatch.delenv("BLENDOPT_NO_JIT")
        for f in ("friction_front_n", "friction_rear_n", "regen_front_n", "regen_rear_n", "unmet_n"):
            np.testing.assert_allclose(getattr(fast, f), getattr(ref, f), rtol=1e-12, atol=1e-9,
                                       err_msg=f"{name} {f}")
        np.testing.assert_array_equal(fast.grip_limited, ref.grip_limited)
        if name != "friction":
            assert np.sum(ref.regen_n) > 0.05 * np.sum(d), name  # regen was split, not only friction

    class Tweaked(type(make_strategy("series_ideal", problem))):
        def _target_front_n(self, point, demand_n, cap_front_n, cap_rear_n):
            return 0.5 * demand_n

    t = Tweaked(s.model, s.brakes, driven_axles=s.driven_axles)
    d = np.full(40, 3000.0)
    v = np.full(40, 20.0)
    out = t.split_force(d, v, 0.6, 1.0, np.zeros(40), capacity=(np.zeros(40), np.zeros(40)),
                        loads=braking_loads(t.model, d, 1.0, v, 0.0))
    np.testing.assert_allclose(out.friction_front_n, 1500.0)  # its own _split, not the parent's kernel


@pytest.mark.parametrize("name", ["urban_fwd", "urban_awd", "sc19"])
def test_compiled_regen_limits_are_the_motor_envelopes(name):
    """The motors' regen force limit per axle (torque-speed envelope, low-speed fade, gear, the map's
    measured range) compiled against RegenLimits.motor_limits_n from standstill past the speed limit."""
    from blendopt.physics.limits import RegenLimits
    from blendopt.sim import motion_kernels

    problem = load_problem(name)
    pt = problem.powertrain
    cap = RegenLimits(pt, problem.battery)
    v = np.concatenate([np.linspace(0.0, 80.0, 4001), [1e-6, 0.3, 1.0]])
    want = cap.motor_limits_n(v)
    got = (np.empty(v.size), np.empty(v.size))
    units = [pt.axle_units(a) for a in ("front", "rear")]
    kernels.compiled("regen_limits")(v, *(motion_kernels.regen_parameters(u[0] if u else None, pt.wheel_radius_m)
                                          for u in units), *got)
    for g, w in zip(got, want, strict=True):
        np.testing.assert_allclose(g, w, rtol=1e-13, atol=1e-12)
    assert np.ptp(want[0] + want[1]) > 100.0  # the envelope varies over the range (fade, power limit)


def test_a_capacity_model_giving_scalars_runs_as_in_numpy(urban, monkeypatch):
    """A regen capacity is any callable (speed, SoC) -> (front, rear); one giving scalars (a flat 3 kN
    front capacity) must reach the compiled loops as arrays of the points' shape: the same KPIs and
    trace as without numba, and regen within 3 kN on the front axle alone."""

    def flat_front(speed_mps, soc):
        return 3000.0, 0.0

    cycle = get_cycle("nedc")
    for name in ("series_ideal", "parallel"):
        strategy = make_strategy(name, urban)
        strategy.capacity = flat_front
        fast = simulate(urban, strategy, cycle)
        monkeypatch.setenv("BLENDOPT_NO_JIT", "1")
        ref = simulate(urban, strategy, cycle)
        monkeypatch.delenv("BLENDOPT_NO_JIT")
        assert fast.kpis.braking_efficiency_pct == pytest.approx(ref.kpis.braking_efficiency_pct, rel=1e-9)
        assert fast.kpis.braking_efficiency_pct > 10.0
        assert 500.0 < fast.trace.regen_front_n.max() <= 3000.0 + 1e-9 and not fast.trace.regen_rear_n.any()
        _same_traces(fast.trace, ref.trace, name)


def test_a_capacity_models_own_arrays_stay_writable_and_are_not_shared(urban):
    """The motion keeps a capacity's arrays read-only (strategies share them). A capacity model handing out
    arrays it holds (of the points' shape already) must get them back writable, and what it gave for one
    call must stand when it refills the same buffer for the next: a front capacity of 300 N below SoC 0.6 and
    600 N above, one buffer for both; runs from SoC 0.5, 0.7, 0.5 must peak at 300, 600, 300 N."""
    held = {}

    def stored(speed_mps, soc):
        if "front" not in held or held["front"].shape != np.shape(speed_mps):
            held["front"] = np.empty(np.shape(speed_mps))
            held["rear"] = np.zeros(np.shape(speed_mps))
        held["front"][:] = np.where(np.asarray(soc) < 0.6, 300.0, 600.0)
        return held["front"], held["rear"]

    strategy = make_strategy("series_ideal", urban)
    strategy.capacity = stored
    peaks = []
    for soc0 in (0.5, 0.7, 0.5):
        settings = dataclasses.replace(urban.simulation, initial_soc=soc0)
        result = simulate(urban, strategy, get_cycle("nedc"), settings=settings)
        assert held["front"].flags.writeable and held["rear"].flags.writeable
        assert not result.trace.regen_rear_n.any()
        peaks.append(float(result.trace.regen_front_n.max()))
    assert peaks == pytest.approx([300.0, 600.0, 300.0], abs=1e-9)
