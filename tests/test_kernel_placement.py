"""The compiled placement (physics/kernel/placement.py) against the numpy RoverSim.place.

Tolerances: the general search runs the numpy path's own compiled contact search
(_kernels.contact_search_wheel); what differs is the order of floating-point sums (numpy's
pairwise sums, LAPACK's 3x3 solve) and math.lgamma for scipy's gammaln in the nominal
sinkage, a few ulp: every PLACEMENT field is held to 1e-12 (m, unit vectors, flags exactly).
The planar fast path is the exact maximum of the rim problem, the general search its
golden-section approximation, lower by at most ``|H''| w^2 / 2`` (w the final golden bracket,
H'' = -(1 + m^2)^(3/2) / R the rim profile's curvature at the maximum; :func:`_golden_bound`):
the fast path is held to that bound (~3e-9 m at the defaults; seen: ~1e-10 m), and to the
closed form itself to 1e-12.
"""

from __future__ import annotations

import numpy as np
import pytest

from rover_slip_env.physics import RoverSim, load_rover, load_soil, load_terrain, terrain
from rover_slip_env.physics.kernel.layout import (
    PLACEMENT_DTYPE,
    pack_options,
    pack_rovers,
    pack_soils,
    placement_to_records,
)
from rover_slip_env.physics.kernel.placement import SCRATCH_SAMPLES, place, place_batch, placement_scratch
from rover_slip_env.physics.kernel.soil_law import sinkage_bekker
from rover_slip_env.physics.kernel.terrain import CompiledTerrain, planarity_reach
from rover_slip_env.physics.rover import available_rovers
from rover_slip_env.physics.soil import available_soils
from rover_slip_env.physics.stepper import SIM_OPTION_BOUNDS, RoverState
from rover_slip_env.physics.terrain.spec import available_terrains
from rover_slip_env.physics.wheel_soil import sinkage

ROVERS = [load_rover(r) for r in available_rovers()]
#: shipped terrains on the common 161 x 401 grid (stacked in one sim), and the rest
SHIPPED = available_terrains()


def _poses(rng, ter, n, margin=1.3):
    x0, x1, y0, y1 = ter.extent
    return np.stack(
        [rng.uniform(x0 + margin, x1 - margin, n), rng.uniform(y0 + margin, y1 - margin, n),
         rng.uniform(-np.pi, np.pi, n)], -1,
    )


def _sim(terrains, per_terrain, rng, model="edres", overrides=True, poses=None, **kw):
    """A sim with every shipped rover on each terrain (per_terrain rows each), random poses,
    a soil override on every third row; and its state (random dig-in on the coupled model)."""
    rovers, tidx, pp = [], [], []
    for k, t in enumerate(terrains):
        rovers += [ROVERS[i % len(ROVERS)] for i in range(per_terrain)]
        tidx += [k] * per_terrain
        pp.append(_poses(rng, t, per_terrain) if poses is None else poses[k])
    n = len(rovers)
    soils = None
    if overrides:
        names = available_soils()
        soils = [load_soil(names[i % len(names)]) if i % 3 == 1 else None for i in range(n)]
    sim = RoverSim(rovers, list(terrains), terrain_index=tidx, soils=soils, model=model, **kw)
    dig = rng.uniform(0.0, 0.03, (n, 6)) if model == "coupled" else None
    return sim, RoverState(np.concatenate(pp), np.zeros(n), dig)


def _diff(a, b):
    """Largest |a - b| over every PLACEMENT field (flags and indices as numbers)."""
    return {f: float(np.max(np.abs(np.asarray(a[f], float) - b[f]))) for f in PLACEMENT_DTYPE.names}


GOLD = 0.5 * (np.sqrt(5.0) - 1.0)


def _golden_bound(sim):
    """(length [m], unit-vector) bound of the general search's error against the exact rim
    maximum on a plane: the final golden bracket ``w = 2 ds GOLD^iters`` (``ds = 2 R / (K-1)``,
    the coarse K) holds the maximiser, so the returned height lies at most ``q^3 w^2 / (2 R)``
    below it (q^2 = 1 + m^2, m at most the steepest slope of the sim's terrains). The attitude
    is fitted through hubs >= 0.1 m apart: unit vectors move by at most 2 length / 0.1 m."""
    R = pack_rovers(sim)["radius"]
    w = 2.0 * (2.0 * R / (sim.contact_samples - 1)) * GOLD**sim.golden_iters
    g = max(float(np.max(np.hypot(*np.gradient(np.asarray(t.heights), t.cell_size))))
            for t in sim.world.terrains)
    length = float(np.max((1.0 + g * g) ** 1.5 * w**2 / (2.0 * R)))
    return length, 2.0 * length / 0.1


def _assert_close(d, tol):
    """Every field of ``_diff`` within tol (a (length, unit) pair for the golden bound:
    the unit vectors and rotation take the second)."""
    lt, ut = (tol, tol) if np.isscalar(tol) else tol
    for f, v in d.items():
        assert v <= (ut if f in ("rotation", "frames") else lt), (f, v, d)


def _check(sim, st, tol=1e-12, planar=False):
    ref = placement_to_records(sim.place(st))
    got = place(sim, st, CompiledTerrain.from_sim(sim, planar=planar))
    d = _diff(got, ref)
    _assert_close(d, _golden_bound(sim) if planar else tol)
    for f in ("in_reach", "soil_index", "inside"):
        assert np.array_equal(got[f], ref[f]), f
    return ref, got


@pytest.fixture(scope="module")
def common():
    """The shipped terrains on the 161 x 401 grid (all but step_field), stacked."""
    ts = [load_terrain(n) for n in SHIPPED if n != "step_field"]
    assert all(t.heights.shape == ts[0].heights.shape for t in ts)
    return ts


@pytest.mark.parametrize("model", ["edres", "coupled"])
def test_place_row_matches_numpy_on_shipped_terrains(common, model):
    """Every shipped terrain, every shipped rover, random poses, soil overrides; the coupled
    model with a random dig-in (EDRES: none)."""
    rng = np.random.default_rng(11 if model == "edres" else 12)
    sim, st = _sim(common, 6, rng, model=model)
    _check(sim, st)


def test_place_row_matches_numpy_on_step_field_and_edges():
    """step_field (1 cm grid, edges) and a 3 cm step with rovers straddling its edge: the edge
    refinement (edge_samples near an edge node) must be the reference's."""
    rng = np.random.default_rng(5)
    sf = load_terrain("step_field")
    stp = terrain.step(0.03, 3.0, size=(6.0, 3.0))
    n = 9
    near = np.stack([rng.uniform(2.6, 3.4, n), rng.uniform(-0.4, 0.4, n), rng.uniform(-0.3, 0.3, n)], -1)
    sim, st = _sim([sf, stp], n, rng, poses=[_poses(rng, sf, n), near])
    ref, got = _check(sim, st)
    # the edge search matters: the coarse search alone misses the reference near the edge
    opts = pack_options(sim).reshape(1)
    opts["edge_on"] = False
    coarse = np.zeros(len(st.time), PLACEMENT_DTYPE)
    place_batch(CompiledTerrain.from_sim(sim), pack_rovers(sim), opts, pack_soils(sim.soils), st.pose,
                np.zeros((len(st.time), 6)), coarse, placement_scratch(1))
    assert np.max(np.abs(coarse["hubs"] - ref["hubs"])[n:]) > 1e-9


def test_place_row_matches_numpy_flat_and_slope():
    """Level ground (at a height) and a 15 deg slope rising along 30 deg, general search."""
    rng = np.random.default_rng(6)
    ts = [terrain.flat(0.2, size=(8.0, 5.0), cell_size=0.05),
          terrain.slope(15.0, 30.0, size=(8.0, 5.0), cell_size=0.05)]
    sim, st = _sim(ts, 6, rng, model="coupled")
    _check(sim, st)


def _plane_heights(ter, angle_deg, direction_deg, h0, x, y):
    d = np.radians(direction_deg)
    return h0 + np.tan(np.radians(angle_deg)) * (x * np.cos(d) + y * np.sin(d))


@pytest.mark.parametrize("angle,direction", [(0.0, 0.0), (15.0, 0.0), (15.0, 30.0), (25.0, -117.0)])
def test_planar_fast_path_exact_on_planes(angle, direction):
    """On a plane every hub sits at h + R sqrt(1 + m^2) above the ground under it (m the slope
    along the heading; a plane's hubs need no suspension) and every contact normal is the
    plane's: the fast path to 1e-12 (it is closed form), the general search only to its
    golden-section resolution (:func:`_golden_bound`), to which the two placements agree."""
    rng = np.random.default_rng(int(angle * 10 + direction + 200))
    base = terrain.flat(size=(8.0, 5.0), cell_size=0.05)
    ter = base if angle == 0.0 else terrain.slope(angle, direction, base=base)
    sim, st = _sim([ter], 9, rng, overrides=False)
    T = CompiledTerrain.from_sim(sim)
    assert (T.planar_reach[0] >= 3).mean() > 0.8
    fast = place(sim, st, T)
    gen = place(sim, st, CompiledTerrain.from_sim(sim, planar=False))
    _assert_close(_diff(fast, gen), _golden_bound(sim))
    for f in ("in_reach", "soil_index", "inside"):
        assert np.array_equal(fast[f], gen[f]), f
    # independent: the closed form of the rim on a plane
    tan = np.tan(np.radians(angle))
    dr = np.radians(direction)
    g = tan * np.array([np.cos(dr), np.sin(dr)])  # the plane's gradient
    yaw = st.pose[:, 2]
    m = g[0] * np.cos(yaw) + g[1] * np.sin(yaw)
    R = pack_rovers(sim)["radius"]
    hubs = fast["hubs"]
    ground = _plane_heights(ter, angle, direction, 0.0, hubs[..., 0], hubs[..., 1])
    expect = ground + (R * np.sqrt(1.0 + m**2))[:, None]
    assert np.max(np.abs(hubs[..., 2] - expect)) < 1e-12
    assert np.max(np.abs(fast["suspension"])) < 1e-12
    nrm = np.array([-g[0], -g[1], 1.0]) / np.sqrt(1.0 + tan**2)
    assert np.max(np.abs(fast["frames"][:, :, 0, :] - nrm)) < 1e-12
    # the general search sits at most its resolution below the exact maximum
    low = expect - gen["hubs"][..., 2]
    assert low.min() > -1e-12 and low.max() < _golden_bound(sim)[0]
    if angle != 0.0:
        assert low.max() > 1e-13  # (so the fast path, not the search, gave the exact value)


def test_planar_fast_path_firm_soil_single_point_patch():
    """On a very firm soil (nominal sinkage below the sample sag) the contact patch is one
    sample and the reference's normal is the direction to the hub from its golden-section s*:
    the fast path then runs the general search for that wheel, so it keeps the reference."""
    rng = np.random.default_rng(9)
    ter = terrain.slope(12.0, 20.0, size=(8.0, 5.0), cell_size=0.05)
    sim, st = _sim([ter], 6, rng, overrides=False)
    sim.set_soils(load_soil("wong_heavy_clay_wes"))
    ref = placement_to_records(sim.place(st))
    fast = place(sim, st)
    _assert_close(_diff(fast, ref), _golden_bound(sim))


def test_planar_fast_path_valid_on_shipped_terrains(common):
    """Wherever the map lets the fast path run (planar parts of slope_ramp, step_field, the
    shipped flat zones), the placement stays the reference's within the golden bound."""
    rng = np.random.default_rng(21)
    sim, st = _sim(common, 6, rng)
    T = CompiledTerrain.from_sim(sim)
    assert (T.planar_reach >= 3).any()
    _assert_close(_diff(place(sim, st, T), placement_to_records(sim.place(st))), _golden_bound(sim))


def test_place_row_matches_numpy_at_the_border():
    """Rovers straddling a terrain's border (contacts outside the grid read clamped heights,
    ``inside`` is False): general search to 1e-12, fast path (a slope, whose clamped heights
    leave the plane, and level ground) within the golden bound."""
    rng = np.random.default_rng(8)
    ts = [load_terrain("crater_field"), terrain.slope(15.0, 0.0, size=(8.0, 5.0), cell_size=0.05),
          terrain.flat(size=(8.0, 5.0), cell_size=0.05)]
    poses = []
    for t in ts:
        x0, x1, y0, y1 = t.extent
        n = 6
        lo, hi = rng.uniform(x0 - 0.2, x0 + 0.4, n), rng.uniform(x1 - 0.4, x1 + 0.2, n)
        x = np.where(np.arange(n) % 2 == 0, lo, hi)
        poses.append(np.stack([x, rng.uniform(y0 + 1.0, y1 - 1.0, n), rng.uniform(-np.pi, np.pi, n)], -1))
    sim, st = _sim(ts, 6, rng, poses=poses)
    ref, _ = _check(sim, st)
    assert not ref["inside"].all()
    _check(sim, st, planar=True)


def test_rows_independent():
    """A batch equals each of its rows placed alone (bit for bit): rows on different
    terrains, rovers, soils, near and far from an edge."""
    rng = np.random.default_rng(3)
    stp = terrain.step(0.05, 3.0, size=(6.0, 3.0))
    cf = load_terrain("crater_field")
    near = np.stack([rng.uniform(2.7, 3.3, 6), rng.uniform(-0.3, 0.3, 6), rng.uniform(-0.3, 0.3, 6)], -1)
    sim, st = _sim([stp, cf], 6, rng, model="coupled", poses=[near, _poses(rng, cf, 6)])
    T = CompiledTerrain.from_sim(sim)
    rov, opts, soils = pack_rovers(sim), pack_options(sim).reshape(1), pack_soils(sim.soils)
    scr = placement_scratch(1)
    n = len(st.time)
    batch = np.zeros(n, PLACEMENT_DTYPE)
    place_batch(T, rov, opts, soils, st.pose, st.dig_in, batch, scr)
    for i in range(n):
        one = np.zeros(1, PLACEMENT_DTYPE)
        place_batch(T, rov[i : i + 1], opts, soils, st.pose[i : i + 1], st.dig_in[i : i + 1], one, scr)
        for f in PLACEMENT_DTYPE.names:
            assert np.array_equal(one[f][0], batch[f][i]), (i, f)


def test_scratch_too_small_raises():
    """Options asking for more rim samples than the scratch holds are refused (the sim's
    option bounds never do)."""
    assert SCRATCH_SAMPLES >= max(SIM_OPTION_BOUNDS[k][2] for k in ("contact_samples", "edge_samples"))
    sim = RoverSim(ROVERS[0], terrain.flat(size=(4.0, 3.0)))
    opts = pack_options(sim).reshape(1)
    opts["edge_samples"] = SCRATCH_SAMPLES + 1
    out = np.zeros(1, PLACEMENT_DTYPE)
    with pytest.raises(ValueError, match="scratch too small"):
        place_batch(CompiledTerrain.from_sim(sim), pack_rovers(sim), opts, pack_soils(sim.soils),
                    np.array([[1.5, 0.0, 0.0]]), np.zeros((1, 6)), out, placement_scratch(1))


def test_sinkage_bekker_matches_numpy():
    """The scalar sinkage (nominal load of the placement) against wheel_soil.sinkage on every
    shipped soil, both branches (l_c >= b and < b) and Fn <= 0."""
    rng = np.random.default_rng(4)
    F = np.concatenate([[0.0, -1.0], rng.uniform(0.0, 800.0, 60)])
    R = rng.uniform(0.04, 0.35, F.size)
    b = rng.uniform(0.02, 0.4, F.size)
    for name in available_soils():
        s = load_soil(name)
        ref = sinkage(F, s, R, b)
        got = np.array([sinkage_bekker(F[i], R[i], b[i], s.n, s.k_c, s.k_phi) for i in range(F.size)])
        assert np.all(np.abs(got - ref) <= 1e-14 * np.maximum(ref, 1e-300)), name


def test_planarity_reach_map():
    """Reach on a tilted, rotated plane = the chessboard distance to the grid's border; a
    one-cell ramp (a step) cuts it at the ramp (the ramp cell and its neighbours differ);
    a node perturbed by 1e-9 m breaks the plane around it, one by 1e-15 m does not."""
    t = terrain.slope(10.0, 33.0, size=(3.0, 2.0), cell_size=0.05)
    r = planarity_reach(t.heights)
    ny, nx = t.heights.shape
    J, I = np.mgrid[0 : ny - 1, 0 : nx - 1]
    assert np.array_equal(r[:-1, :-1], np.minimum(np.minimum(J, I), np.minimum(ny - 2 - J, nx - 2 - I)))
    assert (r[-1] == -1).all() and (r[:, -1] == -1).all()
    s = terrain.step(0.02, 1.0, size=(2.0, 1.0), cell_size=0.05)
    rs = planarity_reach(s.heights)
    ir = int(np.flatnonzero(np.diff(s.heights[0]) != 0)[0])  # the ramp cell
    ny, nx = s.heights.shape
    J, I = np.mgrid[0 : ny - 1, 0 : nx - 1]
    border = np.minimum(np.minimum(J, I), np.minimum(ny - 2 - J, nx - 2 - I))
    expect = np.where(np.abs(I - ir) <= 1, -1, np.minimum(border, np.abs(I - ir) - 2))
    assert np.array_equal(rs[:-1, :-1], expect)
    h = np.zeros((41, 41))
    for eps, broken in ((1e-9, True), (1e-15, False)):
        hh = h.copy()
        hh[20, 20] = eps
        rr = planarity_reach(hh)
        assert bool(rr[19, 19] == -1) == broken
        assert (rr[10, 20] < 10) if broken else (rr[10, 20] == 10 and rr[19, 19] == 19)
    cf = load_terrain("crater_field")
    assert (planarity_reach(cf.heights) >= 3).mean() < 0.05


@pytest.mark.slow
@pytest.mark.parametrize("model", ["edres", "coupled"])
def test_place_row_matches_numpy_sweep(common, model):
    """More poses, other search settings (few samples, few golden steps, edges off)."""
    for seed, kw in enumerate([{}, dict(contact_samples=7, golden_iters=3), dict(edge_kink=None),
                               dict(edge_samples=101, contact_samples=31)]):
        rng = np.random.default_rng(100 + seed)
        sim, st = _sim(common, 30, rng, model=model, **kw)
        _check(sim, st)
        _check(sim, st, planar=True)
    rng = np.random.default_rng(7)
    sim, st = _sim([load_terrain("step_field")], 60, rng, model=model)
    _check(sim, st)
