"""``glidermpc calibrate`` on the real ammonite flight, and its bad-input handling."""
import dataclasses
import json

import pytest

from glidermpc.cli import main

pytest.importorskip("dbdreader")

from glidermpc.glider.slocum_log import ammonite_path  # noqa: E402
from glidermpc.glider.vehicle_file import load_vehicle, load_vehicle_file  # noqa: E402


def test_help_is_cheap(capsys):
    assert main(["calibrate", "--help"]) == 0
    assert "--exclude-inflexions" in capsys.readouterr().out


def test_bad_input(tmp_path, capsys):
    out = str(tmp_path / "v.toml")
    assert main(["calibrate", str(tmp_path / "none.mbd"), "--out", out]) == 2
    assert "no such file" in capsys.readouterr().err
    assert main(["calibrate", ammonite_path(), "--out", str(tmp_path / "no" / "v.toml")]) == 2
    assert main(["calibrate", ammonite_path(), "--out", out, "--exclude-inflexions", "-5"]) == 2
    assert main(["calibrate", ammonite_path()]) == 2                     # --out is required
    bad = tmp_path / "bad.mbd"
    bad.write_text("not a dinkum binary file")
    capsys.readouterr()
    assert main(["calibrate", str(bad), "--out", out, "--cache-dir", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "bad.mbd" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "v.toml").exists()


@pytest.mark.slow
def test_calibrate_writes_a_vehicle_that_matches_the_preset(tmp_path):
    out, js = tmp_path / "v.toml", tmp_path / "v.json"
    assert main(["calibrate", ammonite_path(), "--out", str(out), "--json", str(js), "--cache-dir", str(tmp_path),
                 "--quiet"]) == 0
    mine, preset = load_vehicle_file(out), load_vehicle_file("slocum-ammonite")
    for f in dataclasses.fields(preset.params):
        theirs, ours = getattr(preset.params, f.name), getattr(mine.params, f.name)
        if isinstance(theirs, float):
            # the fit is rerun on this machine's numpy and scipy: the last digits may differ
            assert ours == pytest.approx(theirs, rel=1e-12, abs=1e-15), f.name
        else:
            assert ours == theirs, f.name
    assert mine.calibration["Vg_m3"] == preset.calibration["Vg_m3"]
    assert mine.calibration["excluded_around_pump_reversals_s"] == 300.0
    d = json.loads(js.read_text())
    assert d["free"] == ["Vg", "CD0", "epsilon"] and d["fitted_samples"] == 1139
    assert d["pitch_balance"]["Zcm_mm"] == pytest.approx(preset.params.Zcm * 1e3)
    # the header says what was left out, with the value used
    assert "300 s before the start or after the end of each pump reversal" in out.read_text()
    # a wider exclusion fits fewer samples
    out2 = tmp_path / "v2.toml"
    assert main(["calibrate", ammonite_path(), "--out", str(out2), "--exclude-inflexions", "600",
                 "--cache-dir", str(tmp_path), "--quiet"]) == 0
    assert load_vehicle_file(out2).calibration["fitted_samples_nondim"] < 1139
    assert load_vehicle(out2).CD0 != preset.params.CD0
