"""Start-up: the whole ``glidermpc pullup`` process against the floor of Python with numpy (issue #12).

    python benchmarks/bench_startup.py [--runs 15]

Runs each command as a fresh process, alternating them so that the machine's load falls on
both alike, and prints the medians, their ratio and the load. The floor is ``python -c "import
numpy"``: no pull-up can start faster than its interpreter and numpy.
"""
import argparse
import os
import statistics
import subprocess
import sys
import time

from _args import count

COMMANDS = {
    "python -c 'import numpy'": [sys.executable, "-c", "import numpy"],
    "python -c 'import glidermpc'": [sys.executable, "-c", "import glidermpc"],
    "glidermpc pullup": [sys.executable, "-m", "glidermpc.cli", "pullup"],
    "glidermpc steady": [sys.executable, "-m", "glidermpc.cli", "steady"],
}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=count(), default=15, help="runs of each command")
    args = ap.parse_args()
    times = {name: [] for name in COMMANDS}
    load = os.getloadavg()[0]
    for _ in range(args.runs):
        for name, cmd in COMMANDS.items():
            t0 = time.perf_counter()
            subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
            times[name].append(time.perf_counter() - t0)
    floor = statistics.median(times["python -c 'import numpy'"])
    for name, ts in times.items():
        med = statistics.median(ts)
        print(f"{name:32s} median {med:6.3f} s  min {min(ts):6.3f} s  {med / floor:5.2f}x the numpy floor")
    print(f"load average {load:.2f} -> {os.getloadavg()[0]:.2f}, {args.runs} runs each")


if __name__ == "__main__":
    main()
