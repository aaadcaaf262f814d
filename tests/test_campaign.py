"""Campaigns on disk (sim.campaign, glidermpc campaign): rows per run, resume, statistics, CLI."""
import json
import math

import numpy as np
import pytest

from sim import campaign as camp
from sim.scenario import load_scenario


def test_run_one_writes_its_row_the_moment_it_ends(tmp_path):
    sc = load_scenario("slocum-shallow")
    row = camp.run_one(sc, "slocum-pd", 3, out_dir=tmp_path)
    p = camp.part_path(tmp_path, "slocum-pd", 3)
    assert p.exists() and not list(p.parent.glob("*.tmp*"))
    df = camp.load_table(tmp_path)
    assert len(df) == 1 and df.loc[0, "seed"] == 3 and df.loc[0, "controller"] == "slocum-pd"
    assert df.loc[0, "success"] == row["success"] and df["success"].dtype == bool
    for col in ("max_abs_alpha_deg", "pilot_theta_error_deg", "pilot_bladder_error_cc", "pump_energy_J",
                "terminal_V_error_mps", "run_wall_s"):
        assert col in df.columns
    assert camp.finished_runs(tmp_path) == {("slocum-pd", 3)}


def test_an_exception_is_recorded_with_its_traceback_and_never_raised(tmp_path):
    sc = load_scenario("slocum-shallow")
    row = camp.run_one(sc, "open-loop", 1, schedule=object(), problem=object(), out_dir=tmp_path)
    assert row["success"] is False and row["error"] and "Traceback" in row["traceback"]
    df = camp.load_table(tmp_path)
    assert "Traceback" in df.loc[0, "traceback"] and not df.loc[0, "success"]


def test_wilson_and_mcnemar_match_known_values():
    lo, hi = camp.wilson_interval(99, 100)
    assert lo == pytest.approx(0.9455, abs=2e-4) and hi == pytest.approx(0.9982, abs=2e-4)
    assert camp.wilson_interval(0, 10)[0] == 0.0
    assert camp.mcnemar_exact(0, 0) == 1.0
    assert camp.mcnemar_exact(0, 10) == pytest.approx(2 * 0.5 ** 10)
    assert camp.mcnemar_exact(3, 3) == 1.0


def test_summary_pairs_controllers_on_the_same_seeds():
    import pandas as pd

    rows = []
    for s in range(12):
        for c, ok, th in (("mpc", True, 0.5), ("open-loop", s < 2, 3.0)):
            rows.append({"seed": s, "controller": c, "success": ok, "error": "", "pilot_theta_error_deg": th,
                         "pilot_bladder_error_cc": 0.0, "max_abs_alpha_deg": 3.0, "terminal_V_error_mps": 0.0,
                         "terminal_W_error_N": 0.0, "depth_overshoot_m": 1.0, "pump_volume_cc": 300.0,
                         "pump_energy_J": 100.0, "mpc_step_median_s": 0.01 if c == "mpc" else math.nan,
                         "mpc_step_p95_s": 0.02 if c == "mpc" else math.nan,
                         "mpc_step_max_s": 0.03 if c == "mpc" else math.nan, "run_wall_s": 1.0})
    s = camp.summarise_table(pd.DataFrame(rows), "x")
    assert s["controllers"]["mpc"]["success_rate"] == 1.0 and s["controllers"]["open-loop"]["successes"] == 2
    (pair,) = s["paired"]
    assert pair["a"] == "mpc" and pair["a_only_success"] == 10 and pair["b_only_success"] == 0
    assert pair["mcnemar_p"] == pytest.approx(2 * 0.5 ** 10) and pair["a_smaller_theta_error"] == 12
    text = camp.format_table_summary(s)
    assert "McNemar" in text and "Wilson" in text
    json.dumps(s)


def test_load_table_merges_parts_with_different_columns_as_a_concatenation_would(tmp_path):
    import pandas as pd

    base = {c: "" for c in camp.ROW_COLUMNS}
    rows = [dict(base, seed=s, controller="mpc", success=True, climb_reached=True, max_abs_alpha_deg=3.0 + s,
                 pump_energy_J=90.0, fallbacks=0, run_wall_s=0.1)
            for s in range(3)]
    rows[1]["unc_size"] = 0.4                              # an uncertainty draw's column
    rows[2]["traceback"] = 'line one\nline "two", with a comma'
    err = camp.error_row(7, "open-loop", ValueError("bad"), 0.2)
    for r in rows + [err]:
        camp.write_part(tmp_path, r)
    df = camp.load_table(tmp_path)
    files = sorted((tmp_path / "runs").glob("*.csv"))
    ref = pd.concat([pd.read_csv(f, keep_default_na=True) for f in files], ignore_index=True)
    ref["success"] = ref["success"].astype(str).str.lower().isin(("true", "1"))
    ref["error"] = ref["error"].astype(object).fillna("")
    # the same table (the dtype of a text column may be str rather than object: one parse, not a concatenation)
    pd.testing.assert_frame_equal(df, ref.sort_values(["controller", "seed"]).reset_index(drop=True), check_dtype=False)
    assert df["success"].dtype == bool and df["max_abs_alpha_deg"].dtype == float
    assert df.loc[df["seed"] == 2, "traceback"].item() == 'line one\nline "two", with a comma'
    assert math.isnan(df.loc[df["seed"] == 0, "unc_size"].item()) and df["unc_size"].max() == 0.4
    assert not df.loc[df["seed"] == 7, "success"].item() and "bad" in df.loc[df["seed"] == 7, "error"].item()


def test_run_batch_writes_each_row_and_batches_balance_the_workers(tmp_path):
    from glidermpc.commands.campaign import batch_size

    sc = load_scenario("slocum-shallow")
    rows = camp.run_batch(sc, [("slocum-pd", 4), ("slocum-pd", 2)], out_dir=tmp_path, duration=8.0)
    assert [(r["controller"], r["seed"]) for r in rows] == [("slocum-pd", 4), ("slocum-pd", 2)]
    assert camp.finished_runs(tmp_path) == {("slocum-pd", 4), ("slocum-pd", 2)}
    assert all(r["flight_s"] == 8.0 for r in rows)
    assert all(0.0 < r["run_cpu_s"] and 0.0 < r["run_wall_s"] for r in rows)
    for n_jobs, workers in ((1, 2), (7, 2), (100, 2), (1000, 2), (3000, 16), (5, 512)):
        b = batch_size(n_jobs, workers)
        assert 1 <= b <= 8
        assert math.ceil(n_jobs / b) >= min(n_jobs, 4 * workers)     # every worker gets several tasks


def test_campaign_cli_rejects_bad_output_and_input_in_one_line(tmp_path, capsys):
    from glidermpc.cli import main

    f = tmp_path / "file"
    f.write_text("x")
    assert main(["campaign", "--seeds", "1", "--out", str(f)]) == 2
    assert main(["campaign", "--seeds", "1", "--scenario", "no-such", "--out", str(tmp_path / "a")]) == 2
    (tmp_path / "b" / "runs").mkdir(parents=True)
    (tmp_path / "b" / "runs" / "mpc-0.csv").write_text("seed\n0\n")
    assert main(["campaign", "--seeds", "1", "--out", str(tmp_path / "b")]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and "--resume" in err
    assert main(["campaign", "--seeds", "1", "--controllers", "mpc,pid", "--out", str(tmp_path / "c")]) == 2
    assert not (tmp_path / "c").exists()                # checked before any work


@pytest.mark.slow
def test_campaign_cli_on_dask_resumes_and_summarises(tmp_path, capsys):
    """Two seeds of slocum-pd on a one-worker LocalCluster, then --resume with a third."""
    from glidermpc.cli import main

    out = tmp_path / "c"
    code = main(["campaign", "--scenario", "slocum-shallow", "--controllers", "slocum-pd", "--seeds", "2",
                 "--workers", "1", "--out", str(out), "--og1", "--no-progress"])
    assert code in (0, 1)
    s = json.loads((out / "summary.json").read_text())
    assert s["controllers"]["slocum-pd"]["n"] == 2
    assert (out / "og1" / "slocum-pd-0.nc").exists() and (out / "terminal_errors.png").exists()
    before = (out / "runs" / "slocum-pd-0.csv").stat().st_mtime_ns
    code = main(["campaign", "--scenario", "slocum-shallow", "--controllers", "slocum-pd", "--seeds", "3",
                 "--workers", "1", "--out", str(out), "--resume", "--no-progress"])
    assert (out / "runs" / "slocum-pd-0.csv").stat().st_mtime_ns == before      # not flown again
    s = json.loads((out / "summary.json").read_text())
    assert s["controllers"]["slocum-pd"]["n"] == 3
    assert "slocum-pd" in capsys.readouterr().out


def test_a_campaign_without_its_extra_is_refused_before_any_work(tmp_path, monkeypatch, capsys):
    # without dask.distributed the campaign had solved its offline plan, then failed with a bare
    # ModuleNotFoundError; now one line names the module and the extra, and nothing is written
    import sys

    from glidermpc.cli import main

    monkeypatch.setitem(sys.modules, "dask.distributed", None)      # import then raises ImportError
    out = tmp_path / "c"
    assert main(["campaign", "--seeds", "1", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert "'dask.distributed'" in err and "pip install 'glidermpc[campaign]'" in err
    assert "\n" not in err and "Traceback" not in err and not out.exists()
