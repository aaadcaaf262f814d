"""The command line, its outputs, and the README/CI agreement."""
import csv
import importlib.util
import json
import pathlib

import pytest

from glidermpc.cli import main

ROOT = pathlib.Path(__file__).resolve().parent.parent


def _readme_commands():
    spec = importlib.util.spec_from_file_location("readme_commands", ROOT / ".ci" / "readme_commands.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod.quickstart_commands((ROOT / "README.md").read_text())


def test_readme_quickstart_has_two_commands_and_ci_runs_the_second():
    cmds = _readme_commands()
    assert len(cmds) == 2
    main_cmd, test_cmd = cmds
    assert "glidermpc pullup" in main_cmd and "pip install ." in main_cmd
    assert "pytest" in test_cmd and "[test]" in test_cmd
    ci = (ROOT / ".ci" / "run").read_text()
    assert "readme_commands.py test" in ci and "venv" in ci and "set -euo pipefail" in ci


def test_pullup_writes_json_and_csv(tmp_path, capsys):
    j, c = tmp_path / "s.json", tmp_path / "s.csv"
    assert main(["pullup", "--json", str(j), "--csv", str(c)]) == 0
    out = capsys.readouterr().out
    assert "converged" in out and "peak |alpha|" in out
    data = json.loads(j.read_text())
    assert data["status"] == "converged" and data["control_interpolation"] == "foh"
    assert len(data["t"]) == 101 and set(data["states"]) == {"V", "gamma", "Wt"}
    assert set(data["controls"]) == {"alpha", "U"} and len(data["controls"]["U"]) == 101
    assert data["units"]["states.Wt"] == "m/s^2" and data["units"]["controls.U"] == "m/s^3"
    assert data["cost"] == pytest.approx(0.4117259, rel=1e-6) and data["cost_fixed"] == 0.0
    rows = list(csv.DictReader(c.open()))
    assert len(rows) == 101
    for col in ("t_s", "V_mps", "gamma_deg", "alpha_deg", "pump_rate_ccps", "net_mass_kg", "x_m", "z_m"):
        assert col in rows[0]
    assert float(rows[0]["gamma_deg"]) == pytest.approx(-12.7, abs=1e-9)
    assert float(rows[0]["net_mass_kg"]) == pytest.approx(0.124 * 50 / 9.81, rel=1e-9)
    assert float(rows[-1]["z_m"]) > 0


def test_zoh_json_has_interval_controls(tmp_path):
    j = tmp_path / "z.json"
    assert main(["pullup", "--interpolation", "zoh", "--intervals", "40", "--json", str(j)]) == 0
    data = json.loads(j.read_text())
    assert data["control_interpolation"] == "zoh" and len(data["controls"]["alpha"]) == 40


def test_infeasible_pullup_exits_nonzero_with_reason(capsys):
    assert main(["pullup", "--pump-max-ccps", "5"]) == 1
    err = capsys.readouterr().err
    assert "infeasible" in err and "Wt" in err


@pytest.mark.parametrize("argv", [["pullup", "--tf", "0"], ["pullup", "--intervals", "1"], ["pullup", "--v0", "-1"],
                                  ["pullup", "--tf", "nan"], ["pullup", "--bogus", "1"]])
def test_bad_cli_arguments_exit_with_usage_error(argv, capsys):
    with pytest.raises(SystemExit) as e:
        main(argv)
    assert e.value.code == 2
    assert "error" in capsys.readouterr().err


def test_steady_table_and_plot(tmp_path, capsys):
    png = tmp_path / "fig2.png"
    assert main(["steady", "--plot", str(png)]) == 0
    out = capsys.readouterr().out
    assert "1.289" in out and "0.702" in out and "-12.432" in out
    assert png.stat().st_size > 10_000


def test_pullup_plot(tmp_path):
    png = tmp_path / "p.png"
    assert main(["pullup", "--intervals", "40", "--plot", str(png)]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_shortest_tf_flag_finds_the_rate_limit_and_writes_its_schedule(tmp_path, capsys):
    out = tmp_path / "short.json"
    rc = main(["pullup", "--shortest-tf", "--pump-max-ccps", "40", "--tf", "40", "--intervals", "50",
               "--json", str(out)])
    text = capsys.readouterr().out
    assert rc == 0 and "shortest converged tf 30.770 s" in text and "flat out" in text
    data = json.loads(out.read_text())
    assert data["t"][-1] == pytest.approx(30.7696, abs=1e-3) and data["status"] == "converged"


def test_pullup_says_when_the_schedule_outruns_a_slocum_pump(capsys):
    assert main(["pullup"]) == 0
    assert "beyond a Slocum shallow pump" in capsys.readouterr().out       # the report's case: ~95 cc/s
    assert main(["pullup", "--tf", "40", "--pump-max-ccps", "40"]) == 0
    assert "beyond a Slocum shallow pump" not in capsys.readouterr().out
