"""Problem files: extends, built-ins, resolved keys and units."""

import pytest

from blendopt.errors import ProblemError
from blendopt.problem import load_problem


def test_urban_awd_extends_urban_fwd():
    fwd, awd = load_problem("urban_fwd"), load_problem("urban_awd")
    assert awd.vehicle == fwd.vehicle and awd.brakes == fwd.brakes
    assert [u.axle for u in awd.powertrain.units] == ["front", "rear"]
    rear = awd.powertrain.units[1].motor
    front = awd.powertrain.units[0].motor
    assert rear.peak_torque_nm == front.peak_torque_nm / 2 and rear.peak_power_w == front.peak_power_w / 2
    assert rear.base_speed_rpm == pytest.approx(front.base_speed_rpm)
    assert awd.digest != fwd.digest


def test_extends_loop_and_unknown_parent(tmp_path):
    (tmp_path / "a.toml").write_text('[problem]\nextends = "b.toml"\nname = "a"\n')
    (tmp_path / "b.toml").write_text('[problem]\nextends = "a.toml"\nname = "b"\n')
    with pytest.raises(ProblemError, match="problem.extends: expected a chain of problems without a loop"):
        load_problem(tmp_path / "a.toml")
    (tmp_path / "c.toml").write_text('[problem]\nextends = "nope"\nname = "c"\n')
    with pytest.raises(ProblemError, match="problem.extends"):
        load_problem(tmp_path / "c.toml")


def test_resolved_keys_are_quoted_as_written():
    p = load_problem("urban_fwd")
    assert p.resolved["motors.em80.peak_power_kw"] == {"value": 80.0, "unit": "kW", "field": "Motor.peak_power_w"}
    assert p.resolved["battery.cell.capacity_ah"]["value"] == 56.3
    assert p.powertrain.units[0].motor.peak_power_w == 80e3


def test_the_digest_follows_the_parameters_not_the_file():
    """Designed tables are cached and checked by the digest, so it must change with any number that can change
    a design or a run, also in a problem changed with dataclasses.replace (a sweep's variant), and only then."""
    import dataclasses

    import numpy as np

    p = load_problem("urban_fwd")
    assert load_problem("urban_fwd").digest == p.digest and len(p.digest) == 64
    assert dataclasses.replace(p, name="renamed", description="x", cycles=()).digest == p.digest
    radius = dataclasses.replace(p, vehicle=dataclasses.replace(p.vehicle, wheel_radius_m=0.33))
    assert radius.digest != p.digest
    assert dataclasses.replace(radius, vehicle=p.vehicle).digest == p.digest  # the same numbers again
    motor = p.powertrain.units[0].motor
    eta = motor.efficiency.eta.copy()
    eta[3, 4] = np.nextafter(eta[3, 4], 0.0)  # one map cell, one ulp
    emap = dataclasses.replace(motor.efficiency, eta=eta)
    unit = dataclasses.replace(p.powertrain.units[0], motor=dataclasses.replace(motor, efficiency=emap))
    assert dataclasses.replace(p, powertrain=dataclasses.replace(p.powertrain, units=(unit,))).digest != p.digest
    parallel = dataclasses.replace(p.strategies["parallel"], fade_cap_n=p.strategies["parallel"].fade_cap_n + 1.0)
    assert dataclasses.replace(p, strategies={**p.strategies, "parallel": parallel}).digest != p.digest
    assert dataclasses.replace(p, battery=None).digest != p.digest
    with pytest.raises(ValueError, match="digest"):
        dataclasses.replace(p, digest="0" * 64)  # computed, never given
    # a number by its value (0 as 0.0), not what only labels (a motor's name, a data file's note)
    aux0 = dataclasses.replace(p, simulation=dataclasses.replace(p.simulation, auxiliary_power_w=0))
    assert p.simulation.auxiliary_power_w == 0.0 and aux0.digest == p.digest
    labelled = dataclasses.replace(motor, name="other", efficiency=dataclasses.replace(motor.efficiency, note="x.csv"))
    unit = dataclasses.replace(p.powertrain.units[0], motor=labelled)
    assert dataclasses.replace(p, powertrain=dataclasses.replace(p.powertrain, units=(unit,))).digest == p.digest
    # the design digest: what a table's design reads (not the start SoC, the driver or a heuristic's parameter)
    soc = dataclasses.replace(p, simulation=dataclasses.replace(p.simulation, initial_soc=0.5))
    assert soc.digest != p.digest and soc.design_digest == p.design_digest
    assert dataclasses.replace(p, strategies={**p.strategies, "parallel": parallel}).design_digest == p.design_digest
    assert radius.design_digest != p.design_digest
    # parameters are not changed in place: the data arrays are read-only (copies: the caller's stay writable)
    with pytest.raises(ValueError, match="read-only"):
        motor.efficiency.eta[0, 0] = 0.5
    assert eta.flags.writeable and not emap.eta.flags.writeable
    import pickle  # (a sweep's workers get problems pickled: still the same digests, still read-only)

    back = pickle.loads(pickle.dumps(p))
    assert (back.digest, back.design_digest) == (p.digest, p.design_digest)
    assert not back.powertrain.units[0].motor.efficiency.eta.flags.writeable
    assert not back.battery.ocv.ocv_v.flags.writeable
