"""The compiled coupled-model evaluation (issue 13): kernel.coupled.coupled_eval_row against the
numpy reference RoverSim(model="coupled").evaluate, row by row, from identical placements and
warm starts.

Tolerances. Converged rows agree to 1e-9 on every field (the two implementations differ in
rounding only: summation order, elimination / Cholesky vs LAPACK; the LM iterates end at the
same root, polished to rounding). Two fields of a row that ends on the slide-back rule (no
equilibrium; ``traction_limited`` with a residual above LIMIT_TOL) do not agree: its best
least-squares ``residual`` (the LM stops after 20 steps without progress on a flat merit, and
its accept/reject decisions at the rounding level of the merit differ: 188 N vs 225 N measured)
and so its ``newton_iterations``; the test holds both residuals above LIMIT_TOL. Its reported
motion, loads and rates are solved from rest and agree to 1e-9.
"""

import itertools
from dataclasses import replace

import numpy as np
import pytest

from rover_slip_env.physics import RoverSim, load_rover, load_soil
from rover_slip_env.physics import terrain as T
from rover_slip_env.physics.coupled import LIMIT_TOL, motor_torque_limit
from rover_slip_env.physics.kernel import layout as L
from rover_slip_env.physics.kernel import wheel_forward as KW
from rover_slip_env.physics.kernel.coupled import OK, STRESS_LAW, coupled_eval_rows, make_scratch
from rover_slip_env.physics.sinkage_state import DEFAULT_DIG_IN, dig_in_target, relax, relaxation_length
from rover_slip_env.physics.soil import SoilBatch
from rover_slip_env.physics.terrain import load_terrain
from rover_slip_env.physics.wheel_forward import wheel_forces
from rover_slip_env.physics.wheel_soil import bulldozing_resistance, compaction_resistance, sinkage

IARES = load_rover("iares")
EXOMARS = load_rover("exomars")
EXOMADER = load_rover("exomader")
WEAK = replace(IARES, motor_stall_torque=6.0, motor_no_load_speed=4.0, motor_power=40.0, name="weak")
GRID = dict(size=(8.0, 6.0), cell_size=0.1, origin=(-4.0, -3.0))


def _scenarios():
    """One row per case: (rover, terrain index, soil or None, x, y, yaw, rates)."""
    ters = [
        T.flat(**GRID),
        T.slope(6.0, 45.0, **GRID),
        T.step(0.03, 0.8, size=(8.0, 6.0), cell_size=0.02, origin=(-4.0, -3.0)),
        load_terrain("crater_field"),
        T.slope(30.0, 0.0, **GRID),
        T.slope(10.0, 0.0, **GRID),
    ]
    clay = load_soil("wong_clayey_soil_thailand")
    rng = np.random.default_rng(13)
    rows = [
        (IARES, 0, None, 0.0, 0.0, 0.0, np.full(6, 2.0)),  # flat, straight
        (IARES, 1, None, 0.1, -0.2, 0.3, rng.uniform(0.5, 3.0, 6)),  # slope, unequal rates
        (EXOMARS, 2, None, 0.05, 0.0, 0.0, np.full(6, 1.0)),  # front wheels on the step edge
        (EXOMADER, 3, None, -6.0, 0.5, 0.7, rng.uniform(-2.0, 4.0, 6)),  # crater_field
        (WEAK, 0, None, 0.0, 0.5, -0.4, np.full(6, 3.0)),  # motor limits bind
        (IARES, 4, clay, 0.0, 0.0, 0.0, np.full(6, 2.0)),  # no equilibrium: slide-back rule
        (IARES, 0, load_soil("marssim_sand"), 0.2, 0.0, 1.0, np.array([2.0, -1.0, 0.0, 2.5, 1.0, 3.0])),
        (IARES, 5, None, 0.0, 0.0, 0.0, np.full(6, 2.0)),  # stalled within the regularisation
        (EXOMARS, 0, None, 0.0, 0.0, 0.0, np.array([2.0, -2.0, 2.0, -2.0, 2.0, -2.0])),  # turn in place
    ]
    return ters, rows


@pytest.fixture(scope="module")
def case():
    ters, rows = _scenarios()
    rovers = [r[0] for r in rows]
    sim = RoverSim(
        rovers, ters, terrain_index=[r[1] for r in rows], soils=[r[2] for r in rows], model="coupled"
    )
    st = sim.initial_state(x=[r[3] for r in rows], y=[r[4] for r in rows], yaw=[r[5] for r in rows])
    dig = np.zeros((sim.n, 6))
    dig[0] = [0.004, 0.0, 0.002, 0.006, 0.0, 0.001]  # dig-in state on the first row
    st = replace(st, dig_in=dig)
    om = np.stack([r[6] for r in rows])
    return sim, st, om


def _kernel(sim, st, om, recs, pl):
    """Kernel evaluation of every row from the state records ``recs`` (updated in place) at
    the numpy placement ``pl``; the EDRES evaluation for the cold rows from numpy."""
    idx = np.arange(sim.n)
    ed = sim._evaluate_edres(st, om, idx, pl)
    eds = np.zeros(sim.n, L.EVAL_DTYPE)
    eds["twist"] = ed.twist
    eds["forces"] = ed.contacts.forces
    outs = np.zeros(sim.n, L.EVAL_DTYPE)
    codes = np.full(sim.n, -1, dtype=np.int64)
    args = (
        L.pack_rovers(sim), L.pack_options(sim).reshape(1), L.pack_soils(sim.soils),
        L.placement_to_records(pl), recs, np.ascontiguousarray(om), eds, outs, codes, *make_scratch(),
    )
    coupled_eval_rows(*args)
    return outs, codes, args


def _numpy_fields(ev):
    pl = ev.placement
    V, Om = ev.twist[:, None, :3], ev.twist[:, None, 3:]
    u = V + np.cross(Om, pl.contacts - pl.com[:, None])
    w, d = ev.wheels, ev.drive
    return {
        "forces": ev.contacts.forces, "loaded": ev.contacts.loaded, "stable": ev.contacts.stable,
        "residual": ev.contacts.residual, "sinkage": w.sinkage, "R_r": w.R_r, "R_b": w.R_b,
        "F_t_shear": w.Ft_shear, "F_l_shear": w.Fl_shear, "sigma": w.sigma, "slip": w.slip,
        "lateral_slip": w.lateral_slip, "saturated": w.saturated,
        "v_t": np.einsum("nwx,nwx->nw", u, pl.frames[..., 1, :]),  # from the twist: independent
        "v_l": np.einsum("nwx,nwx->nw", u, pl.frames[..., 2, :]),
        "hub_velocity": ev.hub_velocity, "twist": ev.twist, "traction_limited": ev.traction_limited,
        "torque": d.torque, "wheel_rate": d.wheel_rate, "power": d.power, "motor_limited": d.motor_limited,
        "newton_iterations": d.newton_iterations, "dig_in_target": d.dig_in_target,
        "dig_in_speed": d.dig_in_speed, "dig_in_length": d.dig_in_length, "dig_in_capped": d.dig_in_capped,
    }


#: fields in N (or N m, W: a ~0.1-1 m wheel at ~1 rad/s): their absolute tolerance is 1e-9 M g;
#: the others (m/s, m, rad/s, -) 1e-9 of 1
_FORCE_LIKE = ("forces", "R_r", "R_b", "F_t_shear", "F_l_shear", "torque", "power")


def _atol(name, mg, shape):
    s = mg.reshape((-1,) + (1,) * (len(shape) - 1)) if name in _FORCE_LIKE else 1.0
    return 1e-9 * np.broadcast_to(s, shape)


def _close(name, got, want, atol, rtol=1e-9):
    err = np.abs(got - want) - (atol + rtol * np.abs(want))
    bad = np.argwhere(err > 0)
    assert len(bad) == 0, f"{name}: rows {np.unique(bad[:, 0])}, |diff| up to {np.abs(got - want).max():.3g}"


def _compare(sim, outs, ev, slid):
    mg = sim.rover.mass * sim.g
    ref = _numpy_fields(ev)
    for name, want in ref.items():
        got = outs[name]
        if name == "v_t":  # the contact velocity is only defined where the wheel is loaded
            got, want = got * ev.contacts.loaded, want * ev.contacts.loaded
        if name == "v_l":
            got, want = got * ev.contacts.loaded, want * ev.contacts.loaded
        want = np.asarray(want)
        if want.dtype == bool or name == "newton_iterations":
            keep = ~slid if name == "newton_iterations" else np.ones(sim.n, bool)
            assert np.array_equal(got.astype(want.dtype)[keep], want[keep]), name
            continue
        if name == "residual":
            # converged rows: both at rounding. Slid rows: both above LIMIT_TOL (no equilibrium);
            # the value is where the LM gave up on a flat merit, which rounding-level accept
            # decisions move (measured on row 5: 188.0 N here vs 224.9 N in numpy)
            assert np.all(np.abs(got - want)[~slid] <= 1e-9 * mg[~slid]), (name, got, want)
            assert np.all(got[slid] > LIMIT_TOL * mg[slid]), (name, got, want)
            continue
        _close(name, got, want, _atol(name, mg, want.shape))


def _equilibrium_residual(pl, out, mg):
    """Largest |sum of the contact wrenches - weight| / (M g) of the kernel's own forces (the
    placement's frames and contact points: independent of the solver's residual)."""
    p = pl.contacts - pl.com[:, None]
    f = np.einsum("nwc,nwcx->nwx", out["forces"], pl.frames)
    F = f.sum(1)
    M = np.cross(p, f).sum(1)
    F[:, 2] -= mg
    return np.maximum(np.abs(F).max(-1), np.abs(M).max(-1)) / mg


def test_cold_and_warm_rows_agree_with_numpy(case, monkeypatch):
    sim, st, om = case
    pl = sim.place(st)
    recs = L.state_records(st, sim)
    assert not recs["warm_ok"].any()
    outs, codes, _ = _kernel(sim, st, om, recs, pl)
    ev = sim.evaluate(st, om)  # numpy, cold (EDRES start); updates the sim's warm start
    assert np.all(codes == OK)
    slid = ev.contacts.residual > 1e-6 * sim.rover.mass * sim.g
    # the scenarios cover what they claim
    assert slid[5] and ev.traction_limited[5] and ev.traction_limited[7] and not slid[7]
    assert ev.drive.motor_limited[4].all() and not ev.drive.motor_limited[0].any()
    assert np.min(np.abs(pl.frames[2, :, 0, 2])) < 0.999  # a contact normal tilted by the step
    _compare(sim, outs, ev, slid)
    # the warm start the kernel leaves equals numpy's
    np.testing.assert_allclose(recs["warm_q"], sim._warm_q, rtol=1e-9, atol=1e-12)
    assert recs["warm_ok"].all()
    assert np.array_equal(recs["warm_mlim"].astype(bool), sim._warm_mlim)
    assert np.array_equal(recs["warm_cmd"], sim._warm_cmd)
    # the kernel's own forces balance the weight where an equilibrium exists
    res = _equilibrium_residual(pl, outs, sim.rover.mass * sim.g)
    assert np.all(res[~slid] < 1e-10), res
    assert res[5] > 1e-3  # the slide-back rule's forces do not balance

    # warm: one numpy step later (dig-in evolved, warm starts from the step's last solve),
    # with some commands changed (row 4 keeps its command: the motor-limited rates are kept)
    st2, _ = sim.step(st, om, 0.5)
    om2 = om.copy()
    om2[[0, 1, 3]] *= 0.7
    pl2 = sim.place(st2)
    recs2 = L.state_records(st2, sim)
    assert recs2["warm_ok"].all() and np.abs(recs2["dig_in"]).max() > 1e-4
    outs2, codes2, _ = _kernel(sim, st2, om2, recs2, pl2)
    ev2 = sim.evaluate(st2, om2)
    assert np.all(codes2 == OK)
    slid2 = ev2.contacts.residual > 1e-6 * sim.rover.mass * sim.g
    _compare(sim, outs2, ev2, slid2)
    np.testing.assert_allclose(recs2["warm_q"], sim._warm_q, rtol=1e-9, atol=1e-12)

    # every command reversed from those warm starts: numpy starts some rows from rest (the
    # smaller residual); the kernel must choose alike (_compare holds the iteration counts equal)
    import rover_slip_env.physics.stepper as stepper

    solved = []
    orig = stepper.solve_coupled

    def spy(*a, **k):
        solved.append(orig(*a, **k))
        return solved[-1]

    monkeypatch.setattr(stepper, "solve_coupled", spy)
    om3 = -om2
    recs3 = L.state_records(st2, sim)
    outs3, codes3, _ = _kernel(sim, st2, om3, recs3, pl2)
    ev3 = sim.evaluate(st2, om3)
    assert np.all(codes3 == OK)
    rested = solved[-1].rest_started
    assert rested.any() and not rested.all(), rested
    _compare(sim, outs3, ev3, ev3.contacts.residual > 1e-6 * sim.rover.mass * sim.g)


def test_batch_rows_are_independent(case):
    """Each row of a batch equals its own run, whatever the other rows and the order: the
    scratch shared between rows carries nothing from one row to the next."""
    sim, st, om = case
    pl = sim.place(st)
    recs = L.state_records(st, sim)
    recs["warm_ok"] = False
    outs, _, args = _kernel(sim, st, om, recs.copy(), pl)
    rov, opt, soils, pls, _, oms, eds, _, _, ctx, its = args
    for order in (np.arange(sim.n)[::-1], np.array([3, 5, 0])):
        r2 = recs[order].copy()
        o2 = np.zeros(len(order), L.EVAL_DTYPE)
        coupled_eval_rows(rov[order], opt, soils, pls[order], r2, oms[order], eds[order], o2,
                          np.zeros(len(order), np.int64), ctx, its)
        for name in L.EVAL_DTYPE.names:
            assert np.array_equal(o2[name], outs[name][order], equal_nan=True), name


def test_stress_law_row_is_left_to_numpy():
    sim = RoverSim(IARES, T.flat(**GRID), soils=load_soil("k10_sand_wong_reece"), model="coupled")
    st = sim.initial_state()
    pl = sim.place(st)
    recs = L.state_records(st, sim)
    before = recs.copy()
    outs, codes, _ = _kernel(sim, st, np.full((1, 6), 2.0), recs, pl)
    assert codes[0] == STRESS_LAW
    assert np.array_equal(recs, before) and not np.any(outs["forces"])


def test_kernel_forces_are_the_numpy_forward_law_at_the_kernels_solution(case):
    """The compiled law against wheel_forward.wheel_forces at the kernel's own loads and
    kinematics (recomputed from its twist and rates)."""
    sim, st, om = case
    pl = sim.place(st)
    recs = L.state_records(st, sim)
    outs, _, _ = _kernel(sim, st, om, recs, pl)
    V, Om = outs["twist"][:, None, :3], outs["twist"][:, None, 3:]
    u = V + np.cross(Om, pl.contacts - pl.com[:, None])
    vt = np.einsum("nwx,nwx->nw", u, pl.frames[..., 1, :])
    vl = np.einsum("nwx,nwx->nw", u, pl.frames[..., 2, :])
    R = sim.rover.radius[:, None]
    soil = SoilBatch.stack(sim.soils).take(pl.soil_index)
    ld = outs["loaded"].astype(bool)
    wf = wheel_forces(
        soil, R, sim.rover.width[:, None], np.where(ld, outs["forces"][..., 0], 0.0), vt, vl,
        R * outs["wheel_rate"], sim.g[:, None], sim.v_eps, dig_in=st.dig_in,
        compaction_fraction=sim.dig_in.compaction_fraction,
    )
    mg = (sim.rover.mass * sim.g)[:, None]
    for k_name, n_name in (("forces", "Ft"), ("F_t_shear", "Ft_shear"), ("F_l_shear", "Fl_shear")):
        got = outs[k_name][..., 1] if k_name == "forces" else outs[k_name]
        _close(n_name, got * ld, getattr(wf, n_name) * ld, 1e-9 * mg)
    _close("Fl", outs["forces"][..., 2] * ld, wf.Fl * ld, 1e-9 * mg)


def test_scalar_wheel_functions_match_numpy():
    rng = np.random.default_rng(5)
    names = ["dry_sand", "wong_clayey_soil_thailand", "wong_snow_us", "lunar_nominal", "wong_heavy_clay_wes"]
    soils = [load_soil(n) for n in names]
    recs = L.pack_soils(soils)
    for rec, so in zip(recs, soils, strict=True):
        for _ in range(20):
            Fn, R, b = rng.uniform(1, 3000), rng.uniform(0.05, 0.4), rng.uniform(0.05, 0.4)
            z = float(sinkage(Fn, so, R, b))
            assert KW.sinkage(Fn, rec, R, b) == pytest.approx(float(z), rel=1e-13)
            assert KW.compaction_resistance(z, rec, R, b) == pytest.approx(
                float(compaction_resistance(z, so, R, b)), rel=1e-13)
            assert KW.bulldozing_resistance(z, rec, R, 3.711) == pytest.approx(
                float(bulldozing_resistance(z, so, R, b, 3.711)), rel=1e-13)
            vt, vl, rim = (float(v) for v in rng.normal(0, 0.1, 3) * rng.choice([1e-4, 1.0], 3))
            dig = rng.uniform(0, 0.02)
            ref = wheel_forces(so, R, b, Fn, vt, vl, rim, 3.711, 1e-3, dig_in=dig, compaction_fraction=0.3)
            out = np.empty(KW.NW_FORCES)
            KW.wheel_forces(rec, R, b, Fn, vt, vl, rim, 3.711, 1e-3, dig, 0.3, out)
            for i, f in enumerate(("Ft", "Fl", "Ft_shear", "Fl_shear", "torque", "sinkage", "slip",
                                   "slip_angle", "lateral_slip", "sigma", "saturated", "R_r", "R_b")):
                assert out[i] == pytest.approx(float(getattr(ref, f)), rel=1e-12, abs=1e-12), f
    for w in map(float, np.concatenate([rng.uniform(-10, 10, 50), [0.0, 4.0, -4.0, 1e-3]])):
        for par in ((6.0, 4.0, 40.0), (np.inf, np.inf, np.inf), (30.0, 8.0, np.inf), (np.inf, np.inf, 5.0)):
            t, d = motor_torque_limit(w, *par)
            assert KW.motor_torque_limit(w, *par) == pytest.approx((float(t), float(d)), rel=1e-14)
    P = DEFAULT_DIG_IN
    for s in map(float, np.concatenate([rng.uniform(-1.2, 1.2, 50), [0.0, -1.0, 1.0]])):
        # static sinkage: the static cap (off by default, 1.0 here) binds on the small ones
        for zs, Pc in itertools.product((0.05, 0.01, 1e-6, 0.0), (P, replace(P, static_cap=1.0))):
            e, cap = dig_in_target(s, 0.2, Pc, zs)
            ke, kcap = KW.dig_in_target(s, 0.2, Pc.drive_coeff, Pc.drive_exponent, Pc.brake_coeff,
                                        Pc.brake_exponent, Pc.brake_cap, Pc.static_cap, zs)
            assert ke == pytest.approx(float(e), rel=1e-14, abs=1e-300) and kcap == bool(cap)
        zt = abs(s) * 0.05
        assert KW.relaxation_length(zt, 0.2, 1.3) == pytest.approx(
            float(relaxation_length(zt, 0.2, replace(P, relaxation_lengths=1.3))), rel=1e-14)
        assert KW.relax(0.01, zt, 0.3, zt) == pytest.approx(float(relax(0.01, zt, 0.3, zt)), rel=1e-14)


@pytest.mark.slow
def test_random_rows_every_rover_and_first_order_soil_cold_then_warm():
    """A sweep: every shipped rover on every first-order soil, random poses on crater_field and
    a 12 deg cross slope, random rates (some held, some reversed), cold then warm a step later."""
    from rover_slip_env.physics.soil import available_soils

    soils = [load_soil(s) for s in available_soils()]
    soils = [s for s in soils if s.law != "wong_reece"]
    ters = [load_terrain("crater_field"), T.slope(12.0, 90.0, **GRID)]
    rng = np.random.default_rng(11)
    rovers, tidx, sl, xs, ys, yaws = [], [], [], [], [], []
    for r in (IARES, EXOMARS, EXOMADER, WEAK):
        for s in soils:
            k = int(rng.integers(2))
            rovers.append(r)
            tidx.append(k)
            sl.append(s)
            xs.append(rng.uniform(-7, 7) if k == 0 else rng.uniform(-1, 1))
            ys.append(rng.uniform(-2, 2) if k == 0 else rng.uniform(-1, 1))
            yaws.append(rng.uniform(-np.pi, np.pi))
    sim = RoverSim(rovers, ters, terrain_index=tidx, soils=sl, model="coupled")
    st = sim.initial_state(x=xs, y=ys, yaw=yaws)
    om = rng.uniform(-1, 1, (sim.n, 6)) * sim.rover.max_wheel_rate[:, None]
    om[rng.uniform(size=om.shape) < 0.1] = 0.0
    for _ in range(2):
        pl = sim.place(st)
        recs = L.state_records(st, sim)
        outs, codes, _ = _kernel(sim, st, om, recs, pl)
        ev = sim.evaluate(st, om)
        assert np.all(codes == OK)
        slid = ev.contacts.residual > 1e-6 * sim.rover.mass * sim.g
        _compare(sim, outs, ev, slid)
        st, _ = sim.step(st, om, 0.5)
        om = om * rng.uniform(0.8, 1.2, om.shape)
