"""Tables you can trust (issue 26, items 1, 4 and 6): every table read is verified, a bad cache entry is
redesigned and never served, file inputs are bounded, and the design refuses a grid too large before it
allocates anything.

Each hostile case is the one the issue ran against main (where it gave a wrong answer with exit 0 or a
traceback). Tables are designed on a coarse grid (about 450 cells, under a second each). A "re-signed" table
has its ``table_digest`` recomputed after the change, as a careful tamperer (or a hand-made table) would: the
problem's own checks (design digest, axes, regen only where a motor is, the force balance) must still refuse it.
"""

from __future__ import annotations

import copy
import json
import os
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

from blendopt.cli.main import main
from blendopt.errors import BlendoptError, BlendoptWarning
from blendopt.lut import Axis, LookupTable, Output, _none_to_nan
from tests.unit.test_design import coarse

GRID = dict(step=0.2, speeds="[0.0, 60.0]", soc="[0.5, 0.6]", mu="[0.6, 1.0]")


@pytest.fixture(scope="module")
def designed(tmp_path_factory):
    """Coarse urban_fwd series tables (grid and robust) and an urban_awd series table, written as lut.json."""
    from blendopt.design.grid import design_table

    tmp = tmp_path_factory.mktemp("trust")
    fwd = coarse(tmp, "urban_fwd", name="trust_fwd", **GRID)
    awd = coarse(tmp, "urban_awd", name="trust_awd", **GRID)
    out = {"fwd": fwd, "awd": awd, "dir": tmp}
    for key, problem, kind in (("grid", fwd, "grid"), ("robust", fwd, "robust"), ("awd", awd, "grid")):
        table = design_table(problem, "series", kind)  # (the defaults: what the cache designs)
        path = tmp / f"{key}.json"
        path.write_text(table.to_json())
        out[key] = table
        out[f"{key}_path"] = path
    return out


def resign(doc: dict) -> dict:
    """``doc`` with its table digest recomputed (the constructor checks shapes only, not content)."""
    axes = tuple(Axis(a["name"], a["unit"], np.asarray(a["values"], float), a.get("safe", "low")) for a in doc["axes"])
    table = LookupTable(axes=axes, outputs=tuple(Output(o["name"], o["unit"]) for o in doc["outputs"]),
                        values=np.asarray(doc["values"], float), fallback=np.asarray(doc["fallback"], float),
                        feasible=np.asarray(doc["feasible"], bool), status=np.asarray(doc["status"], dtype=object),
                        gap_w=np.asarray(_none_to_nan(doc["gap_w"]), float),
                        stored_power_w=np.asarray(_none_to_nan(doc["stored_power_w"]), float), meta=doc["meta"])
    doc["table_digest"] = table.digest()
    return doc


def cell(doc, key="values", output=0):
    """A cell of the table where the car brakes with regen (decel 0.4 g, the fast speed node, SoC 0.5, mu 1)."""
    speeds = doc["axes"][1]["values"]
    return doc[key][2][speeds.index(60.0)][0][1], output


def _set(doc, value, key="values", output=0):
    row, k = cell(doc, key, output)
    row[k] = value
    return doc


def _regen_off(doc):
    v = np.asarray(doc["values"])
    v[..., 0] = 0.0
    v[..., 1] = 0.0
    doc["values"] = v.tolist()
    return doc


def _mps(doc):
    doc["axes"][1]["values"] = [x / 3.6 for x in doc["axes"][1]["values"]]
    return doc


def _meta(**changes):
    def change(doc):
        doc["meta"].update(changes)
        return doc
    return change


# (case, change, re-sign afterwards, a piece of the expected message)
HOSTILE = [
    ("nan cell", lambda d: _set(d, float("nan")), True, "expected a finite number, got nan"),
    ("inf cell", lambda d: _set(d, float("inf")), True, "expected a finite number, got inf"),
    ("-inf cell", lambda d: _set(d, float("-inf")), True, "expected a finite number, got -inf"),
    ("1e308 force", lambda d: _set(d, 1e308, output=2), True, "expected a force in [0, 1e+07] N"),
    ("negative force", lambda d: _set(d, -500.0, output=2), True, "expected a force in [0, 1e+07] N, got -500"),
    ("regen in the fallback", lambda d: _set(d, 100.0, "fallback", 0), True, "fallback is friction alone"),
    ("regen on the rear of a front-driven car", lambda d: _set(d, 500.0, output=1), True,
     "has no motor on the rear axle"),
    ("regen zeroed (re-signed)", _regen_off, True, "expected the four forces to add up to the demand"),
    ("regen zeroed", _regen_off, False, "table_digest: expected the SHA-256 of the table's content"),
    ("speed axis in m/s labelled km/h", _mps, True, "axis speed_kmh: expected the problem's [design] nodes"),
    ("design digest null", _meta(design_digest=None, problem_digest=None), True, "got null"),
    ("design digest 0", _meta(design_digest=0), True, "meta.design_digest: expected the design digest"),
    ("design digest false", _meta(design_digest=False), True, "got false"),
    ("design digest of another problem", _meta(design_digest="0" * 64), True, "with other parameters"),
    ("meta.design a string", _meta(design="x"), True, "meta.design: expected a table of design options"),
    ("kind against the axes", _meta(kind="robust"), True, "meta.kind: a robust table has no mu axis"),
    ("unit of an axis", lambda d: d["axes"][1].update(unit="m/s") or d, True, "axis speed_kmh: expected the unit"),
    ("a renamed output", lambda d: d["outputs"][0].update(name="regen_frnt_n") or d, True, "missing regen_front_n"),
    ("table digest missing", lambda d: d.pop("table_digest") and d, False, "table_digest: expected the SHA-256"),
    ("table digest null", lambda d: d.update(table_digest=None) or d, False, "table_digest: expected the SHA-256"),
]


@pytest.mark.parametrize(("case", "change", "sign", "message"), HOSTILE, ids=[h[0] for h in HOSTILE])
def test_a_hostile_lut_is_refused_in_one_line_naming_the_file(designed, tmp_path, capsys, case, change, sign,
                                                               message):
    doc = change(copy.deepcopy(json.loads(designed["grid_path"].read_text())))
    if sign:
        doc = resign(doc)
    path = tmp_path / "lut.json"
    path.write_text(json.dumps(doc))
    code = main(["simulate", str(designed["fwd"].source_file), "--cycle", "nedc", "--strategy", "optimal_series",
                 "--lut", str(path), "--json"])
    out, err = capsys.readouterr()
    assert code == 2 and out == "", case
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"blendopt: error: {path}: "), err
    assert message in lines[0], lines[0]


def test_the_good_table_runs_and_reads_back_to_its_digest(designed, capsys):
    table = designed["grid"]
    back = LookupTable.from_json(designed["grid_path"])
    assert back.digest() == table.digest() == json.loads(designed["grid_path"].read_text())["table_digest"]
    assert main(["simulate", str(designed["fwd"].source_file), "--cycle", "nedc", "--strategy", "optimal_series",
                 "--lut", str(designed["grid_path"]), "--json"]) == 0
    eta = json.loads(capsys.readouterr().out)["cycles"][0]["strategies"]["optimal_series"]["braking_efficiency_pct"]
    assert 0 < eta < 100


def test_an_awd_table_with_its_digests_nulled_does_not_run_on_the_fwd_car(designed, tmp_path, capsys):
    # issue 26.1: "the urban_awd table with its digests set to null, 0 or false runs on urban_fwd (eta_b 27.1)"
    for value in (None, 0, False):
        doc = json.loads(designed["awd_path"].read_text())
        doc["meta"].update(design_digest=value, problem_digest=value)
        path = tmp_path / "awd.json"
        path.write_text(json.dumps(resign(doc)))
        assert main(["simulate", str(designed["fwd"].source_file), "--cycle", "nedc", "--strategy",
                     "optimal_series", "--lut", str(path)]) == 2
        err = capsys.readouterr().err
        assert "meta.design_digest" in err and err.count("\n") == 1


@pytest.mark.parametrize("text, message", [
    ('{"values": [' + "9" * 400 + "]}", "an integer of 400 digits"),
    ("[" * 200_000 + "]" * 200_000, "nested more than 32 deep"),
    ('{"a":' * 40 + "1" + "}" * 40, "nested more than 32 deep"),
    ('["not an object"]', "expected an object, got a list"),
    ("\xff\xfe", "not UTF-8"),
    ('{"format": "blendopt-lut/1", "axes": "x"}', "axes: expected a list of objects"),
])
def test_hostile_json_is_refused_without_a_traceback(tmp_path, text, message):
    path = tmp_path / "t.json"
    path.write_bytes(text.encode("latin-1") if text.startswith("\xff") else text.encode())
    with pytest.raises(BlendoptError, match="not a JSON|expected") as exc:
        LookupTable.from_json(path)
    assert message in str(exc.value) and str(exc.value).startswith(str(path))


def test_non_regular_and_oversized_files_are_refused_before_reading(tmp_path, monkeypatch):
    with pytest.raises(BlendoptError, match="character device"):
        LookupTable.from_json("/dev/zero")
    big = tmp_path / "big.json"
    with open(big, "wb") as fh:  # a sparse 300 MB file: refused from its size, never read
        fh.truncate(300_000_000)
    with pytest.raises(BlendoptError, match="at most 250 MB, got 300 MB"):
        LookupTable.from_json(big)


def test_a_fifo_given_as_lut_is_refused_and_does_not_hang(designed, tmp_path):
    fifo = tmp_path / "lut.fifo"
    os.mkfifo(fifo)
    r = subprocess.run([sys.executable, "-m", "blendopt", "simulate", str(designed["fwd"].source_file), "--cycle",
                        "nedc", "--strategy", "optimal_series", "--lut", str(fifo)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "expected a regular file, got a FIFO" in r.stderr and "Traceback" not in r.stderr


def test_json_export_of_a_table_with_nan_is_refused_not_written(designed):
    table = designed["grid"]
    values = table.values.copy()
    values[1, 1, 0, 0, 0] = np.nan
    bad = LookupTable(axes=table.axes, outputs=table.outputs, values=values, fallback=table.fallback,
                      feasible=table.feasible, status=table.status, gap_w=table.gap_w,
                      stored_power_w=table.stored_power_w, meta=table.meta)
    with pytest.raises(BlendoptError, match=f"values at decel_g={table.axes[0].values[1]:g}, .*expected a finite number, got nan"):
        bad.to_json()
    assert "NaN" not in table.to_json()


# ---------------------------------------------------------------------------
# the cache: a bad entry is redesigned, never served
# ---------------------------------------------------------------------------


def _entry(problem, kind="grid"):
    from blendopt.design.cache import SUFFIX, cache_dir, cache_key

    return cache_dir() / f"{cache_key(problem, 'series', kind)}{SUFFIX}"


_NPZ_DOC_ARRAYS = ("values", "fallback", "feasible", "status", "gap_w", "stored_power_w")


def _npz(doc: dict, compressed: bool = False, extra: dict | None = None, header: bytes | None = None,
         lie: bool = False) -> bytes:
    """A cache entry written by hand from a table document (as to_dict gives, tampered or not), the way the cache
    stores one: the JSON header as UTF-8 bytes, the arrays as numpy arrays, the status as names and codes;
    ``extra`` members added or put in place of the cache's; ``lie``: ``values.npy`` declares 2**40 elements."""
    import io
    import zipfile

    arrays = {k: doc[k] for k in _NPZ_DOC_ARRAYS}
    head = header if header is not None else json.dumps({k: v for k, v in doc.items() if k not in arrays}).encode()
    names, codes = np.unique(np.asarray(arrays.pop("status"), dtype=str), return_inverse=True)
    members = {"header": np.frombuffer(head, dtype=np.uint8), "status_names": names,
               "status_codes": codes.reshape(np.shape(doc["feasible"])).astype(np.uint32),
               **{k: np.asarray(_none_to_nan(v), dtype=bool if k == "feasible" else float) for k, v in arrays.items()},
               **(extra or {})}
    buf = io.BytesIO()
    (np.savez_compressed if compressed else np.savez)(buf, **members)
    if not lie:
        return buf.getvalue()
    head = io.BytesIO()
    np.lib.format.write_array_header_1_0(head, {"descr": "<f8", "fortran_order": False, "shape": (2 ** 40,)})
    out = io.BytesIO()
    with zipfile.ZipFile(io.BytesIO(buf.getvalue())) as zin, zipfile.ZipFile(out, "w", zipfile.ZIP_STORED) as zo:
        for info in zin.infolist():
            zo.writestr(info.filename, head.getvalue() + bytes(64) if info.filename == "values.npy"
                        else zin.read(info.filename))
    return out.getvalue()


CACHE_TAMPER = {
    "nan cell": lambda d: _npz(_set(d, float("nan"))),
    "regen zeroed, right design digest": lambda d: _npz(_regen_off(d)),
    "regen zeroed and re-signed": lambda d: _npz(resign(_regen_off(d))),
    "meta.design a string (re-signed)": lambda d: _npz(resign(_meta(design="x")(d))),
    "400-digit integer in the header's meta": lambda d: _npz(d, header=json.dumps(
        {k: v for k, v in d.items() if k not in _NPZ_DOC_ARRAYS}).encode().replace(b'"meta": {', b'"meta": {"n": '
                                                                                    + b"9" * 400 + b",", 1)),
    "header nested 200,000 deep": lambda d: _npz(d, header=b"[" * 200_000 + b"]" * 200_000),
    "compressed members (a zip bomb's form)": lambda d: _npz(d, compressed=True),
    "an extra member": lambda d: _npz(d, extra={"more": np.zeros(3)}),
    "a pickled object array in place of the status names": lambda d: _npz(d, extra={
        "status_names": np.array(sorted(set(np.ravel(d["status"]))), dtype=object)}),
    "a member declaring a shape larger than it holds": lambda d: _npz(d, extra={"values": np.zeros(3)}, lie=True),
    "a .npy file in front of the zip": lambda d: np.lib.format.magic(1, 0) + _npz(d),
    "not a zip": lambda d: b"{",
    "empty": lambda d: b"",
    "the JSON table itself": lambda d: json.dumps(d).encode(),
}


@pytest.mark.parametrize("case", list(CACHE_TAMPER))
def test_a_tampered_cache_entry_is_redesigned_not_served(designed, tmp_path, monkeypatch, case):
    from blendopt.design.cache import cached_table, table_from_npz

    monkeypatch.setenv("BLENDOPT_CACHE", str(tmp_path / "cache"))
    problem, good = designed["fwd"], designed["grid"]
    path = _entry(problem)
    path.parent.mkdir(parents=True)
    path.write_bytes(CACHE_TAMPER[case](json.loads(good.to_json())))
    with pytest.warns(BlendoptWarning, match=f"{path}: a bad table cache entry") as rec:
        table = cached_table(problem, "series")
    assert len([w for w in rec if issubclass(w.category, BlendoptWarning)]) == 1
    assert table.digest() == good.digest()  # designed again: the table a fresh design gives
    assert table_from_npz(path).digest() == good.digest()  # and written over the bad entry
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert cached_table(problem, "series").digest() == good.digest()  # now served, no warning


def test_a_robust_table_renamed_into_the_grid_slot_is_not_served(designed, tmp_path, monkeypatch):
    from blendopt.design.cache import cached_table

    monkeypatch.setenv("BLENDOPT_CACHE", str(tmp_path / "cache"))
    problem = designed["fwd"]
    grid_slot = _entry(problem, "grid")
    grid_slot.parent.mkdir(parents=True)
    from blendopt.design.cache import table_to_npz

    grid_slot.write_bytes(table_to_npz(designed["robust"]))
    with pytest.warns(BlendoptWarning, match="meta.kind: expected a grid table, got 'robust'"):
        table = cached_table(problem, "series", "grid")
    assert table.meta["kind"] == "grid" and "mu" in table.axis_names


def test_a_cache_entry_that_is_a_fifo_is_replaced_without_hanging(designed, tmp_path, monkeypatch):
    from blendopt.design.cache import cached_table

    monkeypatch.setenv("BLENDOPT_CACHE", str(tmp_path / "cache"))
    path = _entry(designed["fwd"])
    path.parent.mkdir(parents=True)
    os.mkfifo(path)
    with pytest.warns(BlendoptWarning, match="expected a regular file, got a FIFO"):
        table = cached_table(designed["fwd"], "series")
    assert path.is_file() and table.digest() == designed["grid"].digest()


def test_simulate_says_whether_a_table_is_designed_or_taken_from_the_cache(designed, tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("BLENDOPT_CACHE", str(tmp_path / "cache"))
    src = str(designed["fwd"].source_file)
    args = ["simulate", src, "--cycle", "nedc", "--strategy", "optimal_series", "--json"]
    assert main(args) == 0
    err = capsys.readouterr().err
    assert "optimal_series: designing the series grid table of trust_fwd" in err and "cached as" in err
    assert main(args) == 0
    err = capsys.readouterr().err
    assert "optimal_series: the series grid table of trust_fwd from the cache" in err and "designing" not in err


CONCURRENT = """
import sys
from blendopt.problem import load_problem
from blendopt.design.cache import cached_table
print(cached_table(load_problem(sys.argv[1]), "series").digest())
"""


def test_three_processes_designing_the_same_table_at_once_agree(designed, tmp_path):
    env = {**os.environ, "BLENDOPT_CACHE": str(tmp_path / "cache"), "OPENBLAS_NUM_THREADS": "1"}
    procs = [subprocess.Popen([sys.executable, "-c", CONCURRENT, str(designed["fwd"].source_file)], env=env,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for _ in range(3)]
    outs = [p.communicate(timeout=300) for p in procs]
    assert all(p.returncode == 0 for p in procs), [o[1][-300:] for o in outs]
    assert {o[0].strip() for o in outs} == {designed["grid"].digest()}
    files = sorted(Path(tmp_path / "cache").iterdir())
    assert [f.suffix for f in files] == [".npz"]  # one entry, no temporary file left
    from blendopt.design.cache import table_from_npz

    assert table_from_npz(files[0]).digest() == designed["grid"].digest()


# ---------------------------------------------------------------------------
# bounded work: the grid is refused before anything is allocated
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("key, value, named", [
    ("decel_step_g", "1e-6", "design.decel_step_g"),
    ("decel_step_g", "1e-9", "design.decel_step_g"),
    ("speed_kmh", "[" + ", ".join(f"{x * 0.0005:.4f}" for x in range(200_000)) + "]", "design.speed_kmh"),
])
def test_a_grid_over_the_cell_limit_is_refused_before_allocating(tmp_path, capsys, key, value, named):
    import time

    from blendopt.design.grid import MAX_CELLS

    src = tmp_path / "huge.toml"
    src.write_text(f'[problem]\nname = "huge"\nextends = "urban_fwd"\n[design]\n{key} = {value}\n')
    t0 = time.perf_counter()
    assert main(["design", str(src), "--out", str(tmp_path / "out"), "--quiet"]) == 2
    assert time.perf_counter() - t0 < 30  # (1e-9 ran 203 s to 4.6 GB before)
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and named in err and f"at most {MAX_CELLS:,} cells" in err and "GB" in err
    assert not (tmp_path / "out").exists()
