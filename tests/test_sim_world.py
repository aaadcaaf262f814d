"""The closed-loop world: plant, ocean, actuators, sensors (physics checks)."""
import dataclasses
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from sim.actuators import Actuator
from sim.ocean import Ocean, OceanConfig
from sim.plant import Plant
from sim.scenario import load_scenario
from sim.sensors import Sensors, SensorsConfig
from sim.world import World


def _with(sc, section, **changes):
    return dataclasses.replace(sc, **{section: dataclasses.replace(getattr(sc, section), **changes)})


def _fly(world, commands):
    out = []
    for u in commands:
        _, ua = world.step(u)
        out.append(ua)
    return np.array(world.history["state"]), np.array(out)


COMMANDS = [(0.0, 0.0)] * 2 + [(-2e-4, -0.3)] * 5 + [(-3e-4, -0.5)] * 5 + [(0.0, 0.0)] * 3


@pytest.mark.slow
def test_plant_flies_the_rigid_body_model_exactly_when_calm():
    sc = load_scenario("report")
    world = World(sc)
    S, U = _fly(world, COMMANDS)
    np.testing.assert_allclose(U, np.array(COMMANDS), rtol=1e-12, atol=0)   # generous: nothing clipped
    model = sc.model
    x = np.concatenate([sc.boundary_states()[0], [sc.run.x0, sc.run.z0]])
    ref = [x.copy()]
    for u in U:
        def rhs(t, s, u=u):
            f = model.f(s[:6], u)
            gam = s[2] - s[1]
            return np.concatenate([f, [s[0] * math.cos(gam), -s[0] * math.sin(gam)]])
        x = solve_ivp(rhs, (0, sc.run.cycle), x, rtol=1e-11, atol=1e-13, method="DOP853").y[:, -1]
        ref.append(x.copy())
    ref = np.array(ref)
    model_states = world.plant.model_state(S)
    err = np.abs(model_states - ref[:, :6]) / model.x_scale
    assert err.max() < 1e-6
    np.testing.assert_allclose(S[:, 6:], ref[:, 6:], atol=1e-6)
    # the manoeuvre really moved things (the comparison is not vacuous)
    assert abs(model_states[-1, 4] - model_states[0, 4]) > 3.0


def test_uniform_steady_current_changes_only_track_over_ground():
    sc = load_scenario("report")
    a, _ = _fly(World(sc), COMMANDS)
    b, _ = _fly(World(_with(sc, "ocean", current_surface=0.3)), COMMANDS)
    flow = [0, 1, 2, 3, 4, 5, 7]
    np.testing.assert_array_equal(a[:, flow], b[:, flow])          # bit for bit
    t = np.arange(len(a)) * sc.run.cycle
    np.testing.assert_allclose(b[:, 6] - a[:, 6], 0.3 * t, atol=1e-9)


@pytest.mark.slow
def test_vertical_water_velocity_changes_depth_not_flight():
    sc = load_scenario("report")
    a, _ = _fly(World(sc), COMMANDS)
    b, _ = _fly(World(_with(sc, "ocean", w_steady=0.05)), COMMANDS)
    np.testing.assert_array_equal(a[:, :7], b[:, :7])
    t = np.arange(len(a)) * sc.run.cycle
    np.testing.assert_allclose(a[:, 7] - b[:, 7], 0.05 * t, atol=1e-9)


def test_pycnocline_changes_net_buoyancy_by_hull_volume_times_density_change():
    cfg = OceanConfig(rho_surface=1025.0, pycnocline_drho=2.0, pycnocline_depth=30.0,
                      pycnocline_thickness=2.0)
    ocean = Ocean(cfg, 0)
    sc = load_scenario("report")
    plant = Plant(sc.vehicle, ocean)
    z_hi, z_lo = 10.0, 60.0
    drho = float(ocean.rho(z_lo) - ocean.rho(z_hi))
    assert drho == pytest.approx(2.0, rel=1e-6)
    dW = plant.net_weight(z_lo, 0.0) - plant.net_weight(z_hi, 0.0)
    assert dW == pytest.approx(-sc.vehicle.g * plant.hull_volume * drho, rel=1e-12)
    assert plant.hull_volume == pytest.approx(sc.vehicle.m / 1025.0)        # neutral at the surface
    # about 60 g per kg/m^3 for a ~50 L hull (docs/sources.md): 2 kg/m^3 -> ~0.1 kg
    assert -dW / sc.vehicle.g == pytest.approx(0.0976, rel=0.01)


def test_report_plant_W_equals_model_W():
    sc = load_scenario("report")
    w = World(sc)
    assert w.model_state()[4] == pytest.approx(sc.boundary_states()[0][4], rel=1e-12)


def test_same_seed_same_run_bit_for_bit_and_seeds_differ():
    sc = load_scenario("slocum-shallow")
    cmds = [(0.0, 0.0)] * 3 + [(-1e-4, -0.3)] * 4 + [(0.0, 0.0)] * 3
    runs = []
    for seed in (5, 5, 6):
        w = World(sc, seed=seed)
        ys = []
        for u in cmds:
            y, _ = w.step(u)
            ys.append([y.get(c, np.nan) for c in ("depth", "pitch", "bladder_volume", "battery_position")])
        runs.append((np.array(w.history["state"]), np.array(ys)))
    np.testing.assert_array_equal(runs[0][0], runs[1][0])
    np.testing.assert_array_equal(runs[0][1], runs[1][1])
    assert not np.array_equal(runs[0][0], runs[2][0])
    assert not np.array_equal(runs[0][1], runs[2][1])


def test_sensor_noise_statistics():
    base = SensorsConfig()
    cfg = dataclasses.replace(
        base,
        depth=dataclasses.replace(base.depth, resolution=0.0, drift=0.0, period=1.0),
        pitch=dataclasses.replace(base.pitch, resolution=0.0, period=1.0))
    s = Sensors(cfg, 3)
    truth = {"depth": 20.0, "pitch": -0.1, "bladder_volume": 1e-4, "battery_position": 0.01, "speed": 0.5}
    n = 4000
    d = np.array([s.sample(float(k + 1), truth)["depth"] for k in range(n)])
    sem = 0.01 / math.sqrt(n)
    assert abs(d.mean() - 20.0) < 4 * sem
    assert d.std() == pytest.approx(0.01, rel=0.06)       # std of a sample std ~ 1/sqrt(2n) = 1.1 %
    # quantisation: pitch at 0.1 deg resolution only takes multiples of the step
    q = Sensors(SensorsConfig(), 4)
    p = np.array([q.sample(4.0 * (k + 1), truth)["pitch"] for k in range(200)])
    steps = p / math.radians(0.1)
    np.testing.assert_allclose(steps, np.round(steps), atol=1e-9)


def test_internal_wave_rms_and_reproducibility():
    cfg = OceanConfig(iw_rms=0.02, iw_vertical_scale=20.0, iw_time_scale=600.0, iw_modes=32)
    z = np.linspace(0, 1000, 401)[:, None]
    t = np.linspace(0, 50000, 401)[None, :]
    w = Ocean(cfg, 11).w(z, t)
    assert np.sqrt(np.mean(w ** 2)) == pytest.approx(0.02, rel=0.1)
    np.testing.assert_array_equal(w, Ocean(cfg, 11).w(z, t))
    assert not np.array_equal(w, Ocean(cfg, 12).w(z, t))
    # smooth: vertical scale ~ 20 m, so 0.1 m apart the field barely changes
    dw = Ocean(cfg, 11).w(10.1, 100.0) - Ocean(cfg, 11).w(10.0, 100.0)
    assert abs(dw) < 0.02 * 2 * math.pi / 20 * 1.5 * 0.1 * math.sqrt(32)


def test_turbulence_statistics():
    ocean = Ocean(OceanConfig(turbulence_rms=0.005, turbulence_time_scale=5.0), 2)
    vel = []
    for _ in range(20000):
        ocean.turbulence_step(1.0)
        vel.append(ocean._turb.copy())
    vel = np.array(vel)
    assert np.std(vel[:, 0]) == pytest.approx(0.005, rel=0.1)
    lag1 = np.corrcoef(vel[:-1, 1], vel[1:, 1])[0, 1]
    assert lag1 == pytest.approx(math.exp(-1 / 5), abs=0.03)


def test_actuator_clipping_is_counted_and_applied_reported():
    a = Actuator(-1.0, 1.0, rate_max=0.1, deadband=0.05, position=0.0)
    assert a.command_rate(0.5, 4.0) == pytest.approx(0.1)
    assert a.n_rate_clipped == 1
    a.advance(4.0)
    assert a.position == pytest.approx(0.4)
    r = a.command_rate(0.1, 8.0)               # 0.8 would pass the range end at 1.0
    assert r == pytest.approx(0.6 / 8.0) and a.n_range_clipped == 1
    a.advance(8.0)
    assert a.position == pytest.approx(1.0)
    assert a.command_rate(-0.001, 4.0) == 0.0 and a.n_deadband == 1    # 4 mm < 5 cm deadband
    r = a.command_target(0.7, 1.0)
    assert r == pytest.approx(-0.1)
    assert a.counts()["commands"] == 4


def test_world_reports_the_applied_command_when_clipped():
    sc = load_scenario("slocum-shallow")
    w = World(sc, seed=0)
    _, ua = w.step((-1.0, -100.0))             # far beyond both rate limits, within range
    ratio = sc.battery.mass / sc.vehicle.m
    assert ua[0] == pytest.approx(-sc.battery.rate_max * ratio)
    assert ua[1] == pytest.approx(-sc.pump.rate_max * sc.vehicle.g * sc.pump.rho_ref)
    c = w.counts()
    assert c["battery"]["rate_clipped"] == 1 and c["pump"]["rate_clipped"] == 1
    # the actuators moved by exactly the applied rates
    assert w.actuators.battery.position == pytest.approx(
        (sc.boundary_states()[0][5] - sc.run.xcm_trim) / ratio - sc.battery.rate_max * sc.run.cycle)


def test_target_commands_reach_the_climb_glide():
    sc = load_scenario("slocum-shallow")
    w = World(sc, seed=0)
    xf = sc.boundary_states()[1]
    for _ in range(20):
        w.step((xf[5], xf[4]), kind="target")
    assert w.actuators.xcm() == pytest.approx(xf[5], abs=1e-9)
    assert w.actuators.pump.position == pytest.approx(-xf[4] / (sc.vehicle.g * sc.pump.rho_ref), abs=1e-9)


def test_compressible_hull_gets_heavier_with_depth():
    sc = load_scenario("report")
    sc = _with(sc, "plant", compressibility=5e-10, neutral_depth=20.0)
    plant = Plant(sc.vehicle, Ocean(sc.ocean, 0), sc.plant)
    assert plant.net_weight(20.0, 0.0) == pytest.approx(0.0, abs=1e-12)     # neutral where defined
    dW = plant.net_weight(120.0, 0.0) - plant.net_weight(20.0, 0.0)
    expected = sc.vehicle.g * 1027.0 * plant.hull_volume * 5e-10 * (1027.0 * sc.vehicle.g * 100.0)
    assert dW == pytest.approx(expected, rel=1e-9)
    assert dW > 0


def test_model_error_changes_the_flight():
    sc = load_scenario("report")
    a, _ = _fly(World(sc), [(0.0, 0.0)] * 10)
    b, _ = _fly(World(_with(sc, "plant", scale_CD0=1.3)), [(0.0, 0.0)] * 10)
    assert np.abs(a[:, 0] - 0.77).max() < 1e-9               # nominal: stays on its steady glide
    assert b[-1, 0] < 0.77 - 0.02                             # more drag: slower


def test_turbulence_kicks_flow_relative_velocity_only():
    s = np.array([0.77, math.radians(4.3), math.radians(-8.13), 0.0, -6e-4, 0.0129, 0.0, 20.0])
    k = Plant.kick(s, np.array([0.0, 0.01]))                  # water suddenly rises 1 cm/s
    gam0, gam1 = s[2] - s[1], k[2] - k[1]
    assert k[2] == s[2]
    np.testing.assert_allclose([k[0] * math.cos(gam1), k[0] * math.sin(gam1)],
                               [s[0] * math.cos(gam0), s[0] * math.sin(gam0) - 0.01], atol=1e-15)
    assert k[1] > s[1]                                         # relative flow from below: more alpha
    sc = _with(load_scenario("report"), "ocean", turbulence_rms=0.005)
    b, _ = _fly(World(sc, seed=1), [(0.0, 0.0)] * 10)
    assert 1e-4 < np.abs(b[:, 0] - 0.77).max() < 0.05


def test_plume_and_multi_rate_sensors_and_fast_cycle():
    ocean = Ocean(OceanConfig(plume_w=-0.1, plume_radius=350.0, plume_x=1000.0), 0)
    assert float(ocean.w(30.0, 0.0, 1000.0)) == pytest.approx(-0.1)
    assert abs(float(ocean.w(30.0, 0.0, 3000.0))) < 1e-6
    sc = load_scenario("report")
    sc = _with(sc, "run", cycle=0.5)
    sc = dataclasses.replace(sc, sensors=dataclasses.replace(
        sc.sensors, pitch=dataclasses.replace(sc.sensors.pitch, period=1.0),
        depth=dataclasses.replace(sc.sensors.depth, period=0.5)))
    w = World(sc, seed=0)
    seen = [set(w.step((0.0, 0.0))[0]) for _ in range(8)]
    assert all("depth" in s for s in seen)
    assert [("pitch" in s) for s in seen] == [False, True] * 4
    assert w.t == pytest.approx(4.0)


def _compiled_plant_or_skip(plant):
    if plant._compiled_integrator() is None:
        pytest.skip("numba is not installed (or GLIDERMPC_NO_NUMBA): only the numpy plant exists")


@pytest.mark.parametrize("name", ["slocum-shallow-uncertain", "plume"])
def test_compiled_truth_integration_is_the_numpy_one_to_round_off(name):
    # every term of the plant's right-hand side switched on: model error, ballast, trim and Zcm
    # offsets, compressible hull, pycnocline and gradient, sheared current, internal waves, plume
    sc = load_scenario("slocum-shallow")
    if name == "plume":
        sc = _with(sc, "ocean", plume_w=-0.12, plume_radius=30.0, plume_x=5.0, w_steady=0.01)
    sc = _with(sc, "plant", scale_CLa=0.8, scale_CD0=1.3, scale_K=1.2, scale_CMa=0.9, scale_CMq=1.1,
               scale_added_mass=1.2, ballast=0.03, xcm_offset=3e-4, zcm_offset=1e-3, compressibility=6e-10)
    w = World(sc, seed=5)
    plant = w.plant
    _compiled_plant_or_skip(plant)
    s = w.state.copy()
    t = 0.0
    for rates in [(0.0, 0.0), (2e-4, -4e-5), (-3e-4, 4e-5), (1e-4, 1e-5)] * 2:
        runs = []
        for compiled in (True, False):
            plant.compiled = compiled
            path = []
            end = plant.integrate(t, s, 4.0, *rates, pieces=8, path=path)
            runs.append((end, np.array([p for _, p in path]), [tt for tt, _ in path]))
        (a, pa, ta), (b, pb, tb) = runs
        scale = np.array([0.5, 0.1, 1.0, 0.1, 1e-4, 1e-2, 10.0, 10.0])
        assert np.abs((pa - pb) / scale).max() < 1e-13
        np.testing.assert_array_equal(a, pa[-1])
        np.testing.assert_array_equal(b, pb[-1])
        assert ta == tb
        s, t = a, t + 4.0
    assert abs(s[7] - w.state[7]) > 0.5                        # it flew: depth changed


def test_a_subclassed_ocean_or_plant_flies_the_numpy_loop_which_calls_its_methods():
    class Denser(Ocean):
        def rho(self, z):
            return super().rho(z) + 2.0 * np.tanh(np.asarray(z, float) / 10.0)

    class Heavier(Plant):
        def net_weight(self, z, Vb):
            return super().net_weight(z, Vb) + 0.05

    sc = load_scenario("slocum-shallow")
    s = World(sc, seed=1).state
    for plant in (Plant(sc.vehicle, Denser(sc.ocean, 1), sc.plant), Heavier(sc.vehicle, Ocean(sc.ocean, 1), sc.plant)):
        assert plant._compiled_integrator() is None
        a = plant.integrate(0.0, s, 4.0, 1e-4, 1e-5)
        plant.compiled = False
        np.testing.assert_array_equal(a, plant.integrate(0.0, s, 4.0, 1e-4, 1e-5))
    plain = Plant(sc.vehicle, Ocean(sc.ocean, 1), sc.plant)
    assert np.abs(plain.integrate(0.0, s, 4.0, 1e-4, 1e-5) - a).max() > 1e-6     # the overrides were flown
