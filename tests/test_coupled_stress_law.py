"""The coupled rover model on the Wong-Reece stress law (issue 14b): one law dispatch in
``wheel_forces``, the unified ``WheelForces``, equilibrium and energy on a stress-law soil."""

import numpy as np
import pytest
from scipy.optimize import brentq

from rover_slip_env.physics import RoverSim, load_rover, load_soil, wong_reece_single_wheel
from rover_slip_env.physics import terrain as T
from rover_slip_env.physics.coupled import energy_terms  # noqa: F401
from rover_slip_env.physics.soil import SoilBatch
from rover_slip_env.physics.wheel_forward import WheelForces, wheel_forces
from rover_slip_env.physics.wong_reece import WongReeceWheelForces, wong_reece_wheel_forces

IARES = load_rover("iares")
SAND = load_soil("dry_sand")
K10WR = load_soil("k10_sand_wong_reece")
FIELDS = tuple(WheelForces.__dataclass_fields__)


def _flat():
    return T.flat(size=(8.0, 6.0), cell_size=0.1, origin=(-4.0, -3.0))


def _kinematics(rng, shape):
    rim = rng.uniform(-0.2, 0.2, shape)
    vt = rim * rng.uniform(-0.5, 1.5, shape)
    vl = rng.uniform(-0.05, 0.05, shape)
    Fn = rng.uniform(-10.0, 300.0, shape)  # some unloaded wheels
    rim[0, 0], vt[0, 0], vl[0, 0] = 0.0, 0.0, 0.0  # a wheel at rest
    return Fn, vt, vl, rim


def test_mixed_batch_equals_each_law_alone_on_its_rows():
    rng = np.random.default_rng(3)
    shape = (5, 6)
    soils = [SAND, K10WR, SAND.replace(law="wong_reece"), load_soil("wong_lete_sand")]
    labels = rng.integers(0, len(soils), shape)
    labels[0, :2] = (0, 1)
    batch = SoilBatch.stack(soils).take(labels)
    Fn, vt, vl, rim = _kinematics(rng, shape)
    got = wheel_forces(batch, 0.1, 0.1, Fn, vt, vl, rim, 9.81, 1e-3)
    assert type(got) is WheelForces
    for i, j in np.ndindex(shape):
        so = soils[labels[i, j]]
        one = wheel_forces(so, 0.1, 0.1, Fn[i, j], vt[i, j], vl[i, j], rim[i, j], 9.81, 1e-3)
        for k in FIELDS:
            np.testing.assert_allclose(
                getattr(got, k)[i, j], getattr(one, k), rtol=1e-12, atol=1e-12, err_msg=k
            )
        if so.law == "wong_reece":  # the dispatch runs the stress law itself on these rows
            wr = wong_reece_wheel_forces(so, 0.1, 0.1, Fn[i, j], vt[i, j], vl[i, j], rim[i, j], 9.81, 1e-3)
            for k in FIELDS:
                np.testing.assert_allclose(getattr(got, k)[i, j], getattr(wr, k), rtol=1e-12, atol=1e-12)
    # the stacked perturbation shape of the coupled solver, (K, N, 6), mixed too
    stack = np.stack([Fn, Fn * 1.01])
    got2 = wheel_forces(batch, 0.1, 0.1, stack, vt, vl, rim, 9.81, 1e-3)
    np.testing.assert_allclose(got2.Ft[0], got.Ft, rtol=1e-12, atol=1e-12)
    assert got2.Ft.shape == (2,) + shape


def test_stress_law_result_fills_the_wheel_forces_contract():
    """Ft = Ft_shear - d R_r, Fl = Fl_shear - R_b v_l / max(|v_l|, v_eps), Fn <= 0 gives 0
    (but the slip angle)."""
    rng = np.random.default_rng(5)
    Fn, vt, vl, rim = _kinematics(rng, (4, 6))
    ve = 1e-3
    r = wong_reece_wheel_forces(K10WR, 0.1, 0.1, Fn, vt, vl, rim, 9.81, ve)
    assert isinstance(r, WheelForces) and isinstance(r, WongReeceWheelForces)
    d = np.where(np.abs(rim) >= np.abs(vt), np.where(rim < 0, -1.0, 1.0), np.sign(vt))
    out = np.abs(rim + vt) >= ve  # outside the blend band of the travel direction
    assert out.sum() >= 20 and not out[0, 0]
    np.testing.assert_allclose(r.Ft[out], (r.Ft_shear - d * r.R_r)[out], rtol=0, atol=1e-12)
    np.testing.assert_allclose(r.Fl, r.Fl_shear - r.R_b * vl / np.maximum(np.abs(vl), ve), rtol=0, atol=1e-12)
    assert np.all(r.R_r >= 0) and np.all(r.R_b >= 0)
    off = Fn <= 0
    for k in FIELDS:  # slip_angle is the hub's kinematics (both laws report it unloaded too)
        if k != "slip_angle":
            assert np.all(np.asarray(getattr(r, k))[off] == 0), k
    # the axle torque is the shear's moment, not R Ft_shear (the stress law's shear acts
    # around the arc): for a driven, loaded wheel it exceeds R Ft_shear
    drive = (~off) & (rim > 0) & (vt > 0) & (vt < rim)
    assert drive.any() and np.all(r.torque[drive] > 0.1 * r.Ft_shear[drive])
    assert np.all(np.abs(r.torque[drive] - 0.1 * r.Ft_shear[drive]) > 0)


def test_stress_law_forces_continuous_where_the_travel_direction_switches():
    """A held wheel (R omega = 0) whose hub passes through rest, and a wheel spun backwards at
    its hub's forward speed: Ft continuous (steps of 1e-6 v_eps change it by < 1e-4 R_r), 0 at
    the symmetric point, the one-frame value outside the band."""
    ve = 1e-3
    for rim0 in (0.0, -0.05):
        vt = -rim0 + ve * np.array([-2.0, -1.0, -1e-6, 0.0, 1e-6, 1.0, 2.0])
        r = wong_reece_wheel_forces(K10WR, 0.1, 0.1, 245.25, vt, 0.0, rim0, 9.81, ve)
        rr = r.R_r[3]
        assert abs(r.Ft[4] - r.Ft[2]) < 1e-4 * rr and abs(r.Ft[3] - 0.5 * (r.Ft[2] + r.Ft[4])) < 1e-4 * rr
        np.testing.assert_allclose(r.Ft[[0, 1]], r.Ft_shear[[0, 1]] + r.R_r[[0, 1]], rtol=1e-12)
        np.testing.assert_allclose(r.Ft[[5, 6]], r.Ft_shear[[5, 6]] - r.R_r[[5, 6]], rtol=1e-12)
        assert np.all(np.diff(r.Ft[1:6]) < 0)  # across the band: the blend, monotone
        if rim0 == 0:  # a held wheel: constant beyond the band (skidding at s = -1)
            assert np.all(np.diff(r.Ft) <= 0)
    assert wong_reece_wheel_forces(K10WR, 0.1, 0.1, 245.25, 0.0, 0.0, 0.0).Ft == 0


def test_held_rover_on_flat_stress_law_soil_rests():
    """Wheels held (rates 0) on flat ground after driving: the rover rests, not traction-limited
    (before the blend of the travel direction it slid back at the sliding speed)."""
    sim = RoverSim(IARES, _flat(), model="coupled", soils=K10WR)
    st, _ = sim.step(sim.initial_state(0.0, 0.0, 0.0), np.full((1, 6), 2.0), 0.5)
    ev = sim.evaluate(st, np.zeros((1, 6)))
    assert not ev.traction_limited[0]
    assert np.abs(ev.twist[0]).max() < 1e-9 and np.abs(ev.wheels.Ft[0]).max() < 1e-9 * IARES.mass * 9.81


def test_equal_rates_on_flat_stress_law_soil_slip_is_the_single_wheel_dp_zero_root():
    """IARES on the fitted K10 stress-law soil: every wheel's net longitudinal force ~0 and its
    slip is the root of wong_reece_single_wheel(...).Ft == 0 at the wheel's load (brentq,
    xtol 1e-15); tolerance 1e-9 on the slip (the solver stops at 1e-12 M g on the force)."""
    sim = RoverSim(IARES, _flat(), model="coupled", soils=K10WR)
    ev = sim.evaluate(sim.initial_state(0.0, 0.0, 0.0), np.full((1, 6), 2.0))
    assert not ev.traction_limited[0]
    Fn = ev.contacts.forces[0, :, 0]
    mg = IARES.mass * 9.81
    assert Fn.sum() == pytest.approx(mg, rel=1e-12)
    assert np.all(np.abs(ev.wheels.Ft[0]) <= 1e-9 * mg)
    R, b = IARES.wheel_radius, IARES.wheel_width
    for i in range(6):
        s0 = brentq(
            lambda s, W=Fn[i]: float(wong_reece_single_wheel(K10WR, R, b, W, s).Ft), 1e-6, 1.0, xtol=1e-15
        )
        assert abs(ev.wheels.slip[0, i] - s0) <= 1e-9
    # the first-order law on the same soil's Bekker fields gives another slip: the law is used
    bj = RoverSim(IARES, _flat(), model="coupled", soils=K10WR.replace(law="bekker_janosi"))
    ev_bj = bj.evaluate(bj.initial_state(0.0, 0.0, 0.0), np.full((1, 6), 2.0))
    assert abs(ev_bj.wheels.slip[0, 0] - ev.wheels.slip[0, 0]) > 1e-3


def test_stress_law_soil_beyond_the_rover_is_traction_limited_not_nan():
    """dry_sand on the stress law: IARES's 0.1 m wheels at 245 N sink ~56 mm and no slip gives
    a positive drawbar pull (brentq has no root), so no equilibrium: traction-limited."""
    soil = SAND.replace(law="wong_reece")
    R, b = IARES.wheel_radius, IARES.wheel_width
    pulls = [float(wong_reece_single_wheel(soil, R, b, 245.25, s).Ft) for s in np.linspace(0.0, 1.0, 11)]
    assert max(pulls) < 0
    sim = RoverSim(IARES, _flat(), model="coupled", soils=soil)
    ev = sim.evaluate(sim.initial_state(0.0, 0.0, 0.0), np.full((1, 6), 2.0))
    assert ev.traction_limited[0] and np.all(np.isfinite(ev.twist))


def test_energy_balance_on_the_stress_law():
    """P_motor = slip + compaction + bulldozing + potential + normal on a stress-law soil
    (slope and turn), each term recomputed from the reported twist and the placement: the
    balance is the rigid-body power of the contact forces against the weight's, so it checks
    the equilibrium the solver found with the stress law's forces."""
    ter = T.slope(3.0, 30.0, size=(8.0, 6.0), cell_size=0.1, origin=(-4.0, -3.0))
    sim = RoverSim(IARES, ter, model="coupled", soils=K10WR)
    c = sim.evaluate(sim.initial_state(0.0, 0.0, 0.0), np.array([[2.0, 1.6, 2.0, 1.6, 2.0, 1.6]]))
    assert not c.traction_limited[0]
    pl = c.placement
    u = c.twist[0, :3] + np.cross(c.twist[0, 3:], pl.contacts[0] - pl.com[0])
    fr = pl.frames[0]
    vn, vt, vl = (np.einsum("wx,wx->w", u, fr[:, k]) for k in range(3))
    w = c.wheels
    om = c.drive.wheel_rate[0]
    rim = IARES.wheel_radius * om
    Fn = c.contacts.forces[0, :, 0]
    motor = np.sum(c.drive.torque[0] * om)
    d = np.where(np.abs(rim) >= np.abs(vt), np.sign(rim), np.sign(vt))
    terms = {
        "slip": np.sum(w.torque[0] * om - w.Ft_shear[0] * vt - w.Fl_shear[0] * vl),
        "compaction": np.sum(d * w.R_r[0] * vt),
        "bulldozing": np.sum(w.R_b[0] * vl**2 / np.maximum(np.abs(vl), sim.v_eps)),
        "potential": IARES.mass * 9.81 * c.twist[0, 2],
        "normal": -np.sum(Fn * vn),
    }
    assert terms["slip"] > 0 and terms["compaction"] > 0 and terms["bulldozing"] > 0
    assert abs(motor - sum(terms.values())) <= 1e-6 * abs(motor)
    # and the shear dissipation is not the first-order form Ft_shear (R omega - v_t): the
    # stress law's torque carries the shear's moment around the arc
    fo = np.sum(w.Ft_shear[0] * (rim - vt) - w.Fl_shear[0] * vl)
    assert abs(fo - terms["slip"]) > 1e-3 * abs(motor)


def test_coupled_robustness_short_on_stress_law_soils():
    """8 rovers x 4 steps on shipped terrains, random rates with zeros and reversals, every
    wheel on a stress-law soil (the fitted K10 sand, dry sand and Lete sand on the law):
    finite observables, |slip| <= 1."""
    rng = np.random.default_rng(7)
    ters = [T.load_terrain(n) for n in T.available_terrains()]
    soils = [K10WR, SAND.replace(law="wong_reece"), load_soil("wong_lete_sand").replace(law="wong_reece")]
    N = 8
    names = ["iares", "exomars", "exomader"]
    rovers = [load_rover(names[i % 3]) for i in range(N)]
    tidx = rng.integers(0, len(ters), N)
    sim = RoverSim(rovers, ters, terrain_index=tidx, soils=[soils[i % 3] for i in range(N)], model="coupled")
    x0 = np.array([ters[k].extent[0] for k in tidx]) + rng.uniform(1.5, 15.0, N)
    st = sim.initial_state(x=x0, y=rng.uniform(-2.5, 2.5, N), yaw=rng.uniform(-np.pi, np.pi, N))
    lim = sim.rover.max_wheel_rate[:, None]
    for k in range(4):
        rates = rng.uniform(-1, 1, (N, 6)) * lim
        if k == 1:
            rates[:] = 0.0
        elif k == 2:
            rates = -rates
        elif k == 3:
            rates[:, ::2] = 0.0
        st, info = sim.step(st, rates, 0.5)
        for name in ("Fn", "Ft", "Fl", "slip", "lateral_slip", "sinkage", "R_r", "R_b", "twist", "torque"):
            assert np.all(np.isfinite(getattr(info, name))), (k, name)
        assert np.all(np.isfinite(st.pose)) and np.all(np.abs(info.slip) <= 1.0)
