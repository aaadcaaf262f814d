"""Every method on one point-mass problem, side by side (the report's figure 7 and its check).

:func:`compare_methods` solves a problem five ways and measures how far each lands from the
SCP answer:

* ``scp``: the package's SCP engine on multiple shooting (first-order hold, ``problem.N``
  intervals), :func:`glidermpc.glider.pullup.solve_pullup`;
* ``indirect``: Pontryagin's boundary-value problem by ``solve_bvp``, warm-started from the
  SCP states and the costates of its QP duals (:func:`glidermpc.verify.costates.scp_costates`);
* ``indirect_shooting``: the report's way, ``root`` over ``solve_ivp`` on the initial
  costates, started from the SCP duals' lam(0);
* ``direct_shooting``: POST-like piecewise-constant controls on the same grid (SLSQP with
  sensitivity gradients), started from the SCP controls;
* ``pseudospectral``: the SCP engine again, on Legendre-Gauss-Lobatto collocation
  (:class:`glidermpc.ocp.collocation.LGLCollocation`), from its own initial guess (for now
  without the engine's second-order term, see :func:`default_lgl_settings`).

and certifies the SCP answer with its dual costates (:func:`glidermpc.verify.certify`).
When SCP finds the problem infeasible, the methods that would start from its answer are
skipped (status ``skipped``); the pseudospectral run still gives its own verdict.

Costs are totals, 1/2 ∫ (Ralpha alpha^2 + RU U^2) dt with the fixed controls' constant part
included (``cost_free`` leaves it out). Deviations are the largest differences from the SCP
trajectory over the SCP node times. A method that fails or raises is reported with its status
and message; it does not stop the others.
"""
from __future__ import annotations

import math
import time

import numpy as np

from glidermpc.ocp.status import Status

__all__ = ["METHODS", "compare_methods", "default_lgl", "default_lgl_settings", "to_jsonable", "format_table"]

#: The methods in the order they run and print.
METHODS = ("scp", "indirect", "indirect_shooting", "direct_shooting", "pseudospectral")

#: SLSQP iteration limit of the direct-shooting run; the report's cases need 6-45 from the
#: SCP controls, and a hopeless start should fail in seconds rather than minutes.
DIRECT_SHOOTING_MAXITER = 150

#: LGL segment degree aimed at by :func:`default_lgl`. One global polynomial of ~100 nodes
#: makes OSQP's ADMM crawl on the dense, ill-conditioned differentiation matrix (most QPs go
#: to Clarabel); ten segments of degree 10 solve the five test cases in 3 s of CPU against
#: 13 s for four of degree 25, with the same costs to 1e-9.
LGL_SEGMENT_DEGREE = 10


def default_lgl(intervals):
    """The LGL transcription comparable to ``intervals`` multiple-shooting intervals.

    About ``intervals + 1`` nodes, in segments of degree about 10.

    Parameters
    ----------
    intervals : int
        Multiple-shooting intervals N, >= 2.
    """
    from glidermpc.ocp.collocation import LGLCollocation

    if isinstance(intervals, bool) or not isinstance(intervals, (int, np.integer)) or intervals < 2:
        raise ValueError(f"intervals must be an integer >= 2, got {intervals!r}")
    segments = max(1, int(round(intervals / LGL_SEGMENT_DEGREE)))
    degree = max(2, int(math.ceil(intervals / segments)))
    return LGLCollocation(n_nodes=segments * degree + 1, segments=segments)


def _entry(status, message, cost=float("nan"), cost_fixed=float("nan"), solve_time_s=float("nan"),
           iterations=-1, t=None, x=None, u=None, lam=None):
    ok = status == "converged"
    return {"status": status, "success": ok, "message": message, "cost": float(cost),
            "cost_free": float(cost - cost_fixed), "cost_fixed": float(cost_fixed),
            "solve_time_s": float(solve_time_s), "iterations": int(iterations),
            "trajectory": None if t is None else {"t": np.asarray(t, float), "x": np.asarray(x, float),
                                                   "u": np.asarray(u, float),
                                                   "lam": None if lam is None else np.asarray(lam, float)}}


def _from_verify(res):
    return _entry(res.status, res.message, res.cost, res.cost_fixed,
                  res.solve_time_s, res.iterations, res.t, res.x, res.u, res.lam)


def _from_schedule(sched, t_dense=None):
    t = sched.t if t_dense is None else t_dense
    x = sched.X if t_dense is None else sched.state_at(t_dense)
    return _entry(sched.status, sched.message, sched.cost + sched.cost_fixed, sched.cost_fixed,
                  sched.solve_time_s, sched.iterations, t, x, sched.control_at(t))


def _failure(exc):
    return _entry(Status.SOLVER_FAILED, f"{type(exc).__name__}: {exc}")


def _deviation(ref, entry):
    """Largest |x_method - x_scp| over the SCP node times, per state."""
    tr = entry["trajectory"]
    if tr is None or ref is None or tr["t"].size < 2:
        return {"V_mps": float("nan"), "gamma_deg": float("nan"), "Wt_mps2": float("nan")}
    t_ref, x_ref = ref
    inside = (t_ref >= tr["t"][0]) & (t_ref <= tr["t"][-1] + 1e-9)
    if not np.all(inside):          # a failed shooting run stopped early
        return {"V_mps": float("nan"), "gamma_deg": float("nan"), "Wt_mps2": float("nan")}
    d = [float(np.max(np.abs(np.interp(t_ref, tr["t"], tr["x"][:, i]) - x_ref[:, i]))) for i in range(3)]
    return {"V_mps": d[0], "gamma_deg": math.degrees(d[1]), "Wt_mps2": d[2]}


def default_lgl_settings(settings=None):
    """SCP settings for the pseudospectral run: ``settings`` without the dynamics' curvature.

    The engine's second-order term (the Lagrangian curvature convexified by sigma J'J and
    checked by a banded Cholesky factorisation) assumes the narrow band of a multiple-shooting
    pattern. On LGL segments the band is about 250 wide: each check costs about 0.3 s and the
    iteration stalls at tf = 60 s, Ralpha = 1. Without it, SCP on LGL converges in every case
    tried (up to about 100 iterations, so the limit is raised to at least 300).

    Parameters
    ----------
    settings : SCPSettings, optional
        The settings of the multiple-shooting run (default ``SCPSettings()``).
    """
    import dataclasses

    from glidermpc.ocp.scp import SCPSettings

    s = settings if settings is not None else SCPSettings()
    return dataclasses.replace(s, second_order=False, max_iterations=max(s.max_iterations, 300))


def compare_methods(problem, *, methods=METHODS, solver="osqp", settings=None, lgl=None,
                    lgl_settings=None, strategy="auto", progress=None):
    """Solve a point-mass problem by every method; costs, times, deviations and a certificate.

    Parameters
    ----------
    problem : OptimalControlProblem
        A point-mass problem of the class :class:`glidermpc.verify.indirect.PointMassOCP`
        accepts (e.g. :func:`glidermpc.glider.pullup.report_problem`).
    methods : sequence of str
        Which of :data:`METHODS` to run; ``scp`` always runs (the others start from it).
    solver : {"osqp", "clarabel", "cvxpy"}
        QP backend of both SCP runs.
    settings : SCPSettings, optional
        SCP tuning of both SCP runs.
    lgl : LGLCollocation, optional
        The pseudospectral transcription; default :func:`default_lgl` of ``problem.N``.
    lgl_settings : SCPSettings, optional
        SCP tuning of the pseudospectral run; default :func:`default_lgl_settings` of
        ``settings`` (no second-order term; the entry's ``second_order`` says which).
    strategy : str
        Initial-guess strategy of both SCP runs (see :data:`glidermpc.glider.pullup.STRATEGIES`).
    progress : callable, optional
        Called with a one-line message as each method finishes.

    Returns
    -------
    dict
        ``{"problem": {...}, "methods": {name: entry}, "certificate": {...}}``. Each entry has
        ``status`` (a :class:`~glidermpc.ocp.status.Status` value, or "skipped" for a method not run), ``success``,
        ``message``, ``cost`` (total), ``cost_free``, ``cost_fixed``, ``solve_time_s``,
        ``iterations``, ``deviation`` (largest difference from SCP: ``V_mps``, ``gamma_deg``,
        ``Wt_mps2``) and ``trajectory`` (``t`` [s], ``x``, ``u``, ``lam`` in SI, or None).
    """
    from glidermpc.glider.pullup import solve_pullup
    from glidermpc.verify.certificate import certify
    from glidermpc.verify.costates import scp_costates
    from glidermpc.verify.direct_shooting import solve_direct_shooting
    from glidermpc.verify.indirect import PointMassOCP, solve_indirect_bvp, solve_indirect_shooting

    ocp = PointMassOCP(problem)                # the problem class every method handles
    unknown = set(methods) - set(METHODS)
    if unknown:
        raise ValueError(f"methods must be among {METHODS}, got unknown {sorted(unknown)}")
    say = progress if progress is not None else (lambda msg: None)
    out = {}
    t0 = time.perf_counter()
    sched = lam_scp = None
    try:
        sched = solve_pullup(problem, strategy=strategy, solver=solver, settings=settings)
        out["scp"] = _from_schedule(sched)
        if sched.costates is not None:
            lam_scp = scp_costates(sched)[1]
            out["scp"]["trajectory"]["lam"] = lam_scp
    except Exception as exc:            # noqa: BLE001 -- a failing method is reported, not raised
        out["scp"] = _failure(exc)
    say(f"scp: {out['scp']['status']} ({time.perf_counter() - t0:.1f} s)")
    ref = (sched.t, sched.X) if sched is not None else None
    usable = sched is not None and np.all(np.isfinite(sched.X))
    runs = {
        "indirect": lambda: _from_verify(solve_indirect_bvp(problem, sched.t, sched.X, lam_scp)),
        "indirect_shooting": lambda: _from_verify(solve_indirect_shooting(problem, lam_scp[0])),
        "direct_shooting": lambda: _from_verify(solve_direct_shooting(problem, sched.control_at(sched.t),
                                                                      estimate_lam=False,
                                                                      maxiter=DIRECT_SHOOTING_MAXITER)),
        "pseudospectral": lambda: _pseudospectral(problem, lgl, solver,
                                                  lgl_settings if lgl_settings is not None
                                                  else default_lgl_settings(settings), strategy),
    }
    needs_lam = {"indirect", "indirect_shooting"}
    for name in METHODS[1:]:
        if name not in methods:
            continue
        t1 = time.perf_counter()
        if name != "pseudospectral" and not usable:
            out[name] = _entry("skipped", "no SCP solution to start from")
        elif name != "pseudospectral" and ocp.bounds_bind(sched.X):
            out[name] = _entry("skipped", "a state bound binds on the SCP optimum (the floor on V, say): this "
                               "method's conditions hold only where no state bound does")
        elif name != "pseudospectral" and sched.status == "infeasible":
            # nothing to verify: the second transcription still checks the verdict
            out[name] = _entry("skipped", "SCP found the problem infeasible: " + sched.message)
        elif name in needs_lam and lam_scp is None:
            out[name] = _entry("skipped", "the SCP solution has no dual costates to start from")
        else:
            try:
                with np.errstate(all="ignore"):
                    out[name] = runs[name]()
            except Exception as exc:    # noqa: BLE001
                out[name] = _failure(exc)
        say(f"{name}: {out[name]['status']} ({time.perf_counter() - t1:.1f} s)")
    for entry in out.values():
        entry["deviation"] = _deviation(ref, entry)
    cert = {"passed": False, "lam_source": "scp_duals", "message": "no SCP solution with duals"}
    c = None
    if usable and lam_scp is not None:
        try:
            c = certify(problem, sched.t, sched.X, sched.control_at(sched.t), lam_scp)
        except Exception as exc:        # noqa: BLE001 -- reported like a failing method
            cert["message"] = f"{type(exc).__name__}: {exc}"
    if c is not None:
        cert = {"passed": bool(c.passed), "lam_source": "scp_duals", "failures": list(c.failures),
                **{k: float(getattr(c, k)) for k in ("stationarity", "bound_sign", "adjoint", "dynamics",
                                                      "boundary", "transversality", "legendre_clebsch_min")},
                "thresholds": dict(c.thresholds), "message": c.summary().splitlines()[0]}
    return {"problem": {"name": problem.name, "tf_s": problem.tf, "R": [float(r) for r in problem.R],
                        "intervals": problem.N, "x0": problem.x0.tolist(), "xf": problem.xf.tolist(),
                        "fixed_controls": sorted(problem.model.control_names[j] for j in problem.fixed_controls)},
            "methods": out, "certificate": cert, "total_time_s": time.perf_counter() - t0}


def _pseudospectral(problem, lgl, solver, settings, strategy):
    from glidermpc.glider.pullup import solve_pullup

    lgl = lgl if lgl is not None else default_lgl(problem.N)
    s = solve_pullup(problem, strategy=strategy, solver=solver, settings=settings, transcription=lgl,
                     fly_out=False)
    # the collocation polynomial sampled on a dense grid, so the deviation sees between the nodes
    entry = _from_schedule(s, np.linspace(0.0, problem.tf, 4 * len(s.t) + 1))
    entry["nodes"] = int(lgl.n_nodes)
    entry["segments"] = int(lgl.segments)
    entry["second_order"] = bool(settings.second_order)
    return entry


def to_jsonable(result, trajectories=True):
    """The result of :func:`compare_methods` with arrays as lists (NaN as None), for JSON.

    Parameters
    ----------
    result : dict
        From :func:`compare_methods`.
    trajectories : bool
        Keep each method's trajectory (SI units; ``units`` says which).
    """
    def conv(v):
        if isinstance(v, dict):
            return {k: conv(x) for k, x in v.items()}
        if isinstance(v, (list, tuple)):
            return [conv(x) for x in v]
        if isinstance(v, np.ndarray):
            return conv(v.tolist())
        if isinstance(v, (float, np.floating)):
            return float(v) if math.isfinite(v) else None
        if isinstance(v, np.integer):
            return int(v)
        return v

    out = conv(result)
    for entry in out["methods"].values():
        if not trajectories:
            entry.pop("trajectory", None)
    out["units"] = {"cost": "-", "solve_time_s": "s", "deviation.V_mps": "m/s", "deviation.gamma_deg": "deg",
                    "deviation.Wt_mps2": "m/s^2", "trajectory.t": "s",
                    "trajectory.x": "V m/s, gamma rad, Wt m/s^2", "trajectory.u": "alpha rad, U m/s^3",
                    "trajectory.lam": "cost per state unit"}
    return out


def format_table(result) -> str:
    """The comparison as a text table: method, status, cost, time, iterations, deviations.

    Parameters
    ----------
    result : dict
        From :func:`compare_methods`.
    """
    head = (f"{'method':18s} {'status':14s} {'cost':>12s} {'time [s]':>9s} {'iter':>5s} "
            f"{'dV [m/s]':>9s} {'dgamma [deg]':>12s} {'dWt [m/s^2]':>11s}")
    lines = [head]
    for name, e in result["methods"].items():
        d = e.get("deviation", {})
        it = e["iterations"]
        lines.append(f"{name:18s} {e['status']:14s} {e['cost']:12.7g} {e['solve_time_s']:9.2f} "
                     f"{(str(it) if it >= 0 else '-'):>5s} {d.get('V_mps', float('nan')):9.1e} "
                     f"{d.get('gamma_deg', float('nan')):12.1e} {d.get('Wt_mps2', float('nan')):11.1e}")
    c = result["certificate"]
    if "stationarity" in c:
        lines.append(f"certificate (SCP duals): {'PASSED' if c['passed'] else 'FAILED'}  stationarity "
                     f"{c['stationarity']:.1e}  adjoint {c['adjoint']:.1e}  dynamics {c['dynamics']:.1e}  "
                     f"Legendre-Clebsch min {c['legendre_clebsch_min']:.3f}"
                     + (f"  failed: {', '.join(c['failures'])}" if c["failures"] else ""))
    else:
        lines.append(f"certificate: not computed ({c['message']})")
    return "\n".join(lines)
