"""Replaying ammonite's inflexion through the truth plant (issue #13 item 5).

The calibrated vehicle (preset slocum-ammonite, fitted with +-300 s around each pump reversal
left out) predicts the inflexion it was not fitted on better than the report's vehicle. Against
gliderflight's dynamic model calibrated on the same samples it loses on depth and w: that model
is given the measured pitch, ours predicts it (docs/real_inflexion.md).
"""
import json
import math

import numpy as np
import pytest

from glidermpc.cli import main
from glidermpc.glider.slocum_log import ammonite_path, read_flight

pytest.importorskip("dbdreader")

from sim.replay import START_NOTE, default_windows, replay, replay_vehicle  # noqa: E402

#: rms of simulated - measured over ammonite's default window (3195..3929 s), as recorded by
#: `glidermpc replay` (docs/real_inflexion.md): depth [m], pitch [deg], w [m/s].
#: gliderflight: its dynamic model calibrated on the same steady samples (1 sample in 2, each
#: steady run from its steady glide, Nelder-Mead stopped at its 60 evaluations, 214 s on two
#: shared cores; sim.replay.gliderflight_calibrate_dynamic), its values below, then the window
#: integrated from its steady glide at the window's start. Pitch is its input: no pitch figure.
RECORDED = {
    "slocum-ammonite": {"depth_m": 12.06, "pitch_deg": 2.38, "w_mps": 0.0711},
    "report": {"depth_m": 23.94, "pitch_deg": 4.58, "w_mps": 0.1155},
    "gliderflight": {"depth_m": 3.87, "w_mps": 0.0650,
                     "values": {"Vg": 0.05837083612454257, "Cd0": 0.09446858412423494,
                                "epsilon": 6.692902033489871e-10}},
    # the calibrated vehicle's own hydrodynamics and buoyancy at the MEASURED pitch (the steady
    # glide at each sample, integrated): what is left when pitch is an input, as for gliderflight
    "ammonite_at_measured_pitch": {"depth_m": 2.73, "w_mps": 0.0684},
}
#: Who predicts the unseen inflexion better, as recorded: gliderflight on depth and w (it is
#: given the measured pitch; our plant predicts it, 2.4 deg rms, -1.3 deg before the pump).
BETTER = {"depth_m": "gliderflight", "w_mps": "gliderflight"}


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    return read_flight(ammonite_path(), cache_dir=tmp_path_factory.mktemp("cac"))


@pytest.fixture(scope="module")
def window(flight):
    (w,) = default_windows(flight)
    return w


@pytest.fixture(scope="module")
def ours(flight, window):
    return replay(flight, replay_vehicle("slocum-ammonite", flight), *window)


def test_default_window_is_300_s_around_the_inflexion(flight, window):
    (x,) = flight.inflexions()
    assert window == (x.t_start - 300, x.t_end + 300)
    assert x.t_end - x.t_start == pytest.approx(137, abs=2)   # the deep pump's run


@pytest.mark.slow
def test_start_is_the_steady_glide_at_the_measured_pitch(flight, ours, window):
    s = ours.start
    i = int(np.flatnonzero(flight.t >= window[0])[0])
    assert s["pitch_deg"] == pytest.approx(math.degrees(flight.pitch[i]))
    assert s["depth_m"] == flight.depth[i] and s["q_degps"] == 0.0
    assert 0.3 < s["V_mps"] < 0.6 and 0 < s["alpha_deg"] < 4
    assert ours.notes[0] == START_NOTE and "not measured" in START_NOTE


def test_replay_json_layout(ours):
    d = ours.to_dict()
    n = len(d["t_s"])
    for key in ("depth_m", "pitch_deg", "w_mps"):
        assert set(d[key]) == {"measured", "simulated"} and len(d[key]["measured"]) == n
        assert len(d[key]["simulated"]) == n
    assert set(d["rms"]) == {"depth_m", "pitch_deg", "w_mps"}
    json.dumps(d, allow_nan=False)


@pytest.mark.slow
def test_calibrated_vehicle_beats_the_report_on_the_unseen_inflexion(flight, window, ours):
    report = replay(flight, replay_vehicle("report", flight), *window)
    a, b = ours.rms(), report.rms()
    for key in ("depth_m", "pitch_deg", "w_mps"):
        assert a[key] < b[key], (key, a[key], b[key])
        assert a[key] == pytest.approx(RECORDED["slocum-ammonite"][key], rel=0.02)
        assert b[key] == pytest.approx(RECORDED["report"][key], rel=0.02)


def _gliderflight_recorded(flight, window):
    from glidermpc.glider.calibration import calibrate
    from sim.replay import gliderflight_dynamic

    pytest.importorskip("gliderflight")
    cal = calibrate(flight, pitch_balance=False)
    rec = {"values": RECORDED["gliderflight"]["values"], "decimate": 2, "samples": 569, "stopped": "max_evaluations",
           "evaluations": 60, "seconds": 214.0, "rms_mps": 0.0593}
    return cal, gliderflight_dynamic(flight, cal.mask, cal.values, *window, calibrated=rec)


@pytest.mark.slow
def test_calibrated_vehicle_against_gliderflight_dynamic(flight, window, ours):
    # gliderflight's dynamic model with its recorded calibration predicts the window; the
    # ordering asserted is the recorded one (BETTER), both ways, with the recorded figures.
    _, gf = _gliderflight_recorded(flight, window)
    a, g = ours.rms(), gf.rms()
    for key in ("depth_m", "w_mps"):
        assert g[key] == pytest.approx(RECORDED["gliderflight"][key], rel=0.02), (key, g[key])
        assert a[key] == pytest.approx(RECORDED["slocum-ammonite"][key], rel=0.02), (key, a[key])
        if BETTER[key] == "gliderflight":
            assert g[key] < a[key], (key, a[key], g[key])
        else:
            assert a[key] < g[key], (key, a[key], g[key])
    assert gf.start["t_s"] == ours.start["t_s"] and gf.start["w_mps"] < 0      # diving at the start


def test_why_gliderflight_wins_is_pitch(flight, window, ours):
    # The calibrated vehicle's hydrodynamics and buoyancy, fed the measured pitch (steady glide
    # at each sample), do as well as gliderflight: the depth the replay loses comes from the pitch
    # it predicts (biased nose-down by 1-3 deg), not from the drag or the buoyancy.
    from glidermpc.glider.calibration import model_depth_rate

    rv = replay_vehicle("slocum-ammonite", flight)
    v = {"m": rv.mass, "Vg": rv.Vg, "epsilon": rv.epsilon, "CD0": rv.params.CD0, "K": rv.params.K,
         "CLa": rv.params.CLa, "S": rv.params.S}
    idx = np.flatnonzero((flight.t >= window[0]) & (flight.t <= window[1]))
    tt = flight.t[idx]
    wd = model_depth_rate(flight, v)[idx]
    depth = flight.depth[idx[0]] + np.concatenate([[0.0], np.cumsum(0.5 * (wd[1:] + wd[:-1]) * np.diff(tt))])
    d_rms = float(np.sqrt(np.mean((depth - flight.depth[idx]) ** 2)))
    w_rms = float(np.sqrt(np.mean((-np.gradient(depth, tt) + flight.depth_rate()[idx]) ** 2)))
    rec = RECORDED["ammonite_at_measured_pitch"]
    assert d_rms == pytest.approx(rec["depth_m"], rel=0.02) and w_rms == pytest.approx(rec["w_mps"], rel=0.02)
    assert d_rms < RECORDED["gliderflight"]["depth_m"] < ours.rms()["depth_m"]
    x = flight.inflexions()[0]
    before = ours.t < x.t_start
    bias = float(np.mean(np.degrees(ours.pitch_simulated[before] - ours.pitch_measured[before])))
    assert -2.0 < bias < -0.5      # nose-down: steeper, faster dive, deeper than measured


@pytest.mark.slow
def test_gliderflight_dynamic_calibration_reproduces_the_recorded_one(flight, window):
    # The calibration (60 evaluations, about 4 minutes on two shared cores) gives the recorded
    # values; they sit within a fifth of the steady calibration's standard errors of its values
    # (the cost is flat there) and fit the steady samples as well (5.93 cm/s).
    from sim.replay import gliderflight_calibrate_dynamic

    pytest.importorskip("gliderflight")
    from glidermpc.glider.calibration import calibrate

    cal = calibrate(flight, pitch_balance=False)
    c = gliderflight_calibrate_dynamic(flight, cal.mask, cal.values)
    rec = RECORDED["gliderflight"]["values"]
    assert c["samples"] == 569 and c["stopped"] in ("max_evaluations", "converged")
    # it stops at its evaluation budget on a flat cost, so its digits follow the numpy and scipy
    # builds: between numpy 2.4 releases Vg moved by 4.1e-5 relative and Cd0 by 0.8 %, each
    # within a fraction of the steady calibration's standard error
    for k, ours in (("Vg", "Vg"), ("Cd0", "CD0")):
        assert abs(c["values"][k] - rec[k]) < 0.5 * cal.stderr[ours], (k, c["values"][k], cal.stderr[ours])
        assert abs(c["values"][k] - cal.values[ours]) < 0.5 * cal.stderr[ours], (k, c["values"][k])
    assert c["values"]["epsilon"] == pytest.approx(rec["epsilon"], abs=1e-6)
    assert abs(rec["Vg"] - cal.values["Vg"]) < 0.2 * cal.stderr["Vg"]
    assert abs(rec["Cd0"] - cal.values["CD0"]) < 0.3 * cal.stderr["CD0"]
    assert c["rms_mps"] == pytest.approx(0.0593, abs=0.0005)


def test_replay_cli_bad_input(tmp_path, capsys):
    flight = ammonite_path()
    assert main(["replay", flight, "--vehicle", "report", "--start", "10"]) == 2
    assert "together" in capsys.readouterr().err
    assert main(["replay", flight, "--vehicle", "report", "--start", "20", "--end", "10"]) == 2
    assert main(["replay", flight, "--vehicle", "nonesuch"]) == 2
    assert "nonesuch" in capsys.readouterr().err
    assert main(["replay", str(tmp_path / "none.mbd"), "--vehicle", "report"]) == 2
    assert main(["replay", flight, "--vehicle", "report", "--json", str(tmp_path / "no" / "x.json")]) == 2
    assert main(["replay", flight, "--vehicle", "report", "--start", "1e9", "--end", "2e9",
                 "--cache-dir", str(tmp_path)]) == 2


def test_replay_cli_writes_json_and_plot(tmp_path):
    j, png = tmp_path / "r.json", tmp_path / "r.png"
    rc = main(["replay", ammonite_path(), "--vehicle", "slocum-ammonite", "--start", "3400", "--end", "3560",
               "--json", str(j), "--plot", str(png), "--cache-dir", str(tmp_path), "--quiet"])
    assert rc == 0 and png.stat().st_size > 10_000
    d = json.loads(j.read_text())
    assert d["t_s"][0] >= 3400 and d["t_s"][-1] <= 3560
    assert set(d["rms"]) == {"depth_m", "pitch_deg", "w_mps"} and d["rms"]["depth_m"] < 5
