"""The envs' hot path on the compiled stepper (issue 13): the in-place records and the
sub-step reuse on level ground.

* the sub-step reuse (EDRES on one horizontal plane: later sub-steps reuse the first
  evaluation, turned by the yaw gained) against the same kernel evaluating every sub-step,
  and against the numpy reference; where it applies and where it must not;
* :class:`~rover_slip_env.physics.kernel.sim.InPlaceStepper` (the records stepped in place)
  against ``RoverSim.step`` (fresh arrays per step), for both models;
* the env core's hand-over between the in-place records and the numpy stepper when a soil the
  kernel does not cover arrives (the coupled model on a stress-law soil), and back.
"""

from __future__ import annotations

import numpy as np
import pytest

from rover_slip_env.physics import RoverSim, load_rover, load_soil
from rover_slip_env.physics import terrain as T
from rover_slip_env.physics.kernel.layout import placement_to_records
from rover_slip_env.physics.kernel.sim import InPlaceStepper
from rover_slip_env.physics.kernel.step import _moved_on_plane, _on_one_horizontal_plane

IARES = load_rover("iares")


def _rates(N, seed=0):
    rng = np.random.default_rng(seed)
    w = IARES.max_wheel_rate
    om = np.empty((N, 6))
    base = rng.uniform(0.3, 1.0, N)[:, None] * w
    turn = rng.uniform(-0.4, 0.4, N)[:, None] * w
    om[:, :3] = base - turn  # left side
    om[:, 3:] = base + turn  # right side: the rover turns, the reuse must turn its vectors
    om[0] = w  # straight, full rate
    return om


def _run(sim, state, om, steps, dt=0.5):
    out = []
    for _ in range(steps):
        state, info = sim.step(state, om, dt)
        out.append((state, info))
    return out


def test_substep_reuse_on_level_ground_equals_evaluating_every_substep():
    """Flat dry sand, eight rovers turning at different rates, 12 steps of 0.5 s (4 sub-steps
    each): reuse on and off agree to 1e-12 (pose, m and rad; forces relative to the weight),
    and both agree with the numpy reference to 1e-9."""
    ter = T.flat(size=(40.0, 40.0), origin=(-20.0, -20.0))
    N = 8
    rng = np.random.default_rng(3)
    sims = {}
    variants = (("reuse", "numba", True), ("full", "numba", False), ("numpy", "numpy", True))
    for name, backend, reuse in variants:
        sim = RoverSim([IARES] * N, ter, backend=backend)
        sim._substep_reuse = reuse
        sim._repack()
        sims[name] = sim
    xy = rng.uniform(-5, 5, (2, N))
    st = sims["numpy"].initial_state(xy[0], xy[1], rng.uniform(-np.pi, np.pi, N))
    om = _rates(N)
    runs = {k: _run(s, st, om, 12) for k, s in sims.items()}
    W = IARES.mass * 9.81
    for k in range(12):
        (sr, ir), (sf, i_f), (sn, i_n) = runs["reuse"][k], runs["full"][k], runs["numpy"][k]
        assert np.all(ir.substeps >= 2)  # there is something to reuse
        np.testing.assert_allclose(sr.pose, sf.pose, rtol=0, atol=1e-12)
        np.testing.assert_allclose(ir.twist, i_f.twist, rtol=0, atol=1e-12)
        np.testing.assert_allclose(ir.hub_velocity, i_f.hub_velocity, rtol=0, atol=1e-12)
        np.testing.assert_allclose(ir.Fn / W, i_f.Fn / W, rtol=0, atol=1e-12)
        np.testing.assert_allclose(ir.slip, i_f.slip, rtol=0, atol=1e-12)
        for f in ("origin", "com", "rotation", "hubs", "contacts", "frames"):  # moved, not placed
            a, b = getattr(ir.placement, f), getattr(i_f.placement, f)
            np.testing.assert_allclose(a, b, rtol=0, atol=1e-12, err_msg=f)
        assert np.array_equal(ir.placement.soil_index, i_f.placement.soil_index)
        assert np.array_equal(ir.placement.inside, i_f.placement.inside)
        np.testing.assert_allclose(sr.pose, sn.pose, rtol=0, atol=1e-9)
        np.testing.assert_allclose(ir.Fn / W, i_n.Fn / W, rtol=0, atol=1e-9)
    # the rovers turned (so the reuse turned its vectors) and moved
    dyaw = np.abs(np.angle(np.exp(1j * (runs["reuse"][-1][0].pose[:, 2] - st.pose[:, 2]))))
    assert np.all(dyaw[1:] > 0.05)
    assert np.all(np.hypot(*(runs["reuse"][-1][0].pose[:, :2] - st.pose[:, :2]).T) > 0.3)


def _placement_record(sim, x, y, yaw):
    """The compiled placement (the records the reuse condition reads) at one pose."""
    from rover_slip_env.physics.kernel.placement import place

    return place(sim, sim.initial_state([x], [y], [yaw]))[0]


def test_substep_reuse_applies_only_on_one_level_plane_of_one_soil():
    """The reuse's condition: true on flat ground; false on a 10 deg slope, astride a step
    edge, with wheels on two soils, and with a wheel off the map."""
    from rover_slip_env.physics.kernel.terrain import CompiledTerrain

    cases = [
        ("flat", T.flat(size=(20.0, 20.0)), (10.0, 0.0), True),  # (origin (0, -10) m)
        ("slope", T.slope(10.0, size=(20.0, 20.0)), (10.0, 0.0), False),
        ("step edge", T.step(0.05, 10.0, size=(20.0, 6.0), origin=(0.0, -3.0)), (10.0, 0.0), False),
        ("beyond the step", T.step(0.05, 10.0, size=(20.0, 6.0), origin=(0.0, -3.0)), (15.0, 0.0), True),
        ("off the map", T.flat(size=(20.0, 20.0)), (0.05, 0.0), False),
    ]
    for name, ter, (x, y), want in cases:
        sim = RoverSim(IARES, ter, backend="numba")
        ct = CompiledTerrain.from_sim(sim)
        rover = sim._compiled.params()[0][0]
        got = _on_one_horizontal_plane(ct, rover, _placement_record(sim, x, y, 0.3))
        assert got == want, name
    # two soils under one rover: soil labels split along x = 10 m
    ter = T.flat(size=(20.0, 20.0))
    xs = np.arange(ter.heights.shape[1]) * ter.cell_size + ter.origin[0]
    labels = np.broadcast_to((xs >= 10.0).astype(np.int64)[None, :], ter.heights.shape).copy()
    two = T.flat(size=(20.0, 20.0), soils=["dry_sand", "wong_snow_us"], soil_labels=labels)
    sim = RoverSim(IARES, two, backend="numba")
    ct = CompiledTerrain.from_sim(sim)
    rover = sim._compiled.params()[0][0]
    assert not _on_one_horizontal_plane(ct, rover, _placement_record(sim, 10.0, 0.0, 0.0))
    assert _on_one_horizontal_plane(ct, rover, _placement_record(sim, 15.0, 0.0, 0.0))


@pytest.mark.parametrize("model", ["edres", "coupled"])
def test_in_place_records_step_as_rover_sim_step(model):
    """Stepping the records in place (the envs' path) gives RoverSim.step's results bit for
    bit (the same kernel, no fresh arrays), with some rows inactive on some steps."""
    ter = T.slope(8.0, size=(30.0, 12.0), origin=(0.0, -6.0))
    N = 5
    a = RoverSim([IARES] * N, ter, backend="numba", model=model)
    b = RoverSim([IARES] * N, ter, backend="numba", model=model)
    st = a.initial_state(np.linspace(4, 12, N), np.zeros(N), np.linspace(-0.3, 0.3, N))
    ip = InPlaceStepper(b._compiled, st, placement_to_records(b.place(st)))
    om = _rates(N, seed=1)
    active = np.ones(N, dtype=bool)
    sa = st
    for k in range(6):
        if k == 3:
            active = np.array([True, False, True, True, False])
        sa_new, ia = a.step(sa, np.where(active[:, None], om, 0.0), 0.5)
        from rover_slip_env.physics import RoverState

        sa = RoverState.where(active, sa_new, sa)
        ip.step(np.where(active[:, None], om, 0.0), 0.5, None if active.all() else active)
        np.testing.assert_array_equal(ip.pose, sa.pose)
        np.testing.assert_array_equal(ip.time, sa.time)
        if model == "coupled":
            np.testing.assert_array_equal(ip.dig_in, sa.dig_in)
        rows = np.flatnonzero(active)
        for f in ("Fn", "Ft", "slip", "sinkage", "twist", "torque"):
            np.testing.assert_array_equal(getattr(ip, f)[rows], getattr(ia, f)[rows], err_msg=f)


def test_env_core_hands_the_state_over_to_numpy_and_back():
    """A coupled env core on a first-order soil steps in the compiled records; a stress-law
    soil sends the sim to numpy: the core hands the state over (same pose, time, dig-in) and
    steps on; the first-order soil brings it back."""
    from rover_slip_env.envs.core import RoverSlipCore

    core = RoverSlipCore(1, "flat_traction", model="coupled")
    rng = np.random.default_rng(0)
    core.reset_rows([0], [rng])
    for _ in range(4):
        core.step_rows(np.ones((1, 6)), [rng])
    assert core._inplace is not None
    before = core.state
    assert before.dig_in is not None and np.any(before.dig_in != 0)
    core.sim.set_soils([load_soil("k10_sand_wong_reece")], rovers=[0])
    assert core.sim.backend_in_use == "numpy"
    assert core._records() is None and core._inplace is None
    after = core.state
    np.testing.assert_array_equal(after.pose, before.pose)
    np.testing.assert_array_equal(after.dig_in, before.dig_in)
    _, _, res = core.step_rows(np.ones((1, 6)), [rng])
    assert np.isfinite(res["reward"]).all() and core.state.time[0] == pytest.approx(before.time[0] + core.dt)
    core.sim.set_soils(None)
    core.step_rows(np.ones((1, 6)), [rng])
    assert core._inplace is not None
    assert core.state.time[0] == pytest.approx(before.time[0] + 2 * core.dt)


def test_placement_moved_on_the_plane_equals_placing_and_stops_where_the_plane_ends():
    """The rigid move of a level-plane placement: equal to place_row at the new pose (1e-12)
    while the rover stays on the plane; False onto a step, onto another soil, off the map."""
    from rover_slip_env.physics.kernel.terrain import CompiledTerrain

    cases = [
        ("flat", T.flat(size=(20.0, 20.0)), (10.0, 0.0, 0.3), (10.4, 0.2, 0.5), True),
        ("onto the step", T.step(0.05, 10.0, size=(20.0, 6.0), origin=(0.0, -3.0)), (8.0, 0.0, 0.0),
         (9.6, 0.0, 0.0), False),
        ("off the map", T.flat(size=(20.0, 20.0)), (1.0, 0.0, 0.0), (0.2, 0.0, 0.0), False),
    ]  # fmt: skip
    ter = T.flat(size=(20.0, 20.0))
    xs = np.arange(ter.heights.shape[1]) * ter.cell_size + ter.origin[0]
    labels = np.broadcast_to((xs >= 10.0).astype(np.int64)[None, :], ter.heights.shape).copy()
    two = T.flat(size=(20.0, 20.0), soils=["dry_sand", "wong_snow_us"], soil_labels=labels)
    cases.append(("onto another soil", two, (8.0, 0.0, 0.0), (9.5, 0.0, 0.0), False))
    for name, ter, frm, to, want in cases:
        sim = RoverSim(IARES, ter, backend="numba")
        ct = CompiledTerrain.from_sim(sim)
        rover = sim._compiled.params()[0][0]
        src = _placement_record(sim, *frm)
        assert _on_one_horizontal_plane(ct, rover, src), name
        dst = src.copy()
        z0, s0 = src["contacts"][0, 2], src["soil_index"][0]
        got = _moved_on_plane(ct, rover, src, np.array(frm), np.array(to), z0, s0, dst)
        assert got == want, name
        if want:
            ref = _placement_record(sim, *to)
            for f in ("origin", "com", "rotation", "hubs", "contacts", "frames", "suspension"):
                np.testing.assert_allclose(dst[f], ref[f], rtol=0, atol=1e-12, err_msg=f"{name} {f}")
            assert np.array_equal(dst["soil_index"], ref["soil_index"]) and dst["inside"] == ref["inside"]
