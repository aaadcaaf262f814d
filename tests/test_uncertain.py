"""Uncertain gliders (sim.uncertainty): draws per seed, the truth only; planner and EKF nominal."""
import math

import numpy as np
import pytest

from sim.scenario import estimator_config, load_scenario, scenario_from_dict
from sim.uncertainty import UNCERTAINTY_KEYS, draw_uncertainty, parse_uncertainty
from sim.world import World


@pytest.fixture(scope="module")
def unc():
    return load_scenario("slocum-shallow-uncertain")


def test_shipped_uncertain_scenarios_draw_every_key_with_its_source():
    import tomllib
    from pathlib import Path

    from sim.scenario import SCENARIO_DIR

    for name in ("slocum-shallow-uncertain", "slocum-deep-uncertain"):
        text = (SCENARIO_DIR / f"{name}.toml").read_text()
        table = tomllib.loads(text)["uncertainty"]
        assert set(table) == set(UNCERTAINTY_KEYS)
        for line in text.split("\n[uncertainty]\n")[1].splitlines():
            if "=" in line and not line.lstrip().startswith("#"):
                assert "docs/sources.md#" in line, line
        assert Path(SCENARIO_DIR / f"{name}.toml").exists()


def test_draws_are_per_seed_reproducible_and_inside_their_ranges(unc):
    a, b, c = World(unc, seed=3), World(unc, seed=3), World(unc, seed=4)
    assert a.draw == b.draw and a.draw != c.draw
    for name, (lo, hi) in unc.uncertainty.ranges.items():
        assert lo <= a.draw.get(name) <= hi
    assert 0.0 <= a.draw.size <= 1.0
    sizes = [World(unc, seed=s).draw.size for s in range(30)]
    assert 0.3 < np.mean(sizes) < 0.8                    # uniform draws: about 1/sqrt(3) on average


def test_the_truth_is_drawn_the_planner_and_filter_stay_nominal(unc):
    w = World(unc, seed=5)
    d = w.draw
    nominal = unc.vehicle
    assert w.plant.params.CD0 == pytest.approx(nominal.CD0 * d.get("scale_CD0"))
    assert w.plant.params.CLa == pytest.approx(nominal.CLa * d.get("scale_CLa"))
    assert w.plant.params.Zcm == pytest.approx(nominal.Zcm + d.get("zcm_offset"))
    assert w.plant.config.ballast == pytest.approx(d.get("ballast"))
    # the scenario (what planner and EKF see) is untouched
    assert unc.model.params == nominal and unc.plant.ballast == 0.0
    cfg = estimator_config(unc)
    assert cfg.rho_ref == unc.pump.rho_ref and cfg.trim_bias
    # ballast makes the truth heavy by g * ballast at the same bladder and depth (density offset aside)
    x = w.model_state()
    assert abs(x[2] - unc.boundary_states()[0][2]) < 1e-9          # flies the commanded dive pitch


def test_ballast_and_trim_change_the_truth_as_stated():
    base = load_scenario("slocum-shallow")
    text = {"scenario": {"name": "t"}, "vehicle": {"preset": "slocum-ammonite", "Zcm": 0.005},
            "run": {"speed_mps": 0.36, "alpha_deg": 1.5, "z0_m": 20.0},
            "pump": {"rho_ref_kgm3": 1025.0},
            "plant": {"neutral_depth_m": 20.0},
            "ocean": {"rho_surface_kgm3": 1025.0},
            "uncertainty": {"ballast_g": [20.0, 20.0], "xcm_offset_mm": [0.3, 0.3]}}
    sc = scenario_from_dict(text)
    assert sc.vehicle == base.vehicle
    w0 = World(scenario_from_dict({k: v for k, v in text.items() if k != "uncertainty"}), seed=1)
    w = World(sc, seed=1)
    z, vb = 20.0, 0.0
    assert w.plant.net_weight(z, vb) - w0.plant.net_weight(z, vb) == pytest.approx(sc.vehicle.g * 0.020, rel=1e-9)
    s = w.state.copy()
    assert w.plant.model_state(s)[5] - s[5] == pytest.approx(0.3e-3)
    assert w.draw.size == 0.0                       # degenerate ranges: no spread


@pytest.mark.parametrize("table, key", [({"ballast_kg": [0, 1]}, "ballast_kg"), ({"ballast_g": 30}, "ballast_g"),
                                        ({"scale_CD0": [1.2, 0.8]}, "scale_CD0"), ({"scale_K": [0.0, 1.0]}, "scale_K")])
def test_bad_uncertainty_tables_name_the_key(table, key):
    with pytest.raises(ValueError, match=key):
        parse_uncertainty(table)


def test_no_uncertainty_leaves_the_world_as_it_was():
    sc = load_scenario("slocum-shallow")
    assert not sc.uncertainty.enabled
    w = World(sc, seed=2)
    assert w.draw.values == {} and w.truth is sc
    keep = [0, 1, 2, 3, 5]           # W differs: the water at 20 m is not the flight computer's 1025 kg/m^3
    np.testing.assert_allclose(w.model_state()[keep], sc.boundary_states()[0][keep], atol=1e-12)
    assert draw_uncertainty(sc.uncertainty, np.random.default_rng(0)).size == 0.0
    assert math.isfinite(w.plant.hull_volume)


def test_the_density_error_is_the_offset_at_the_neutral_depth_and_the_gradient_pivots_there():
    """rho_true(z) - rho_nominal(z) = rho_offset + rho_gradient_error (z - z_neutral): at the depth
    the hull is ballasted for the error is the offset alone, whatever the gradient error (not
    the gradient error times the depth from the surface: 3 kg/m^3, 175 g, at 600 m)."""
    sc = load_scenario("slocum-deep-uncertain")
    zn = sc.plant.neutral_depth
    from sim.ocean import Ocean
    from sim.uncertainty import Draw, truth_scenario

    calm = dict(iw_rms=0.0, turbulence_rms=0.0)
    import dataclasses

    nominal = Ocean(dataclasses.replace(sc.ocean, **calm), rng=0)
    tr = truth_scenario(sc, Draw({"rho_offset": 0.2, "rho_gradient_error": -0.004}, 1.0))
    truth = Ocean(dataclasses.replace(tr.ocean, **calm), rng=0)
    for z in (zn - 10.0, zn, zn + 10.0):
        assert float(truth.rho(z) - nominal.rho(z)) == pytest.approx(0.2 - 0.004 * (z - zn), abs=1e-9)


def test_the_filter_can_carry_a_zcm_offset_as_the_trim_it_acts_like():
    """EKFConfig(trim_bias, zcm_bias): b_Z flies as the centre of mass Xcm + b_Z tan(theta)
    (Zcm enters the pitch moment only with sin(theta)), its Jacobian is exact, and an initial
    estimate without b_Z is padded with b_Z = 0 +- zcm_sd."""
    import dataclasses

    from glidermpc.glider.estimation import ZCM_STATES, AugmentedGliderModel, EKFConfig, GliderEKF
    from glidermpc.glider.models import RigidBodyModel

    sc = load_scenario("slocum-deep-uncertain")
    m = AugmentedGliderModel(sc.model, trim_bias=True, zcm_bias=True)
    assert m.state_names == ZCM_STATES and m.n_x == 11
    x = np.array([0.35, 0.02, 0.4, 0.01, -1.0, -0.002, 20.0, 0.01, 0.1, 1e-4, 5e-4])
    u = np.array([[1e-5, 0.01]])
    f, A, _ = m.evaluate(x[None], u, jacobians=True)
    deep = RigidBodyModel(dataclasses.replace(sc.vehicle, Zcm=sc.vehicle.Zcm + x[10]))
    xm = x[:6].copy()
    xm[4] += x[8]
    xm[5] += x[9]
    np.testing.assert_allclose(f[0, :6], deep.f(xm[None], u)[0], rtol=1e-9, atol=1e-12)
    num = np.empty((11, 11))
    for j in range(11):
        d = np.zeros(11)
        d[j] = 1e-7
        num[:, j] = (m.f((x + d)[None], u)[0] - m.f((x - d)[None], u)[0]) / 2e-7
    assert np.abs(num - A[0]).max() <= 1e-7 * np.abs(A[0]).max()
    cfg = EKFConfig(trim_bias=True, zcm_bias=True, zcm_sd=1.4e-3)
    ekf = GliderEKF(sc.model, np.zeros(10) + [0.48, 0.02, -0.45, 0, 2.6, 0.003, 600, 0, 0, 0], np.ones(10) * 1e-4, cfg)
    assert ekf.x.size == 11 and ekf.P[10, 10] == pytest.approx(1.4e-3 ** 2) and "b_Z" in ekf.biases


def test_a_scenario_that_draws_a_zcm_offset_gives_its_filter_the_zcm_state():
    """The uncertain scenarios draw Zcm within +-1 mm: their filter estimates b_Z with the
    uniform range's standard deviation as its prior; a scenario without that draw keeps the
    10-state filter."""
    import math

    from sim.scenario import estimator_config

    for name in ("slocum-shallow-uncertain", "slocum-deep-uncertain"):
        sc = load_scenario(name)
        lo, hi = sc.uncertainty.ranges["zcm_offset"]
        cfg = estimator_config(sc)
        assert cfg.has_zcm and cfg.zcm_sd == pytest.approx((hi - lo) / math.sqrt(12.0))
        assert cfg.zcm_sd == pytest.approx(2e-3 / math.sqrt(12.0))
    assert not estimator_config(load_scenario("slocum-shallow")).has_zcm
