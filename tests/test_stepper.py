"""The rover on a DEM: placement, statics, slip and motion (issue 3)."""

import numpy as np
import pytest
from scipy.optimize import brentq

from rover_slip_env.physics import (
    RoverSim,
    available_rovers,
    available_soils,
    equilibrium_matrix,
    load_rover,
    load_soil,
    single_wheel,
)
from rover_slip_env.physics import terrain as T
from rover_slip_env.tools.limits import slope_progress, step_crossing

IARES = load_rover("iares")


def _flat(**kw):
    return T.flat(size=(8.0, 6.0), cell_size=0.1, origin=(-4.0, -3.0), **kw)


def test_flat_ground_weight_shared_and_equilibrium():
    sim = RoverSim(IARES, _flat())
    st = sim.initial_state()
    _, info = sim.step(st, np.zeros((1, 6)), 0.1)
    Mg = IARES.mass * 9.81
    assert info.loaded.all() and info.n_loaded[0] == 6 and info.stable[0]
    assert info.Fn.sum() == pytest.approx(Mg, rel=1e-9)
    pl = sim.place(st)
    f = np.stack([info.Fn, info.Ft, info.Fl], -1)
    A = equilibrium_matrix(pl.contacts - pl.com[:, None], pl.frames)
    res = np.linalg.norm(A[0] @ f[0].reshape(18) - [0, 0, Mg, 0, 0, 0])
    assert res <= 1e-9 * Mg


@pytest.mark.parametrize("angle,direction,yaw", [(5, 0, 0), (12, 37, 1.0), (20, 200, -2.0), (8, 90, 0.3)])
def test_uniform_slope_body_attitude_equals_slope(angle, direction, yaw):
    ter = T.slope(angle, direction, size=(8.0, 6.0), cell_size=0.1, origin=(-4.0, -3.0))
    sim = RoverSim(IARES, ter)
    pl = sim.place(sim.initial_state(0.3, -0.2, yaw))
    a, d = np.radians(angle), np.radians(direction)
    normal = np.array([-np.tan(a) * np.cos(d), -np.tan(a) * np.sin(d), 1.0])
    normal /= np.linalg.norm(normal)
    err = np.arccos(np.clip(pl.rotation[0, :, 2] @ normal, -1, 1))
    assert err <= 1e-6
    # and on the uniform slope the contact normals are the terrain normal too
    np.testing.assert_allclose(pl.frames[0, :, 0], np.tile(normal, (6, 1)), atol=2e-3)


def test_flat_straight_drive_slip_equals_single_wheel_rolling_resistance_balance():
    soil = load_soil("dry_sand")
    sim = RoverSim(IARES, _flat())
    st = sim.initial_state()
    omega = 2.0
    for _ in range(3):
        st, info = sim.step(st, np.full((1, 6), omega), 0.5)
    W = IARES.mass * 9.81 / 6
    R, b = IARES.wheel_radius, IARES.wheel_width
    # independent: the slip at which the single-wheel drawbar pull vanishes (shear = R_r)
    s_ref = brentq(lambda s: single_wheel(soil, R, b, W, s).drawbar_pull, 1e-9, 1.0, xtol=1e-14)
    np.testing.assert_allclose(info.slip[0], s_ref, atol=1e-6)
    # and the rover moves at the hub speed of that slip
    assert info.twist[0, 0] == pytest.approx(omega * R * (1 - s_ref), rel=1e-6)
    assert st.pose[0, 0] == pytest.approx(1.5 * omega * R * (1 - s_ref), rel=1e-6)


def test_slope_climb_slip_rises_then_the_rover_stalls():
    angles = np.arange(0.0, 26.0, 1.0)
    speed, slip = slope_progress(IARES, ["dry_sand", "wong_lete_sand"], angles, g=9.81)
    for i in range(2):
        moving = speed[i] > 0.02
        # strictly rising slip while the rover climbs, then a critical slope where it stalls
        assert np.all(np.diff(slip[i][moving]) > 0)
        assert moving[0] and not moving[-1]
        crit = angles[np.argmin(moving)]
        assert np.all(~moving[angles >= crit]) and np.all(slip[i][angles >= crit] > 0.95)
    # the firmer LETE sand climbs steeper than the paper's dry sand
    crit_dry = angles[np.argmin(speed[0] > 0.02)]
    crit_lete = angles[np.argmin(speed[1] > 0.02)]
    assert 5 <= crit_dry < crit_lete <= 25


def test_cross_slope_drifts_downhill_more_on_steeper_slopes():
    angles = np.array([2.0, 4.0, 6.0, 8.0])
    ters = [T.slope(a, 90.0, size=(8.0, 6.0), cell_size=0.1, origin=(-2.0, -3.0)) for a in angles]
    sim = RoverSim([IARES] * 4, ters, terrain_index=np.arange(4), soils=load_soil("wong_lete_sand"))
    st = sim.initial_state()
    for _ in range(12):
        st, _ = sim.step(st, np.full((4, 6), 2.0), 0.5)
    x, y = st.pose[:, 0], st.pose[:, 1]
    assert np.all(x > 0.9)
    drift_per_m = -y / x  # the slope rises along +y: downhill is -y
    assert np.all(drift_per_m > 0.01)
    assert np.all(np.diff(drift_per_m) > 0)


def test_step_small_climbed_high_blocks_on_dry_sand_firmer_soil_climbs():
    crossed = step_crossing(IARES, ["dry_sand", "marssim_sand"], [0.25, 0.5], g=9.81)
    assert crossed[0, 0]  # 0.25 R climbed on dry sand
    assert not crossed[0, 1]  # 0.5 R blocks on dry sand (the paper's Fig. 8)
    assert crossed[1, 1]  # the firmer MarsSim sand climbs it


def test_blocked_rover_is_immobilised_with_spinning_wheels():
    ter = T.step(0.05, 1.0, size=(4.0, 3.0), cell_size=0.01, origin=(-1.0, -1.5))
    sim = RoverSim(IARES, ter)
    st = sim.initial_state()
    for _ in range(30):
        st, info = sim.step(st, np.full((1, 6), IARES.max_wheel_rate), 0.5)
    assert info.immobilised[0] and info.saturated[0].all()
    assert np.linalg.norm(info.twist[0, :2]) < 1e-9


def test_soil_map_loose_patch_changes_only_the_wheels_on_it():
    ter = _flat(soils=["wong_lete_sand", "dry_sand"])
    labels = np.zeros(ter.shape, dtype=int)
    labels[:, ter.xs >= 0.8] = 1  # loose patch ahead of the rover
    ter = ter.with_soils(soil_labels=labels)
    sim = RoverSim(IARES, ter)
    st = sim.initial_state()
    _, before = sim.step(st, np.full((1, 6), 2.0), 0.1)
    st = sim.initial_state(x=0.4)  # front wheels (x = 0.9 m) on the patch, others not
    _, after = sim.step(st, np.full((1, 6), 2.0), 0.1)
    front, rest = [0, 1], [2, 3, 4, 5]
    assert np.all(after.sinkage[0, front] > 1.5 * before.sinkage[0, front])
    assert np.all(after.slip[0, front] > before.slip[0, front] + 0.05)
    np.testing.assert_allclose(after.sinkage[0, rest], before.sinkage[0, rest], rtol=0.1)
    assert np.all(np.abs(after.slip[0, rest] - before.slip[0, rest]) < 0.02)


def test_batched_equals_looped():
    rng = np.random.default_rng(3)
    rovers = [load_rover(n) for n in ("iares", "exomars", "exomader", "iares")]
    ters = [
        T.slope(10.0, 30.0, size=(8.0, 6.0), cell_size=0.05, origin=(-4.0, -3.0)),
        T.fractal(rms=0.03, seed=4, size=(8.0, 6.0), cell_size=0.05, origin=(-4.0, -3.0)),
        T.step(0.03, 0.6, size=(6.0, 4.0), cell_size=0.01, origin=(-2.0, -2.0)),
    ]
    tidx = np.array([0, 1, 2, 1])
    soils = [load_soil("dry_sand"), None, load_soil("lunar_nominal"), load_soil("wong_lete_sand")]
    g = np.array([9.81, 3.711, 1.62, 9.81])
    batch = RoverSim(rovers, ters, terrain_index=tidx, soils=soils, g=g)
    solo = [RoverSim([rovers[i]], [ters[tidx[i]]], soils=[soils[i]], g=g[i]) for i in range(4)]
    st = batch.initial_state(
        x=rng.uniform(-0.5, 0.5, 4), y=rng.uniform(-0.5, 0.5, 4), yaw=rng.uniform(-1, 1, 4)
    )
    sts = [st[i] for i in range(4)]
    for _ in range(6):
        rates = rng.uniform(-1, 1, (4, 6)) * batch.rover.max_wheel_rate[:, None]
        st, info = batch.step(st, rates, 0.5)
        for i in range(4):
            sts[i], inf_i = solo[i].step(sts[i], rates[i : i + 1], 0.5)
            np.testing.assert_allclose(st.pose[i], sts[i].pose[0], rtol=0, atol=1e-12)
            for name in ("Fn", "Ft", "Fl", "slip", "sinkage", "twist"):
                np.testing.assert_allclose(
                    getattr(info, name)[i], getattr(inf_i, name)[0], rtol=1e-12, atol=1e-12
                )


def _all_shipped():
    return [T.load_terrain(n) for n in T.available_terrains()]


@pytest.mark.parametrize(
    "N,steps,model",
    [
        (400, 25, "edres"),
        (10, 4, "coupled"),
        pytest.param(2000, 50, "edres", marks=pytest.mark.slow, id="100k"),
        pytest.param(2000, 50, "coupled", marks=pytest.mark.slow, id="100k-coupled"),
    ],
)
def test_robustness_random_steps_all_terrains_rovers_soils(N, steps, model):
    """N rovers x steps with random rates, zeros and reversals (the slow case: 100,000), for
    both rover models."""
    rng = np.random.default_rng(11)
    ters = _all_shipped()
    names = available_rovers()
    rovers = [load_rover(names[i % len(names)]) for i in range(N)]
    soil_names = available_soils()
    soils = [None if i % 4 == 0 else load_soil(soil_names[i % len(soil_names)]) for i in range(N)]
    tidx = rng.integers(0, len(ters), N)
    sim = RoverSim(
        rovers, ters, terrain_index=tidx, soils=soils, g=rng.choice([9.81, 3.711, 1.62], N), model=model
    )
    x0 = np.array([ters[k].extent[0] for k in tidx]) + rng.uniform(1.5, 15.0, N)
    st = sim.initial_state(x=x0, y=rng.uniform(-2.5, 2.5, N), yaw=rng.uniform(-np.pi, np.pi, N))
    lim = sim.rover.max_wheel_rate[:, None]
    for k in range(steps):
        mode = k % 5
        rates = rng.uniform(-1, 1, (N, 6)) * lim
        if mode == 1:
            rates[:] = 0.0
        elif mode == 2:
            rates = -rates
        elif mode == 3:
            rates[:, ::2] = 0.0
        st, info = sim.step(st, rates, float(rng.choice([0.1, 0.5, 1.0])))
        for name in ("Fn", "Ft", "Fl", "slip", "lateral_slip", "sinkage", "R_r", "R_b", "twist", "torque"):
            assert np.all(np.isfinite(getattr(info, name))), (k, name)
        assert np.all(np.isfinite(st.pose))
        assert np.all(np.abs(info.slip) <= 1.0)


def test_bad_dem_and_bad_input_refused():
    h = np.zeros((50, 50))
    h[3, 7] = np.nan
    with pytest.raises(T.TerrainError, match=r"'heights' has 1 non-finite value.*row j=3, column i=7"):
        T.Terrain(h, cell_size=0.1)
    tiny = T.flat(size=(0.5, 0.5), cell_size=0.05)
    with pytest.raises(ValueError, match="smaller than rover 'iares'"):
        RoverSim(IARES, tiny)
    sim = RoverSim(IARES, _flat())
    with pytest.raises(ValueError, match=r"wheel_rates\[0, 2\] = nan"):
        sim.step(sim.initial_state(), np.array([[1, 1, np.nan, 1, 1, 1.0]]), 0.1)
    with pytest.raises(ValueError, match="shape"):
        sim.step(sim.initial_state(), np.ones((2, 6)), 0.1)
    with pytest.raises(ValueError, match="dt"):
        sim.step(sim.initial_state(), np.ones((1, 6)), -1.0)


def test_changing_soil_or_gravity_between_steps_takes_effect():
    """The placement reused from the previous step must not outlive a change of settings."""
    sim = RoverSim(IARES, _flat())
    st, _ = sim.step(sim.initial_state(), np.full((1, 6), 2.0), 0.5)
    sim.set_soils(load_soil("wong_lete_sand"))
    sim.set_gravity(3.711)
    got, info = sim.step(st, np.full((1, 6), 2.0), 0.5)
    fresh = RoverSim(IARES, _flat(), soils=load_soil("wong_lete_sand"), g=3.711)
    ref, info_ref = fresh.step(st, np.full((1, 6), 2.0), 0.5)
    np.testing.assert_array_equal(got.pose, ref.pose)
    np.testing.assert_array_equal(info.sinkage, info_ref.sinkage)
    with pytest.raises(ValueError, match="read-only"):
        sim.g[0] = 1.0


def test_substeps_keep_a_long_step_from_jumping_an_edge():
    """A 0.05 m step blocks on dry sand whether the rover gets there in 0.25 s or 4 s steps."""
    ter = T.step(0.05, 1.5, size=(5.0, 3.0), cell_size=0.01, origin=(-1.0, -1.5))
    stops = []
    for dt in (0.25, 4.0):
        sim = RoverSim(IARES, ter)
        st = sim.initial_state()
        for _ in range(int(40 / dt)):
            st, info = sim.step(st, np.full((1, 6), IARES.max_wheel_rate), dt)
        if dt == 4.0:
            assert info.substeps[0] == 1  # stalled: no motion left to sub-step
        stops.append(st.pose[0, 0])
    front_hub = stops[0] + 0.5
    assert front_hub < 1.5  # stopped at the edge, not beyond
    assert stops[1] == pytest.approx(stops[0], abs=0.03)
    # and while moving freely, a 4 s step is cut into sub-steps of at most R/4
    sim = RoverSim(IARES, _flat())
    _, info = sim.step(sim.initial_state(), np.full((1, 6), IARES.max_wheel_rate), 4.0)
    assert info.substeps[0] >= 4.0 * 0.2 / (IARES.wheel_radius / 4)


def test_fine_options_make_blocking_independent_of_dt_and_speed():
    """At the DEFAULT options (edge refinement: 61-sample rim search and 2 mm sub-steps near
    a DEM edge only) a rover stops at the same place in front of a blocking step whatever its
    step length and wheel speed (before, this needed limits.FINE everywhere)."""
    rover = load_rover("exomader")
    ter = T.step(0.5 * rover.wheel_radius, 4.0, size=(6.0, 3.0), cell_size=0.01, origin=(2.0, -1.5))
    stops = []
    for dt, frac in ((0.25, 1.0), (1.0, 1.0), (0.5, 0.6)):
        sim = RoverSim(rover, ter, soils=load_soil("dry_sand"))
        st = sim.initial_state(x=3.6)
        for _ in range(int(12 / dt)):
            st, info = sim.step(st, np.full((1, 6), frac * rover.max_wheel_rate), dt)
        assert info.immobilised[0]
        stops.append(st.pose[0, 0])
    assert max(stops) - min(stops) < 1e-3
    # the rear wheel's rim is at the edge: blocked by the last pair of wheels
    rear_rim = stops[0] + min(x for x, _ in rover.hub_xy) + rover.wheel_radius
    assert 3.95 < rear_rim < 4.05


def test_edres_batch_rows_equal_their_own_single_runs():
    """The traction-limited re-solve iterates row by row: a row of a batch equals its own
    N = 1 evaluation to 1e-12, whatever its batch mates need (before, the loop stopped on the
    batch as a whole, so a row kept re-solving while a mate still saturated)."""
    ter = T.step(0.06, 0.6, size=(8.0, 6.0), cell_size=0.01, origin=(-4.0, -3.0))
    xs = [0.0, 0.02, 0.04, 0.06, 0.08, -1.0]
    rates = np.array(
        [[3.5] * 6, [3.5, 3.5, 0.0, 0.0, 3.5, 3.5], [1.0] * 6, [3.5, 1.0] * 3, [3.5] * 6, [2.0] * 6]
    )
    sim = RoverSim([IARES] * len(xs), ter)
    ev = sim.evaluate(sim.initial_state(x=xs), rates)
    sat = ev.wheels.saturated.sum(-1)
    assert sat.max() > 0 and len(set(sat.tolist())) > 1  # rows needing different re-solves
    for i, x in enumerate(xs):
        s1 = RoverSim(IARES, ter)
        e1 = s1.evaluate(s1.initial_state(x=x), rates[i : i + 1])
        np.testing.assert_allclose(ev.contacts.forces[i], e1.contacts.forces[0], rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(ev.twist[i], e1.twist[0], rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(ev.wheels.slip[i], e1.wheels.slip[0], rtol=1e-12, atol=1e-12)
