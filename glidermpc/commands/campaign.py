"""``glidermpc campaign``: many seeds, several controllers, on dask.distributed (uses ``sim``).

Each run's row is written to ``DIR/runs/<controller>-<seed>.csv`` the moment it ends (temp file
+ os.replace), so a killed campaign loses only the runs in flight and ``--resume`` finishes it.
The summary goes to stdout and ``DIR/summary.json``; the merged table to ``DIR/runs.csv``; the
figures to ``DIR/success_vs_uncertainty.png`` and ``DIR/terminal_errors.png``.

Exit codes: 0 every run succeeded; 1 some run failed its success test or raised; 2 bad input
(flags, scenario, output folder); 130 interrupted (every finished run is kept).
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
from pathlib import Path

from glidermpc.commands._args import count, flag_range, integer
from glidermpc.files import json_safe

__all__ = ["register", "run"]

CONTROLLER_CHOICES = ("mpc", "open-loop", "slocum-pd")


def _controllers(text):
    import argparse

    names = [n.strip() for n in str(text).split(",") if n.strip()]
    bad = [n for n in names if n not in CONTROLLER_CHOICES]
    if not names or bad or len(set(names)) != len(names):
        raise argparse.ArgumentTypeError(f"--controllers must be distinct names from {','.join(CONTROLLER_CHOICES)}, "
                                         f"comma-separated; got {text!r}")
    return tuple(names)


def register(sub):
    """Add the ``campaign`` parser to the argparse subparsers ``sub``."""
    p = sub.add_parser("campaign", help="fly a scenario over many seeds with several controllers (dask)")
    p.add_argument("--scenario", default="slocum-shallow", help="a shipped scenario name or a .toml file")
    p.add_argument("--controllers", type=_controllers, default=CONTROLLER_CHOICES,
                   help="comma-separated: mpc,open-loop,slocum-pd (default all three)")
    seeds = count("--seeds", 1, 100_000, why="a hundred thousand runs is days on one machine")
    p.add_argument("--seeds", type=seeds, required=True, help=f"number of seeds; {flag_range(seeds)}")
    p.add_argument("--first-seed", type=integer("--first-seed", 0), default=0, help="first seed (default 0)")
    g = p.add_mutually_exclusive_group()
    workers = count("--workers", 1, 512, why="processes of one machine")
    g.add_argument("--workers", type=workers, default=None,
                   help=f"processes of the local dask cluster (default: the CPU count); {flag_range(workers)}")
    g.add_argument("--scheduler", metavar="ADDRESS", type=_scheduler, default=None,
                   help="run on an existing dask scheduler: PROTOCOL://HOST:PORT or a scheduler file")
    p.add_argument("--out", metavar="DIR", required=True, help="output folder (runs/, summary.json, figures)")
    p.add_argument("--resume", action="store_true", help="finish a campaign in DIR, skipping finished runs")
    p.add_argument("--og1", action="store_true", help="also write each flight as OG1: DIR/og1/<controller>-<seed>.nc")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(run=run)


def _scheduler(text: str) -> str:
    """An argparse type: a dask scheduler address (``tcp://host:port``) or an existing scheduler file."""
    import re

    if re.fullmatch(r"(tcp|tls|inproc|ucx|ws|wss)://[^\s:/]+(:\d{1,5})?", text) or Path(text).is_file():
        return text
    raise argparse.ArgumentTypeError(f"--scheduler must be PROTOCOL://HOST:PORT (e.g. tcp://127.0.0.1:8786) "
                                     f"or an existing scheduler file, got {text!r}")


def _check_out(out: Path, resume: bool) -> None:
    """Output folder checks before any work: creatable, writable, not a finished campaign unless resumed."""
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {str(out)!r} exists and is not a folder")
    if out.is_dir() and (out / "runs").is_dir() and any((out / "runs").glob("*.csv")) and not resume:
        raise ValueError(f"--out {str(out)!r} already holds a campaign; pass --resume to finish it or choose "
                         "another folder")
    try:
        (out / "runs").mkdir(parents=True, exist_ok=True)
        probe = out / "runs" / ".write-test"
        probe.write_text("")
        probe.unlink()
    except OSError as exc:
        raise ValueError(f"--out {str(out)!r} is not writable: {exc.strerror or exc}") from None


def run(args) -> int:
    """Plan once, fly every (seed, controller) on dask, write rows as they end, summarise."""
    from sim.scenario import load_scenario

    from glidermpc.checks import require_extra

    require_extra("a campaign", "campaign", ("dask.distributed", "pandas"))
    out = Path(args.out)
    try:
        scenario = load_scenario(args.scenario)
    except FileNotFoundError as exc:
        raise ValueError(str(exc)) from None
    _check_out(out, args.resume)
    if args.og1:
        from glidermpc.glider.og1 import require_og1

        require_og1()
        (out / "og1").mkdir(exist_ok=True)

    from sim import campaign as camp

    seeds = list(range(args.first_seed, args.first_seed + args.seeds))
    todo = [(c, s) for s in seeds for c in args.controllers]
    done = camp.finished_runs(out) if args.resume else set()
    todo = [job for job in todo if job not in done]
    schedule = problem = None
    if any(c != "slocum-pd" for c in args.controllers) and todo:
        from sim.planning import offline_problem, offline_schedule

        # solved before the cluster starts, so that a command that stops while planning (Ctrl-C, an error)
        # has spawned no worker; overlapping the two would save about a second of the start-up
        problem = offline_problem(scenario)
        schedule = offline_schedule(scenario, problem=problem)
        print(f"offline plan  {schedule.status}: {schedule.message} ({schedule.solve_time_s:.1f} s)", flush=True)
    code = 0
    interrupted = False
    if todo:
        try:
            pool = _Pool(args)
            try:
                _fly(args, pool, scenario, schedule, problem, todo, out, camp)
            finally:
                pool.close()
        except KeyboardInterrupt:
            interrupted = True
            print("\nglidermpc campaign: interrupted; finished runs are kept in "
                  f"{out / 'runs'} (finish with --resume)", file=sys.stderr)
    df = camp.load_table(out)
    df = df[df["controller"].isin(args.controllers) & df["seed"].isin(seeds)]
    summary = camp.summarise_table(df, scenario.name)
    summary.update(seeds=[seeds[0], seeds[-1]], schedule_status=str(getattr(schedule, "status", "")) or None,
                   interrupted=interrupted)
    from glidermpc.files import atomic_write_text

    atomic_write_text(out / "summary.json", json.dumps(json_safe(summary), indent=1, allow_nan=False))
    atomic_write_text(out / "runs.csv", df.to_csv(index=False))
    if len(df):
        try:
            camp.campaign_figures(df, out)
        except Exception as exc:                      # noqa: BLE001 - figures must not lose a campaign
            print(f"glidermpc campaign: figures not written: {exc}", file=sys.stderr)
    print(camp.format_table_summary(summary))
    if interrupted:
        return 130
    if len(df) and not bool(df["success"].all()):
        code = 1
    return code


class _Pool:
    """The dask client: a LocalCluster of ``--workers`` processes, or ``--scheduler``."""

    def __init__(self, args):
        for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
            os.environ.setdefault(var, "1")
        from dask.distributed import Client, LocalCluster

        self.cluster = None
        if args.scheduler:
            self.client = Client(args.scheduler, timeout="20s")
        else:
            n = args.workers or os.cpu_count() or 1
            self.cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None,
                                        silence_logs=50)
            self.client = Client(self.cluster)
        workers = self.client.scheduler_info().get("workers", {})
        self.n_workers = max(1, len(workers) or (args.workers or 1))

    def close(self):
        try:
            self.client.close()
        finally:
            if self.cluster is not None:
                self.cluster.close()


def batch_size(n_jobs: int, n_workers: int) -> int:
    """Runs per dask task: at least 4 tasks a worker (the last ones balance the load), at most 8 runs."""
    return max(1, min(8, n_jobs // (4 * max(1, n_workers))))


def _fly(args, pool, scenario, schedule, problem, todo, out, camp) -> int:
    """Submit the runs to dask in small batches; rows are written by the workers; a bar counts them."""
    from dask.distributed import as_completed

    client = pool.client
    bar = None
    failed = 0
    try:
        sc_f, sched_f, prob_f = client.scatter([scenario, schedule, problem], broadcast=True)
        size = batch_size(len(todo), pool.n_workers)
        batches = [todo[i:i + size] for i in range(0, len(todo), size)]
        futures = {client.submit(camp.run_batch, sc_f, b, sched_f, prob_f, str(out), args.og1, pure=False,
                                 key=f"runs-{i}"): b for i, b in enumerate(batches)}
        if not args.no_progress:
            from tqdm import tqdm

            bar = tqdm(total=len(todo), unit="run", desc="campaign", file=sys.stderr, dynamic_ncols=True)
        for fut in as_completed(futures):
            try:
                rows = fut.result()
            except Exception as exc:                  # noqa: BLE001 - a worker died: record its runs
                rows = []
                for c, s in futures[fut]:
                    if not camp.part_path(out, c, s).exists():
                        row = camp.error_row(int(s), c, exc, math.nan)
                        camp.write_part(out, row)
                        rows.append(row)
            failed += sum(not row.get("success", False) for row in rows)
            if bar is not None:
                bar.set_postfix(failed=failed, refresh=False)
                bar.update(len(futures[fut]))
    finally:
        if bar is not None:
            bar.close()
    return failed
