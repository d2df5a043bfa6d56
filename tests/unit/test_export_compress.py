"""``blendopt compress`` (issue 23 item 1): a table to a byte budget, designed again and re-certified.

A coarse urban_fwd table (a few seconds to design) is compressed to budgets that force nodes
out. What must hold, each checked against something the compressor does not compute itself:

- the bytes: what the compact C export really holds (its arrays' sizes, compiled and
  measured in test_export_compact.py) equals the budget figure, and is within the budget;
- the rules: the independent model of tests/independent (its own physics, not blendopt's)
  finds no rule broken by more than 1 N at any cell, and blendopt's checker with a seed the
  compressor never used finds no point over 1 N between the cells;
- the storage: every stored number is offset + scale x an integer in the type's range;
- the nodes: a subset of the source's (moved to multiples of 2^-16), axis ends kept;
- node selection on a table with a known kink keeps the kink and drops the flat nodes.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from blendopt.design.compress import compress_table, select_nodes, storage_bytes, stored_integers
from blendopt.errors import BlendoptError
from blendopt.export import export
from blendopt.lut import Axis, LookupTable, Output
from tests.independent.checker import check_cells
from tests.independent.physics import Car

from .test_design import coarse

CHECK = 4000


@pytest.fixture(scope="module")
def source(tmp_path_factory):
    from blendopt.design.grid import design_table

    tmp = tmp_path_factory.mktemp("compress")
    problem = coarse(tmp, "urban_fwd", step=0.01,
                     speeds="[0.0, 20.0, 30.0, 40.0, 50.0, 60.0, 70.0, 80.0, 90.0, 100.0, 120.0, 140.0, 164.8]",
                     soc="[0.5, 0.7, 0.78]", mu="[0.5, 1.0]", name="compress_fwd")
    table = design_table(problem, "series", "grid")
    assert table.meta["check"]["over_1_n"] == 0  # a clean source (a coarser design is not)
    return problem, table


@pytest.fixture(scope="module")
def small(source):
    problem, table = source
    budget = storage_bytes(table.shape, 4, "int16", table.shape[:2], 3, 2) // 2
    return budget, compress_table(problem, table, budget, "int16", check_points=CHECK)


def test_the_budget_holds_and_is_what_the_c_holds(small, tmp_path):
    budget, lut = small
    c = lut.meta["compression"]
    assert c["const_bytes"] <= budget
    res = export(lut, "c", tmp_path)
    assert res.const_bytes == c["const_bytes"]  # the compact export's own count of its arrays
    assert sum(lut.shape) < sum(c["source_shape"])  # nodes were removed


def test_no_rule_broken_by_the_independent_model_nor_a_fresh_check(source, small):
    from blendopt.design.check import check_table

    problem, _ = source
    _, lut = small
    worst = check_cells(Car(problem), lut, "series").worst()
    assert max(worst.values()) <= 1.0, worst  # every cell, the independent physics
    fresh = check_table(problem, lut, 20_000, seed=12345)  # points the compressor never saw
    assert fresh.summary()["over_1_n"] == 0, fresh.summary()
    assert lut.meta["check"]["over_1_n"] == 0


def test_stored_numbers_are_int16_and_nodes_a_subset_of_the_source(source, small):
    _, table = source
    _, lut = small
    q = stored_integers(lut)
    assert q.min() >= -32768 and q.max() <= 32767
    st = lut.meta["storage"]
    assert all(float(np.log2(s)).is_integer() for s in st["scale"])  # Q format
    for a, b in zip(lut.axes, table.axes, strict=True):
        assert a.values[0] == pytest.approx(b.values[0], abs=2 ** -17) and a.values[-1] == pytest.approx(b.values[-1],
                                                                                                       abs=2 ** -17)
        assert np.all(np.min(np.abs(a.values[:, None] - b.values[None, :]), axis=1) <= 2 ** -17)
        assert np.array_equal(a.values * 65536, np.round(a.values * 65536))


def test_a_drop_of_the_grip_axis_gives_the_robust_table(source):
    problem, table = source
    budget = storage_bytes(table.shape[:3], 4, "uint16", table.shape[:2], 3, 2)
    lut = compress_table(problem, table, budget, "uint16", drop_mu=True, check_points=CHECK)
    assert lut.axis_names == ("decel_g", "speed_kmh", "soc") and lut.meta["kind"] == "robust"
    assert lut.meta["compression"]["dropped_axes"] == ["mu"] and lut.meta["check"]["over_1_n"] == 0
    worst = check_cells(Car(problem), lut, "series").worst()
    assert max(worst.values()) <= 1.0, worst


def test_errors_are_one_line(source):
    problem, table = source
    with pytest.raises(BlendoptError, match="--max-bytes: even"):
        compress_table(problem, table, 100, "int16", check_points=CHECK)
    with pytest.raises(BlendoptError, match="--dtype: expected one of float32, int16, uint16"):
        compress_table(problem, table, 10**6, "int8", check_points=CHECK)
    from blendopt.problem import load_problem

    with pytest.raises(BlendoptError, match="designed for 'compress_fwd'"):
        compress_table(load_problem("urban_fwd"), table, 10**6, "int16", check_points=CHECK)


def test_selection_keeps_the_kink_and_drops_the_flat_nodes():
    # regen = min(z, 0.4) (a kink at 0.4), linear in speed: with room for 3 x 2 nodes the decel axis keeps
    # 0, 0.4, 1 and the speed axis its ends only
    z = np.linspace(0.0, 1.0, 11)
    v = np.linspace(0.0, 100.0, 6)
    Z, V = np.meshgrid(z, v, indexing="ij")
    vals = np.stack([np.minimum(Z, 0.4) * (1 + V / 100), 0 * Z], axis=-1)
    lut = LookupTable(axes=(Axis("decel_g", "g", z), Axis("speed_kmh", "km/h", v)),
                      outputs=(Output("regen_front_n", "N"), Output("friction_front_n", "N")), values=vals,
                      fallback=vals * 0, feasible=np.ones(Z.shape, bool), status=np.full(Z.shape, "ok", dtype=object),
                      gap_w=np.zeros(Z.shape), stored_power_w=np.zeros(Z.shape))
    kept = select_nodes(lut, lambda sizes: sizes[0] * sizes[1] <= 6)
    assert z[kept[0]].tolist() == [0.0, 0.4, 1.0] and v[kept[1]].tolist() == [0.0, 100.0]


def test_cli_compress_writes_the_table_and_reports(source, tmp_path, capsys):
    from blendopt.cli.main import main

    problem, table = source
    src = tmp_path / "lut.json"
    src.write_text(table.to_json())
    budget = storage_bytes(table.shape, 4, "uint16", table.shape[:2], 3, 2) // 2
    code = main(["compress", str(src), "--max-bytes", str(budget), "--dtype", "uint16", "--out", str(tmp_path / "c"),
                 "--problem", str(problem.source_file), "--check-points", str(CHECK), "--cycle", "nedc", "--json",
                 "--quiet"])
    out, err = capsys.readouterr()
    assert code == 0, err
    doc = json.loads(out)
    assert doc["const_bytes"] <= budget and doc["check"]["over_1_n"] == 0
    e = doc["energy"]["nedc"]
    assert e["compressed"]["regen_energy_kwh"] <= e["full"]["regen_energy_kwh"] * 1.02
    back = LookupTable.from_json(tmp_path / "c" / "lut.json")
    assert back.meta["storage"]["dtype"] == "uint16"
    assert (tmp_path / "c" / "lut.csv").read_text().startswith("decel_g,speed_kmh,soc,mu,regen_front_n")
    # bad input: one line, exit 2, nothing written
    code = main(["compress", str(src), "--max-bytes", "100", "--out", str(tmp_path / "d"), "--problem",
                 str(problem.source_file), "--no-energy", "--quiet"])
    _, err = capsys.readouterr()
    assert code == 2 and err.count("\n") == 1 and "--max-bytes" in err and not (tmp_path / "d" / "lut.json").exists()
    code = main(["compress", str(src), "--max-bytes", "65536", "--out", str(tmp_path / "e"), "--no-energy"])
    _, err = capsys.readouterr()
    assert code == 2 and err.count("\n") == 1 and "--problem" in err


def test_ideal_split_spacing_is_the_straight_lines_miss():
    """Closed form against the car's own axle loads: the ideal front force m g z Fz1(z)/(Fz1+Fz2) at rest is
    quadratic in z, and a straight line between nodes ``ideal_split_max_gap_g(tol)`` apart misses it by tol at
    the middle (a gap twice as wide misses by four times)."""
    import blendopt
    from blendopt.design.compress import ideal_split_max_gap_g
    from blendopt.physics.vehicle import VehicleModel

    problem = blendopt.load_problem("urban_fwd")
    model = VehicleModel.from_problem(problem)

    def front(z):
        f1, f2 = model.axle_loads_n(np.asarray([z * model.g]), np.asarray([0.0]))
        return float(model.mass_kg * model.g * z * f1[0] / (f1[0] + f2[0]))

    for tol in (0.5, 2.0):
        gap = ideal_split_max_gap_g(problem, tol)
        for a in (0.3, 0.6):
            miss = 0.5 * (front(a) + front(a + gap)) - front(a + gap / 2)
            assert abs(miss) == pytest.approx(tol, rel=1e-6)
            miss2 = 0.5 * (front(a) + front(a + 2 * gap)) - front(a + gap)
            assert abs(miss2) == pytest.approx(4 * tol, rel=1e-6)


def test_selection_keeps_the_spacing_limit():
    """With a spacing limit on [lo, hi], no two kept neighbours whose interval meets it are farther apart than
    the limit, however small the budget allows elsewhere; outside it the flat nodes go."""
    x = np.linspace(0.0, 1.0, 41)
    data = np.zeros((41, 3, 1))
    table = LookupTable(axes=(Axis("decel_g", "g", x, "low"), Axis("speed_kmh", "km/h", np.array([0.0, 50.0, 100.0]),
                                                                    "low")),
                        outputs=(Output("regen_front_n", "N"),), values=data, fallback=data,
                        feasible=np.ones((41, 3), bool), status=np.full((41, 3), "ok", object),
                        gap_w=np.zeros((41, 3)), stored_power_w=np.zeros((41, 3)), meta={})
    kept = select_nodes(table, lambda sizes: sizes[0] * sizes[1] <= 40, max_gap=[(0.5, 1.0, 0.1), None])
    z = x[kept[0]]
    inside = [(a, b) for a, b in zip(z[:-1], z[1:], strict=True) if b > 0.5]
    assert inside and all(b - a <= 0.1 + 1e-12 for a, b in inside)
    assert z[0] == 0.0 and z[-1] == 1.0 and not any(0.0 < v < 0.45 for v in z)
    # the fewest nodes: 0, then 0.5 (the interval below lo is free), then every 0.1 to 1: 7 (a greedy walking
    # from 0 in steps of 0.1 keeps 11), and a budget of 7 x 2 cells fits
    from blendopt.design.compress import _spaced

    assert x[_spaced(x, set(), 0.5, 1.0, 0.1 + 1e-9)].round(6).tolist() == [0.0, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0]
    assert len(select_nodes(table, lambda sizes: sizes[0] * sizes[1] <= 14, max_gap=[(0.5, 1.0, 0.1 + 1e-9), None])[0]) == 7
