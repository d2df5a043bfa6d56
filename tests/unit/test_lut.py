"""LookupTable: multilinear interpolation (exact on multilinear functions), clamping, the
non-finite fallback, and a deterministic JSON round-trip."""

import numpy as np
import pytest

from blendopt.errors import BlendoptError
from blendopt.lut import Axis, LookupTable, Output


def table(f):
    axes = (Axis("decel_g", "g", np.array([0.0, 0.2, 0.5, 1.0])),
            Axis("speed_kmh", "km/h", np.array([0.0, 30.0, 130.0])),
            Axis("soc", "-", np.array([0.2, 0.8]), safe="high"))
    g = np.meshgrid(*(a.values for a in axes), indexing="ij")
    vals = np.stack([f(*g), 2 * f(*g)], axis=-1)
    fb = np.stack([np.zeros_like(g[0]), g[0] * 100.0], axis=-1)
    shape = vals.shape[:-1]
    return LookupTable(axes=axes, outputs=(Output("a_n", "N"), Output("b_n", "N")), values=vals, fallback=fb,
                       feasible=np.ones(shape, bool), status=np.full(shape, "ok", dtype=object),
                       gap_w=np.zeros(shape), stored_power_w=np.ones(shape), meta={"problem": "t", "x": [1, 2]})


def bilin(z, v, s):
    # multilinear in each input separately: interpolation must reproduce it exactly
    return 3.0 + 5.0 * z - 0.02 * v + 7.0 * s + 0.1 * z * v - 4.0 * z * s + 0.01 * v * s * z


def test_multilinear_function_is_reproduced_between_nodes():
    lut = table(bilin)
    rng = np.random.default_rng(1)
    x = np.column_stack([rng.uniform(0, 1, 500), rng.uniform(0, 130, 500), rng.uniform(0.2, 0.8, 500)])
    out = lut.evaluate(x)
    assert np.allclose(out[:, 0], bilin(*x.T), rtol=1e-12, atol=1e-12)
    assert np.allclose(out[:, 1], 2 * bilin(*x.T))


def test_inputs_are_clamped_at_the_axis_ends():
    lut = table(bilin)
    assert lut.evaluate([2.0, -5.0, 0.9])[0] == pytest.approx(bilin(1.0, 0.0, 0.8))


def test_non_finite_input_gives_the_fallback_at_the_safe_ends():
    lut = table(bilin)
    out = lut.evaluate([[0.5, np.nan, 0.3], [np.inf, 10.0, 0.3]])
    assert out[0, 1] == pytest.approx(50.0)  # fallback b = 100 * decel at decel 0.5
    assert out[1].tolist() == [0.0, 0.0]  # decel unknown: its safe (low) end, no force


def test_named_call_and_errors():
    lut = table(bilin)
    out = lut(decel_g=[0.1, 0.2], speed_kmh=50.0, soc=0.5)
    assert out["a_n"].shape == (2,)
    with pytest.raises(BlendoptError, match="missing soc"):
        lut(decel_g=0.1, speed_kmh=1.0)


def test_json_round_trip_is_exact_and_deterministic(tmp_path):
    lut = table(bilin)
    text = lut.to_json()
    p = tmp_path / "lut.json"
    p.write_text(text)
    back = LookupTable.from_json(p)
    assert back.to_json() == text
    assert np.array_equal(back.values, lut.values) and back.digest() == lut.digest()
    header, rows = lut.long_rows()
    assert header[:3] == ["decel_g", "speed_kmh", "soc"] and len(rows) == 4 * 3 * 2


def test_bad_table_files_are_one_line_errors(tmp_path):
    p = tmp_path / "x.json"
    p.write_text("{not json")
    with pytest.raises(BlendoptError, match="not a JSON lookup table"):
        LookupTable.from_json(p)
    p.write_text('{"format": "other"}')
    with pytest.raises(BlendoptError, match="format"):
        LookupTable.from_json(p)


def test_a_text_passed_as_path_is_not_echoed_whole():
    """from_json given a table's text instead of its path: one short line, not the whole text back."""
    from blendopt.errors import BlendoptError
    from blendopt.lut import LookupTable

    text = '{"axes": [' + "0.0, " * 100_000 + "]}"
    with pytest.raises(BlendoptError) as err:
        LookupTable.from_json(text)
    assert len(str(err.value)) < 300 and "cannot be read" in str(err.value)


def test_digest_and_exports_follow_meta_added_after_construction(tmp_path):
    # the design adds meta entries (its final check) after building the table; the cached
    # digest and JSON-able meta must follow, or exported files would describe an older table
    from blendopt.export.tables import csv_text, json_text

    lut = table(bilin)
    before = lut.digest()
    assert '"check"' not in json_text(lut)
    lut.meta["check"] = {"violations": 0, "margins": [0.5, float("nan")]}
    assert lut.digest() != before
    assert '"check":{"margins":[0.5,null],"violations":0}' in json_text(lut)
    assert '"violations":0' in csv_text(lut)
    lut.meta["x"] = [1, 3]  # replacing an entry, not only adding one
    assert '"x":[1,3]' in json_text(lut)
    assert LookupTable.from_json(_write(tmp_path, lut)).digest() == lut.digest()


def _write(tmp_path, lut):
    path = tmp_path / "t.json"
    path.write_text(lut.to_json())
    return path


def test_pickle_round_trip_leaves_the_cache_behind():
    import pickle

    lut = table(bilin)
    lut.meta["big"] = [float(i) for i in range(20000)]
    bare = len(pickle.dumps(lut))
    digest = lut.digest()  # fills the cache with a JSON-able copy of meta
    back = pickle.loads(pickle.dumps(lut))
    assert len(pickle.dumps(lut)) == bare
    assert back.digest() == digest
    assert np.array_equal(back.values, lut.values)
