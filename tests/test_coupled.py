"""The kinematically coupled rover model (issue 10): RoverSim(model="coupled")."""

from dataclasses import replace

import numpy as np
import pytest
from scipy.optimize import brentq

from rover_slip_env.physics import RoverSim, load_rover, load_soil, single_wheel
from rover_slip_env.physics import terrain as T
from rover_slip_env.physics.coupled import energy_terms, motor_torque_limit, solve_coupled  # noqa: F401
from rover_slip_env.physics.rover import RoverError
from rover_slip_env.physics.wheel_forward import V_EPS, smooth_sign, wheel_forces
from rover_slip_env.physics.wheel_soil import saturation_force

IARES = load_rover("iares")
SAND = load_soil("dry_sand")
FL, FR, ML, MR, RL, RR = range(6)


def _flat():
    return T.flat(size=(8.0, 6.0), cell_size=0.1, origin=(-4.0, -3.0))


def _slope(deg, direction=0.0):
    return T.slope(deg, direction, size=(8.0, 6.0), cell_size=0.1, origin=(-4.0, -3.0))


def _ev(ter, rates, model="coupled", rover=IARES, x=0.0, y=0.0, yaw=0.0, **kw):
    sim = RoverSim(rover, ter, model=model, **kw)
    return sim, sim.evaluate(sim.initial_state(x, y, yaw), np.atleast_2d(np.asarray(rates, dtype=float)))


def _solution(sim, ev):
    """The quantities the energy balance and the slip check need, recomputed from the
    reported twist and the placement (independent of the solver's internals)."""
    pl = ev.placement
    V, Om = ev.twist[0, :3], ev.twist[0, 3:]
    p = pl.contacts[0] - pl.com[0]
    u = V + np.cross(Om, p)
    fr = pl.frames[0]
    return (
        u,
        np.einsum("wx,wx->w", u, fr[:, 0]),
        np.einsum("wx,wx->w", u, fr[:, 1]),
        np.einsum("wx,wx->w", u, fr[:, 2]),
    )


# --- flat ground, straight ---------------------------------------------------------------


def test_equal_rates_on_flat_slip_is_single_wheel_dp_zero_and_twist_is_edres():
    rates = np.full(6, 2.0)
    _, c = _ev(_flat(), rates)
    _, e = _ev(_flat(), rates, model="edres")
    Fn = c.contacts.forces[0, :, 0]
    assert Fn.sum() == pytest.approx(IARES.mass * 9.81, rel=1e-12)
    for i in range(6):
        s0 = brentq(
            lambda s, W=Fn[i]: float(single_wheel(SAND, 0.1, 0.1, W, s).drawbar_pull), 1e-6, 1.0, xtol=1e-15
        )
        assert abs(c.wheels.slip[0, i] - s0) <= 1e-9
    np.testing.assert_allclose(c.twist, e.twist, rtol=0, atol=1e-9 * np.abs(e.twist).max())
    assert not c.traction_limited[0] and c.contacts.stable[0]


def test_straight_slope_climbs_agree_with_edres_within_half_a_percent():
    """Uniform slopes 2-7 deg: forward speed of the coupled model within 0.5 % of EDRES.
    (EDRES shares traction by minimum norm, the coupled model by equal slip: the loads differ
    front to rear, so the speeds differ slightly.)"""
    for deg in (2.0, 4.0, 6.0, 7.0):
        _, c = _ev(_slope(deg), np.full(6, 2.0))
        _, e = _ev(_slope(deg), np.full(6, 2.0), model="edres")
        vc, ve = np.linalg.norm(c.twist[0, :3]), np.linalg.norm(e.twist[0, :3])
        assert abs(vc / ve - 1) < 5e-3, deg
        assert np.ptp(c.wheels.slip[0]) < 1e-9  # one hub speed, one rim speed: one slip


def test_rates_scaled_by_lambda_scale_the_twist():
    """Exact while every hub speed exceeds v_eps (equal rates, turning in place)."""
    for ter, rates in (
        (_flat(), np.full(6, 2.0)),
        (_flat(), np.array([2.0, -2.0] * 3)),
        (_slope(5.0), np.full(6, 3.0)),
    ):
        _, ref = _ev(ter, rates)
        for lam in (0.5, 1.1):
            _, c = _ev(ter, lam * rates)
            np.testing.assert_allclose(c.twist, lam * ref.twist, rtol=0, atol=1e-9 * np.abs(ref.twist).max())
            np.testing.assert_allclose(c.wheels.slip, ref.wheels.slip, rtol=0, atol=1e-9)
            assert not c.drive.motor_limited.any()


# --- locked and idle wheels --------------------------------------------------------------


def test_locked_wheel_on_a_moving_rover_slides_at_slip_minus_one_and_brakes():
    """Rear-left wheel locked, driving down a 10 deg slope: it is dragged (slip -1) and
    brakes with the soil's full shear along its sliding direction, plus R_r."""
    rates = np.full(6, 2.0)
    rates[RL] = 0.0
    sim, c = _ev(_slope(10.0, 180.0), rates)
    _, vn, vt, vl = _solution(sim, c)
    assert vt[RL] > 10 * V_EPS  # the wheel's hub moves over the ground
    assert c.wheels.slip[0, RL] == -1.0
    Fn = c.contacts.forces[0, RL, 0]
    cap = float(saturation_force(0.0, Fn, SAND, 0.1, 0.1))
    S = np.hypot(c.wheels.Ft_shear[0, RL], c.wheels.Fl_shear[0, RL])
    assert S == pytest.approx(cap, rel=1e-9)  # full shear, along -(v_t, v_l)
    assert c.wheels.Ft_shear[0, RL] == pytest.approx(-cap * vt[RL] / np.hypot(vt[RL], vl[RL]), rel=1e-9)
    assert c.contacts.forces[0, RL, 1] == pytest.approx(
        c.wheels.Ft_shear[0, RL] - c.wheels.R_r[0, RL], rel=1e-9
    )
    assert c.drive.torque[0, RL] < 0 and c.drive.power[0, RL] == 0.0  # held by the brake: no work
    _, free = _ev(_slope(10.0, 180.0), np.full(6, 2.0))
    assert c.twist[0, 0] < free.twist[0, 0]


def _distance(rates, model, T_end=10.0, dt=1.0):
    sim = RoverSim(IARES, _flat(), model=model)
    st = sim.initial_state(-1.0)
    x0 = st.pose[0, 0]
    for _ in range(int(T_end / dt)):
        st, _ = sim.step(st, np.atleast_2d(rates), dt)
    return st.pose[0, 0] - x0


def test_middle_pair_locked_goes_at_most_0_6_of_the_all_driven_distance():
    locked = np.array([2.0, 2.0, 0.0, 0.0, 2.0, 2.0])
    full = np.full(6, 2.0)
    ratio = _distance(locked, "coupled") / _distance(full, "coupled")
    assert ratio <= 0.6
    assert _distance(locked, "edres") / _distance(full, "edres") == pytest.approx(2 / 3, rel=1e-6)


def test_left_right_split_costs_more_energy_per_metre():
    def j_per_m(rates):
        _, c = _ev(_flat(), rates)
        return np.sum(np.abs(c.drive.power)) / np.linalg.norm(c.twist[0, :2])

    ratio = j_per_m(np.array([2.0, 1.0] * 3)) / j_per_m(np.full(6, 2.0))
    assert ratio >= 1.1


# --- symmetry, turning -------------------------------------------------------------------


def test_symmetric_commands_give_no_yaw_and_mirrored_commands_mirror_it():
    _, c = _ev(_slope(4.0), [2.0, 2.0, 1.0, 1.0, 2.5, 2.5])
    assert abs(c.twist[0, 1]) < 1e-12 and abs(c.twist[0, 5]) < 1e-12
    a = np.array([2.0, 1.0, 2.2, 0.8, 2.0, 1.5])
    mirror = a[[1, 0, 3, 2, 5, 4]]
    _, c1 = _ev(_flat(), a)
    _, c2 = _ev(_flat(), mirror)
    assert abs(c1.twist[0, 5]) > 1e-4
    assert c2.twist[0, 5] == pytest.approx(-c1.twist[0, 5], rel=1e-8)
    assert c2.twist[0, 0] == pytest.approx(c1.twist[0, 0], rel=1e-8)
    assert c2.twist[0, 1] == pytest.approx(-c1.twist[0, 1], abs=1e-12)


def test_turning_in_place_loads_the_corners_laterally_and_turns_slower_than_no_slip():
    w = 2.0
    _, c = _ev(_flat(), [-w, w] * 3)
    Fl = c.contacts.forces[0, :, 2]
    corners = [FL, FR, RL, RR]
    assert np.all(np.abs(Fl[corners]) > 10.0)  # N
    assert np.all(np.abs(Fl[[ML, MR]]) < 1e-9)
    no_slip = 2 * IARES.wheel_radius * w / 1.1  # rim speed difference / track
    yaw = c.twist[0, 5]
    assert 0 < yaw < 0.5 * no_slip
    assert np.linalg.norm(c.twist[0, :3]) < 1e-12


# --- energy, consistency -----------------------------------------------------------------


@pytest.mark.parametrize(
    "ter,rates",
    [
        (_slope(5.0, 30.0), [2.0, 1.2, 2.2, 1.0, 1.8, 1.3]),
        (_flat(), [-2.0, 2.0, -2.0, 2.0, -2.0, 2.0]),
        (T.step(0.02, 0.52, size=(8.0, 6.0), cell_size=0.01, origin=(-4.0, -3.0)), [2.0] * 6),
    ],
    ids=["slope-turn", "spin", "step-edge"],
)
def test_energy_balance_every_term_named(ter, rates):
    sim, c = _ev(ter, rates)  # step-edge: the front wheels' contact normals tilt ~13 deg back
    assert not c.traction_limited[0]
    u, vn, vt, vl = _solution(sim, c)
    w = c.wheels
    rim = IARES.wheel_radius * c.drive.wheel_rate[0]
    Fn = c.contacts.forces[0, :, 0]
    motor = np.sum(c.drive.torque[0] * c.drive.wheel_rate[0])
    terms = {
        "slip": np.sum(w.Ft_shear[0] * (rim - vt) - w.Fl_shear[0] * vl),
        "compaction": np.sum(w.R_r[0] * smooth_sign(vt / V_EPS) * vt),
        "bulldozing": np.sum(w.R_b[0] * smooth_sign(vl / V_EPS) * vl),
        "potential": IARES.mass * 9.81 * c.twist[0, 2],
        "normal": -np.sum(Fn * vn),
    }
    assert terms["slip"] > 0 and terms["compaction"] >= 0 and terms["bulldozing"] >= 0
    total = sum(terms.values())
    assert abs(motor - total) <= 1e-6 * abs(motor)
    if ter.name.startswith("step"):
        assert abs(terms["normal"]) > 1e-3 * abs(motor)  # the edge does work


def test_reported_slip_equals_slip_recomputed_from_twist_and_rates():
    sim, c = _ev(_slope(3.0, 60.0), [2.0, 0.5, 1.5, -0.3, 0.0, 2.5])
    _, vn, vt, vl = _solution(sim, c)
    rim = IARES.wheel_radius * c.drive.wheel_rate[0]
    ref = np.maximum(np.maximum(np.abs(rim), np.abs(vt)), V_EPS)
    sgn = np.where(rim != 0, np.sign(rim), np.sign(vt))
    np.testing.assert_allclose(c.wheels.slip[0], np.clip(sgn * (rim - vt) / ref, -1, 1), rtol=0, atol=1e-12)
    np.testing.assert_allclose(c.wheels.lateral_slip[0], np.clip(-vl / ref, -1, 1), rtol=0, atol=1e-12)


# --- motors ------------------------------------------------------------------------------


def test_motor_limit_slows_the_wheel_and_holds_the_torque_at_the_limit():
    weak = replace(IARES, motor_stall_torque=6.0, motor_no_load_speed=4.0, motor_power=40.0, name="weak")
    rates = np.full(6, 3.0)
    _, strong = _ev(_slope(6.0), rates)
    assert not strong.drive.motor_limited.any()
    need = strong.drive.torque[0]
    tl, _ = motor_torque_limit(3.0, 6.0, 4.0, 40.0)
    assert np.all(need > tl)  # the soil demands more than the weak motor has at 3 rad/s
    _, c = _ev(_slope(6.0), rates, rover=weak)
    w = c.drive.wheel_rate[0]
    assert np.all(w < 3.0 - 1e-3) and c.drive.motor_limited[0].all()
    lim, _ = motor_torque_limit(w, 6.0, 4.0, 40.0)
    np.testing.assert_allclose(c.drive.torque[0], lim, rtol=1e-6)
    assert c.twist[0, 0] < strong.twist[0, 0]


def test_bad_model_and_motor_values_refused_by_name():
    with pytest.raises(ValueError, match=r"model = 'wong'.*allowed: \['edres', 'coupled'\]"):
        RoverSim(IARES, _flat(), model="wong")
    with pytest.raises(RoverError, match=r"'motor_stall_torque' = -1.0.*finite number > 0"):
        replace(IARES, motor_stall_torque=-1.0)
    with pytest.raises(RoverError, match=r"'motor_no_load_speed' = 2.0.*> max_wheel_rate = 3.5"):
        replace(IARES, motor_no_load_speed=2.0)
    with pytest.raises(ValueError, match="v_eps"):
        RoverSim(IARES, _flat(), model="coupled", v_eps=0.0)


# --- continuity, limits, batching --------------------------------------------------------


def _max_jump(y):
    return np.max(np.abs(np.diff(y, axis=0)))


def test_forward_law_continuous_across_zero_rate_and_zero_speed():
    """Sweeps through R omega = 0 (hub moving) and v = 0 (wheel turning), and both at once:
    the largest jump between neighbouring samples halves when the spacing halves (no
    discontinuity) and stays below 1 N for a 1e-5 m/s spacing."""
    Fn = 245.0
    for sweep in ("rim", "v", "both"):
        jumps = []
        for n in (2001, 4001):
            s = np.linspace(-0.01, 0.01, n)
            rim = {"rim": s, "v": 0.05, "both": s}[sweep]
            vt = {"rim": 0.05, "v": s, "both": 0.7 * s}[sweep]
            vl = {"rim": 0.003, "v": 0.0, "both": -0.4 * s}[sweep]
            f = wheel_forces(SAND, 0.1, 0.1, Fn, vt, vl, rim, 9.81, V_EPS)
            jumps.append(max(_max_jump(f.Ft), _max_jump(f.Fl), _max_jump(f.torque / 0.1)))
        assert jumps[1] < 0.6 * jumps[0], sweep
        # slope below 3e5 N/(m/s) (R_r's ramp 1.5 R_r / v_eps ~ 8e4 plus the shear's ~ 2e5)
        assert jumps[0] < 3.0, sweep


def test_rover_twist_continuous_across_zero_rates():
    lam = np.linspace(-0.02, 0.02, 21)
    base = np.array([1.0, 0.4, 1.0, 0.4, 1.0, 0.4])
    sim = RoverSim(IARES, _flat(), model="coupled")
    st = sim.initial_state()
    tw = np.array([sim.evaluate(st, (k * base)[None]).twist[0] for k in lam])
    d = np.abs(np.diff(tw, axis=0)).max()
    # the twist moves by at most the rim-speed increment between samples
    assert d <= IARES.wheel_radius * (lam[1] - lam[0]) * 1.0 + 1e-12
    assert np.abs(tw[10]).max() < 1e-15  # all wheels held: at rest


def test_demand_beyond_the_soil_is_traction_limited_and_slides_back():
    # 30 deg of clayey soil (phi = 13 deg): the weight's pull exceeds what six saturated
    # wheels (plus their compaction resistance against sliding back) can hold
    sim, c = _ev(_slope(30.0), np.full(6, 2.0), soils=load_soil("wong_clayey_soil_thailand"))
    assert c.traction_limited[0] and not c.contacts.stable[0]
    V = c.twist[0, :3]
    assert np.linalg.norm(V) == pytest.approx(sim.slide_speed, rel=1e-9)
    assert V[0] < 0 and V[2] < 0  # down the slope
    # 10 deg: beyond EDRES's stall, the coupled rover is stalled to within v_eps
    _, c = _ev(_slope(10.0), np.full(6, 2.0))
    assert c.traction_limited[0] and np.linalg.norm(c.twist[0, :3]) < V_EPS


def test_batched_equals_looped():
    rovers = [IARES, load_rover("exomars"), load_rover("exomader"), IARES]
    ters = [
        _flat(),
        _slope(6.0, 45.0),
        T.step(0.03, 0.8, size=(8.0, 6.0), cell_size=0.02, origin=(-4.0, -3.0)),
    ]
    tidx = [0, 1, 2, 1]
    soils = [None, load_soil("wong_lete_sand"), None, load_soil("marssim_sand")]
    g = [9.81, 3.711, 9.81, 1.62]
    rng = np.random.default_rng(3)
    rates = rng.uniform(-1, 1, (3, 4, 6)) * np.array([r.max_wheel_rate for r in rovers])[:, None]
    rates[1, 2] = 0.0
    sim = RoverSim(rovers, ters, terrain_index=tidx, soils=soils, g=g, model="coupled")
    st = sim.initial_state(x=[0.0, -0.5, 0.2, 0.3], yaw=[0.0, 0.4, 0.1, -2.0])
    infos = []
    for k in range(3):
        st, info = sim.step(st, rates[k], 0.5)
        infos.append(info)
    for i in range(4):
        s1 = RoverSim(rovers[i], ters, terrain_index=[tidx[i]], soils=[soils[i]], g=g[i], model="coupled")
        st1 = s1.initial_state(x=[0.0, -0.5, 0.2, 0.3][i], yaw=[0.0, 0.4, 0.1, -2.0][i])
        for k in range(3):
            st1, inf1 = s1.step(st1, rates[k, i][None], 0.5)
            for name in ("Fn", "Ft", "Fl", "slip", "twist", "torque", "wheel_rate"):
                np.testing.assert_allclose(
                    getattr(infos[k], name)[i], getattr(inf1, name)[0], rtol=1e-12, atol=1e-12
                )
        np.testing.assert_allclose(st.pose[i], st1.pose[0], rtol=1e-12, atol=1e-12)


# --- environments ------------------------------------------------------------------------


def test_v1_envs_use_the_coupled_model_and_the_model_kwarg_overrides():
    import gymnasium as gym

    import rover_slip_env  # noqa: F401

    assert gym.make("RoverSlip/SlopeClimb-v1").unwrapped.core.sim.model == "coupled"
    assert gym.make("RoverSlip/SlopeClimb-v0").unwrapped.core.sim.model == "edres"
    assert gym.make("RoverSlip/SlopeClimb-v0", model="coupled").unwrapped.core.sim.model == "coupled"
    assert gym.make("RoverSlip/SlopeClimb-v1", model="edres").unwrapped.core.sim.model == "edres"
    with pytest.raises(ValueError, match=r"model = 'bekker'.*allowed: \['edres', 'coupled'\]"):
        gym.make("RoverSlip/SlopeClimb-v1", model="bekker")


def test_v1_sensors_hold_the_wheel_torques_and_energy_is_motor_work():
    import gymnasium as gym

    env = gym.make("RoverSlip/FlatTraction-v1", obs_mode="sensors")
    core = env.unwrapped.core
    obs, _ = env.reset(seed=2)
    assert obs.shape == (21,) and "wheel_torque" in core.obs_groups
    sl = core.obs_groups["wheel_torque"]
    ref_t = IARES.wheel_radius * IARES.mass * 9.81 / 6
    sim = RoverSim(IARES, core.terrains, model="coupled", soils=core.sim.soils[-1])
    st = core.state.copy()
    a = np.array([1.0, 0.5, 1.0, 0.5, 1.0, 0.5], dtype=np.float32)
    obs, _, _, _, info = env.step(a)
    _, ref = sim.step(st, (a * IARES.max_wheel_rate)[None].astype(float), core.dt)
    np.testing.assert_allclose(obs[sl], (ref.torque[0] / ref_t).astype(np.float32), rtol=1e-5, atol=1e-6)
    assert info["energy"] == pytest.approx(
        np.sum(np.abs(ref.torque[0] * ref.wheel_rate[0])) * core.dt, rel=1e-9
    )
    assert np.all(np.abs(obs[sl]) > 0.01)


def test_eval_limits_demo_accept_the_model():
    from rover_slip_env.tools import evaluate as E
    from rover_slip_env.tools.demo import build_parser

    assert E.build_parser().parse_args(["--model", "coupled"]).model == "coupled"
    sets = E.with_model(E.load_scenarios(["blocking"]), "coupled")
    assert all(sc.env_kwargs["model"] == "coupled" for s in sets for sc in s.scenarios)
    assert build_parser().parse_args(["--model", "coupled"]).model == "coupled"
    with pytest.raises(SystemExit):
        E.build_parser().parse_args(["--model", "wong"])


def test_rest_start_under_a_new_command_keeps_the_solution_and_cuts_the_iterations(monkeypatch):
    """Under a changed command the solver starts from the warm twist or from rest, whichever
    leaves the smaller residual (``solve_coupled(rest_start=)``): the equilibria reached are the
    same as from the warm twist alone (to the solver's tolerance), in fewer iterations under
    random commands (the warm twist of another command sits across the saturation kinks)."""
    import rover_slip_env.physics.stepper as stepper

    rng = np.random.default_rng(7)
    N = 12
    rates = rng.uniform(-1, 1, (6, N, 6)) * IARES.max_wheel_rate

    def run():
        sim = RoverSim([IARES] * N, _flat(), model="coupled")
        st = sim.initial_state(x=np.zeros(N))
        poses, iters = [], 0
        for k in range(len(rates)):
            st, info = sim.step(st, rates[k], 0.5)
            poses.append(st.pose.copy())
            iters += int(info.newton_iterations.sum())
        return np.array(poses), iters

    with_rest, it_rest = run()
    warm_only_solver = lambda *a, **k: solve_coupled(*a, **{**k, "rest_start": None})  # noqa: E731
    monkeypatch.setattr(stepper, "solve_coupled", warm_only_solver)
    warm_only, it_warm = run()
    np.testing.assert_allclose(with_rest, warm_only, rtol=0, atol=1e-9)
    assert it_rest < 0.8 * it_warm, (it_rest, it_warm)
