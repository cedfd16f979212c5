"""The terrain grid rules (issue 12): GridSpec, the one soil-label rounding, the one inside test
and the one footprint check, shared by Terrain and the stepper's TerrainStack."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from rover_slip_env.physics import RoverSim, load_rover, load_soil
from rover_slip_env.physics import terrain as T
from rover_slip_env.physics.terrain import GridSpec, Terrain, TerrainError
from rover_slip_env.physics.world import TerrainStack

RNG = np.random.default_rng(2026)
SOILS = (load_soil("dry_sand"), load_soil("wong_lete_sand"), load_soil("dlr_mars_simulant"))


# ---- GridSpec --------------------------------------------------------------------------------


def test_gridspec_nodes_from_the_rounding_rule():
    g = GridSpec(size=(1.03, 0.5), cell_size=0.1)
    # nx = ceil(1.03 / 0.1) + 1 = 12, ny = ceil(0.5 / 0.1) + 1 = 6; default origin (0, -(ny-1) c / 2)
    assert g.shape == (6, 12)
    assert g.origin == (0.0, pytest.approx(-0.25))
    xmin, xmax, ymin, ymax = g.extent
    assert (xmin, ymin) == g.origin
    assert xmax == pytest.approx(1.1) and ymax == pytest.approx(0.25)
    np.testing.assert_allclose(g.xs, 0.1 * np.arange(12))
    t = T.flat(grid=g)
    assert t.shape == g.shape and t.origin == g.origin
    # the terrain's own grid is the node span (size rounded up to whole cells): same nodes
    assert t.grid.shape == g.shape and t.grid.origin == g.origin and t.grid.size == pytest.approx((1.1, 0.5))
    with pytest.raises(dataclasses.FrozenInstanceError):
        g.cell_size = 0.2  # type: ignore[misc]


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(cell_size=0.0), r"GridSpec: field 'cell_size' = 0.0 must be a finite number > 0 \(m\)"),
        (dict(cell_size=-0.1), r"field 'cell_size' = -0.1 must be a finite number > 0"),
        (dict(cell_size=float("nan")), r"field 'cell_size' = nan must be a finite number"),
        (dict(cell_size=True), r"field 'cell_size' = True must be"),
        (dict(cell_size=5e-5), r"field 'cell_size' = 5e-05 is outside the allowed range \[0.0001, 1000\] m"),
        (dict(cell_size=2e3), r"field 'cell_size' = 2000.0 is outside the allowed range \[0.0001, 1000\] m"),
        (dict(size=(4.0, 0.0)), r"field 'size'\[1\] = 0.0 must be a finite number > 0 \(m\)"),
        (dict(size=(-1.0, 2.0)), r"field 'size'\[0\] = -1.0 must be a finite number > 0"),
        (dict(size=4.0), r"field 'size' = 4.0 must be a pair of numbers \(m\)"),
        (dict(size=(1e5, 1e5)), r"field 'size' = \[100000.0, 100000.0\] m at cell_size = 0.05 m.*nodes.*"
         r"outside the allowed range \[4, 2e\+07\]"),
        (dict(origin=(2e7, 0.0)), r"field 'origin\[0\]' = 20000000.0 is outside the allowed range "
         r"\[-1e\+07, 1e\+07\] m"),
        (dict(origin=(0.0, "a")), r"field 'origin'\[1\] = 'a' must be a finite number"),
        (dict(origin=(1.0, 2.0, 3.0)), r"field 'origin' = \(1.0, 2.0, 3.0\) must be a pair"),
    ],
)
def test_gridspec_errors_name_field_value_and_range(kwargs, match):
    with pytest.raises(TerrainError, match=match):
        GridSpec(**kwargs)


OLD_KEYWORD_CASES = [
    ("flat", (0.2,), dict(size=(3.0, 2.0), cell_size=0.1, origin=(-1.0, -1.0))),
    ("flat", (), dict(size=(3.0, 2.0))),
    ("slope", (10.0, 30.0), dict(size=(4.0, 3.0), cell_size=0.05, origin=(-2.0, -1.5))),
    ("slope", (5.0,), dict(cell_size=0.2)),
    ("step", (0.05, 1.0), dict(size=(2.0, 1.0), origin=(-0.5, -0.5))),  # default cell 0.01 m
    ("steps", ([0.02, 0.03], 0.5), dict(size=(2.0, 1.0), cell_size=0.02)),
    ("rock_field", (2.0, 0.1, 3), dict(size=(3.0, 2.0), cell_size=0.05)),
    ("crater", (0.8, 0.3, 0.05), dict(size=(3.0, 3.0), cell_size=0.05, origin=(-1.5, -1.5))),
    ("fractal", (0.8, 0.02, 5), dict(size=(3.0, 2.0), cell_size=0.05)),
]


@pytest.mark.parametrize("gen, args, old", OLD_KEYWORD_CASES)
def test_old_grid_keywords_equal_gridspec(gen, args, old):
    fn = T.GENERATORS[gen]
    default_cell = T.STEP_CELL if gen in ("step", "steps") else T.DEFAULT_CELL
    spec = GridSpec(
        size=old.get("size", T.DEFAULT_SIZE),
        cell_size=old.get("cell_size", default_cell),
        origin=old.get("origin"),
    )
    a = fn(*args, **old)
    b = fn(*args, grid=spec)
    assert a == b and a.name == b.name
    assert a.shape == spec.shape and a.origin == spec.origin and a.cell_size == spec.cell_size


def test_generator_default_grids():
    # no grid at all: 20 m x 8 m, x from 0 and y centred; 0.05 m cells, 0.01 m for step(s)
    assert T.flat().shape == (161, 401) and T.flat().origin == (0.0, -4.0)
    assert T.step(0.05, 1.0).cell_size == 0.01 and T.step(0.05, 1.0).shape == (801, 2001)


def test_grid_conflicts_refused():
    g = GridSpec(size=(2.0, 1.0), cell_size=0.1)
    with pytest.raises(TerrainError, match=r"either grid or \['cell_size'\]"):
        T.flat(grid=g, cell_size=0.1)
    base = T.flat(grid=g)
    with pytest.raises(TerrainError, match="either base or grid"):
        T.slope(5.0, base=base, grid=g)
    with pytest.raises(TerrainError, match=r"either base or \['size'\]"):
        T.slope(5.0, base=base, size=(2.0, 1.0))
    with pytest.raises(TerrainError, match="must be a GridSpec"):
        T.flat(grid=(2.0, 1.0))


def test_terrain_grid_round_trip():
    for t in (T.load_terrain("crater_field"), Terrain(RNG.normal(size=(7, 9)), 0.3, (-1.2, 0.7))):
        g = t.grid
        assert g.shape == t.shape and g.origin == t.origin and g.cell_size == t.cell_size
        u = T.flat(grid=g)
        np.testing.assert_array_equal(u.xs, t.xs)
        np.testing.assert_array_equal(u.ys, t.ys)


def test_toml_grid_keys_still_map(tmp_path):
    p = tmp_path / "g.toml"
    p.write_text('generator = "step"\nsize = [2.0, 1.0]\norigin = [-0.5, -0.5]\n[params]\nheight = 0.05\n'
                 "x_step = 1.0\n")
    assert T.load_terrain(p) == T.step(0.05, 1.0, grid=GridSpec(size=(2.0, 1.0), cell_size=0.01,
                                                                 origin=(-0.5, -0.5)), name="g")
    q = tmp_path / "h.toml"
    q.write_text('generator = "flat"\n[params]\ngrid = 1\n')
    with pytest.raises(TerrainError, match=r"unknown key\(s\) \['grid'\]"):
        T.load_terrain(q)


# ---- one soil-label rounding -------------------------------------------------------------------


def test_half_cell_soil_label_agrees_terrain_and_stepper():
    # the case: x = 0.025 m on 0.05 m cells lies exactly half way between nodes 0 and 1
    labels = np.zeros((3, 4), dtype=int)
    labels[:, 1::2] = 1  # columns 1 and 3 are soil 1
    t = Terrain(np.zeros((3, 4)), 0.05, (0.0, 0.0), soil_labels=labels, soils=SOILS[:2])
    assert 0.025 / 0.05 == 0.5 and np.rint(0.5) == 0.0  # the point is exact; np.rint would take node 0
    # half up: the point takes the upper node (i = 1), whose label is 1
    assert t.soil_label(0.025, 0.0) == 1
    assert TerrainStack([t]).soil_label(0, 0.025, 0.0) == 1
    assert T.node_index(0.025, 0.0, 0.05, 4) == 1 and T.node_index(0.0249999, 0.0, 0.05, 4) == 0


def test_every_half_cell_point_agrees_on_a_stack():
    # cell 0.25 m (a power of two) so every half-cell coordinate is exact in binary
    ny, nx, c = 5, 6, 0.25
    a = Terrain(np.zeros((3, 3)), 0.5, (-1.0, -1.0), soils=SOILS[:1], name="first")
    lab = RNG.integers(0, 3, (ny, nx))
    b = Terrain(np.zeros((ny, nx)), c, (1.0, -2.0), soil_labels=lab, soils=SOILS, name="second")
    stack = TerrainStack([a, b])
    ii, jj = np.meshgrid(np.arange(-1, nx) + 0.5, np.arange(-1, ny) + 0.5)  # half points, also off grid
    x, y = 1.0 + c * ii, -2.0 + c * jj
    # expected from the convention alone: half up, then clamped to the grid
    ie = np.clip(np.floor(ii) + 1, 0, nx - 1).astype(int)
    je = np.clip(np.floor(jj) + 1, 0, ny - 1).astype(int)
    np.testing.assert_array_equal(b.soil_label(x, y), lab[je, ie])
    np.testing.assert_array_equal(stack.soil_label(1, x, y), lab[je, ie] + len(a.soils))
    # and at random points, batched over both terrains
    k = RNG.integers(0, 2, 400)
    px, py = RNG.uniform(-2.0, 3.0, 400), RNG.uniform(-3.0, 1.0, 400)
    looped = [len(a.soils) * kk + [a, b][kk].soil_label(u, v) for kk, u, v in zip(k, px, py, strict=True)]
    np.testing.assert_array_equal(stack.soil_label(k, px, py), looped)


def test_stepper_placement_soils_are_terrain_soil_labels():
    t = T.soil_bands(T.flat(size=(8.0, 6.0), cell_size=0.1, origin=(-4.0, -3.0)), [-0.3, 0.05], [0, 1, 2],
                     soils=SOILS)
    sim = RoverSim(load_rover("iares"), t)
    pl = sim.place(sim.initial_state())
    c = pl.contacts[0]
    np.testing.assert_array_equal(pl.soil_index[0], t.soil_label(c[:, 0], c[:, 1]))
    assert len(set(pl.soil_index[0].tolist())) >= 2  # the bands split the wheels: the check can fail


# ---- one inside test, one footprint check -----------------------------------------------------


def test_stack_inside_equals_terrain_contains():
    a = Terrain(np.zeros((7, 9)), 0.3, (-1.2, 0.7))
    b = Terrain(np.zeros((4, 5)), 0.5, (0.0, 0.0))
    stack = TerrainStack([a, b])
    xmin, xmax, ymin, ymax = a.extent
    edge_x = np.array([xmin, xmax, xmax + 1e-9, np.nan, 0.0])
    edge_y = np.array([ymin, ymax, 1.0, 1.0, 1.0])
    assert stack.inside(0, edge_x, edge_y).tolist() == [True, True, False, False, True]
    k = RNG.integers(0, 2, 300)
    x, y = RNG.uniform(-2.0, 3.0, 300), RNG.uniform(-0.5, 3.0, 300)
    for margin in (0.0, 0.2, -0.1):
        looped = [[a, b][kk].contains(u, v, margin) for kk, u, v in zip(k, x, y, strict=True)]
        np.testing.assert_array_equal(stack.inside(k, x, y, margin), looped)
    assert stack.inside(k, x, y).any() and not stack.inside(k, x, y).all()


def test_footprint_rules():
    t = T.flat(cell_size=0.1, size=(1.0, 0.5))  # 1 m x 0.5 m
    t.require_size(0.9, 0.4)  # along x it fits
    with pytest.raises(TerrainError, match=r"smaller than rover 'r'.*longer side 0.9 m.*shorter side 0.5 m"):
        t.require_size(0.9, 0.4, any_heading=True, rover="r")  # turned by 90 deg it does not
    t.require_size(0.5, 0.4, any_heading=True)
    with pytest.raises(TerrainError, match="rover footprint width"):
        t.require_size(0.5, 0.0)
    assert math.isclose(t.size[0], 1.0) and math.isclose(t.size[1], 0.5)
