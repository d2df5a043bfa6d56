import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from blendopt.strategies import STRATEGIES, make_strategy


@settings(max_examples=100, deadline=None)
@given(z=st.floats(0.0, 1.2), v=st.floats(0.0, 45.0), name=st.sampled_from(sorted(STRATEGIES)))
def test_forces_sum_to_demand_and_are_nonnegative(urban, z, v, name):
    s = make_strategy(name, urban)
    out = s.split(z, v)
    demand = s.model.brake_force_demand_n(z, v)
    assert np.isclose(float(out.total_n), float(demand), rtol=1e-9, atol=1e-6)
    for f in (out.friction_front_n, out.friction_rear_n, out.regen_front_n, out.regen_rear_n):
        assert float(f) >= 0.0
