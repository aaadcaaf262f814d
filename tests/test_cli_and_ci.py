"""The command line, its outputs, and the README/CI agreement."""
import csv
import importlib.util
import json
import pathlib
import tempfile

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
    cap = capsys.readouterr()
    assert "infeasible" in cap.err and "Wt" in cap.err and "--shortest-tf" in cap.err   # the hint leads on
    assert "infeasible: infeasible" not in cap.out + cap.err


@pytest.mark.parametrize("argv", [["pullup", "--tf", "0"], ["pullup", "--intervals", "1"], ["pullup", "--v0", "-1"],
                                  ["pullup", "--tf", "nan"], ["pullup", "--bogus", "1"]])
def test_bad_cli_arguments_exit_with_usage_error(argv, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "error" in err and len(err.strip().splitlines()) == 1


def test_steady_table_and_plot(tmp_path, capsys):
    png = tmp_path / "fig2.png"
    assert main(["steady", "--plot", str(png)]) == 0
    out = capsys.readouterr().out
    assert "12.89" in out and "7.02" in out and "-12.432" in out          # Xcm in mm
    assert png.stat().st_size > 10_000


def test_pullup_plot(tmp_path):
    png = tmp_path / "p.png"
    assert main(["pullup", "--intervals", "40", "--plot", str(png)]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_shortest_tf_flag_finds_the_rate_limit_and_writes_its_schedule(tmp_path, capsys):
    out = tmp_path / "short.json"
    rc = main(["pullup", "--shortest-tf", "--pump-max-ccps", "40", "--intervals", "50",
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


def test_bare_command_prints_help_with_the_exit_codes(capsys):
    assert main([]) == 0
    out = capsys.readouterr().out
    assert "usage: glidermpc" in out and "exit codes" in out and "130" in out


def test_version_and_help_exit_0(capsys):
    from glidermpc import __version__

    assert main(["--version"]) == 0
    assert __version__ in capsys.readouterr().out
    assert main(["pullup", "--help"]) == 0
    out = capsys.readouterr().out
    assert "3600" in out and "exit codes" in out          # the stated bounds and the exit codes


def test_python_dash_m_runs_the_command():
    import subprocess
    import sys

    r = subprocess.run([sys.executable, "-m", "glidermpc", "--version"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and "glidermpc" in r.stdout


def test_negative_numbers_are_values_and_errors_speak_degrees(capsys):
    assert main(["steady", "--alpha-deg", "-1e9"]) == 2
    err = capsys.readouterr().err
    assert "expected one argument" not in err and "deg" in err and "-1000000000" in err
    assert main(["steady", "--alpha-deg", "95"]) == 2
    cap = capsys.readouterr()
    assert "95" in cap.err and "deg" in cap.err and "1.658" not in cap.err and cap.out == ""   # no header first


def test_steady_json_and_the_reports_rounding(tmp_path, capsys):
    j = tmp_path / "s.json"
    assert main(["steady", "--json", str(j)]) == 0
    out = capsys.readouterr().out
    assert "-12.7" in out and "-12.432" in out and "rounds" in out
    d = json.loads(j.read_text())
    assert d["report_rounded_start"]["gamma_deg"] == -12.7
    assert d["exact_steady_start"]["gamma_deg"] == pytest.approx(-12.432, abs=1e-3)
    assert d["glides"][2]["Xcm_mm"] == pytest.approx(12.89, abs=0.01)


def test_quiet_prints_nothing_but_writes(tmp_path, capsys):
    j = tmp_path / "s.json"
    assert main(["--quiet", "steady", "--json", str(j)]) == 0
    assert capsys.readouterr().out == "" and j.exists()


@pytest.mark.parametrize("flag", ["--json", "--csv", "--plot"])
def test_output_paths_are_checked_before_any_work(flag, tmp_path, capsys, monkeypatch):
    import glidermpc.glider.pullup as pullup

    def no_solve(*a, **k):
        raise AssertionError("solved before checking the output path")

    monkeypatch.setattr(pullup, "solve_pullup", no_solve)
    for bad in (str(tmp_path / "no" / "x.out"), str(tmp_path), ""):
        assert main(["pullup", flag, bad]) == 2
        err = capsys.readouterr().err
        assert len(err.strip().splitlines()) == 1 and flag in err and ".tmp-" not in err
    assert list(tmp_path.iterdir()) == []


def test_an_output_may_not_overwrite_another_or_an_input(tmp_path, capsys):
    same = str(tmp_path / "same.out")
    assert main(["pullup", "--json", same, "--csv", same]) == 2
    assert "same file" in capsys.readouterr().err
    assert not (tmp_path / "same.out").exists()


def test_oserror_at_write_time_names_the_users_path(tmp_path, capsys, monkeypatch):
    import errno

    import glidermpc.files as files

    def full(*a, **k):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(tempfile, "mkstemp", full)
    target = tmp_path / "s.json"
    assert main(["steady", "--json", str(target)]) == 2
    err = capsys.readouterr().err
    assert "No space left" in err and str(target) in err and len(err.strip().splitlines()) == 1


def test_ctrl_c_exits_130_and_writes_nothing(tmp_path, capsys, monkeypatch):
    import glidermpc.commands.steady as steady

    def interrupted(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(steady, "glides", interrupted)
    assert main(["steady", "--json", str(tmp_path / "s.json")]) == 130
    assert "interrupted" in capsys.readouterr().err and list(tmp_path.iterdir()) == []


def test_an_unexpected_failure_is_one_line_exit_1(capsys, monkeypatch):
    import glidermpc.commands.steady as steady

    def boom(*a, **k):
        raise RuntimeError("the solver fell over")

    monkeypatch.setattr(steady, "glides", boom)
    assert main(["steady"]) == 1
    err = capsys.readouterr().err
    assert "Traceback" not in err and "fell over" in err and len(err.strip().splitlines()) == 1


def test_shortest_tf_without_bounds_refuses_naming_them(capsys):
    assert main(["pullup", "--shortest-tf"]) == 2
    assert "--pump-max-ccps" in capsys.readouterr().err
    assert main(["pullup", "--shortest-tf", "--model", "rigid-body", "--pump-max-ccps", "40"]) == 2
    assert "--xcm-rate-max-mmps" in capsys.readouterr().err


def test_infeasible_files_are_written_only_when_asked_and_marked(tmp_path, capsys):
    c, j = tmp_path / "p.csv", tmp_path / "p.json"
    assert main(["pullup", "--pump-max-ccps", "5", "--intervals", "30", "--csv", str(c)]) == 1
    assert not c.exists() and "--keep-failed" in capsys.readouterr().err
    assert main(["pullup", "--pump-max-ccps", "5", "--intervals", "30", "--csv", str(c), "--json", str(j),
                 "--keep-failed"]) == 1
    assert c.read_text().startswith("# INFEASIBLE")
    d = json.loads(j.read_text())
    assert d["flyable"] is False and "INFEASIBLE" in d["warning"]


@pytest.mark.slow
def test_baseline_help_lists_only_its_flags_and_plots_figure_8(tmp_path, capsys):
    assert main(["baseline", "--help"]) == 0
    out = capsys.readouterr().out
    assert "--free-pump" not in out and "--alpha-max-deg" not in out and "rigid body only" in out
    png = tmp_path / "b.png"
    assert main(["baseline", "--window", "10", "--intervals", "30", "--plot", str(png)]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def _readme_flags():
    """(command, flag) for every ``--flag`` the README names on a ``glidermpc <command>`` line."""
    import re

    text = (ROOT / "README.md").read_text()
    found = set()
    command = None
    for line in text.splitlines():
        m = re.search(r"glidermpc (\w+)", line)
        if m:
            command = m.group(1)
        elif not line.startswith("  "):
            command = None
        if command:
            for flag in re.findall(r"\[?(--[a-z][a-z0-9-]*)", line.split("`glidermpc")[-1] if m else line):
                found.add((command, flag))
    return found


def test_every_flag_the_readme_names_exists():
    import argparse

    from glidermpc.cli import build_parser

    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    missing = []
    for command, flag in sorted(_readme_flags()):
        sp = sub.choices.get(command)
        if sp is not None and not any(flag in a.option_strings for a in sp._actions):
            missing.append(f"{command} {flag}")
    assert not missing, missing


def test_accuracy_and_multistart_reach_solve_pullup(monkeypatch, capsys):
    import glidermpc.glider.pullup as pullup

    seen = {}

    class Stop(Exception):
        pass

    def capture(problem, strategy="auto", guess=None, solver="osqp", transcription=None, settings=None,
                fly_out=True, progress=None, accuracy=None):
        seen.update(strategy=strategy, accuracy=accuracy)
        raise Stop("captured")

    monkeypatch.setattr(pullup, "solve_pullup", capture)
    assert main(["pullup", "--accuracy", "1e-3", "--multistart"]) == 1      # Stop: a failure of the work
    assert seen == {"strategy": "multistart", "accuracy": 1e-3}

    def old(problem, strategy="auto", guess=None, solver="osqp", transcription=None, settings=None,
            fly_out=True, progress=None):
        raise AssertionError("solved")

    monkeypatch.setattr(pullup, "solve_pullup", old)
    capsys.readouterr()
    assert main(["pullup", "--accuracy", "1e-3"]) == 2
    assert "accuracy" in capsys.readouterr().err


def test_an_interrupted_solve_exits_130_and_writes_nothing(tmp_path, monkeypatch, capsys):
    import glidermpc.glider.pullup as pullup

    class Interrupted:
        status = "interrupted"
        message = "interrupted: the user pressed Ctrl-C"

    monkeypatch.setattr(pullup, "solve_pullup", lambda *a, **k: Interrupted())
    j = tmp_path / "p.json"
    assert main(["pullup", "--json", str(j)]) == 130
    assert not j.exists() and "interrupted" in capsys.readouterr().err


def test_vehicle_flag_changes_the_glide_and_a_bad_one_is_refused(tmp_path, capsys):
    """--vehicle slocum-ammonite (calibrated on a real flight) glides far steeper than the report's vehicle."""
    out = {}
    for vehicle in ("report", "slocum-ammonite"):
        j = tmp_path / f"{vehicle}.json"
        assert main(["steady", "--vehicle", vehicle, "--v", "0.35", "--alpha-deg", "3", "--json", str(j)]) == 0
        out[vehicle] = json.loads(j.read_text())["glides"][0]["gamma_deg"]
    assert out["slocum-ammonite"] < out["report"] - 0.5       # a real Slocum's worse L/D: a steeper dive
    assert main(["steady", "--vehicle", "no-such-vehicle"]) == 2
    assert "no-such-vehicle" in capsys.readouterr().err


def test_simulate_vehicle_flag_replaces_the_scenario_vehicle(capsys):
    """--vehicle on simulate replaces the scenario's [vehicle] table (slocum-shallow names the
    calibrated preset with its own Zcm: the replacement keeps the preset's), and a bad one is
    refused in one line with exit 2."""
    from sim.scenario import load_scenario

    calibrated = load_scenario("slocum-shallow", vehicle="slocum-ammonite").vehicle
    assert calibrated == load_scenario("slocum-shallow").vehicle.replace(Zcm=calibrated.Zcm)
    assert main(["simulate", "--vehicle", "no-such-vehicle", "--controller", "open-loop"]) == 2
    assert "no-such-vehicle" in capsys.readouterr().err


@pytest.mark.parametrize("argv", [["pullup"], ["pullup", "--pump-max-ccps", "40"],
                                  ["pullup", "--pump-max-ccps", "40", "--strategy", "straight"],
                                  ["pullup", "--pump-max-ccps", "40", "--fixed-pump"],
                                  ["pullup", "--pump-max-ccps", "40", "--model", "rigid-body"],
                                  ["pullup", "--multistart"], ["pullup", "--model", "rigid-body", "--multistart"],
                                  ["pullup", "--pump-max-ccps", "40", "--strategy", "pump-arcs"]])
def test_the_cli_and_the_library_agree_on_which_pullups_run_several_starts(argv):
    # the CLI decides on the flags before numpy loads; solve_pullup on the problem they pose
    from glidermpc.cli import _one_shot, _parser
    from glidermpc.commands._args import problem_from_args
    from glidermpc.commands.pullup import _strategy
    from glidermpc.glider.pullup import _keeps_the_cheapest

    from glidermpc.glider.start_rule import SCANNING_STRATEGIES

    args = _parser(argv).parse_args(argv)
    problem = problem_from_args(args)
    strategy = _strategy(args, args.model == "rigid-body")
    several = _keeps_the_cheapest(problem, strategy) or strategy in SCANNING_STRATEGIES
    assert _one_shot(args) is not several


@pytest.mark.parametrize("flags", [["--tf", "30"], ["--tf", "34.9"], ["--tf", "35"], ["--tf", "60"],
                                   ["--tf", "30", "--xcm-rate-max-mmps", "0.69"], ["--tf", "30", "--free-pump"]])
def test_the_cli_and_the_library_agree_on_which_pullups_walk_tf_down(flags):
    # a walk down is one solve a step: the CLI takes the compiled engine for it (30 s: 1.8 s
    # against 6.1 s on numpy and OSQP), deciding before numpy loads
    from glidermpc.cli import _one_shot, _parser
    from glidermpc.commands._args import problem_from_args
    from glidermpc.glider.pullup import RIGID_STRATEGIES, _start_names, anchor_tf

    argv = ["pullup", "--model", "rigid-body", *flags]
    args = _parser(argv).parse_args(argv)
    problem = problem_from_args(args)
    walks = _start_names(problem, "auto", RIGID_STRATEGIES)[0] == "continuation" and anchor_tf(problem) > problem.tf
    assert _one_shot(args) is not walks
    assert walks == (flags == ["--tf", "30"] or flags == ["--tf", "34.9"])


def test_a_pump_bounded_point_mass_pullup_runs_the_compiled_engine():
    # its default runs four starts: numba's start-up pays back (40 cc/s, tf 90 s: 3.0 s, 11.1 s
    # on numpy alone); one start stays on numpy
    from glidermpc.cli import _one_shot, _parser

    def one_shot(argv):
        return _one_shot(_parser(argv).parse_args(argv))

    assert one_shot(["pullup"]) and one_shot(["pullup", "--pump-max-ccps", "40", "--strategy", "straight"])
    assert not one_shot(["pullup", "--pump-max-ccps", "40"])
    assert one_shot(["pullup", "--pump-max-ccps", "40", "--model", "rigid-body"])


def test_the_multistart_help_states_the_trial_budget_and_margin_the_library_uses(capsys):
    # the CLI's help is written before numpy loads, so its figures are plain text: they must be
    # the library's own
    from glidermpc.cli import main
    from glidermpc.glider.pullup import HELD_START_MARGIN, MULTISTART_TRIAL_ITERATIONS

    assert main(["pullup", "--help"]) == 0
    text = " ".join(capsys.readouterr().out.split())
    assert f"each start gets {MULTISTART_TRIAL_ITERATIONS} iterations" in text
    assert f"within {HELD_START_MARGIN:.0%}".replace("%", " %") in text
