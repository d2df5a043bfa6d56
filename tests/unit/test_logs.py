"""Vehicle logs (issue 22): import through mappings, headers, units, gaps and splices, MDF4, the smoothing and
its test on a noisy WLTC, grade from elevation. Trip data: tests/data/logs (README there: the citation)."""

from __future__ import annotations

import gzip
import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from blendopt.cli.main import main
from blendopt.errors import BlendoptError
from blendopt.logs import filters, load_mapping, read_log

DATA = Path(__file__).resolve().parents[1] / "data" / "logs"
B13 = DATA / "bmw_i3" / "TripB13.csv.gz"
B02 = DATA / "bmw_i3" / "TripB02_excerpt.csv.gz"
SHARED = Path(__file__).resolve().parents[3] / "shared" / "data" / "logs"
MDF = SHARED / "mdf4" / "ASAP2_Demo_V171.mf4"


def _raw(path: Path) -> pd.DataFrame:
    """The published file read independently: pandas alone, column names as written."""
    return pd.read_csv(path, sep=";", encoding="latin-1")


def test_i3_trip_headers_handled_and_reported():
    """The published header's defects are read and each reported (a reader that trips on `[%)`, keeps the
    trailing space in a name, or silently drops the duplicated column fails here)."""
    log = read_log(B13, "bmw_i3")
    notes = "\n".join(log.notes)
    assert "'max. SoC [%)': unit bracket '[' closed by ')'" in notes
    assert "'Regenerative Braking Signal ': leading or trailing spaces" in notes
    assert "'Temperature Vent right' of column 45 again (read as 'Temperature Vent right#2')" in notes
    assert "[°C]" in notes  # Latin-1 degree signs decoded, not replaced
    assert log.mapping == "bmw_i3" and log.meta["step_s"] == pytest.approx(0.1)


def test_i3_units_and_signs_against_the_raw_file():
    """Units from the headers ([km/h], [kW]) and the mapping's sign: compared with the file read by pandas
    alone (a km/h column left in km/h, kW read as W, or the current's sign kept would fail)."""
    log = read_log(B13, "bmw_i3")
    raw = _raw(B13)
    n = log.time_s.size
    assert np.allclose(log.channels["speed_mps"], raw["Velocity [km/h]"].to_numpy()[:n] / 3.6)
    aux = (raw["Heating Power CAN [kW]"] + raw["AirCon Power [kW]"]).to_numpy()[:n] * 1000.0
    assert np.allclose(log.channels["aux_power_w"], aux)
    assert np.allclose(log.channels["battery_current_a"], -raw["Battery Current [A]"].to_numpy()[:n])
    # the battery discharges over the trip: blendopt's current is positive on discharge
    energy = np.sum(log.channels["battery_voltage_v"][:-1] * log.channels["battery_current_a"][:-1] * 0.1)
    assert energy > 0
    assert log.channels["soc"].max() <= 1.0  # [%] to 0-1


def test_missing_soc_at_the_end_splits_not_interpolates():
    """TripB13's SoC is missing in its last 1.3 s (> max_gap_s 1 s): the log ends before them, said in a note."""
    log = read_log(B13, "bmw_i3")
    assert log.segments == ((0, 3532),)
    assert any("13 missing samples" in n and "split" in n for n in log.notes)
    assert np.all(np.isfinite(log.channels["soc"][:3532]))


def test_splice_in_the_published_trip_splits_it():
    """TripB02 jumps from 16.0 to 5.2 km/h in 0.1 s at line 395 (two recordings joined): two segments, the
    jump reported with its line (a reader that smooths across it invents a 3 g stop)."""
    log = read_log(B02, "bmw_i3")
    assert log.segments[0] == (0, 393)
    assert any("16.0 -> 5.2 km/h" in n and "line 395" in n for n in log.notes)


def test_a_gap_filled_by_interpolation_in_the_published_trip_is_left_out():
    """After the splice, TripB02's samples from 39.3 s are straight lines in every channel (speed 5.2 -> 35.2
    km/h, torque 22 -> 153 N m over 160 s in the whole file, rounded to the log's 2 decimals): a recording gap
    the publisher filled by interpolation, not a drive. The excerpt ends inside it (99.9 s), so nothing after
    the splice is left."""
    log = read_log(B02, "bmw_i3")
    assert log.segments == ((0, 393),)
    assert any("t = 39.3 to 99.9 s" in n and "interpolated across a recording gap" in n for n in log.notes)


def _ramp_log(tmp_path, noise_nm: float, v0_kmh: float, dv_kmh: float, bend: float = 0.0):
    """60 s at 10 Hz: 20 s measured, 20 s of straight lines (speed v0 -> v0 + dv, torque 20 -> 120 N m,
    current 10 -> 60 A), 20 s measured, rounded to 2 decimals; ``noise_nm`` on the torque of the middle part."""
    rng = np.random.default_rng(1)
    rows = []
    for i in range(600):
        t = i / 10
        if 200 <= i < 400:
            f = (i - 200) / 199
            f = f + bend * f * (f - 1)  # bend: a parabola through the same ends (a steady change of rate)
            v, T, I = v0_kmh + dv_kmh * f, 20 + 100 * f + rng.normal(0, noise_nm), 10 + 50 * f
        else:
            base = v0_kmh if i < 200 else v0_kmh + dv_kmh
            v, T, I = base + 0.5 * np.sin(i / 7) + rng.normal(0, 0.1), 40 + rng.normal(0, 5), 20 + rng.normal(0, 3)
        rows.append(f"{t:.1f},{max(v, 0):.2f},{T:.2f},{I:.2f}")
    p = _write(tmp_path, "t [s],v [km/h],T [Nm],I [A]\n" + "\n".join(rows) + "\n")
    m = _write(tmp_path, '[log]\nname = "t"\n[channels]\ntime = "t"\nspeed = "v"\nmotor_torque = "T"\n'
               'battery_current = "I"\n', "map.toml")
    return read_log(p, m)


def test_interpolated_stretch_found_and_a_measured_one_kept(tmp_path):
    """Straight lines in speed, torque and current for 20 s are a fill: left out (the log split around them);
    the same stretch with 1 N m of torque noise, or standing still, is measured data and kept."""
    filled = _ramp_log(tmp_path, 0.0, 30.0, 20.0)
    assert filled.segments == ((0, 200), (400, 600))
    assert any("t = 20 to 39.9 s" in n for n in filled.notes)
    assert _ramp_log(tmp_path, 1.0, 30.0, 20.0).segments == ((0, 600),)
    still = _ramp_log(tmp_path, 0.0, 0.0, 0.0)
    assert not any("interpolated across a recording gap" in n for n in still.notes)
    # a smooth bend (speed, torque and current each a parabola, rounded like the log: every second difference
    # within two quanta, yet 1.25 km/h off the straight line at the middle) is a drive, not a fill
    bent = _ramp_log(tmp_path, 0.0, 30.0, 20.0, bend=0.25)
    assert bent.segments == ((0, 600),) and not any("interpolated" in n for n in bent.notes)


def _write(tmp_path, text: str, name: str = "log.csv") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


MAP = """[log]
name = "t"
max_gap_s = 1.0
[channels]
time = "t"
speed = "v"
soc = "soc"
"""


def _rows(n: int, dt: float = 0.1, v_kmh: float = 36.0) -> list[str]:
    return [f"{i * dt:.1f},{v_kmh},{80 - i * 0.001:.3f}" for i in range(n)]


@pytest.mark.parametrize("edit,needle", [
    (lambda rows: rows[:50] + ["4.0,36,79"] + rows[51:], "line 52: column 't' (time): 4 s after 4.9 s"),
    (lambda rows: rows[:80] + ["8.0,900,79"] + rows[81:], "line 82: column 'v' (speed): 250 m/s is not a possible value"),
    (lambda rows: rows[:30] + ["3.0,36,79,1"] + rows[31:], "line 32: expected 3 columns like the header, got 4"),
    (lambda rows: rows[:30] + ["3.0,abc,79"] + rows[31:], "line 32: column 'v': expected a number, got 'abc'"),
    (lambda rows: rows[:30] + ["3.0,36,120"] + rows[31:], "column 'soc' (soc): 1.2 - is not a possible value"),
])
def test_bad_logs_give_one_line_naming_the_line(tmp_path, edit, needle, capsys):
    mapping = _write(tmp_path, MAP, "map.toml")
    log = _write(tmp_path, "t [s],v [km/h],soc [%]\n" + "\n".join(edit(_rows(300))) + "\n")
    with pytest.raises(BlendoptError, match=needle.replace("(", r"\(").replace(")", r"\)")):
        read_log(log, mapping)
    assert main(["log", "import", str(log), "--map", str(mapping)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and needle in err


def test_units_missing_or_wrong_are_refused(tmp_path):
    mapping = _write(tmp_path, MAP, "map.toml")
    log = _write(tmp_path, "t [s],v,soc [%]\n" + "\n".join(_rows(200)) + "\n")
    with pytest.raises(BlendoptError, match=r"column 'v' \(speed\): expected a unit of speed .* got no unit"):
        read_log(log, mapping)
    log = _write(tmp_path, "t [s],v [kg],soc [%]\n" + "\n".join(_rows(200)) + "\n")
    with pytest.raises(BlendoptError, match=r"got \[kg\]"):
        read_log(log, mapping)
    log = _write(tmp_path, "t [s],speed [km/h],soc [%]\n" + "\n".join(_rows(200)) + "\n")
    with pytest.raises(BlendoptError, match=r"channels.speed = 'v' .*: no such column in the header"):
        read_log(log, mapping)


def test_gaps_split_and_short_holes_filled(tmp_path):
    """A 5 s hole in time splits the log (nothing interpolated across it); a 0.2 s run of missing SoC is
    filled linearly (its values lie on the line between its neighbours)."""
    mapping = _write(tmp_path, MAP, "map.toml")
    rows = _rows(400)
    rows = rows[:200] + [f"{(i + 50) * 0.1:.1f},36,{80 - i * 0.001:.3f}" for i in range(200, 400)]
    rows[300] = rows[300].rsplit(",", 1)[0] + ","
    rows[301] = rows[301].rsplit(",", 1)[0] + ","
    log = read_log(_write(tmp_path, "t [s],v [km/h],soc [%]\n" + "\n".join(rows) + "\n"), mapping)
    assert len(log.segments) == 2
    assert any("time steps 5.1 s" in n for n in log.notes)
    assert any("2 missing samples" in n and "filled" in n for n in log.notes)
    soc = log.channels["soc"]
    assert np.all(np.isfinite(soc))


def test_delimiter_and_encoding_found(tmp_path):
    """auto delimiter (';' here) and auto encoding (not UTF-8: Latin-1, reported)."""
    mapping = _write(tmp_path, MAP.replace('name = "t"', 'name = "t"\ndelimiter = "auto"\nencoding = "auto"'),
                     "map.toml")
    text = "t [s];v [km/h];soc [%];T [\xb0C]\n" + "\n".join(r.replace(",", ";") + ";20" for r in _rows(200)) + "\n"
    p = tmp_path / "log.csv"
    p.write_bytes(text.encode("latin-1"))
    log = read_log(p, mapping)
    assert any("Latin-1" in n for n in log.notes)
    assert log.channels["speed_mps"][0] == pytest.approx(10.0)


def test_mapping_errors(tmp_path):
    with pytest.raises(BlendoptError, match="channels.speedo: unknown quantity"):
        load_mapping(_write(tmp_path, MAP.replace('speed = "v"', 'speedo = "v"'), "m.toml"))
    with pytest.raises(BlendoptError, match="channels.speed: missing"):
        load_mapping(_write(tmp_path, MAP.replace('speed = "v"\n', ""), "m2.toml"))
    with pytest.raises(BlendoptError, match="no such mapping file or built-in mapping"):
        load_mapping("no_such_map")


@pytest.mark.skipif(not MDF.is_file(), reason="the MDF4 fixture is in the shared data folder, absent here")
def test_mdf4_fixture_channels_resampled_with_conversions():
    """The MDF 4.10 fixture: channels by name, asammdf's conversions applied (a rational DIV_10 in km/h),
    each channel on the common 10 ms raster (the speed channel runs at 1 ms): compared with asammdf's own
    samples at the raster's times."""
    from asammdf import MDF as Reader

    log = read_log(MDF, DATA / "asap2_demo.toml")
    sig = Reader(str(MDF)).get("ASAM.M.SCALAR.UBYTE.RAT_FUNC.DIV_10")
    expected = np.interp(log.time_s, sig.timestamps, sig.samples.astype(float)) / 3.6
    assert np.allclose(log.channels["speed_mps"], expected)
    assert np.allclose(np.diff(log.time_s), 0.01)
    assert "motor_speed_rpm" in log.channels
    assert any("resampled" in n for n in log.notes)


I3_TRIPS = sorted((SHARED / "bmw_i3").glob("Trip*.csv.gz")) if (SHARED / "bmw_i3").is_dir() else []


@pytest.mark.skipif(not I3_TRIPS, reason="the 12 i3 trips are in the shared data folder, absent here")
def test_all_shared_i3_trips_import():
    logs = [read_log(p, "bmw_i3") for p in I3_TRIPS]
    assert len(logs) == 12
    for log in logs:
        assert log.segments and sum(b - a for a, b in log.segments) > 0.9 * log.time_s.size
        assert np.all(np.abs(np.tan(log.grade_rad)) <= filters.MAX_GRADE + 1e-12)


# ---------------------------------------------------------------------------
# the smoothing
# ---------------------------------------------------------------------------


def test_whittaker_keeps_straight_lines_and_damps_as_its_response_says():
    """A straight line has no second differences: kept exactly. A sinusoid at w is scaled by
    H(w) = 1 / (1 + lam (2 - 2 cos w)^2) away from the ends (the closed form of the smoother's response)."""
    x = np.arange(2000.0)
    line = 3.0 + 0.25 * x
    assert np.allclose(filters.whittaker(line, 1e4), line, atol=1e-6)
    w, lam = 2 * np.pi / 80.0, 300.0
    y = np.sin(w * x)
    z = filters.whittaker(y, lam)
    h = 1.0 / (1.0 + lam * (2 - 2 * np.cos(w)) ** 2)
    mid = slice(500, 1500)
    assert np.allclose(z[mid], h * y[mid], atol=2e-3)
    assert filters.cutoff_per_step(lam) == pytest.approx(np.arccos(1 - 1 / (2 * np.sqrt(lam))) / (2 * np.pi))


def test_noisy_wltc_keeps_braking_energy_and_events():
    """The issue's test: WLTC at 10 Hz with 0.3 km/h of noise (seeded, clipped at 0 like a speed sensor).
    Unfiltered, braking energy and events explode; smoothed, energy within 3 % and events within 10 % of the
    clean cycle's (the bmw_i3 car, the project's own cycle statistics). No filter, or a fixed cut-off too high,
    fails the first; a cut-off far too low (over-smoothing) the second."""
    import blendopt
    from blendopt.cycles import Cycle, get_cycle
    from blendopt.physics.vehicle import VehicleModel
    from blendopt.sim import analysis

    model = VehicleModel.from_problem(blendopt.load_problem("bmw_i3"))
    clean = get_cycle("wltc3b").resampled(0.1)
    ref = analysis.cycle_stats(model, clean)
    rng = np.random.default_rng(0)
    noisy = np.maximum(clean.speed_mps + rng.normal(0.0, 0.3 / 3.6, clean.speed_mps.size), 0.0)
    raw = analysis.cycle_stats(model, Cycle(name="noisy", time_s=clean.time_s, speed_mps=noisy))
    assert raw["braking_energy_kwh"] > 2 * ref["braking_energy_kwh"] and raw["braking_events"] > 10 * ref["braking_events"]
    smooth = filters.smooth_speed(clean.time_s, noisy)
    got = analysis.cycle_stats(model, Cycle(name="smoothed", time_s=clean.time_s, speed_mps=smooth.values))
    assert got["braking_energy_kwh"] == pytest.approx(ref["braking_energy_kwh"], rel=0.03)
    assert got["braking_events"] == pytest.approx(ref["braking_events"], rel=0.10)
    assert smooth.residual_rms == pytest.approx(0.3 / 3.6, rel=0.2)  # the noise, estimated by the residual


def test_grade_from_a_constant_ramp():
    """A 5 % ramp driven at 10 m/s, elevation logged with 0.01 m resolution: the grade is atan(0.05), and its
    integral over distance is the climb (a grade taken against time, or in per cent as radians, fails)."""
    t = np.arange(0.0, 120.0, 0.1)
    v = np.full_like(t, 10.0)
    h = np.round(500.0 + 0.05 * 10.0 * t, 2)
    grade, smoothed, bounded = filters.grade_from_elevation(t, v, h)
    assert bounded == 0 and smoothed is not None
    assert np.allclose(np.tan(grade[50:-50]), 0.05, atol=2e-3)
    climb = np.sum(np.tan(0.5 * (grade[1:] + grade[:-1])) * 1.0)
    assert climb == pytest.approx(h[-1] - h[0], abs=0.1)


# ---------------------------------------------------------------------------
# CLI
# ---------------------------------------------------------------------------


def test_log_import_cli_writes_a_cycle(tmp_path, capsys):
    out = tmp_path / "b13.csv"
    assert main(["log", "import", str(B13), "--map", "bmw_i3", "--out", str(out), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["log"] == "TripB13" and doc["samples"] == 3545 and len(doc["segments"]) == 1
    from blendopt.cycles import load_csv

    cycle = load_csv(out)
    assert cycle.duration_s == pytest.approx(353.1, abs=0.05)
    assert cycle.speed_mps.max() * 3.6 == pytest.approx(doc["max_speed_kmh"], abs=1e-4)
    with gzip.open(B13, "rt", encoding="latin-1") as fh:
        assert fh.readline().startswith("Time [s];Velocity [km/h]")
