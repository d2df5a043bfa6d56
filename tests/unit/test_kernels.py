"""The simulator's compiled kernels (numba) against their pure-Python references and closed forms.

The references are the undecorated loops; the compiled versions must give the same numbers to
round-off on real runs, and both must match hand-solvable cases (constant power on a flat OCV, a
friction-free car following a ramp).
"""

import dataclasses
import math

import numpy as np
import pytest

from blendopt import get_cycle, simulate
from blendopt.params import OcvCurve
from blendopt.physics import battery as bat
from blendopt.sim import kernels

needs_numba = pytest.mark.skipif(not kernels.jit_enabled(), reason="numba not installed or BLENDOPT_NO_JIT set")


def _kpi_values(k):
    out = {}
    for f in dataclasses.fields(k):
        v = getattr(k, f.name)
        if dataclasses.is_dataclass(v):
            for g in dataclasses.fields(v):
                out[f"{f.name}.{g.name}"] = getattr(v, g.name)
        elif isinstance(v, (int, float)) and not isinstance(v, bool):
            out[f.name] = v
    return out


@needs_numba
@pytest.mark.parametrize("mode", ["backward", "forward"])
@pytest.mark.parametrize("soc0", [0.79, 0.205, 0.5])
def test_compiled_and_reference_kernels_give_the_same_kpis(urban, monkeypatch, mode, soc0):
    """Near the regen taper (0.79), near the discharge floor (0.205: a WLTC uses about 2 % SoC, so the
    battery runs empty in it) and mid-window: every KPI the same to 1e-9 relative, compiled or not."""
    cycle = get_cycle("wltc3b")
    settings = dataclasses.replace(urban.simulation, initial_soc=soc0)
    compiled = simulate(urban, "series_max_regen", cycle, mode, settings=settings)
    monkeypatch.setenv("BLENDOPT_NO_JIT", "1")
    assert not kernels.jit_enabled()
    reference = simulate(urban, "series_max_regen", cycle, mode, settings=settings)
    a, b = _kpi_values(compiled.kpis), _kpi_values(reference.kpis)
    assert a.keys() == b.keys()
    for key in a:
        assert a[key] == pytest.approx(b[key], rel=1e-9, abs=1e-12), key
    np.testing.assert_allclose(compiled.trace.soc, reference.trace.soc, rtol=0, atol=1e-12)


def test_kernel_pack_formulas_match_the_battery_module(urban):
    """The kernels' float copies of OCV, charge/discharge limits and the R-int root agree with
    blendopt.physics.battery (itself checked against closed forms in test_closed_forms)."""
    b = urban.battery
    soc_grid, ocv_grid, pars = kernels.pack_parameters(b)
    slope = kernels._ocv_slopes(soc_grid, ocv_grid)
    rng = np.random.default_rng(3)
    lo = 0  # walked from one point to the next, as the recursion does (the points here jump anywhere)
    for s in np.concatenate([rng.uniform(0.0, 1.0, 200), [0.0, b.discharge_min_soc, b.regen_full_below_soc,
                                                            b.regen_max_soc, 1.0]]):
        e, lo = kernels._ocv(s, lo, soc_grid, ocv_grid, slope)
        assert e == pytest.approx(float(bat.ocv_v(b, np.array([s]))[0]), rel=1e-12)
        assert kernels._charge_limit(s, e, pars) == pytest.approx(
            float(bat.max_charge_power_w(b, np.array([s]))[0]), rel=1e-12, abs=1e-9)
        assert kernels._discharge_limit(s, e, pars) == pytest.approx(
            float(bat.max_discharge_power_w(b, np.array([s]))[0]), rel=1e-12, abs=1e-9)
        for p in (-40e3, -1e3, 0.0, 5e3, 60e3):
            assert kernels._current(e, pars[0], 0.5 / pars[0], p) == pytest.approx(
                float(bat.current_for_power_a(b, np.array([s]), np.array([p]))[0]), rel=1e-12, abs=1e-12)


@pytest.mark.parametrize("compiled", [False, True])
def test_battery_recursion_constant_power_on_a_flat_ocv(urban, compiled):
    """Flat OCV E, resistance R, constant power P: I = (E - sqrt(E^2 - 4 R P)) / (2 R) at every step and
    SoC falls linearly, s_k = s_0 - I dt k / Q (hand solution of the R-int model)."""
    if compiled and not kernels.jit_enabled():
        pytest.skip("numba not installed")
    b = dataclasses.replace(urban.battery, ocv=OcvCurve(soc=np.array([0.0, 1.0]), ocv_v=np.array([3.6, 3.6])))
    soc_grid, ocv_grid, pars = kernels.pack_parameters(b)
    n, dt, power = 500, 1.0, 20e3
    run = kernels.kernel("battery_recursion") if compiled else kernels.REFERENCE["battery_recursion"]
    soc, p_batt, limited = np.empty(n + 1), np.empty(n), np.zeros(n, dtype=bool)
    current, volt = np.empty(n), np.empty(n)
    k = run(0, 0.7, np.full(n, dt), np.full(n, power), np.zeros(n), np.zeros(n), np.zeros(n, dtype=bool),
            soc_grid, ocv_grid, pars, soc, p_batt, limited, current, volt)
    assert k == -1
    e, r = 3.6 * b.cells_series, b.resistance_ohm
    i = (e - math.sqrt(e * e - 4 * r * power)) / (2 * r)
    np.testing.assert_allclose(soc, 0.7 - i * dt * np.arange(n + 1) / b.capacity_as, rtol=0, atol=1e-12)
    assert not limited.any()
    np.testing.assert_allclose(p_batt, power)
    np.testing.assert_allclose(current, i, rtol=1e-12)
    np.testing.assert_allclose(volt, e - r * i, rtol=1e-12)


@pytest.mark.parametrize("compiled", [False, True])
def test_driver_loop_follows_a_ramp_exactly_without_road_loads(compiled):
    """No drag, no rolling resistance, flat: the feed-forward m a_ref alone makes v = v_ref at every step,
    so the PI never acts (Euler on a linear ramp is exact)."""
    if compiled and not kernels.jit_enabled():
        pytest.skip("numba not installed")
    dt, n = 0.1, 301
    t = np.arange(n) * dt
    vref = np.minimum(1.5 * t, 20.0)
    aref = np.append(np.diff(vref) / dt, 0.0)
    grid = np.linspace(0, 40, 600)
    lim = np.full(grid.size, 1e6)
    # m, kp, ki, mu, dt, cd, f0, K, weight, cz
    pars = np.array([1500.0, 2.0, 0.5, 1.0, dt, 0.0, 0.0, 0.0, 1500 * 9.81, 0.0])
    run = kernels.kernel("driver_loop") if compiled else kernels.REFERENCE["driver_loop"]
    v = np.zeros(n)
    run(vref, aref, np.ones(n), np.zeros(n), np.full(n, np.inf), lim, float(grid[1] - grid[0]), pars, v)
    np.testing.assert_allclose(v, vref, rtol=0, atol=1e-9)
    # a traction limit of m * 1 m/s^2 caps the acceleration: v grows by 1 m/s per second
    lim_low = np.full(grid.size, 1500.0)
    run(vref, aref, np.ones(n), np.zeros(n), np.full(n, np.inf), lim_low, float(grid[1] - grid[0]), pars, v)
    np.testing.assert_allclose(v[:100], np.minimum(t[:100] * 1.0, 20.0), rtol=0, atol=1e-9)


def test_kernel_cache_is_dropped_when_any_kernel_file_changes(tmp_path):
    """numba keys a cached kernel by its own file only; blendopt.jit.check_cache drops every kernel's cache
    files when any kernel file changed (a kernel calling another file's helper would keep stale code)."""
    from blendopt import jit

    root = tmp_path / "pkg"
    for name in jit._KERNEL_FILES:
        (root / name).parent.mkdir(parents=True, exist_ok=True)
        (root / name).write_text(f"# {name}\n")

    def plant():  # cache files numba would have written beside two of the kernel files
        files = [root / "sim" / "__pycache__" / "trace_kernels.backward_run-9.py311.nbi",
                 root / "strategies" / "__pycache__" / "kernels.grip_layer-3.py311.1.nbc"]
        for f in files:
            f.parent.mkdir(exist_ok=True)
            f.write_bytes(b"x")
        return files

    files = plant()
    assert jit.check_cache(root)  # no record of the sources yet: dropped
    assert not any(f.exists() for f in files)
    files = plant()
    assert not jit.check_cache(root)  # unchanged sources: kept
    assert all(f.exists() for f in files)
    (root / "strategies" / "kernels.py").write_text("# a helper changed\n")  # another file than the kernel's
    keep = [root / "sim" / "__pycache__" / "kernels.cpython-311.pyc", root / "sim" / "trace_kernels.py"]
    keep[0].write_bytes(b"bytecode")
    assert jit.check_cache(root)
    assert not any(f.exists() for f in files)
    assert all(f.exists() for f in keep)  # only numba's index and data files go
    files = plant()
    (root / "__pycache__" / "numba_kernels.sha256").write_bytes(b"\xff\xfe garbage")  # a damaged record
    assert jit.check_cache(root) and not any(f.exists() for f in files)


def test_the_kernel_cache_check_runs_once_before_the_first_compile(monkeypatch, tmp_path):
    """compile_kernel checks the cache (once per process); a check of another folder does not count."""
    from blendopt import jit

    monkeypatch.setattr(jit, "_CACHE_CHECKED", False)
    (tmp_path / "pkg").mkdir()
    jit.check_cache(tmp_path / "pkg")
    assert jit._CACHE_CHECKED is False
    calls = []
    monkeypatch.setattr(jit, "_COMPILED", {})
    real = jit.check_cache
    monkeypatch.setattr(jit, "check_cache", lambda package=None: calls.append(package) or real(package))
    if not jit.enabled():
        pytest.skip("numba not installed or BLENDOPT_NO_JIT set")

    def tiny(x):
        return x + 1.0

    assert jit.compile_kernel(tiny)(1.0) == 2.0
    assert calls and calls[0] is None
