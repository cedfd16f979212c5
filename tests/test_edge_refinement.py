"""Edge refinement of the stepper (physics/edges.py, RoverSim edge_* options): DEM edges are
found where they are, planar ground runs the coarse rule unchanged, and the blocking outcome
on the blocking scenario set does not depend on dt or on the wheel rate."""

import numpy as np
import pytest

from rover_slip_env.physics import RoverSim, load_rover, load_soil
from rover_slip_env.physics import terrain as T
from rover_slip_env.physics.edges import EDGE_KINK, edge_distance, edge_nodes


def test_edges_found_at_steps_and_not_on_planes():
    # a plane of any slope has no edge node; the one-cell ramp of a step has its two kinks
    for deg in (0.0, 10.0, 30.0):
        ter = T.slope(deg, 35.0, size=(4.0, 3.0), cell_size=0.05)
        assert not edge_nodes(ter.heights, ter.cell_size).any()
        assert np.isinf(edge_distance(ter.heights, ter.cell_size)).all()
    ter = T.step(0.02, 1.0, size=(3.0, 1.0), cell_size=0.01, origin=(0.0, -0.5))
    cols = np.flatnonzero(edge_nodes(ter.heights, ter.cell_size).any(axis=0))
    x = ter.origin[0] + cols * ter.cell_size
    np.testing.assert_allclose(x, [0.99, 1.0], atol=1e-9)
    d = edge_distance(ter.heights, ter.cell_size)
    j = ter.heights.shape[0] // 2
    i = int(round((1.3 - ter.origin[0]) / ter.cell_size))
    assert d[j, i] == pytest.approx(0.3, abs=1e-9)
    # a step too low for the threshold (slope change h / cell below EDGE_KINK) is not an edge
    low = T.step(0.4 * EDGE_KINK * 0.01, 1.0, size=(3.0, 1.0), cell_size=0.01, origin=(0.0, -0.5))
    assert not edge_nodes(low.heights, low.cell_size).any()


def test_planar_ground_runs_exactly_the_coarse_rule():
    """No edge on a slope: the default sim equals the one with edge refinement off, bit for
    bit, with the same sub-step counts (both models)."""
    rover = load_rover("iares")
    ter = T.slope(6.0, 20.0, size=(12.0, 8.0), cell_size=0.1, origin=(-4.0, -4.0))
    rates = np.array([[3.0, 2.0, 3.0, 2.0, 3.0, 2.0], [2.5] * 6])
    for model in ("edres", "coupled"):
        out = []
        for opts in ({}, {"edge_kink": None}):
            sim = RoverSim([rover] * 2, ter, soils=load_soil("dry_sand"), model=model, **opts)
            st = sim.initial_state()
            for dt in (0.5, 1.0, 2.0):
                st, info = sim.step(st, rates, dt)
            out.append((st.pose, info.substeps, info.slip))
        for a, b in zip(*out, strict=True):
            np.testing.assert_array_equal(a, b)
        assert out[0][1].max() > 1  # the coarse rule did sub-step


def test_edge_refinement_only_near_the_edge():
    """Only a rover pressing on an edge takes short sub-steps; a batch mate on flat ground
    keeps its coarse count, and its rows equal its own single run."""
    rover = load_rover("exomader")
    step = T.step(0.5 * rover.wheel_radius, 4.0, size=(6.0, 3.0), cell_size=0.01, origin=(2.0, -1.5))
    flat = T.flat(size=(6.0, 3.0), cell_size=0.01, origin=(2.0, -1.5))
    sim = RoverSim([rover] * 2, [step, flat], terrain_index=[0, 1], soils=load_soil("dry_sand"))
    st = sim.initial_state(x=[4.24 - 0.0, 4.24])
    rates = np.full((2, 6), rover.max_wheel_rate)
    st, info = sim.step(st, rates, 0.5)
    coarse = int(np.ceil(rover.max_rim_speed * 0.5 / (rover.wheel_radius / 4)))
    assert info.substeps[1] <= coarse
    assert info.substeps[0] > 2 * coarse
    solo = RoverSim(rover, flat, soils=load_soil("dry_sand"))
    st1, info1 = solo.step(solo.initial_state(x=4.24), rates[:1], 0.5)
    np.testing.assert_allclose(st.pose[1], st1.pose[0], rtol=0, atol=1e-12)


def _blocking_cases():
    from rover_slip_env.tools.evaluate import load_scenario_set, resolve_set_path

    s = load_scenario_set(resolve_set_path("blocking"))
    return [
        (sc.env_kwargs["rover"], sc.env_kwargs["soil"], sc.env_kwargs["task_options"]["step_heights"][0])
        for sc in s.scenarios
    ]


def crossings(cases, dt, rate, duration=40.0, **opts):
    """(len(cases),) bool: the rover of each (rover, soil, step height [m]) case, at ``rate``
    times its wheel-rate limit, gets its rear rims 5 cm past the step within ``duration``
    (the ObstacleCrossing geometry, started with the front rims 3 cm before the edge; each
    soil at its body's gravity). All cases are one batch."""
    rovers = [load_rover(r) for r, _, _ in cases]
    soils = [load_soil(s) for _, s, _ in cases]
    x_step, ters, x0, goal = 1.0, [], [], []
    for rv, (_, _, h) in zip(rovers, cases, strict=True):
        fl, fw = rv.footprint
        hx = [x for x, _ in rv.hub_xy]
        size, origin = (fl + 1.6, fw + 0.6), (x_step - fl - 0.4, -(fw + 0.6) / 2)
        ters.append(T.step(h, x_step, size=size, cell_size=0.01, origin=origin))
        x0.append(x_step - max(hx) - rv.wheel_radius - 0.03)
        goal.append(x_step - min(hx) + rv.wheel_radius + 0.05)
    g = [s.g for s in soils]
    sim = RoverSim(rovers, ters, terrain_index=np.arange(len(cases)), soils=soils, g=g, **opts)
    st = sim.initial_state(x=np.array(x0))
    w = np.array([[rate * r.max_wheel_rate] * 6 for r in rovers])
    crossed = np.zeros(len(cases), dtype=bool)
    for _ in range(int(round(duration / dt))):
        st, _ = sim.step(st, w, dt)
        crossed |= st.pose[:, 0] > np.array(goal)
        if crossed.all():
            break
    return crossed


CONFIGS = ((0.5, 1.0), (0.25, 1.0), (1.0, 1.0), (0.5, 0.6), (0.5, 0.8))


@pytest.mark.slow
@pytest.mark.xfail(
    strict=True,
    reason="2 of the 45 cases still change outcome with dt / rate at the default options "
    "(iares wong_lete_sand 0.5 R, exomader marssim_sand 0.5 R; 8 of 45 with edge refinement off): "
    "issue 11 item 3 is only partly met; finer sub-steps and rim searches move the mixed set "
    "instead of shrinking it (1 of 45 at 1 mm, 3 at 0.5 mm, 5 with 241 samples: docs/physics.md section 4)",
)
def test_default_blocking_outcome_independent_of_dt_and_rate_on_the_blocking_set():
    """Issue 11 item 3: the 45 cases of configs/scenarios/blocking.toml, dt 0.25 / 0.5 /
    1.0 s at full rate and 60 / 80 % of the rate at 0.5 s: the same cases cross every time.
    (With edge refinement off, 8 of the 45 cases changed outcome over these configurations.)"""
    cases = _blocking_cases()
    assert len(cases) == 45
    out = np.array([crossings(cases, dt, rate) for dt, rate in CONFIGS])
    mixed = [cases[i] for i in np.flatnonzero(out.any(0) & ~out.all(0))]
    assert not mixed, mixed
    assert 0 < out[0].sum() < len(cases)  # the set holds both outcomes
