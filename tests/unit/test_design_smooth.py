"""Drivability smoothing (issue 10, item 8) on a coarse urban_fwd series table: weight 0 changes nothing, a
weight keeps every cell inside its certified box [0, R*] and lowers the roughness, and the smoothed table still
meets every rule between its cells."""

from __future__ import annotations

import numpy as np
import pytest

from blendopt.design.grid import design_table
from blendopt.design.smooth import roughness_n, smooth_table
from blendopt.errors import BlendoptError
from tests.unit.test_design import coarse


@pytest.fixture(scope="module")
def table(tmp_path_factory):
    pb = coarse(tmp_path_factory.mktemp("smooth"), "urban_fwd", step=0.05,
                speeds="[0.0, 20.0, 40.0, 60.0, 80.0, 100.0]", soc="[0.5, 0.78]", mu="[0.6, 1.0]")
    return pb, design_table(pb, "series", "grid", check_points=2000)


def test_weight_zero_is_the_optimal_table(table):
    pb, t = table
    s = smooth_table(pb, t, 0.0, check_points=0)
    np.testing.assert_array_equal(s.values, t.values)
    assert s.meta["smoothing"]["cells_changed"] == 0


def test_smoothing_stays_in_the_certified_box_and_is_smoother(table):
    pb, t = table
    k = t.output_index("regen_front_n")
    s = smooth_table(pb, t, 0.05, check_points=2000)
    r0, r1 = t.values[..., k], s.values[..., k]
    assert np.all(r1 >= -1e-9) and np.all(r1 <= r0 + 1e-6)
    assert roughness_n(r1) < roughness_n(r0)
    sm = s.meta["smoothing"]
    assert sm["cells_changed"] > 0 and sm["stored_power_cost_pct"] > 0
    # the table's own stored power and gaps are recomputed: cells gave power away, bounds unchanged
    f = t.feasible
    np.testing.assert_allclose((s.stored_power_w + s.gap_w)[f], (t.stored_power_w + t.gap_w)[f], rtol=1e-9)
    assert np.all(s.stored_power_w[f] <= t.stored_power_w[f] + 1e-6)
    # friction makes up the demand exactly, and nothing between the cells breaks a rule by more than 1 N
    total = s.values[..., :4].sum(axis=-1)
    np.testing.assert_allclose(total[f], t.values[..., :4].sum(axis=-1)[f], rtol=1e-9, atol=1e-6)
    assert s.meta["check"]["over_1_n"] == 0, s.meta["check"]


def test_parallel_tables_are_refused(table):
    pb, t = table
    import dataclasses

    par = dataclasses.replace(t, meta={**t.meta, "architecture": "parallel"})
    with pytest.raises(BlendoptError, match="series"):
        smooth_table(pb, par, 0.1)


def test_design_table_option_smooths(table):
    pb, t = table
    s = design_table(pb, "series", "grid", check_points=2000, smoothing_w_per_n2=0.05)  # as the fixture
    assert s.meta["smoothing"]["weight_w_per_n2"] == 0.05
    np.testing.assert_allclose(s.values, smooth_table(pb, t, 0.05, check_points=0).values, atol=1e-3)
