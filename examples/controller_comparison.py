"""The three controllers over 50 seeds in slocum-shallow: success rates, peak alpha, terminal errors.

    python examples/controller_comparison.py [OUTDIR] [N_SEEDS] [SCENARIO] [Q_BW_SCALE]

SCENARIO defaults to slocum-shallow (slocum-pycnocline inflects just above a sharp pycnocline);
Q_BW_SCALE scales the EKF's net-weight-bias random walk (default 1, the scenario's
estimator_config; 0.1 is what tests/test_closed_loop.py flies the MPC seeds with).

Every seed is its own ocean (internal waves, turbulence) and sensor noise, the same for all
three controllers (a paired comparison): the MPC on the EKF, the offline optimum replayed open
loop, and today's practice (fixed pump rate, pitch PD with deadband). Prints progress, the
summary table and writes the figure and the summary as JSON.
"""
import json
import pathlib
import sys

from sim.campaign import format_summary, run_campaign
from sim.controllers import CONTROLLERS
from sim.figures import plot_comparison
from sim.scenario import load_scenario


def main(outdir="figures", n_seeds=50, scenario="slocum-shallow", q_bw_scale=1.0):
    out = pathlib.Path(outdir)
    out.mkdir(parents=True, exist_ok=True)
    sc = load_scenario(scenario)
    names = list(CONTROLLERS)
    camp = run_campaign(sc, controllers=names, seeds=range(int(n_seeds)), progress=True,
                        ekf_overrides={"q_bW": f"scale:{float(q_bw_scale)!r}"})
    print(format_summary(camp))
    stem = f"controller_comparison_{sc.name}"
    fig = out / f"{stem}.png"
    plot_comparison(fig, camp["summary"], camp["per_run"],
                    title=f"{sc.name}, {n_seeds} seeds, EKF q_bW x{float(q_bw_scale):g}: " + ", ".join(
                        f"{n} {100 * camp['summary'][n]['success_rate']:.0f}% success" for n in names))
    (out / f"{stem}.json").write_text(json.dumps(
        {"summary": camp["summary"], "seeds": camp["seeds"]}, indent=1, default=float))
    print(f"wrote {fig}")


if __name__ == "__main__":
    main(*sys.argv[1:])
