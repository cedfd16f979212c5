"""Sinkage as state (issue 11): the coupled model's dig-in (physics/sinkage_state.py)."""

from dataclasses import replace

import numpy as np
import pytest
from scipy.optimize import brentq

from rover_slip_env.physics import RoverSim, RoverState, load_rover, load_soil
from rover_slip_env.physics import terrain as T
from rover_slip_env.physics.coupled import energy_terms, sinking_motion  # noqa: F401
from rover_slip_env.physics.fit import read_wheel_csv
from rover_slip_env.physics.sinkage_state import (
    DEFAULT_DIG_IN,
    DigInParams,
    dig_in_rate,
    dig_in_target,
    fit_dig_in,
    relax,
)
from rover_slip_env.physics.wheel_forward import V_EPS, smooth_sign
from rover_slip_env.physics.wheel_soil import compaction_resistance, sinkage

IARES = load_rover("iares")
SAND = load_soil("dry_sand")
ROVERS = ("iares", "exomars", "exomader")


def _flat(L=12.0):
    return T.flat(size=(L, 6.0), cell_size=0.1, origin=(-4.0, -3.0))


def _slope(deg, direction=0.0):
    return T.slope(deg, direction, size=(8.0, 6.0), cell_size=0.1, origin=(-4.0, -3.0))


# --- the law and its calibration ---------------------------------------------------------


def test_refit_gives_the_shipped_dig_in_law_and_refutes_full_compaction():
    fit = fit_dig_in()
    for name in ("drive_coeff", "drive_exponent", "brake_coeff", "brake_exponent", "compaction_fraction"):
        assert getattr(fit.params, name) == pytest.approx(getattr(DEFAULT_DIG_IN, name), rel=1e-5), name
    # the law reproduces the measured depth increments (independent: the table's means)
    d = read_wheel_csv("configs/data/k10_smooth_wheel.csv")
    s, depth = d["slip"], d["wheel_depth_mm"]
    d0 = depth[np.abs(s) < 0.01].mean()
    for lvl in (0.23, 0.5, 0.75, 0.9):
        m = np.abs(s - lvl) < 0.01
        e, _ = dig_in_target(s[m].mean(), 0.058)
        assert 1000 * e == pytest.approx(depth[m].mean() - d0, abs=1.5)
    assert fit.drive["rms_mm"] < 1.0 and fit.drive["n"] == 15
    assert fit.drive["coeff_std"] < 0.1 * fit.drive["coeff"]
    # the whole dug depth as compacted rut (kappa = 1) misses the drawbar pulls by > 50 N rms
    assert fit.compaction["rms_N_kappa1"] > 50.0 > 1.0 > fit.compaction["rms_N"]
    assert 0.0 < fit.params.compaction_fraction < 0.05


def test_braking_dig_in_is_capped_and_flagged():
    R = 0.1
    e, cap = dig_in_target(np.array([-1.0, -0.5, 0.0, 0.5, 1.0]), R)
    assert cap.tolist() == [True, False, False, False, False]
    assert e[0] == pytest.approx(DEFAULT_DIG_IN.brake_cap * R, rel=1e-12)  # 0.62 R uncapped
    assert 0 < e[1] < DEFAULT_DIG_IN.brake_cap * R and e[2] == 0.0
    assert np.all(np.diff(e[2:]) > 0)
    with pytest.raises(ValueError, match="brake_cap"):
        replace(DEFAULT_DIG_IN, brake_cap=1.5)
    for bad in ("0.3", None):  # a clear ValueError, not numbers' TypeError
        with pytest.raises(ValueError, match="brake_cap"):
            replace(DEFAULT_DIG_IN, brake_cap=bad)
    assert replace(DEFAULT_DIG_IN, static_cap=float("inf")).static_cap == float("inf")
    with pytest.raises(ValueError, match="static_cap"):
        replace(DEFAULT_DIG_IN, static_cap=float("nan"))
    with pytest.raises(ValueError, match="drive_coeff"):
        DigInParams(drive_coeff=float("nan"), drive_exponent=1.0, brake_coeff=0.5, brake_exponent=2.0)


def test_static_cap_stops_the_runaway_on_a_soil_that_hardly_sinks():
    # heavy clay: 0.003 mm static sinkage under IARES's wheel load; the dig-in law, calibrated on
    # sand (dig-in up to 0.85 of the static datum), extrapolated to it runs the slip from 0.08 to
    # 0.998 within 0.1 s; capped at the static sinkage (static_cap=1, an option) the rover drives
    # at its EDRES slip
    soil = load_soil("wong_heavy_clay_wes")
    z_s = float(sinkage(IARES.mass * 9.81 / 6, soil, IARES.wheel_radius, IARES.wheel_width))
    assert 0 < z_s < 1e-5
    on = replace(DEFAULT_DIG_IN, static_cap=1.0)
    e, cap = dig_in_target(np.array([0.1, 0.5]), IARES.wheel_radius, on, z_s)
    assert cap.all() and np.allclose(e, z_s)
    e, cap = dig_in_target(np.array([0.1, 0.5]), IARES.wheel_radius, DEFAULT_DIG_IN, z_s)
    assert not cap.any() and np.all(e > 1e-3)  # the default: no static cap

    def run(params, backend="numpy"):
        sim = RoverSim([IARES], [_flat()], soils=[soil], model="coupled", backend=backend, dig_in=params)
        st, rates = sim.initial_state(), np.full((1, 6), IARES.max_wheel_rate)
        for _ in range(6):
            st, info = sim.step(st, rates, 0.02)
        return info

    ref = RoverSim([IARES], [_flat()], soils=[soil])
    edres = ref.step(ref.initial_state(), np.full((1, 6), IARES.max_wheel_rate), 0.02)[1]
    capped = run(on)
    assert np.all(np.abs(capped.slip - edres.slip) < 0.02) and capped.dig_in_capped.all()
    compiled = run(on, "numba")  # the compiled kernel caps alike
    np.testing.assert_allclose(compiled.slip, capped.slip, rtol=0, atol=1e-9)
    assert compiled.dig_in_capped.all()
    runaway = run(DEFAULT_DIG_IN)  # no cap (the default): the runaway
    assert np.all(runaway.slip > 0.9) and not runaway.dig_in_capped.any()


def test_relaxation_is_the_exact_exponential():
    # exact: two sub-steps compose into one (an explicit Euler step would not), any step length
    e0, et, L = 0.03, 0.01, 0.1
    for d1, d2 in [(0.01, 0.02), (0.3, 0.5), (2.0, 7.0)]:
        two = relax(relax(e0, et, d1, L), et, d2, L)
        assert two == pytest.approx(relax(e0, et, d1 + d2, L), rel=1e-14)
        assert et <= two <= e0
    assert relax(e0, et, 1.0, 0.0) == et  # off the ground: the target at once
    # the rate is the derivative of the update at zero distance
    h = 1e-7
    assert (relax(e0, et, 0.2 * h, L) - e0) / h == pytest.approx(dig_in_rate(e0, et, 0.2, L), rel=1e-6)


# --- behaviour of the rover ---------------------------------------------------------------


def _spin(rover, rates_fn, seconds=30.0, dt=0.5, deg=15.0):
    """A rover that cannot move: 15 deg of dry sand is beyond every default rover (stalled
    within the regularisation, wheels spinning). Returns the per-step largest sinkage, the
    dig-in, the total rim travel and the last info."""
    sim = RoverSim(rover, _slope(deg), model="coupled")
    st = sim.initial_state()
    zmax, rim, info = [], 0.0, None
    for k in range(int(round(seconds / dt))):
        w = rates_fn(k, info)
        st, info = sim.step(st, np.full((1, 6), w), dt)
        rim += w * rover.wheel_radius * dt
        zmax.append(float(np.max(info.sinkage[0])))
    return np.array(zmax), st.dig_in[0], rim, info, sim


def test_spinning_in_place_digs_in_monotonically():
    z, dig, _, info, sim = _spin(IARES, lambda k, i: IARES.max_wheel_rate)
    assert info.traction_limited[0] and np.all(info.slip[0] > 0.99)
    assert z[-1] - z[0] >= 5e-3
    assert np.all(np.diff(z) >= -1e-12)
    # it settles at the law's dig-in at full slip
    e_full, _ = dig_in_target(1.0, IARES.wheel_radius)
    np.testing.assert_allclose(dig, e_full, rtol=2e-3)


@pytest.mark.slow
def test_a_rate_cut_at_slip_over_0_6_bounds_the_dig_in():
    """Controller: start at 10 % of the max rate, halve the rates whenever the mean slip of
    the last step exceeded 0.6, else raise them by 25 % (up to the max). Bound: the dig-in
    grows at most like the law at its largest target e*(1) and shortest rut l_c(z_s) over the
    rim travel D, e <= e*(1) (1 - exp(-D / l_c)); and it stays below half the open-loop one."""
    wmax = IARES.max_wheel_rate
    state = {"w": 0.1 * wmax}

    def ctl(k, info):
        if info is not None:
            slip = float(np.mean(info.slip[0]))
            state["w"] = state["w"] * 0.5 if slip > 0.6 else min(1.25 * state["w"], wmax)
        return state["w"]

    z, dig, rim, info, sim = _spin(IARES, ctl)
    R = IARES.wheel_radius
    e_full, _ = dig_in_target(1.0, R)
    Fn = info.Fn[0]
    zs = sinkage(Fn, SAND, R, IARES.wheel_width)
    bound = e_full * (1.0 - np.exp(-rim / np.sqrt(2 * R * zs)))
    assert np.all(dig <= bound + 1e-9)
    assert np.max(dig) < 0.5 * e_full
    assert np.max(z) - z[0] < 10e-3  # stated bound: less than 10 mm beyond the first step's


def test_recovery_to_static_sinkage_over_one_contact_length_rolled():
    """Downhill at the slope where gravity pays the compaction resistance, the wheels roll
    without slip: a dug-in wheel recovers its static sinkage, ``e = e0 exp(-x / l_c)`` with x
    the distance rolled and ``l_c = sqrt(2 R z_s)``."""
    R, b, Mg = IARES.wheel_radius, IARES.wheel_width, IARES.mass * 9.81

    def balance(th):  # per wheel: weight's downhill pull minus R_r at the static sinkage
        Fn = Mg * np.cos(th) / 6
        return Mg * np.sin(th) / 6 - compaction_resistance(sinkage(Fn, SAND, R, b), SAND, R, b)

    th = brentq(balance, 0.01, 0.8)
    sim = RoverSim(IARES, _slope(np.degrees(th), 180.0), model="coupled")  # rising towards -x
    e0 = 0.02
    st = RoverState(np.zeros((1, 3)), np.zeros(1), np.full((1, 6), e0))
    w, dt = 2.0, 0.1
    x, e = 0.0, np.full(6, e0)
    for _ in range(12):
        st, info = sim.step(st, np.full((1, 6), w), dt)
        x += w * R * dt
        assert np.max(np.abs(info.slip[0])) < 0.01
        lc = np.sqrt(2 * R * sinkage(info.Fn[0], SAND, R, b))  # per wheel: the loads differ on the slope
        e = e * np.exp(-w * R * dt / lc)
        np.testing.assert_allclose(st.dig_in[0], e, atol=0.03 * e0)
    assert x > 2 * lc.max() and np.all(st.dig_in[0] < 0.2 * e0)


@pytest.mark.parametrize("name", [ROVERS[0], *(pytest.param(r, marks=pytest.mark.slow) for r in ROVERS[1:])])
def test_default_rovers_settle_on_flat_dry_sand_at_full_rate(name):
    """Settled: over 5 s after the first 10 s the slip changes by < 1e-4 and the sinkage by
    < 0.01 mm on every wheel; no runaway (slip < 0.9, an equilibrium, dig-in below the law's
    full-slip value)."""
    rover = load_rover(name)
    sim = RoverSim(rover, _flat(16.0), model="coupled", soils=SAND)
    st = sim.initial_state(x=-3.0)
    hist = []
    for _ in range(30):
        st, info = sim.step(st, np.full((1, 6), rover.max_wheel_rate), 0.5)
        hist.append((info.slip[0].copy(), info.sinkage[0].copy()))
    slip = np.array([h[0] for h in hist])
    sink = np.array([h[1] for h in hist])
    assert np.ptp(slip[20:], axis=0).max() < 1e-4
    assert np.ptp(sink[20:], axis=0).max() < 1e-5
    assert slip[-1].max() < 0.9 and not info.traction_limited[0]
    e_full, _ = dig_in_target(1.0, rover.wheel_radius)
    assert np.all(st.dig_in[0] > 0) and np.all(st.dig_in[0] < e_full)


# --- energy, geometry, EDRES --------------------------------------------------------------


@pytest.mark.parametrize("ter", [_flat(), _slope(6.0, 30.0)], ids=["flat", "slope"])
def test_energy_balance_closes_with_the_sinkage_term(ter):
    rates = np.array([[3.5, 3.0, 2.0, 2.6, 3.4, 1.2]])
    sim = RoverSim(IARES, ter, model="coupled")
    st = sim.initial_state()
    ev = sim.evaluate(st, rates)
    assert not ev.traction_limited[0]
    pl, d, w = ev.placement, ev.drive, ev.wheels
    rate = dig_in_rate(st.dig_in, d.dig_in_target, d.dig_in_speed, d.dig_in_length)
    sm = sinking_motion(pl, ev.contacts.loaded, rate)
    # velocities recomputed from the reported twist (not the solver's)
    V, Om = ev.twist[0, :3], ev.twist[0, 3:]
    p = pl.contacts[0] - pl.com[0]
    u = V + np.cross(Om, p)
    vn, vt, vl = (np.einsum("wx,wx->w", u, pl.frames[0][:, k]) for k in range(3))
    rim = IARES.wheel_radius * d.wheel_rate[0]
    Fn, Ft, Fl = (ev.contacts.forces[0, :, k] for k in range(3))
    motor = np.sum(d.torque[0] * d.wheel_rate[0])
    Mg = IARES.mass * 9.81
    terms = {
        "slip": np.sum(w.Ft_shear[0] * (rim - vt) - w.Fl_shear[0] * vl),
        "compaction": np.sum(w.R_r[0] * smooth_sign(vt / V_EPS) * vt),
        "bulldozing": np.sum(w.R_b[0] * smooth_sign(vl / V_EPS) * vl),
        "potential": Mg * (ev.twist[0, 2] + sm.velocity[0, 2]),
        "normal": -np.sum(Fn * vn),
        "sinkage": np.sum(Fn * rate[0] * pl.frames[0][:, 0, 2]),
        "sinking_shear": -np.sum(Ft * sm.tangential_velocity[0, :, 0] + Fl * sm.tangential_velocity[0, :, 1]),
    }
    assert terms["sinkage"] > 1e-3 * motor  # the wheels dig in: the term matters
    assert abs(motor - sum(terms.values())) <= 1e-6 * abs(motor)
    # the descent of G is the placement's: finite difference of the placement in the dig-in
    # (on level ground the placement's hub plane is the fit; on a slope the vertical hub
    # plane and the fit of normal velocities differ at O(1 - cos): 0.8 % at 6 deg)
    h = 1e-4
    com = [sim.place(RoverState(st.pose, st.time, st.dig_in + sgn * h * rate)).com[0, 2] for sgn in (1, -1)]
    tol = 1e-4 if ter.name.startswith("flat") else 2e-2
    assert (com[0] - com[1]) / (2 * h) == pytest.approx(sm.velocity[0, 2], rel=tol)


def test_edres_keeps_static_sinkage_and_ignores_a_dig_in():
    ter = _slope(5.0, 20.0)
    sim = RoverSim(IARES, ter, model="edres")
    st = sim.initial_state()
    assert st.dig_in is None
    rates = np.array([[3.0, 2.0, 3.0, 2.5, 1.0, 3.5]])
    new, info = sim.step(st, rates, 0.5)
    assert new.dig_in is None
    np.testing.assert_array_equal(
        info.sinkage[0],
        np.where(info.loaded[0], sinkage(info.Fn[0], SAND, IARES.wheel_radius, IARES.wheel_width), 0),
    )
    assert not info.dig_in_capped.any()
    # the contact points lie on the surface (the rim touches it) and a dig-in changes nothing
    c = info.placement.contacts[0]
    np.testing.assert_allclose(c[:, 2], ter.height(c[:, 0], c[:, 1]), atol=1e-12)
    sim2 = RoverSim(IARES, ter, model="edres")
    new2, info2 = sim2.step(RoverState(st.pose, st.time, np.full((1, 6), 0.05)), rates, 0.5)
    np.testing.assert_array_equal(new2.pose, new.pose)
    for k in ("Fn", "Ft", "slip", "sinkage", "twist"):
        np.testing.assert_array_equal(getattr(info2, k), getattr(info, k))


def test_placement_lowers_the_rover_by_the_dig_in():
    sim = RoverSim(IARES, _flat(), model="coupled")
    st = sim.initial_state()
    p0 = sim.place(st)
    p1 = sim.place(RoverState(st.pose, st.time, np.full((1, 6), 0.01)))
    np.testing.assert_allclose(p1.hubs[..., 2], p0.hubs[..., 2] - 0.01, atol=1e-12)
    np.testing.assert_allclose(p1.contacts[..., 2], p0.contacts[..., 2] - 0.01, atol=1e-12)
    np.testing.assert_allclose(p1.com[..., 2], p0.com[..., 2] - 0.01, atol=1e-12)


def test_dig_in_law_from_sim_options_table():
    from rover_slip_env.physics.stepper import check_sim_options

    sim = RoverSim(IARES, _flat(), model="coupled", dig_in={"compaction_fraction": 0.3})
    assert sim.dig_in.compaction_fraction == 0.3 and sim.dig_in.drive_coeff == DEFAULT_DIG_IN.drive_coeff
    with pytest.raises(ValueError, match="kappa"):
        check_sim_options({"dig_in": {"kappa": 1.0}})
    with pytest.raises(ValueError, match="compaction_fraction = 2.0"):
        check_sim_options({"dig_in": {"compaction_fraction": 2.0}})


def test_the_module_does_not_shadow_the_public_sinkage_function():
    import rover_slip_env.physics as P
    from rover_slip_env.physics import wheel_soil

    assert P.sinkage is wheel_soil.sinkage and P.DigInParams is DigInParams


def test_rover_state_ops_carry_the_dig_in():
    a = RoverState(np.zeros((2, 3)), np.zeros(2), np.arange(12.0).reshape(2, 6))
    b = RoverState(np.ones((1, 3)), np.ones(1))
    c = RoverState.concatenate([a, b])
    assert c.dig_in.shape == (3, 6) and np.all(c.dig_in[2] == 0) and np.all(c.dig_in[1] == a.dig_in[1])
    assert np.all(c[1].dig_in == a.dig_in[1]) and c[1:].dig_in.shape == (2, 6)
    cp = a.copy()
    cp.dig_in[0, 0] = -1
    assert a.dig_in[0, 0] == 0
    w = RoverState.where(np.array([True, False]), a, RoverState(np.ones((2, 3)), np.ones(2)))
    assert np.all(w.dig_in[0] == a.dig_in[0]) and np.all(w.dig_in[1] == 0) and np.all(w.pose[1] == 1)


def test_v1_env_carries_the_dig_in_and_reset_clears_it():
    import gymnasium as gym

    import rover_slip_env  # noqa: F401

    env = gym.make("RoverSlip/FlatTraction-v1")
    env.reset(seed=0)
    core = env.unwrapped.core
    for _ in range(3):
        env.step(np.ones(env.action_space.shape, dtype=np.float32))
    assert core.state.dig_in is not None and np.all(core.state.dig_in > 1e-3)
    env.reset(seed=1)
    assert np.all(core.state.dig_in == 0)
    env.close()
