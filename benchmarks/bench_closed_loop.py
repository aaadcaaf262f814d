"""Benchmark the closed loop and the campaign on slocum-shallow: per-flight time, real-time factor, throughput.

    python benchmarks/bench_closed_loop.py [--flights K] [--scenario NAME] [--campaign-seeds N]
                                           [--workers W] [--no-campaign] [--numpy-plant] [--profile CTRL]
                                           [--json PATH]

In-process part: the scenario's offline plan is solved once (timed apart: it is not part of a
flight), then each controller (``mpc``, ``open-loop``) flies seeds 1..K of the scenario with
:func:`sim.closed_loop.run_closed_loop` and its metrics are evaluated, one flight after
another, after one warm-up flight (imports, numba's cache loads). Reported per controller: the
median wall and CPU (process) time of a flight including its metrics, the real-time factor
``duration / median wall``, and how much of a flight the controller's own ``step`` calls take
(the loop's recorded step times) against the rest (truth plant, sensors, EKF, recorder,
metrics). ``--numpy-plant`` also flies them with the numpy truth integration
(``sim.plant.Plant.compiled = False``) in the same run, for a before/after ratio under the same
load.

Campaign part: ``glidermpc campaign --scenario NAME --controllers mpc --seeds N --workers W
--out TMP --no-progress`` in a subprocess, the whole command timed (start-up, cluster, plan,
runs, summary, figures), and again with 2 seeds for the fixed cost; the 1000-seed time is
extrapolated from the two as ``T(2) + (T(N) - T(2)) (1000 - 2) / (N - 2)`` (or measured, with
``--campaign-seeds 1000``).

The machine may be shared: the load average is printed before and after, and ratios measured
in the same run (the real-time factor, numpy / compiled) are steadier than absolute times.
The scenario's version is quoted: the git commit that last changed its file and the file's
SHA-256.
"""
import argparse
import hashlib
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from _args import count

ROOT = Path(__file__).resolve().parents[1]


def load_average() -> str:
    try:
        return " ".join(f"{v:.2f}" for v in os.getloadavg()) + f" on {os.cpu_count()} CPUs"
    except OSError:
        return "unknown"


def scenario_version(name: str) -> dict:
    """The scenario file, the last commit that changed it and its SHA-256 (first 12 hex digits)."""
    from sim.scenario import load_scenario  # noqa: F401 - the package must import

    path = Path(name) if name.endswith(".toml") else ROOT / "sim" / "scenarios" / f"{name}.toml"
    out = {"file": str(path.relative_to(ROOT)) if path.is_relative_to(ROOT) else str(path)}
    try:
        out["sha256"] = hashlib.sha256(path.read_bytes()).hexdigest()[:12]
    except OSError:
        out["sha256"] = None
    try:
        out["commit"] = subprocess.run(["git", "log", "-1", "--format=%h %cs", "--", str(path)], cwd=ROOT,
                                       capture_output=True, text=True, check=True).stdout.strip() or None
        dirty = subprocess.run(["git", "status", "--porcelain", "--", str(path)], cwd=ROOT, capture_output=True,
                               text=True).stdout.strip()
        if dirty:
            out["commit"] += " (modified)"
    except (OSError, subprocess.CalledProcessError):
        out["commit"] = None
    return out


def fly(scenario, name, schedule, problem, seeds):
    """Fly ``seeds`` with controller ``name``; per flight: wall, CPU and controller-step times [s]."""
    from sim.closed_loop import run_closed_loop
    from sim.controllers import make_controller

    rows = []
    for seed in seeds:
        w0, c0 = time.perf_counter(), time.process_time()
        ctrl = make_controller(name, scenario, schedule=schedule, problem=problem)
        res = run_closed_loop(scenario, ctrl, seed=seed, reference=schedule)
        m = res.metrics()
        rows.append({"wall": time.perf_counter() - w0, "cpu": time.process_time() - c0,
                     "controller": float(sum(res.step_time_s)), "success": bool(m["success"]),
                     "error": res.error})
    return rows


def summarise(rows, duration):
    wall = statistics.median(r["wall"] for r in rows)
    cpu = statistics.median(r["cpu"] for r in rows)
    ctrl = statistics.median(r["controller"] for r in rows)
    return {"flights": len(rows), "median_wall_s": wall, "median_cpu_s": cpu, "real_time_factor": duration / wall,
            "real_time_factor_cpu": duration / cpu, "controller_median_s": ctrl,
            "rest_of_loop_median_s": statistics.median(r["wall"] - r["controller"] for r in rows),
            "successes": sum(r["success"] for r in rows), "errors": [r["error"] for r in rows if r["error"]]}


def closed_loop_part(args, out):
    import sim.plant
    from sim.planning import offline_problem, offline_schedule
    from sim.scenario import load_scenario

    sc = load_scenario(args.scenario)
    t0 = time.perf_counter()
    problem = offline_problem(sc)
    schedule = offline_schedule(sc, problem=problem)
    out["offline_plan_s"] = time.perf_counter() - t0
    out["offline_plan_status"] = str(schedule.status)
    duration = sc.run.cycle * int(np.ceil(sc.run.duration / sc.run.cycle - 1e-9))
    out["flight_s"] = duration
    print(f"offline plan {schedule.status} in {out['offline_plan_s']:.2f} s (not part of a flight); "
          f"a flight is {duration:g} s of manoeuvre time")
    seeds = list(range(1, args.flights + 1))
    variants = [("compiled plant", True)] + ([("numpy plant", False)] if args.numpy_plant else [])
    out["controllers"] = {}
    for name in ("mpc", "open-loop"):
        for label, compiled in variants:
            sim.plant.Plant.compiled = compiled
            fly(sc, name, schedule, problem, [0])                     # warm-up: imports, numba cache loads
            s = summarise(fly(sc, name, schedule, problem, seeds), duration)
            out["controllers"][f"{name} ({label})" if args.numpy_plant else name] = s
            print(f"{name:<10} {label:<15} median {1e3 * s['median_wall_s']:7.1f} ms wall, "
                  f"{1e3 * s['median_cpu_s']:7.1f} ms CPU per flight: {s['real_time_factor']:6.0f}x real time "
                  f"({s['real_time_factor_cpu']:.0f}x on CPU time); controller steps "
                  f"{1e3 * s['controller_median_s']:.1f} ms, the rest {1e3 * s['rest_of_loop_median_s']:.1f} ms; "
                  f"{s['successes']}/{s['flights']} succeeded")
        sim.plant.Plant.compiled = True
    if args.numpy_plant:
        for name in ("mpc", "open-loop"):
            a, b = out["controllers"][f"{name} (numpy plant)"], out["controllers"][f"{name} (compiled plant)"]
            print(f"{name}: numpy plant / compiled plant per flight = {a['median_wall_s'] / b['median_wall_s']:.2f} "
                  f"(wall), {a['median_cpu_s'] / b['median_cpu_s']:.2f} (CPU)")
    if args.profile:
        import cProfile
        import pstats

        pr = cProfile.Profile()
        pr.enable()
        fly(sc, args.profile, schedule, problem, seeds[:5])
        pr.disable()
        pstats.Stats(pr).sort_stats("tottime").print_stats(25)


def campaign(args, seeds):
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [sys.executable, "-m", "glidermpc", "campaign", "--scenario", args.scenario, "--controllers", "mpc",
               "--seeds", str(seeds), "--workers", str(args.workers), "--out", str(Path(tmp) / "c"), "--no-progress"]
        t0 = time.perf_counter()
        p = subprocess.run(cmd, capture_output=True, text=True)
        wall = time.perf_counter() - t0
        if p.returncode not in (0, 1):
            raise RuntimeError(f"{' '.join(cmd)} exited {p.returncode}:\n{p.stderr[-2000:]}")
        import csv

        with open(Path(tmp) / "c" / "runs.csv", newline="") as fh:
            table = list(csv.DictReader(fh))
        run_wall = sorted(float(r["run_wall_s"]) for r in table)
        run_cpu = [float(r["run_cpu_s"]) for r in table if r.get("run_cpu_s") not in (None, "")]
        return {"seeds": seeds, "wall_s": wall, "exit_code": p.returncode, "runs": len(table),
                "successes": sum(r["success"].lower() == "true" for r in table),
                "run_wall_median_s": run_wall[len(run_wall) // 2] if run_wall else None,
                "run_wall_sum_s": sum(run_wall), "run_cpu_sum_s": sum(run_cpu) if run_cpu else None,
                "run_cpu_median_s": sorted(run_cpu)[len(run_cpu) // 2] if run_cpu else None,
                "command": " ".join(cmd[1:]).replace(str(tmp), "TMP")}


def campaign_part(args, out):
    small = campaign(args, 2)
    big = campaign(args, args.campaign_seeds)
    n = args.campaign_seeds
    per_run = (big["wall_s"] - small["wall_s"]) / max(1, n - 2)
    t1000 = big["wall_s"] if n == 1000 else small["wall_s"] + per_run * (1000 - 2)
    out["campaign"] = {"small": small, "big": big, "per_run_s": per_run, "fixed_s": small["wall_s"] - 2 * per_run,
                       "t1000_s": t1000, "t1000_measured": n == 1000}
    print(f"campaign {small['command']}: {small['wall_s']:.1f} s (the fixed cost: start-up, cluster, plan, "
          f"summary, figures)")
    print(f"campaign {big['command']}: {big['wall_s']:.1f} s, {big['runs']} runs ({big['successes']} succeeded), "
          f"a run's median wall in its worker {big['run_wall_median_s']:.3f} s")
    print(f"throughput {1 / per_run:.2f} runs/s on {args.workers} workers; 1000 seeds "
          f"{'took' if n == 1000 else 'would take'} {t1000:.0f} s ({t1000 / 60:.1f} min; target 5 min)")
    if big["run_cpu_sum_s"]:
        # what the same campaign needs of W cores it has to itself: the runs' CPU time shared by the
        # workers, plus what is not runs (start-up, plan, summary), measured by the 2-seed campaign
        fixed = small["wall_s"] - small["run_wall_sum_s"] / args.workers
        cpu1000 = big["run_cpu_median_s"] * 1000
        proj = fixed + cpu1000 / args.workers
        out["campaign"].update(run_cpu_median_s=big["run_cpu_median_s"], fixed_not_runs_s=fixed,
                               t1000_on_free_cores_s=proj)
        print(f"a run's median CPU time {big['run_cpu_median_s']:.3f} s (wall in its worker "
              f"{big['run_wall_median_s']:.3f} s: the machine's load); on {args.workers} cores of its own 1000 "
              f"seeds would take about {fixed:.0f} s + 1000 x {big['run_cpu_median_s']:.3f} s / {args.workers} = "
              f"{proj:.0f} s ({proj / 60:.1f} min)")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenario", default="slocum-shallow")
    ap.add_argument("--flights", type=count(), default=10, help="flights per controller (seeds 1..K)")
    ap.add_argument("--campaign-seeds", type=int, default=200, help="seeds of the timed campaign (> 2)")
    ap.add_argument("--workers", type=count(), default=2)
    ap.add_argument("--no-campaign", action="store_true", help="skip the campaign part")
    ap.add_argument("--numpy-plant", action="store_true", help="also fly with the numpy truth integration")
    ap.add_argument("--profile", choices=("mpc", "open-loop"), help="cProfile five flights of this controller")
    ap.add_argument("--json", help="write the figures here")
    args = ap.parse_args()
    if args.campaign_seeds <= 2:
        ap.error("--campaign-seeds must be > 2")
    out = {"scenario": args.scenario, "version": scenario_version(args.scenario), "load_before": load_average()}
    v = out["version"]
    print(f"scenario {args.scenario}: {v['file']} at {v['commit']}, sha256 {v['sha256']}; load {out['load_before']}")
    closed_loop_part(args, out)
    if not args.no_campaign:
        campaign_part(args, out)
    out["load_after"] = load_average()
    print(f"load average after: {out['load_after']}")
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
