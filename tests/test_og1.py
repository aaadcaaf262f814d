"""OG1 NetCDF of a simulated flight (issue #14 item 6): written, reopened and analysed with the
community tools (glidertest 0.1.0, gliderflight 1.2.1).

The flight is the truth plant of ``sim`` (``slocum-shallow``: its pycnocline, density gradient,
hull compressibility and sheared horizontal current, but still water vertically: no internal
waves, turbulence, steady w or plume) flown with its own RK4 integrator:

* a steady dive from 4 m (bladder and battery of the scenario's steady dive, at 4 m);
* at 30 m (checked once a 4-s flight-computer cycle) a pump reversal: +340 cc at the scenario's 40 cc/s and the battery across at
  0.15 in/s (both at once, as a Slocum's flight computer does), then a steady climb;
* at 8 m the reverse, then a dive to 16 m.

That is three profiles (dive, climb, dive) and two inflexions. The OG1 samples are the true
state every 2 s (noise free); the truth channel is every 0.2 s.
"""
import dataclasses
import math
import warnings
from datetime import datetime, timezone

import numpy as np
import pytest

xr = pytest.importorskip("xarray")
pytest.importorskip("netCDF4")
pytest.importorskip("gsw")
gliderflight = pytest.importorskip("gliderflight")

from glidermpc.glider.og1 import (PHASE_ASCENT, PHASE_DESCENT, PHASE_INFLEXION, OG1Flight, OG1Meta,  # noqa: E402
                                  flat_earth_latlon, flight_to_og1, write_og1)
from sim.ocean import Ocean  # noqa: E402
from sim.plant import Plant  # noqa: E402
from sim.scenario import load_scenario  # noqa: E402

def _glidertest():
    """glidertest's tools: the `checks` extra, installed for the slow step (.ci/run)."""
    return pytest.importorskip("glidertest.tools")


STEP = 0.2            # s: truth record and plant chunk (RK4 steps of at most STEP; see test_step_is_fine)
SAMPLE = 2.0          # s: OG1 sample period
EPOCH = datetime(2025, 6, 1, 8, 30, 0, tzinfo=timezone.utc)
ORIGIN = (43.25, 5.10)   # deg: off Marseille
HEADING = 120.0          # deg


def _scenario():
    """slocum-shallow's world and actuators with the report's hull (Zcm 8 mm) gliding at 0.40 m/s,
    alpha 4.3 deg: a glider that settles within a minute of a pycnocline crossing, so that the
    steady-model checks below have steady samples. (The rebuilt scenario's calibrated hull glides
    at 0.16 m/s below the pycnocline and settles over minutes; what is tested here is the OG1 file
    and the tools that read it, for which either hull will do.)"""
    from glidermpc.glider.params import SLOCUM_REPORT

    sc = load_scenario("slocum-shallow")
    ocean = dataclasses.replace(sc.ocean, iw_rms=0.0, turbulence_rms=0.0, w_steady=0.0, plume_w=0.0)
    plant = dataclasses.replace(sc.plant, max_step=STEP)
    run = dataclasses.replace(sc.run, speed=0.40, alpha=math.radians(4.3), xcm_trim=0.0)
    return dataclasses.replace(sc, vehicle=SLOCUM_REPORT.replace(Zcm=0.008), run=run, ocean=ocean, plant=plant)


def fly(sc=None, turn_deep=30.0, turn_shallow=8.0, end_depth=16.0, z_start=4.0):
    """Fly dive - inflexion - climb - inflexion - dive; return the truth record (dict of arrays)."""
    sc = sc or _scenario()
    plant = Plant(sc.vehicle, Ocean(sc.ocean, sc.run.seed), sc.plant)
    p, g = sc.vehicle, sc.vehicle.g
    dive, climb = sc.glide("dive"), sc.glide("climb")
    ratio = sc.battery.mass / p.m
    rate_vb = sc.pump.rate_max
    rate_x = sc.battery.rate_max * ratio                       # dXcm/dt of the battery at full rate

    def bladder_for(W, z):                                     # Vb giving net weight W at depth z
        vol = plant.hull_volume * (1.0 - plant.config.compressibility * float(plant.pressure(z)))
        return (p.m - W / g) / float(plant.ocean.rho(z)) - vol

    vb_dive = bladder_for(dive.W, z_start)
    dvb = 2.0 * dive.W / (g * float(plant.ocean.rho(z_start)))    # dive -> climb bladder change
    s = np.array([dive.V, dive.alpha, dive.theta, 0.0, vb_dive, dive.Xcm, 0.0, z_start])
    t = 0.0
    moves = []                                                  # (t0, t1, rate_xcm, rate_vb)

    def rates(tm):
        rx = sum(r for a, b, r, _ in moves if a <= tm < b)
        rv = sum(r for a, b, _, r in moves if a <= tm < b)
        return rx, rv

    def advance(s, t):
        cuts = sorted({t, t + STEP} | {e for m in moves for e in m[:2] if t < e < t + STEP})
        for a, b in zip(cuts[:-1], cuts[1:]):
            s = plant.integrate(a, s, b - a, *rates(0.5 * (a + b)))
        return s

    def reverse(t, to_climb):
        sign = 1.0 if to_climb else -1.0
        moves.append((t, t + dvb / rate_vb, 0.0, sign * rate_vb))
        moves.append((t, t + (dive.Xcm - climb.Xcm) / rate_x, -sign * rate_x, 0.0))

    rec = {k: [] for k in ("time", "V", "alpha", "theta", "q", "Vb", "Xcm", "x", "z", "W", "rho", "dzdt")}

    def record(t, s):
        for k, v in zip(("V", "alpha", "theta", "q", "Vb", "Xcm", "x", "z"), s):
            rec[k].append(v)
        rec["time"].append(t)
        rec["W"].append(float(plant.net_weight(s[7], s[4])))
        rec["rho"].append(float(plant.ocean.rho(s[7])))
        rec["dzdt"].append(plant.derivative(t, s, 0.0, 0.0)[7])

    stage, t_end = 0, None
    record(t, s)
    while True:
        s = advance(s, t)
        t = round(t + STEP, 9)
        record(t, s)
        if abs(t / sc.run.cycle - round(t / sc.run.cycle)) > 1e-6:
            continue                                           # the flight computer decides once a cycle
        if stage == 0 and s[7] >= turn_deep:
            reverse(t, to_climb=True)
            stage = 1
        elif stage == 1 and s[7] <= turn_shallow:
            reverse(t, to_climb=False)
            stage = 2
        elif stage == 2 and s[7] >= end_depth and t_end is None:
            t_end = t + 20.0
            stage = 3
        assert t < 3000.0, "the flight did not reach its turning depths"
        if t_end is not None and t >= t_end:
            break
    out = {k: np.array(v) for k, v in rec.items()}
    out["battery"] = (out["Xcm"] - sc.run.xcm_trim) / ratio
    out["hull_volume"] = plant.hull_volume
    out["scenario"] = sc
    return out


def og1_flight(truth) -> OG1Flight:
    every = int(round(SAMPLE / STEP))
    k = slice(0, None, every)
    return OG1Flight(
        time=truth["time"][k], depth=truth["z"][k], pitch=truth["theta"][k], range=truth["x"][k],
        density=truth["rho"][k], bladder_volume=truth["Vb"][k], battery_position=truth["battery"][k],
        truth={"time": truth["time"], "V": truth["V"], "alpha": truth["alpha"], "W": truth["W"],
               "dzdt": truth["dzdt"]},
        truth_units={"V": "m s-1", "alpha": "rad", "W": "N", "dzdt": "m s-1"})


def og1_meta(sc) -> OG1Meta:
    return OG1Meta(epoch=EPOCH, origin_lat=ORIGIN[0], origin_lon=ORIGIN[1], heading=HEADING,
                   platform_serial="unit_999", platform_name="glidermpc-sim",
                   institution="glidermpc", contributor_name="Sim Pilot", contributor_email="pilot@example.org",
                   contributing_institutions="glidermpc", internal_mission_identifier=sc.name,
                   comment=f"scenario {sc.name}, still water")


@pytest.fixture(scope="module")
def truth():
    return fly()


@pytest.fixture(scope="module")
def og1_file(truth, tmp_path_factory):
    sc = truth["scenario"]
    meta = og1_meta(sc)
    path = tmp_path_factory.mktemp("og1") / f"{meta.dataset_id()}.nc"
    write_og1(og1_flight(truth), path, meta)
    return path


@pytest.fixture()
def ds(og1_file):
    with xr.open_dataset(og1_file) as d:
        yield d.load()


def _samples(truth):
    every = int(round(SAMPLE / STEP))
    return {k: v[::every] for k, v in truth.items() if isinstance(v, np.ndarray)}


def _gliderflight_model(sc, hull_volume, calibrate=False):
    p = sc.vehicle
    gm = gliderflight.SteadyStateCalibrate(rho0=sc.ocean.rho_surface) if calibrate else \
        gliderflight.SteadyStateGliderModel(rho0=sc.ocean.rho_surface)
    # the plant's lift CLa alpha and drag CD0 + K (CLa alpha)^2 in gliderflight's terms
    gm.define(mg=p.m, Vg=hull_volume, epsilon=sc.plant.compressibility, S=p.S, Cd0=p.CD0,
              aw=p.CLa, ah=0.0, Cd1=p.K * p.CLa ** 2)
    return gm


def _gf_data(ds, dhdt=None):
    d = dict(time=(ds.TIME.values - ds.TIME.values[0]) / np.timedelta64(1, "s"),
             pressure=ds.PRES.values / 10.0,                       # dbar -> bar
             pitch=np.radians(ds.PITCH.values),
             buoyancy_change=ds.BLADDER_VOLUME.values * 1e6,      # m3 -> cc
             density=ds.DENSITY.values)
    if dhdt is not None:
        d["dhdt"] = dhdt
    return d


def _seconds(ds):
    return (ds.TIME.values - ds.TIME.values[0]) / np.timedelta64(1, "s")


def _since(ds, event):
    """Seconds since the last sample where ``event`` holds (inf before the first)."""
    t = _seconds(ds)
    te = t[event]
    return np.array([ti - te[te <= ti].max() if np.any(te <= ti) else np.inf for ti in t])


def _since_inflexion(ds):
    return _since(ds, ds.PHASE.values == PHASE_INFLEXION)


def _steady(ds, margin_s=60.0, drho_dt_max=2e-3):
    """Quasi-steady samples, chosen from the file alone: in a profile (PHASE 1 or 2) and at least
    ``margin_s`` after the last inflexion or the last sample where the density along the path
    changed faster than ``drho_dt_max`` [kg m-3 s-1].

    The density test drops the crossing of the 2 kg/m3 pycnocline (24 m, about 0.03 kg m-3 s-1
    at the glide's sink rate against 1e-3 for the background gradient): there the net weight
    halves within about 80 s, the glide's speed lags behind it (a time scale of about 35 s) and
    the steady model is wrong by up to about 6 mm/s; the test prints that figure.
    """
    t = _seconds(ds)
    fast = np.abs(np.gradient(ds.DENSITY.values, t)) > drho_dt_max
    disturbed = (ds.PHASE.values == PHASE_INFLEXION) | fast
    return np.isin(ds.PHASE.values, (PHASE_ASCENT, PHASE_DESCENT)) & (_since(ds, disturbed) >= margin_s)


# ------------------------------------------------------------------------------------------------

def test_flight_is_dive_inflexion_climb(truth):
    z = truth["z"]
    assert z.min() == pytest.approx(4.0, abs=0.01) and 30.0 <= z.max() < 32.0
    w = -truth["dzdt"]
    assert w.min() < -0.05 and w.max() > 0.05                    # it really dives and climbs
    assert truth["Vb"].min() > -230e-6 and truth["Vb"].max() < 230e-6   # within the pump


def test_step_is_fine():
    """RK4 at 0.2 s against the scenario's 0.05 s over the first dive and reversal: same flight."""
    sc = _scenario()
    a = fly(sc, turn_deep=6.0, turn_shallow=5.5, end_depth=5.8)
    global STEP
    old, STEP = STEP, 0.05
    try:
        b = fly(dataclasses.replace(sc, plant=dataclasses.replace(sc.plant, max_step=0.05)),
                turn_deep=6.0, turn_shallow=5.5, end_depth=5.8)
    finally:
        STEP = old
    tb = b["time"]
    keep = np.isin(np.round(tb, 6), np.round(a["time"], 6))
    n = min(keep.sum(), a["time"].size)
    assert np.max(np.abs(b["z"][keep][:n] - a["z"][:n])) < 1e-3
    assert np.max(np.abs(b["dzdt"][keep][:n] - a["dzdt"][:n])) < 1e-4


def test_file_reopens_as_og1(ds, og1_file, truth):
    assert og1_file.name == "unit_999_20250601T083000_R.nc"
    assert np.issubdtype(ds.TIME.dtype, np.datetime64)
    assert ds.TIME.encoding["units"] == "seconds since 1970-01-01T00:00:00Z"
    assert ds.TIME.values[0] == np.datetime64("2025-06-01T08:30:00")
    assert ds.sizes["N_MEASUREMENTS"] > 300
    for name, units in {"LATITUDE": "degrees_north", "LONGITUDE": "degrees_east", "DEPTH": "m",
                        "PRES": "dbar", "DENSITY": "kg m-3", "PITCH": "degrees",
                        "LATITUDE_GPS": "degrees_north", "LONGITUDE_GPS": "degrees_east",
                        "BLADDER_VOLUME": "m3", "BATTERY_POSITION": "m",
                        "TRUTH_W": "N", "TRUTH_DZDT": "m s-1"}.items():
        assert ds[name].attrs["units"] == units, name
        assert ds[name].attrs["long_name"], name
    for name, std in {"TIME": "time", "LATITUDE": "latitude", "LONGITUDE": "longitude", "DEPTH": "depth",
                      "PRES": "sea_water_pressure", "DENSITY": "sea_water_density", "PITCH": "platform_pitch"}.items():
        assert ds[name].attrs["standard_name"] == std
    for name in ("TIME_GPS", "PHASE", "PHASE_QC", "PROFILE_NUMBER", "PROFILE_DIRECTION", "SEGMENT_NUMBER",
                 "TRAJECTORY", "PLATFORM_MODEL", "WMO_IDENTIFIER", "DEPLOYMENT_TIME", "DEPLOYMENT_LATITUDE",
                 "DEPLOYMENT_LONGITUDE", "TRUTH_TIME"):
        assert name in ds.variables, name
    a = ds.attrs
    assert a["Conventions"] == "CF-1.8, ACDD-1.3, OG-1.0" and a["featureType"] == "trajectory"
    for key in ("title", "platform", "platform_vocabulary", "id", "contributor_name", "contributor_email",
                "contributor_role", "contributing_institutions", "rtqc_method", "start_date", "date_created",
                "time_coverage_start", "time_coverage_end"):
        assert a[key], key
    assert a["id"] == "unit_999_20250601T083000_R" and a["start_date"] == "20250601T083000"
    assert str(ds.TRAJECTORY.values) == "unit_999_20250601T083000"
    assert str(ds.PLATFORM_MODEL.values) == "Teledyne Webb Research Slocum G2"
    assert ds.DEPLOYMENT_TIME.values == np.datetime64("2025-06-01T08:30:00")
    assert float(ds.DEPLOYMENT_LATITUDE) == ORIGIN[0]
    # GPS: the start fix only (the glider never surfaces)
    assert np.isfinite(ds.LATITUDE_GPS.values).sum() == 1 and np.isfinite(ds.LATITUDE_GPS.values[0])
    assert np.isnat(ds.TIME_GPS.values[1:]).all() and ds.TIME_GPS.values[0] == ds.TIME.values[0]
    # PITCH in degrees, nose up; positions flat-earth along the heading
    np.testing.assert_allclose(ds.PITCH.values, np.degrees(_samples(truth)["theta"]), rtol=1e-12)
    assert ds.PITCH.values[0] == pytest.approx(math.degrees(_scenario().glide("dive").theta), abs=1e-9)
    last = ds.isel(N_MEASUREMENTS=-1)
    lat, lon = flat_earth_latlon(0.0, HEADING, *ORIGIN)
    assert (float(lat), float(lon)) == ORIGIN
    dn = math.radians(float(last.LATITUDE) - ORIGIN[0]) * 6371008.8
    de = math.radians(float(last.LONGITUDE) - ORIGIN[1]) * 6371008.8 * math.cos(math.radians(ORIGIN[0]))
    assert math.degrees(math.atan2(de, dn)) % 360 == pytest.approx(HEADING, abs=1e-6)


def test_phase_and_profiles(ds, truth):
    phase = ds.PHASE.values
    prof = ds.PROFILE_NUMBER.values                              # fill -9999 decoded to NaN
    # the dive, the inflexion, the climb, the inflexion, the dive, in that order
    runs = [int(phase[0])] + [int(b) for a, b in zip(phase[:-1], phase[1:]) if a != b]
    assert runs == [PHASE_DESCENT, PHASE_INFLEXION, PHASE_ASCENT, PHASE_INFLEXION, PHASE_DESCENT]
    assert np.nanmax(prof) == 3 and np.isnan(prof[phase == PHASE_INFLEXION]).all()
    assert np.all(np.diff(prof[~np.isnan(prof)]) >= 0)
    np.testing.assert_array_equal(ds.PROFILE_DIRECTION.fillna(0).values[phase == PHASE_DESCENT], 1)
    np.testing.assert_array_equal(ds.PROFILE_DIRECTION.fillna(0).values[phase == PHASE_ASCENT], -1)
    # phase against the true depth rate: descending in PHASE 2, ascending in PHASE 1
    w = _samples(truth)["dzdt"]
    assert (w[phase == PHASE_DESCENT] > 0.01).all() and (w[phase == PHASE_ASCENT] < -0.01).all()


@pytest.mark.slow
def test_glidertest_reads_the_profiles(ds):
    # glidertest's profile checks (they group by PROFILE_NUMBER)
    glidertest_tools = _glidertest()
    phase = ds.PHASE.values
    prof = ds.PROFILE_NUMBER.values
    assert glidertest_tools.check_monotony(ds.PROFILE_NUMBER.dropna("N_MEASUREMENTS"))
    durations = glidertest_tools.compute_prof_duration(ds)
    assert list(durations.profile_num) == [1, 2, 3]
    t = (ds.TIME.values - ds.TIME.values[0]) / np.timedelta64(1, "s")
    for n, minutes in zip(durations.profile_num, durations.profile_duration):
        tt = t[prof == n]
        assert minutes == int((tt.max() - tt.min()) // 60)
    maxd = glidertest_tools.max_depth_per_profile(ds)
    assert maxd.attrs["units"] == "m"
    infl_depth = ds.DEPTH.values[phase == PHASE_INFLEXION]
    # the dive and the climb reach within the inflexion's depth range of the 30 m turn
    assert 29.0 < float(maxd.sel(PROFILE_NUMBER=1)) <= 30.0 + 0.5
    assert float(maxd.sel(PROFILE_NUMBER=1)) <= infl_depth.max()
    bias = glidertest_tools.quant_updown_bias(ds, var="DENSITY", v_res=1)
    print("dive-climb DENSITY bias [kg m-3]:", np.nanmax(np.abs(bias.dc.values)))
    assert np.nanmax(np.abs(bias.dc.values)) < 0.05               # density is a function of depth only


@pytest.mark.slow
def test_glidertest_vertical_velocities(ds, truth):
    glidertest_tools = _glidertest()
    sc = truth["scenario"]
    d = glidertest_tools.calc_w_meas(ds)                         # DEPTH_Z from PRES and LATITUDE (gsw)
    np.testing.assert_allclose(-d.DEPTH_Z.values, ds.DEPTH.values, atol=1e-6)
    w_meas = d.GLIDER_VERT_VELO_DZDT.values                     # m/s, positive up
    w_true = -_samples(truth)["dzdt"]
    err = np.abs(w_meas - w_true)[1:-1]
    steady = _steady(ds)[1:-1]
    print(f"w_meas - true w: max {err.max() * 1e3:.3f} mm/s overall, {err[steady].max() * 1e3:.4f} mm/s steady")
    assert err[steady].max() < 2e-4                              # centred difference over 4 s
    assert err.max() < 1e-2                                      # at the pump reversal, the sharpest turn
    # gliderflight's steady flight model with the plant's coefficients and the file's bladder
    gm = _gliderflight_model(sc, truth["hull_volume"])
    res = gm.solve(_gf_data(ds))
    d = d.assign(GLIDER_VERT_VELO_MODEL=("N_MEASUREMENTS", np.asarray(res.w),
                                         {"long_name": "glider vertical speed through water, gliderflight steady model",
                                          "units": "m s-1"}))
    d = glidertest_tools.calc_w_sw(d)
    vc = d.VERT_CURR_MODEL.values
    settled = np.isin(ds.PHASE.values, (PHASE_ASCENT, PHASE_DESCENT)) & (_since_inflexion(ds) >= 60.0)
    print(f"VERT_CURR_MODEL: quasi-steady ({_steady(ds).sum()} samples) max {np.abs(vc[_steady(ds)]).max() * 1e3:.3f}"
          f" mm/s; all settled profile samples (pycnocline included) max {np.abs(vc[settled]).max() * 1e3:.2f} mm/s")
    assert _steady(ds).sum() > 100
    assert np.abs(vc[_steady(ds)]).max() < 5e-4                  # still water: no vertical current
    assert np.abs(vc[settled]).max() < 1e-2                      # the steady model's lag in the pycnocline
    d["VERT_CURR_MODEL"] = d.VERT_CURR_MODEL.where(xr.DataArray(_steady(ds), dims="N_MEASUREMENTS"))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)
        binned = glidertest_tools.quant_binavg(d, var="VERT_CURR_MODEL", dz=5)
    meanw = binned.meanw.values[np.isfinite(binned.meanw.values) & (binned.NNz.values > 0)]
    print("binned VERT_CURR_MODEL [mm/s]:", np.round(meanw * 1e3, 3))
    assert meanw.size >= 3 and np.abs(meanw).max() < 3e-4


@pytest.mark.slow
def test_gliderflight_recovers_net_buoyancy(ds, truth):
    glidertest_tools = _glidertest()
    sc = truth["scenario"]
    st = _steady(ds)
    W_true = _samples(truth)["W"]
    # (a) no bladder, no volume: the steady balance from the file's pitch and w alone
    gm = _gliderflight_model(sc, truth["hull_volume"])
    d = glidertest_tools.calc_w_meas(ds)
    w = d.GLIDER_VERT_VELO_DZDT.values
    pitch = np.radians(ds.PITCH.values)
    alpha = gm.solve_for_angle_of_attack(pitch)
    U = w / np.sin(pitch + alpha)
    _, L, D = gm.compute_lift_and_drag(alpha, U, ds.DENSITY.values)
    B = D / np.sin(pitch + alpha)                                # FB - Fg of the steady glide
    errA = np.abs(B + W_true)[st]
    # (b) gliderflight's calibration of the hull volume from the file (pitch, w, bladder, density)
    cal = _gliderflight_model(sc, truth["hull_volume"] * 1.004, calibrate=True)
    cal.set_input_data(**_gf_data(ds, dhdt=w))
    cal.set_mask(~st)                                            # fit on the steady samples
    cal.xtol = 1e-10      # gliderflight scales Vg by 62 (m3): its default 1e-4 would stop 6 litres off
    Vg = cal.calibrate("Vg")["Vg"]
    cal.define(Vg=Vg)
    cal.solve(_gf_data(ds, dhdt=w))
    FB, Fg = cal.compute_FB_and_Fg(ds.PRES.values * 1e4, ds.DENSITY.values, ds.BLADDER_VOLUME.values)
    errB = np.abs((FB - Fg) + W_true)[st]
    print(f"net buoyancy from pitch and w: max error {errA.max() * 1e3:.2f} mN "
          f"(|W| up to {np.abs(W_true).max():.2f} N); calibrated Vg {Vg * 1e6:.1f} cc vs "
          f"{truth['hull_volume'] * 1e6:.1f} cc, net buoyancy max error {errB.max() * 1e3:.2f} mN")
    assert errA.max() < 0.02                                     # N: 2 g of a 50 kg glider
    assert Vg == pytest.approx(truth["hull_volume"], rel=2e-5)   # about 1 cc of 48.8 litres
    assert errB.max() < 0.01


def test_write_is_atomic_and_checks_the_folder(tmp_path, truth):
    sc = truth["scenario"]
    flight = og1_flight(truth)
    with pytest.raises(FileNotFoundError):
        write_og1(flight, tmp_path / "missing" / "x.nc", og1_meta(sc))
    target = tmp_path / "x.nc"
    target.write_bytes(b"old")
    with pytest.raises(TypeError):
        write_og1(flight, target, object())                       # fails while building
    assert target.read_bytes() == b"old"                          # the old file is untouched
    assert [q.name for q in tmp_path.iterdir()] == ["x.nc"]       # no temporary file left
    write_og1(flight_to_og1(flight, og1_meta(sc)), target)
    with xr.open_dataset(target) as d:
        assert d.sizes["N_MEASUREMENTS"] == flight.size


def test_phase_without_bladder_and_with_surfacings():
    """Depth rate alone: two yos with a surfacing between them; profile, direction and segment."""
    from glidermpc.glider.og1 import PHASE_SURFACING, phase_from_flight, profile_numbers
    t = np.arange(0.0, 800.0, 2.0)
    yo = lambda tt: np.where(tt < 200, 0.1 * tt, 20.0 - 0.1 * (tt - 200))      # noqa: E731  0 -> 20 -> 0 m
    z = np.where(t < 400, yo(t), yo(t - 400))
    phase = phase_from_flight(t, z, surface_depth=0.3)
    prof, direction, seg = profile_numbers(phase)
    assert set(np.unique(phase)) == {PHASE_DESCENT, PHASE_ASCENT, PHASE_INFLEXION, PHASE_SURFACING}
    assert (phase[(z > 0.5) & (t % 400 < 190)] == PHASE_DESCENT).all()
    assert (phase[(z > 0.5) & (t % 400 > 210)] == PHASE_ASCENT).all()
    assert (phase[z <= 0.3] == PHASE_SURFACING).all()
    assert np.max(prof) == 4 and (prof[phase == PHASE_SURFACING] == -9999).all()
    np.testing.assert_array_equal(np.unique(prof[prof > 0]), [1, 2, 3, 4])
    assert (direction[phase == PHASE_DESCENT] == 1).all() and (direction[phase == PHASE_ASCENT] == -1).all()
    # the start is already at the surface (segment 1); it surfaces mid-mission and at the end
    assert seg[0] == 1 and seg[t.size // 2] == 2 and seg[-1] == 3


def test_og1_module_needs_neither_sim_nor_xarray_to_import():
    import subprocess
    import sys
    code = ("import sys; sys.modules['xarray'] = None; sys.modules['netCDF4'] = None; sys.modules['gsw'] = None\n"
            "import glidermpc.glider.og1 as m\n"
            "assert not any(k == 'sim' or k.startswith('sim.') for k in sys.modules), 'og1 imported sim'\n"
            "try:\n    m.flight_to_og1({}, None)\nexcept ImportError as e:\n    assert 'og1' in str(e)\n"
            "else:\n    raise SystemExit('no ImportError')\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
