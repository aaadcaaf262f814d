"""The compiled fast paths (issue #12) compute what the numpy paths compute.

The glider models' compiled kernels against their numpy ``_evaluate`` to round-off; the
compiled RK4 with sensitivities against the numpy RK4; the compiled adaptive fly-out against
``solve_ivp`` at the same tolerance; and ``import glidermpc`` does not import numba.
"""
import dataclasses
import subprocess
import sys

import numpy as np
import pytest

from glidermpc.glider.models import PointMassModel, RigidBodyModel, WithPosition
from glidermpc.glider.params import SLOCUM_REPORT
from glidermpc.ocp.integrate import rk4_interval
from glidermpc.ocp.kernels import numba_available

pytestmark = pytest.mark.skipif(not numba_available(), reason="numba not installed (the fast extra)")


def _points(model, n, seed):
    rng = np.random.default_rng(seed)
    if isinstance(model, PointMassModel):
        x = np.column_stack([rng.uniform(0.2, 1.0, n), rng.uniform(-0.6, 0.6, n), rng.uniform(-0.3, 0.3, n)])
    else:
        x = np.column_stack([rng.uniform(0.2, 1.0, n), rng.uniform(-0.1, 0.1, n), rng.uniform(-0.6, 0.6, n),
                             rng.uniform(-0.05, 0.05, n), rng.uniform(-8, 8, n), rng.uniform(-0.02, 0.02, n)])
    u = rng.standard_normal((n, model.n_u)) * model.u_scale
    return x, u


def _numpy_only(model):
    """The same model with its compiled kernels hidden (the numpy path)."""
    clone = type(model)(model.params)
    clone.kernels = lambda: None
    return clone


MODELS = [PointMassModel(), RigidBodyModel(),
          RigidBodyModel(dataclasses.replace(SLOCUM_REPORT, pitch_damping="conventional"))]


@pytest.mark.parametrize("model", MODELS, ids=["point_mass", "rigid_body", "rigid_body_conventional"])
def test_compiled_kernels_agree_with_numpy_to_round_off(model):
    rhs, jac, p = model.kernels()
    x, u = _points(model, 50, 1)
    f_np, A_np, B_np = model.evaluate(x, u, True)
    for k in range(x.shape[0]):
        f = np.empty(model.n_x)
        A = np.empty((model.n_x, model.n_x))
        B = np.empty((model.n_x, model.n_u))
        rhs.dispatcher(x[k], u[k], p, f)
        np.testing.assert_allclose(f, f_np[k], rtol=1e-14, atol=1e-15 * np.abs(f_np[k]).max())
        jac.dispatcher(x[k], u[k], p, f, A, B)
        np.testing.assert_allclose(f, f_np[k], rtol=1e-14, atol=1e-15 * np.abs(f_np[k]).max())
        np.testing.assert_allclose(A, A_np[k], rtol=1e-13, atol=1e-14 * np.abs(A_np[k]).max())
        np.testing.assert_array_equal(B, B_np[k])


@pytest.mark.parametrize("foh", [True, False])
@pytest.mark.parametrize("model", MODELS[:2], ids=["point_mass", "rigid_body"])
def test_compiled_rk4_with_sensitivities_agrees_with_numpy(model, foh):
    x, u0 = _points(model, 30, 2)
    u1 = _points(model, 30, 3)[1]
    h = np.linspace(0.1, 1.0, 30)
    fast = rk4_interval(model, x, u0, u1, h, 3, foh=foh, sensitivities=True)
    slow = rk4_interval(_numpy_only(model), x, u0, u1, h, 3, foh=foh, sensitivities=True)
    for a, b in zip(fast, slow):
        if b is None:
            assert a is None
            continue
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-13 * np.abs(b).max())
    plain = rk4_interval(model, x, u0, u1, h, 3, foh=foh, sensitivities=False)[0]
    np.testing.assert_allclose(plain, slow[0], rtol=1e-13, atol=1e-15)


@pytest.mark.parametrize("hold", ["foh", "zoh"])
def test_compiled_fly_out_agrees_with_solve_ivp(hold):
    from glidermpc.glider.pullup import report_problem, solve_pullup
    from glidermpc.ocp.shooting import MultipleShooting

    problem = report_problem()
    sched = solve_pullup(problem, transcription=MultipleShooting(hold), fly_out=False)
    flyer = WithPosition(problem.model)
    fast = sched.fly_out(model=flyer)
    flown_fast = dict(sched.flown)
    problem.model.kernels = lambda: None          # the numpy path: solve_ivp (DOP853)
    try:
        slow = sched.fly_out(model=flyer)
    finally:
        del problem.model.kernels
    for name in fast["terminal_error"]:
        assert abs(fast["terminal_error"][name] - slow["terminal_error"][name]) < 1e-8
    for name in flown_fast:
        np.testing.assert_allclose(flown_fast[name], sched.flown[name], rtol=0, atol=1e-7)   # metres
    # the schedule's own integration is far coarser than either fly-out
    assert max(abs(v) for v in fast["terminal_error"].values()) < 1e-3


def test_import_glidermpc_does_not_import_numba():
    code = "import sys, glidermpc; import glidermpc.ocp.scp, glidermpc.glider.models; print('numba' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_without_numba_the_numpy_paths_run():
    code = ("import numpy as np\n"
            "from glidermpc.glider.models import PointMassModel\n"
            "from glidermpc.ocp.integrate import rk4_interval\n"
            "m = PointMassModel(); assert m.kernels() is None\n"
            "x = np.array([[0.8, -0.2, 0.1]]); u = np.zeros((1, 2))\n"
            "print(rk4_interval(m, x, u, u, np.ones(1), 2)[0].shape)\n")
    env = {**__import__("os").environ, "GLIDERMPC_NO_NUMBA": "1"}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True)
    assert out.stdout.strip() == "(1, 3)"


@pytest.mark.parametrize("model", MODELS[:2], ids=["point_mass", "rigid_body"])
def test_compiled_lagrangian_hessians_agree_with_numpy(model):
    from glidermpc.ocp.model import lagrangian_hessians

    x, u = _points(model, 20, 4)
    lam = np.random.default_rng(5).standard_normal((20, model.n_x))
    fast = lagrangian_hessians(model, x, u, lam)
    slow = lagrangian_hessians(_numpy_only(model), x, u, lam)
    np.testing.assert_allclose(fast, slow, rtol=1e-9, atol=1e-9 * np.abs(slow).max())


@pytest.mark.parametrize("model_name", ["point_mass", "rigid_body"])
def test_one_point_evaluate_takes_the_compiled_path_and_agrees_with_numpy(model_name):
    """A single row (a simulator's RK4 step, a filter's prediction) goes through the compiled
    kernel; it must give numpy's f and Jacobians to round-off, and batches still go through numpy."""
    import glidermpc as gm

    model = gm.PointMassModel() if model_name == "point_mass" else gm.RigidBodyModel()
    if model.kernels() is None:
        pytest.skip("numba is not installed")
    rng = np.random.default_rng(4)
    x = model.x_scale * rng.uniform(0.2, 1.0, model.n_x)
    x[0] = 0.6
    u = model.u_scale * rng.uniform(-1.0, 1.0, model.n_u)
    compiled = model.evaluate(x[None, :], u[None, :], True)
    numpy_path = model._evaluate(x[None, :], u[None, :], True)
    for a, b in zip(compiled, numpy_path):
        np.testing.assert_allclose(a, b, rtol=1e-13, atol=1e-15)
    assert model._point_kernels(), "the compiled one-point path was not taken"


def _agree_one_point(model, x, u):
    """The model's compiled kernels against its numpy ``_evaluate``, point by point."""
    rhs, jac, p = model.kernels()
    f_np, A_np, B_np = model._evaluate(x, u, True)
    for k in range(x.shape[0]):
        f, A, B = np.empty(model.n_x), np.empty((model.n_x, model.n_x)), np.empty((model.n_x, model.n_u))
        rhs.dispatcher(x[k], u[k], p, f)
        np.testing.assert_allclose(f, f_np[k], rtol=1e-13, atol=1e-14 * np.abs(f_np[k]).max())
        jac.dispatcher(x[k], u[k], p, f, A, B)
        np.testing.assert_allclose(f, f_np[k], rtol=1e-13, atol=1e-14 * np.abs(f_np[k]).max())
        np.testing.assert_allclose(A, A_np[k], rtol=1e-12, atol=1e-13 * np.abs(A_np[k]).max())
        np.testing.assert_allclose(B, B_np[k], rtol=1e-13, atol=1e-14 * np.abs(B_np[k]).max())


@pytest.mark.parametrize("trim, zcm", [(False, False), (True, False), (True, True)])
def test_the_filters_augmented_model_compiles_to_its_numpy_equations(trim, zcm):
    """The EKF's rigid body with w, depth and biases (9, 10 or 11 states)."""
    from glidermpc.glider.estimation import AugmentedGliderModel

    model = AugmentedGliderModel(RigidBodyModel(), trim_bias=trim, zcm_bias=zcm)
    x6, u = _points(RigidBodyModel(), 20, 7)
    rng = np.random.default_rng(8)
    extra = [rng.uniform(0, 600, 20), rng.uniform(-0.05, 0.05, 20), rng.uniform(-0.3, 0.3, 20)]
    extra += [rng.uniform(-2e-3, 2e-3, 20) for _ in range(model.n_x - 9)]
    _agree_one_point(model, np.column_stack([x6, *extra]), u)


def test_the_offset_free_mpcs_shifted_model_compiles_with_its_shift_and_zcm_offset():
    """The controller writes the shift and b_Z in place; the compiled kernels see them."""
    from sim.controllers import _shifted_model

    model = _shifted_model(RigidBodyModel())
    assert model.kernels() is not None
    x, u = _points(RigidBodyModel(), 20, 9)
    model.shift[:] = [0.01, 0.002, -0.01, 0.001, 0.3, 1e-3]
    model.zcm_offset = 8e-4
    assert model.kernels()[2][-1] == 8e-4
    _agree_one_point(model, x, u)
    model.shift[:] = 0.0
    model.zcm_offset = 0.0
    f_plain = RigidBodyModel().evaluate(x, u, False)[0]
    np.testing.assert_allclose(model.evaluate(x, u, False)[0], f_plain, rtol=1e-14, atol=1e-15)
