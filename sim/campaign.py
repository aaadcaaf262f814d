"""Campaigns: one scenario flown over many seeds by one or several controllers, summarised.

The offline schedule is solved once and shared; every seed gets a fresh controller (they keep
state from cycle to cycle) and its own world (ocean and sensors drawn from the seed). Seeds are
the same for every controller, so the comparison is paired.
"""
from __future__ import annotations

import math
import sys
import time

import numpy as np

from .closed_loop import run_closed_loop
from .controllers import CONTROLLERS, make_controller

__all__ = ["run_campaign", "summarise", "format_summary", "ROW_COLUMNS", "flat_row", "error_row", "run_one",
           "write_part", "finished_runs", "load_table",
           "run_batch", "wilson_interval", "mcnemar_exact", "summarise_table",
           "format_table_summary", "campaign_figures"]


def _pct(values, q):
    a = np.asarray([v for v in values if v is not None and math.isfinite(v)], float)
    return float(np.percentile(a, q)) if a.size else math.nan


def summarise(runs: list) -> dict:
    """Rates and spreads over a list of per-seed metrics (:func:`sim.metrics.evaluate`).

    Parameters
    ----------
    runs : list of dict
        Metrics of each seed.

    Returns
    -------
    dict
        ``n``, ``success_rate``, ``climb_rate``, ``within_margin_rate``, ``max_abs_alpha_deg``
        and ``abs_terminal_error`` (median, p95, max), ``fallbacks`` (total),
        ``mpc_step_time_s`` pooled over seeds (median of medians, p95 of p95s, max),
        ``pump_energy_j`` (median), ``failed_seeds``.
    """
    n = len(runs)
    if n == 0:
        return {"n": 0}
    ok = [r["success"] for r in runs]
    within = [r["time_beyond_margin_s"] <= 0.0 and math.isfinite(r["max_abs_alpha_deg"]) for r in runs]
    out = {"n": n, "success_rate": float(np.mean(ok)), "climb_rate": float(np.mean([r["climb_reached"] for r in runs])),
           "within_margin_rate": float(np.mean(within)),
           "max_abs_alpha_deg": {"median": _pct([r["max_abs_alpha_deg"] for r in runs], 50),
                                 "max": _pct([r["max_abs_alpha_deg"] for r in runs], 100)},
           "abs_terminal_error": {}, "fallbacks": int(sum(r["fallbacks"] for r in runs)),
           "pump_energy_j": {"median": _pct([r["pump_energy_j"] for r in runs], 50)},
           "failed_seeds": [r["seed"] for r in runs if not r["success"]]}
    for key in runs[0]["terminal_error"]:
        vals = [abs(r["terminal_error"][key]) for r in runs]
        out["abs_terminal_error"][key] = {"median": _pct(vals, 50), "p95": _pct(vals, 95), "max": _pct(vals, 100)}
    st = [r["mpc_step_time_s"] for r in runs if r.get("mpc_step_time_s")]
    out["mpc_step_time_s"] = ({"median": _pct([s["median"] for s in st], 50), "p95": _pct([s["p95"] for s in st], 95),
                               "max": _pct([s["max"] for s in st], 100)} if st else None)
    reasons = {}
    for r in runs:
        for d in r["diagnosis"]:
            key = d.split(" on ")[0] if " on " in d else d
            reasons[key] = reasons.get(key, 0) + 1
    out["diagnosis_counts"] = reasons
    return out


def _default_progress(i, total, name, seed, metrics, elapsed):
    mark = "ok" if metrics["success"] else "FAIL"
    print(f"[{i:>4}/{total}] {name:<10} seed {seed:<5} {mark:<4} peak |alpha| {metrics['max_abs_alpha_deg']:5.2f} deg  "
          f"({elapsed:6.1f} s)", file=sys.stderr, flush=True)


def run_campaign(scenario, controllers=CONTROLLERS, seeds=range(20), schedule=None, problem=None,
                 mpc_settings=None, progress=True, keep_results: bool = False, **loop_options) -> dict:
    """Fly ``scenario`` with each controller over each seed.

    Parameters
    ----------
    scenario : Scenario
        The scenario.
    controllers : sequence of str or str
        Names from :data:`sim.controllers.CONTROLLERS` (one name is accepted too).
    seeds : iterable of int
        World seeds.
    schedule : Result, optional
        The offline optimum; solved once with :func:`sim.planning.offline_schedule` if a
        controller needs it.
    problem : OptimalControlProblem, optional
        The MPC's problem; default :func:`sim.planning.offline_problem`.
    mpc_settings : MPCSettings, optional
        Passed to the MPC.
    progress : bool or callable
        True prints one line per run to stderr; a callable gets
        ``(i, total, controller, seed, metrics, elapsed_s)``; False is silent.
    keep_results : bool
        Keep every :class:`~sim.closed_loop.ClosedLoopResult` (memory!).
    **loop_options
        Passed to :func:`sim.closed_loop.run_closed_loop` (``estimator``, ``calm``...).

    Returns
    -------
    dict
        ``scenario``, ``seeds``, ``controllers``, ``per_run`` (name -> list of metrics),
        ``summary`` (name -> :func:`summarise`), ``schedule_status``, ``wall_time_s`` and,
        with ``keep_results``, ``results``.
    """
    names = (controllers,) if isinstance(controllers, str) else tuple(controllers)
    for n in names:
        if n not in CONTROLLERS:
            raise ValueError(f"controllers must be names from {CONTROLLERS}, got {n!r}")
    seeds = [int(s) for s in seeds]
    if not seeds:
        raise ValueError("seeds must not be empty")
    report = _default_progress if progress is True else (progress or None)
    needs_plan = any(n != "slocum-pd" for n in names)
    if needs_plan and (schedule is None or problem is None):
        from .planning import offline_problem, offline_schedule

        problem = offline_problem(scenario) if problem is None else problem
        if schedule is None:
            schedule = offline_schedule(scenario, problem=problem)
    per_run = {n: [] for n in names}
    results = {n: [] for n in names} if keep_results else None
    total = len(names) * len(seeds)
    t0 = time.perf_counter()
    i = 0
    for seed in seeds:
        for n in names:
            ctrl = make_controller(n, scenario, schedule=schedule, problem=problem, mpc_settings=mpc_settings)
            res = run_closed_loop(scenario, ctrl, seed=seed, reference=schedule, **loop_options)
            m = res.metrics()
            per_run[n].append(m)
            if keep_results:
                results[n].append(res)
            i += 1
            if report is not None:
                report(i, total, n, seed, m, time.perf_counter() - t0)
    out = {"scenario": scenario.name, "seeds": seeds, "controllers": list(names), "per_run": per_run,
           "summary": {n: summarise(per_run[n]) for n in names},
           "schedule_status": getattr(schedule, "status", None), "wall_time_s": time.perf_counter() - t0}
    if keep_results:
        out["results"] = results
    return out


def format_summary(campaign: dict) -> str:
    """A text table of a campaign's summaries, one row per controller.

    Parameters
    ----------
    campaign : dict
        From :func:`run_campaign`.
    """
    head = (f"{'controller':<10} {'n':>4} {'success':>8} {'climb':>7} {'in margin':>9} {'peak|a| max':>11} "
            f"{'|dV| p95':>9} {'|dth| p95':>9} {'|da| p95':>9} {'|dW| p95':>9} {'fallbacks':>9} {'MPC med ms':>10}")
    lines = [f"scenario {campaign['scenario']}, seeds {campaign['seeds'][0]}..{campaign['seeds'][-1]} "
             f"({len(campaign['seeds'])}), offline plan {campaign['schedule_status']}", head]
    for n, s in campaign["summary"].items():
        te = s["abs_terminal_error"]
        st = s["mpc_step_time_s"]
        lines.append(f"{n:<10} {s['n']:>4} {100 * s['success_rate']:>7.0f}% {100 * s['climb_rate']:>6.0f}% "
                     f"{100 * s['within_margin_rate']:>8.0f}% {s['max_abs_alpha_deg']['max']:>11.2f} "
                     f"{te['V_mps']['p95']:>9.4f} {te['theta_deg']['p95']:>9.3f} {te['alpha_deg']['p95']:>9.3f} "
                     f"{te['W_N']['p95']:>9.4f} {s['fallbacks']:>9} "
                     f"{(st['median'] * 1e3 if st else float('nan')):>10.2f}")
    return "\n".join(lines)


# -- campaigns on disk (glidermpc campaign): one run, one row, one part file ---------------------

#: Row columns every run writes, in this order (units in the names; see :func:`flat_row`).
ROW_COLUMNS = (
    "seed", "controller", "success", "climb_reached", "error", "reasons",
    "max_abs_alpha_deg", "time_beyond_margin_s", "pilot_theta_error_deg", "pilot_bladder_error_cc",
    "terminal_V_error_mps", "terminal_theta_error_deg", "terminal_alpha_error_deg", "terminal_W_error_N",
    "depth_overshoot_m", "pump_volume_cc", "pump_energy_J", "fallbacks", "max_violation",
    "mpc_step_median_s", "mpc_step_p95_s", "mpc_step_max_s", "run_wall_s", "run_cpu_s", "flight_s", "ekf_b_W_N",
    "ekf_b_X_mm",
    "traceback",
)


def flat_row(metrics: dict, seed: int, controller: str, wall_s: float, biases=None, cpu_s: float = math.nan) -> dict:
    """One table row of a run's metrics (:func:`sim.metrics.evaluate`), units in the column names.

    Parameters
    ----------
    metrics : dict
        The run's metrics (:meth:`Result.metrics`).
    seed : int
        The run's seed.
    controller : str
        The controller's name.
    wall_s : float
        Wall-clock time of the run [s].
    biases : dict, optional
        The filter's last ``b_W`` [N] and ``b_X`` [m]; None: NaN columns.
    cpu_s : float
        CPU time of the run's process over the run [s] (on a shared machine the steadier measure
        of what a run costs; NaN: not measured).
    """
    te, pe = metrics["terminal_error"], metrics["pilot_error"]
    st = metrics.get("mpc_step_time_s") or {}
    row = {"seed": int(seed), "controller": controller, "success": bool(metrics["success"]),
           "climb_reached": bool(metrics["climb_reached"]), "error": metrics.get("error") or "",
           "reasons": "; ".join(metrics["reasons"]),
           "max_abs_alpha_deg": metrics["max_abs_alpha_deg"], "time_beyond_margin_s": metrics["time_beyond_margin_s"],
           "pilot_theta_error_deg": pe["theta_deg"], "pilot_bladder_error_cc": pe["bladder_cc"],
           "terminal_V_error_mps": te["V_mps"], "terminal_theta_error_deg": te["theta_deg"],
           "terminal_alpha_error_deg": te["alpha_deg"], "terminal_W_error_N": te["W_N"],
           "depth_overshoot_m": metrics["depth_overshoot_m"], "pump_volume_cc": metrics["pump_volume_cc"],
           "pump_energy_J": metrics["pump_energy_j"], "fallbacks": int(metrics["fallbacks"]),
           "max_violation": metrics.get("max_violation") if metrics.get("max_violation") is not None else math.nan,
           "mpc_step_median_s": st.get("median", math.nan), "mpc_step_p95_s": st.get("p95", math.nan),
           "mpc_step_max_s": st.get("max", math.nan), "run_wall_s": float(wall_s), "run_cpu_s": float(cpu_s),
           "flight_s": metrics["cycles"] * metrics["cycle_s"],
           "ekf_b_W_N": biases["b_W"] if biases else math.nan,
           "ekf_b_X_mm": biases["b_X"] * 1e3 if biases else math.nan, "traceback": ""}
    row.update(metrics.get("uncertainty") or {})
    return row


def error_row(seed: int, controller: str, exc: BaseException, wall_s: float) -> dict:
    """The row of a run that raised: not a success, the exception and its traceback recorded.

    Parameters
    ----------
    seed : int
        The run's seed.
    controller : str
        The controller's name.
    exc : BaseException
        What the run raised.
    wall_s : float
        Wall-clock time until it raised [s].
    """
    import traceback

    row = {c: math.nan for c in ROW_COLUMNS}
    row.update(seed=int(seed), controller=controller, success=False, climb_reached=False,
               error=f"{type(exc).__name__}: {exc}", reasons="the run raised", fallbacks=0, run_wall_s=float(wall_s),
               traceback="".join(traceback.format_exception(type(exc), exc, exc.__traceback__)))
    return row


def part_path(out_dir, controller: str, seed: int):
    from pathlib import Path

    return Path(out_dir) / "runs" / f"{controller}-{int(seed)}.csv"


def write_part(out_dir, row: dict) -> None:
    """Write one run's row as its own small CSV, atomically (temp file + os.replace).

    Parameters
    ----------
    out_dir : str or PathLike
        The campaign folder (the part goes to ``runs/<controller>-<seed>.csv`` in it).
    row : dict
        The row (:func:`flat_row` or :func:`error_row`).
    """
    import csv
    import io

    from glidermpc.files import atomic_write_text

    cols = list(ROW_COLUMNS) + sorted(k for k in row if k not in ROW_COLUMNS)
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=cols, extrasaction="ignore")
    w.writeheader()
    w.writerow({k: row.get(k, "") for k in cols})
    target = part_path(out_dir, row["controller"], row["seed"])
    target.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(target, buf.getvalue())


def finished_runs(out_dir) -> set:
    """``(controller, seed)`` of every run with a part file in ``out_dir``."""
    from pathlib import Path

    done = set()
    d = Path(out_dir) / "runs"
    if d.is_dir():
        for p in d.glob("*.csv"):
            name, _, seed = p.stem.rpartition("-")
            if name and seed.isdigit():
                done.add((name, int(seed)))
    return done


def load_table(out_dir):
    """Every part file of ``out_dir`` merged into one pandas DataFrame, sorted by controller and seed.

    The parts are read as text and parsed by pandas once (a thousand parts in a fraction of a
    second, not one ``read_csv`` each); a column some parts lack (the uncertainty draw's, an
    error row's) is NaN in them, as a concatenation of the parts would have it.
    """
    import csv
    import io

    import pandas as pd
    from pathlib import Path

    files = sorted((Path(out_dir) / "runs").glob("*.csv"))
    if not files:
        return pd.DataFrame(columns=list(ROW_COLUMNS))
    header, rows = {}, []
    for f in files:
        with open(f, newline="") as fh:
            part = list(csv.reader(fh))
        if not part:
            continue
        cols = part[0]
        for c in cols:
            header.setdefault(c, len(header))
        rows.extend(dict(zip(cols, r)) for r in part[1:])
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(header), restval="")
    w.writeheader()
    w.writerows(rows)
    buf.seek(0)
    df = pd.read_csv(buf, keep_default_na=True)
    df["success"] = df["success"].astype(str).str.lower().isin(("true", "1"))
    df["error"] = df["error"].astype(object).fillna("")
    return df.sort_values(["controller", "seed"]).reset_index(drop=True)


def run_one(scenario, controller: str, seed: int, schedule=None, problem=None, out_dir=None, og1: bool = False,
            **loop_options) -> dict:
    """Fly one seed with one controller and return (and, with ``out_dir``, write) its row.

    An exception anywhere in the run is recorded in the row with its traceback; it never
    propagates (but KeyboardInterrupt does).

    Parameters
    ----------
    scenario : Scenario
        The scenario flown.
    controller : str
        Controller name (:data:`sim.controllers.CONTROLLERS`).
    seed : int
        World seed (ocean, sensors, uncertainty draw).
    schedule : Result, optional
        The offline schedule (see :func:`sim.controllers.make_controller`).
    problem : OptimalControlProblem, optional
        The MPC's problem (see :func:`sim.controllers.make_controller`).
    out_dir : str or PathLike, optional
        Campaign folder to write the row's part file to; None: nothing written.
    og1 : bool
        Also write the run as an OG1 NetCDF file to ``<out_dir>/og1`` (needs ``out_dir``).
    **loop_options
        Passed to :func:`sim.closed_loop.run_closed_loop`.
    """
    t0, c0 = time.perf_counter(), time.process_time()
    try:
        ctrl = make_controller(controller, scenario, schedule=schedule, problem=problem)
        res = run_closed_loop(scenario, ctrl, seed=seed, reference=schedule, **loop_options)
        m = res.metrics()
        row = flat_row(m, seed, controller, time.perf_counter() - t0, res.ekf_biases[-1] if res.ekf_biases else None,
                       cpu_s=time.process_time() - c0)
        if og1 and out_dir is not None:
            from pathlib import Path

            from .og1_export import write_result_og1

            (Path(out_dir) / "og1").mkdir(parents=True, exist_ok=True)
            write_result_og1(res, Path(out_dir) / "og1" / f"{controller}-{int(seed)}.nc", scenario)
    except Exception as exc:                          # noqa: BLE001 - recorded in the row
        row = error_row(seed, controller, exc, time.perf_counter() - t0)
    if out_dir is not None:
        write_part(out_dir, row)
    return row


def run_batch(scenario, jobs, schedule=None, problem=None, out_dir=None, og1: bool = False,
              **loop_options) -> list:
    """:func:`run_one` for each ``(controller, seed)`` of ``jobs`` in turn; their rows, in order.

    One task of a campaign: a handful of runs per task keeps the scheduler's per-task cost (and
    its share of the two cores) small, while each run's row is still written the moment the run
    ends.

    Parameters
    ----------
    scenario : Scenario
        The scenario flown.
    jobs : sequence of (str, int)
        ``(controller, seed)`` pairs.
    schedule, problem, out_dir, og1, **loop_options
        As for :func:`run_one`.
    """
    return [run_one(scenario, c, int(s), schedule, problem, out_dir, og1, **loop_options) for c, s in jobs]


# -- statistics -------------------------------------------------------------------------------------

def wilson_interval(k: int, n: int, z: float = 1.959963984540054) -> tuple:
    """Wilson score interval of a proportion k/n (95 % by default); NaNs for n = 0.

    Parameters
    ----------
    k : int
        Successes.
    n : int
        Trials.
    z : float
        Standard-normal quantile of the confidence level (1.96: 95 %).
    """
    if n == 0:
        return (math.nan, math.nan)
    p = k / n
    den = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return (max(0.0, centre - half), min(1.0, centre + half))


def mcnemar_exact(b: int, c: int) -> float:
    """Two-sided exact McNemar p-value from the discordant counts b (A ok, B not) and c (B ok, A not)."""
    from scipy.stats import binomtest

    n = b + c
    return 1.0 if n == 0 else float(binomtest(min(b, c), n, 0.5).pvalue)


def _num(s):
    import pandas as pd

    return pd.to_numeric(s, errors="coerce")


def summarise_table(df, scenario_name: str = "") -> dict:
    """The campaign's summary: rates with Wilson intervals, paired comparisons, spreads (JSON-ready).

    Parameters
    ----------
    df : pandas.DataFrame
        The campaign's rows (:func:`load_table`).
    scenario_name : str
        The scenario's name, recorded in the summary.
    """
    import numpy as np

    out = {"scenario": scenario_name, "runs": int(len(df)), "controllers": {}, "paired": []}

    def spread(v):
        v = np.asarray(_num(v), float)
        v = v[np.isfinite(v)]
        if v.size == 0:
            return None
        return {"median": float(np.median(v)), "p95": float(np.percentile(v, 95)), "max": float(v.max())}

    names = sorted(df["controller"].unique()) if len(df) else []
    for n in names:
        d = df[df["controller"] == n]
        k, m = int(d["success"].sum()), int(len(d))
        lo, hi = wilson_interval(k, m)
        out["controllers"][n] = {
            "n": m, "successes": k, "success_rate": k / m if m else math.nan, "wilson95": [lo, hi],
            "errors": int((d["error"].astype(str) != "").sum()),
            "failed_seeds": [int(s) for s in d.loc[~d["success"], "seed"]][:50],
            "max_abs_alpha_deg": spread(d["max_abs_alpha_deg"]),
            "abs_pilot_theta_error_deg": spread(np.abs(_num(d["pilot_theta_error_deg"]))),
            "abs_pilot_bladder_error_cc": spread(np.abs(_num(d["pilot_bladder_error_cc"]))),
            "abs_terminal_V_error_mps": spread(np.abs(_num(d["terminal_V_error_mps"]))),
            "abs_terminal_W_error_N": spread(np.abs(_num(d["terminal_W_error_N"]))),
            "depth_overshoot_m": spread(d["depth_overshoot_m"]),
            "pump_volume_cc": spread(d["pump_volume_cc"]), "pump_energy_J": spread(d["pump_energy_J"]),
            "mpc_step_s": ({"median": spread(d["mpc_step_median_s"])["median"],
                            "p95": spread(d["mpc_step_p95_s"])["p95"], "max": spread(d["mpc_step_max_s"])["max"]}
                           if spread(d["mpc_step_median_s"]) else None),
            "run_wall_s": spread(d["run_wall_s"]),
            "run_cpu_s": spread(d["run_cpu_s"]) if "run_cpu_s" in d else None,
        }
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            da = df[df["controller"] == a].set_index("seed")
            db = df[df["controller"] == b].set_index("seed")
            seeds = da.index.intersection(db.index)
            if len(seeds) == 0:
                continue
            sa, sb = da.loc[seeds, "success"].astype(bool), db.loc[seeds, "success"].astype(bool)
            n_ab, n_ba = int((sa & ~sb).sum()), int((~sa & sb).sum())
            ea = np.abs(_num(da.loc[seeds, "pilot_theta_error_deg"])) / 1.0
            eb = np.abs(_num(db.loc[seeds, "pilot_theta_error_deg"]))
            diff = np.asarray(ea - eb, float)
            diff = diff[np.isfinite(diff)]
            p_w = math.nan
            if diff.size and np.any(diff != 0):
                from scipy.stats import wilcoxon

                p_w = float(wilcoxon(diff).pvalue)
            out["paired"].append({
                "a": a, "b": b, "seeds": int(len(seeds)), "a_only_success": n_ab, "b_only_success": n_ba,
                "mcnemar_p": mcnemar_exact(n_ab, n_ba),
                "abs_pilot_theta_error_deg_median_difference": float(np.median(diff)) if diff.size else math.nan,
                "a_smaller_theta_error": int(np.sum(diff < 0)), "b_smaller_theta_error": int(np.sum(diff > 0)),
                "wilcoxon_p": p_w})
    return out


def format_table_summary(summary: dict) -> str:
    """The summary as text (what ``glidermpc campaign`` prints)."""
    lines = [f"scenario {summary['scenario']}: {summary['runs']} runs"]
    lines.append(f"{'controller':<10} {'n':>5} {'success':>8} {'Wilson 95%':>15} {'errors':>6} {'peak|a| max':>11} "
                 f"{'|dth| p95':>9} {'|dVb| p95':>9} {'pump J med':>10} {'MPC ms med':>10}")
    for n, s in summary["controllers"].items():
        lo, hi = s["wilson95"]
        st = s["mpc_step_s"]
        pa = s["max_abs_alpha_deg"]["max"] if s["max_abs_alpha_deg"] else math.nan
        th = s["abs_pilot_theta_error_deg"]["p95"] if s["abs_pilot_theta_error_deg"] else math.nan
        vb = s["abs_pilot_bladder_error_cc"]["p95"] if s["abs_pilot_bladder_error_cc"] else math.nan
        pj = s["pump_energy_J"]["median"] if s["pump_energy_J"] else math.nan
        lines.append(f"{n:<10} {s['n']:>5} {100 * s['success_rate']:>7.1f}% {100 * lo:>6.1f}-{100 * hi:<6.1f}% "
                     f"{s['errors']:>6} {pa:>11.2f} {th:>9.2f} {vb:>9.2f} {pj:>10.1f} "
                     f"{(st['median'] * 1e3 if st else math.nan):>10.1f}")
    for p in summary["paired"]:
        lines.append(f"paired {p['a']} vs {p['b']} ({p['seeds']} seeds): only {p['a']} succeeded {p['a_only_success']}, "
                     f"only {p['b']} {p['b_only_success']}, McNemar p = {p['mcnemar_p']:.3g}; |pitch error| smaller "
                     f"{p['a_smaller_theta_error']} vs {p['b_smaller_theta_error']} (Wilcoxon p = {p['wilcoxon_p']:.3g})")
    return "\n".join(lines)


def campaign_figures(df, out_dir) -> list:
    """Success against the size of the uncertainty, and the distributions of the terminal errors.

    Parameters
    ----------
    df : pandas.DataFrame
        The campaign's rows (:func:`load_table`).
    out_dir : str or PathLike
        Folder the PNG figures are written to.

    Returns
    -------
    list of Path
        The figures written.
    """
    from pathlib import Path

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from glidermpc.files import atomic_save_figure

    out = []
    names = sorted(df["controller"].unique())
    if "unc_size" in df.columns and np.isfinite(_num(df["unc_size"])).any() and _num(df["unc_size"]).max() > 0:
        fig, ax = plt.subplots(figsize=(6, 4))
        size = _num(df["unc_size"])
        edges = np.linspace(0, max(1e-9, float(size.max())), 7)
        for n in names:
            d = df[df["controller"] == n]
            s = _num(d["unc_size"])
            mids, rates = [], []
            for lo, hi in zip(edges[:-1], edges[1:]):
                sel = (s >= lo) & (s <= hi)
                if sel.sum():
                    mids.append(0.5 * (lo + hi))
                    rates.append(100 * d.loc[sel, "success"].mean())
            ax.plot(mids, rates, "o-", label=n)
        ax.set_xlabel("size of the uncertainty draw (RMS of |draw - centre| / half-range)")
        ax.set_ylabel("success [%]")
        ax.set_ylim(-2, 102)
        ax.grid(alpha=0.3)
        ax.legend()
        p = Path(out_dir) / "success_vs_uncertainty.png"
        atomic_save_figure(fig, p)
        plt.close(fig)
        out.append(p)
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.6))
    for ax, col, lab in zip(axes, ("pilot_theta_error_deg", "pilot_bladder_error_cc", "max_abs_alpha_deg"),
                            ("pitch vs commanded climb [deg]", "bladder vs commanded [cc]", "peak |alpha| [deg]")):
        for n in names:
            v = np.asarray(_num(df.loc[df["controller"] == n, col]), float)
            v = v[np.isfinite(v)]
            if v.size:
                ax.hist(v, bins=30, alpha=0.5, label=n)
        ax.set_xlabel(lab)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("runs")
    axes[0].legend()
    p = Path(out_dir) / "terminal_errors.png"
    atomic_save_figure(fig, p)
    plt.close(fig)
    out.append(p)
    return out
