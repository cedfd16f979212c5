"""Terrain grids: bilinear queries, files, generators, shipped terrains and their errors."""

from __future__ import annotations

import importlib.util
import math
import pickle

import numpy as np
import pytest
from scipy.interpolate import RegularGridInterpolator

from rover_slip_env._resources import terrain_dir
from rover_slip_env.physics import available_soils, load_soil
from rover_slip_env.physics.soil import SoilBatch
from rover_slip_env.physics.terrain import (
    Terrain,
    TerrainError,
    available_terrains,
    crater,
    fill_nodata,
    flat,
    fractal,
    load_asc,
    load_npz,
    load_terrain,
    patchwork,
    rock_field,
    save_asc,
    save_npz,
    slope,
    soil_bands,
    step,
    steps,
)

RNG = np.random.default_rng(1234)


def random_terrain(ny=7, nx=9, cell=0.3, origin=(-1.2, 0.7), **kw) -> Terrain:
    return Terrain(RNG.normal(size=(ny, nx)), cell, origin, **kw)


# ---- bilinear queries ----------------------------------------------------------------------


@pytest.mark.parametrize("angle_deg, direction_deg", [(20.0, 0.0), (12.5, 37.0), (-8.0, 200.0), (30.0, 90.0)])
def test_slope_plane_exact(angle_deg, direction_deg):
    t = slope(angle_deg, direction_deg, cell_size=0.05, size=(6.0, 3.0))
    xmin, xmax, ymin, ymax = t.extent
    x = RNG.uniform(xmin, xmax, 500)
    y = RNG.uniform(ymin, ymax, 500)
    a, d = math.radians(angle_deg), math.radians(direction_deg)
    dist = x * math.cos(d) + y * math.sin(d)  # signed distance along the rising direction
    np.testing.assert_allclose(t.height(x, y), math.tan(a) * dist, rtol=0, atol=1e-12)
    n_plane = np.array([-math.sin(a) * math.cos(d), -math.sin(a) * math.sin(d), math.cos(a)])
    n = t.normal(x, y)
    assert n.shape == (500, 3)
    np.testing.assert_allclose(n, np.broadcast_to(n_plane, n.shape), rtol=0, atol=1e-12)
    gx, gy = t.gradient(x, y)
    np.testing.assert_allclose(gx, math.tan(a) * math.cos(d), atol=1e-12)
    np.testing.assert_allclose(gy, math.tan(a) * math.sin(d), atol=1e-12)


def test_slope_run_in_and_plateau():
    t = slope(20.0, start=4.0, end=14.0, cell_size=0.05, size=(20.0, 2.0))
    x = np.array([0.0, 3.9, 4.0, 9.0, 14.0, 19.0])
    expect = math.tan(math.radians(20.0)) * (np.clip(x, 4.0, 14.0) - 4.0)
    np.testing.assert_allclose(t.height(x, 0.3), expect, atol=1e-12)


def test_bilinear_matches_scipy():
    t = random_terrain()
    xmin, xmax, ymin, ymax = t.extent
    x = RNG.uniform(xmin, xmax, (40, 25))
    y = RNG.uniform(ymin, ymax, (40, 25))
    ref = RegularGridInterpolator((t.ys, t.xs), t.heights, method="linear")
    np.testing.assert_allclose(t.height(x, y), ref(np.stack([y, x], axis=-1)), rtol=0, atol=1e-12)
    # at the nodes the heights themselves
    X, Y = np.meshgrid(t.xs, t.ys)
    np.testing.assert_allclose(t.height(X, Y), t.heights, atol=1e-12)


def test_broadcasting_and_scalars():
    t = random_terrain()
    assert t.height(0.1, 1.0).shape == ()
    assert t.height(np.zeros((3, 1)), np.zeros(4)).shape == (3, 4)
    assert t.normal(np.zeros((3, 1)), np.zeros(4)).shape == (3, 4, 3)
    assert t.gradient(np.zeros(5), 1.0)[0].shape == (5,)
    assert t.soil_label(np.zeros((2, 1)), np.zeros(3)).shape == (2, 3)


def test_gradient_matches_finite_differences():
    t = random_terrain()
    xmin, xmax, ymin, ymax = t.extent
    c = t.cell_size
    # points well inside cells (away from the kinks on cell edges)
    i = RNG.integers(0, t.shape[1] - 1, 300)
    j = RNG.integers(0, t.shape[0] - 1, 300)
    x = xmin + (i + RNG.uniform(0.1, 0.9, 300)) * c
    y = ymin + (j + RNG.uniform(0.1, 0.9, 300)) * c
    e = 1e-6
    gx, gy = t.gradient(x, y)
    fx = (t.height(x + e, y) - t.height(x - e, y)) / (2 * e)
    fy = (t.height(x, y + e) - t.height(x, y - e)) / (2 * e)
    np.testing.assert_allclose(gx, fx, atol=1e-7)
    np.testing.assert_allclose(gy, fy, atol=1e-7)
    n = t.normal(x, y)
    np.testing.assert_allclose(np.linalg.norm(n, axis=-1), 1.0, atol=1e-14)
    np.testing.assert_allclose(n[:, 0] / n[:, 2], -gx, atol=1e-12)
    assert (n[:, 2] > 0).all()


def test_outside_is_clamped_and_contains():
    t = random_terrain()
    xmin, xmax, ymin, ymax = t.extent
    ym = 0.5 * (ymin + ymax)
    assert t.height(xmin - 5.0, ym) == t.height(xmin, ym)
    assert t.height(xmax + 5.0, ymax + 1.0) == pytest.approx(t.heights[-1, -1], rel=1e-14, abs=1e-15)
    gx, gy = t.gradient(xmax + 1.0, ym)
    assert gx == 0.0 and gy != 0.0  # constant across the clamped edge, still varying along it
    inside = t.contains([xmin, xmax, xmax + 1e-9, 0.0, np.nan], [ymin, ymax, ym, ym, ym])
    assert inside.tolist() == [True, True, False, True, False]
    assert not t.contains(xmin + 0.1, ym, margin=0.2)
    assert np.isnan(t.height(np.nan, ym))
    with pytest.raises(TerrainError, match="NaN"):
        t.soil_label(np.nan, 0.0)


def test_soil_label_nearest_and_soil_at():
    soils = (load_soil("dry_sand"), load_soil("wong_lete_sand"), load_soil("dlr_mars_simulant"))
    labels = RNG.integers(0, 3, (7, 9))
    t = random_terrain(soils=soils, soil_labels=labels)
    X, Y = np.meshgrid(t.xs, t.ys)
    c = t.cell_size
    np.testing.assert_array_equal(t.soil_label(X + 0.4 * c, Y - 0.4 * c), labels)
    batch = t.soil_at(X, Y)
    assert isinstance(batch, SoilBatch) and batch.shape == labels.shape
    np.testing.assert_array_equal(batch.k_phi, np.array([s.k_phi for s in soils])[labels])
    assert isinstance(t.soil_batch, SoilBatch) and t.soil_batch.shape == (3,)


# ---- validation ----------------------------------------------------------------------------


def test_nan_heights_refused_with_clear_message():
    h = np.zeros((4, 5))
    h[2, 3] = np.nan
    h[3, 1] = np.nan
    with pytest.raises(TerrainError, match=r"2 non-finite.*row j=2, column i=3.*fill"):
        Terrain(h, 0.1)
    t = Terrain(fill_nodata(h, "mean"), 0.1)
    assert np.isfinite(t.heights).all()


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(heights=np.zeros(5), cell_size=0.1), "2-D"),
        (dict(heights=np.zeros((1, 5)), cell_size=0.1), "ny >= 2"),
        (dict(heights=np.zeros((3, 3)), cell_size=0.0), "cell_size"),
        (dict(heights=np.zeros((3, 3)), cell_size=0.1, soil_labels=np.ones((3, 3), int)), "range"),
        (dict(heights=np.zeros((3, 3)), cell_size=0.1, soil_labels=np.zeros((2, 3), int)), "shape"),
        (dict(heights=np.zeros((3, 3)), cell_size=0.1, soil_labels=np.full((3, 3), 0.5)), "integers"),
    ],
)
def test_bad_terrain_refused(kwargs, match):
    with pytest.raises(TerrainError, match=match):
        Terrain(**kwargs)


def test_readonly_equality_pickle():
    t = random_terrain()
    assert not t.heights.flags.writeable and not t.soil_labels.flags.writeable
    with pytest.raises(ValueError):
        t.heights[0, 0] = 1.0
    t.soil_batch  # cached
    u = pickle.loads(pickle.dumps(t))
    assert u == t and not u.heights.flags.writeable
    assert u.height(0.3, 1.1) == t.height(0.3, 1.1)
    assert t != t.with_heights(t.heights + 1.0)


def test_require_size():
    t = flat(cell_size=0.1, size=(1.0, 0.5))
    t.require_size(1.0, 0.5)
    with pytest.raises(TerrainError, match=r"1 m x 0.5 m.*1.2 m x 0.8 m"):
        t.require_size(1.2, 0.8)


# ---- files ---------------------------------------------------------------------------------


def test_asc_round_trip(tmp_path):
    soils = (load_soil("dry_sand"), load_soil("wong_lete_sand"))
    t = random_terrain(soils=soils, soil_labels=RNG.integers(0, 2, (7, 9)))
    save_asc(t, tmp_path / "t.asc")
    u = load_asc(tmp_path / "t.asc", soils=soils, soil_labels=t.soil_labels)
    assert u == t and u.origin == t.origin and u.cell_size == t.cell_size


def test_asc_north_row_first(tmp_path):
    # first data row is the NORTH edge (largest y); xllcorner is the outer corner of the cell
    (tmp_path / "n.asc").write_text(
        "NCOLS 3\nNROWS 2\nXLLCORNER 10.0\nYLLCORNER 20.0\nCELLSIZE 2.0\n1 2 3\n4 5 6\n"
    )
    t = load_asc(tmp_path / "n.asc")
    assert t.origin == (11.0, 21.0)  # centre of the south-west cell
    np.testing.assert_array_equal(t.heights, [[4, 5, 6], [1, 2, 3]])
    assert t.height(11.0, 23.0) == 1.0  # north-west node
    assert t.height(15.0, 21.0) == 6.0  # south-east node
    save_asc(t, tmp_path / "m.asc")
    assert load_asc(tmp_path / "m.asc") == t
    assert (tmp_path / "m.asc").read_text().splitlines()[5].split() == ["1", "2", "3"]


def test_asc_nodata(tmp_path):
    p = tmp_path / "nd.asc"
    p.write_text(
        "ncols 3\nnrows 2\nxllcenter 0\nyllcenter 0\ncellsize 1\nNODATA_value -9999\n1 -9999 3\n4 5 6\n"
    )
    with pytest.raises(TerrainError, match=r"1 NODATA cell.*x=1 m, y=1 m.*nodata=.*fill_min"):
        load_asc(p)
    assert load_asc(p, nodata="fill_min").heights[1, 1] == 1.0
    assert load_asc(p, nodata="fill_mean").heights[1, 1] == pytest.approx(19 / 5)
    assert load_asc(p, nodata=0.5).heights[1, 1] == 0.5
    assert load_asc(p, nodata="fill_nearest").heights[1, 1] in (1.0, 3.0, 5.0)
    with pytest.raises(TerrainError, match="not an option"):
        load_asc(p, nodata="zero")


def test_asc_bad_header(tmp_path):
    p = tmp_path / "bad.asc"
    p.write_text("ncols 3\nnrows 3\nxllcenter 0\nyllcenter 0\ncellsize 1\n1 2 3\n4 5 6\n")
    with pytest.raises(TerrainError, match="6 data values"):
        load_asc(p)


def test_npz_round_trip(tmp_path):
    soils = (load_soil("dry_sand"), load_soil("dry_sand").replace(k_phi=1e5, name="custom_soft"))
    t = random_terrain(soils=soils, soil_labels=RNG.integers(0, 2, (7, 9)))
    save_npz(t, tmp_path / "t.npz")
    u = load_npz(tmp_path / "t.npz")
    assert u == t and u.soils[1].name == "custom_soft"
    save_npz(t, tmp_path / "f.npz", dtype=np.float32)
    np.testing.assert_allclose(load_npz(tmp_path / "f.npz").heights, t.heights, rtol=1e-6)
    np.savez(tmp_path / "x.npz", heights=t.heights, cell_size=0.1, origin=(0, 0), extra=1)
    with pytest.raises(TerrainError, match="unknown key.*extra"):
        load_npz(tmp_path / "x.npz")


# ---- generators ----------------------------------------------------------------------------


def test_flat_grid_convention():
    t = flat(0.2, cell_size=0.05, size=(2.0, 1.0))
    assert t.shape == (21, 41) and t.extent == (0.0, 2.0, -0.5, 0.5) and t.size == (2.0, 1.0)
    assert (t.heights == 0.2).all() and t.soils == (load_soil("dry_sand"),)


def test_step_height():
    t = step(0.075, 1.0, size=(2.0, 0.5))
    assert t.cell_size == 0.01
    y = np.linspace(-0.25, 0.25, 7)
    np.testing.assert_allclose(t.height(1.0, y), 0.075, atol=1e-15)  # top from x_step on
    np.testing.assert_allclose(t.height(1.0 - t.cell_size, y), 0.0, atol=1e-15)  # ramp one cell wide
    np.testing.assert_allclose(t.height(0.995, y), 0.0375, atol=1e-12)
    assert t.heights.max() - t.heights.min() == pytest.approx(0.075, abs=1e-15)
    with pytest.raises(TerrainError, match="x_step"):
        step(0.1, 5.0, size=(2.0, 0.5))


def test_steps_stairs_and_platforms():
    hs = [0.025, 0.05, 0.1]
    t = steps(hs, 1.0, size=(4.0, 0.2))
    x = np.array([0.5, 1.5, 2.5, 3.5])
    np.testing.assert_allclose(t.height(x, 0.0), np.cumsum([0.0, *hs]), atol=1e-12)
    p = steps(hs, 1.0, mode="platforms", platform_length=0.5, size=(4.0, 0.2))
    np.testing.assert_allclose(
        p.height([1.25, 1.75, 2.25, 2.75, 3.25, 3.75], 0.0), [0.025, 0, 0.05, 0, 0.1, 0], atol=1e-12
    )
    with pytest.raises(TerrainError, match="outside the terrain"):
        steps(hs, 2.0, size=(4.0, 0.2))


def test_crater_depth_and_rim():
    R, d, rim = 1.0, 0.3, 0.06
    t = crater(R, d, rim, center=(2.0, 0.0), cell_size=0.02, size=(4.0, 4.0))
    assert t.height(2.0, 0.0) == pytest.approx(rim - d, abs=1e-12)  # floor
    assert t.height(2.0 + R, 0.0) == pytest.approx(rim, abs=1e-12)  # rim crest
    assert t.heights.max() - t.heights.min() == pytest.approx(d, abs=1e-12)  # rim crest to floor
    assert t.height(2.0 + 2 * R, 0.0) == pytest.approx(rim / 8, abs=1e-12)  # ejecta ~ r^-3
    # on a base terrain the relief adds and the base's grid and soils stay
    b = crater(R, d, rim, center=(2.0, 0.0), base=flat(0.5, cell_size=0.02, size=(4.0, 4.0)))
    np.testing.assert_allclose(b.heights, t.heights + 0.5, atol=1e-15)


def test_fractal_rms_and_seed():
    t = fractal(0.8, 0.02, seed=5, cell_size=0.05, size=(10.0, 4.0))
    assert t.heights.std() == pytest.approx(0.02, rel=1e-12)
    assert abs(t.heights.mean()) < 1e-15
    again = fractal(0.8, 0.02, seed=5, cell_size=0.05, size=(10.0, 4.0))
    other = fractal(0.8, 0.02, seed=6, cell_size=0.05, size=(10.0, 4.0))
    assert again == t and other != t
    smooth = fractal(1.0, 0.02, seed=5, cell_size=0.05, size=(10.0, 4.0))
    rough = fractal(0.3, 0.02, seed=5, cell_size=0.05, size=(10.0, 4.0))
    assert np.abs(np.diff(smooth.heights, axis=1)).mean() < np.abs(np.diff(rough.heights, axis=1)).mean()
    with pytest.raises(TerrainError, match="hurst"):
        fractal(1.5, 0.02)


def test_rock_field():
    t = rock_field(0.5, 0.1, seed=2, cell_size=0.02, size=(6.0, 4.0), keep_out=(0.0, 1.5, -2.0, 2.0))
    assert 0.0 <= t.heights.min() and 0.02 < t.heights.max() <= 0.1
    assert (t.heights[:, t.xs <= 1.5] == 0.0).all()
    assert rock_field(0.5, 0.1, seed=2, cell_size=0.02, size=(6.0, 4.0), keep_out=(0.0, 1.5, -2.0, 2.0)) == t


def test_patchwork_and_bands():
    soils = ["wong_lete_sand", "dry_sand", "dlr_mars_simulant"]
    t = patchwork(flat(cell_size=0.1, size=(20.0, 8.0)), soils, patch_size=2.0, seed=1)
    assert set(np.unique(t.soil_labels)) == {0, 1, 2}
    assert [s.name for s in t.soils] == soils
    b = soil_bands(flat(cell_size=0.1, size=(4.0, 1.0)), [1.0, 2.5], [2, 0, 1], soils)
    assert b.soil_label([0.5, 1.0, 2.0, 3.9], 0.0).tolist() == [2, 0, 0, 1]


# ---- shipped terrains and TOML descriptions ------------------------------------------------


def test_shipped_terrains_load():
    names = available_terrains()
    assert {"slope_ramp", "step_field", "mixed_soil", "crater_field"} <= set(names)
    shipped = set(available_soils())
    for name in names:
        t = load_terrain(name)
        assert t.name == name and t.description
        assert np.isfinite(t.heights).all()
        assert set(np.unique(t.soil_labels)) <= set(range(len(t.soils)))
        assert {s.name for s in t.soils} <= shipped
        t.require_size(1.2, 0.8)
        assert t.size[0] >= 19.9 and t.size[1] >= 7.9
    assert len(np.unique(load_terrain("mixed_soil").soil_labels)) == 3
    for p in terrain_dir().iterdir():
        assert p.stat().st_size < 300_000, p


def test_shipped_step_field_heights():
    t = load_terrain("step_field")
    x = np.array([4.0, 7.0, 10.0, 13.0, 16.0])
    rise = t.height(x + 0.5, 1.0) - t.height(x - 0.5, 1.0)
    np.testing.assert_allclose(rise, 0.10 * np.array([0.25, 0.5, 0.75, 1.0, 1.25]), atol=1e-12)


def test_slope_ramp_angle():
    t = load_terrain("slope_ramp")
    assert t.normal(8.0, 0.0)[2] == pytest.approx(math.cos(math.radians(20.0)), abs=1e-12)
    assert t.height(2.0, 0.0) == 0.0


def test_make_terrains_script_builds_crater_field():
    spec = importlib.util.spec_from_file_location("make_terrains", terrain_dir() / "make_terrains.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    built = mod.build_crater_field()
    stored = load_terrain("crater_field")
    assert built.shape == stored.shape and built.origin == stored.origin
    assert built.cell_size == stored.cell_size and built.soils == stored.soils


def write(tmp_path, text, name="t.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_toml_generator_and_soil_map(tmp_path):
    p = write(
        tmp_path,
        'generator = "slope"\ncell_size = 0.1\nsize = [4.0, 2.0]\nsoils = ["dry_sand", "wong_lete_sand"]\n'
        '[params]\nangle_deg = 10.0\n[soil_map]\ntype = "bands"\nedges = [2.0]\nlabels = [0, 1]\n',
    )
    t = load_terrain(p)
    assert t.name == "t" and t.size == (4.0, 2.0)
    assert t.height(3.0, 0.0) == pytest.approx(3.0 * math.tan(math.radians(10.0)), abs=1e-12)
    assert t.soil_label([1.0, 3.0], 0.0).tolist() == [0, 1]


def test_toml_file_terrain(tmp_path):
    save_asc(flat(0.3, cell_size=0.5, size=(3.0, 2.0)), tmp_path / "dem.asc")
    t = load_terrain(write(tmp_path, 'file = "dem.asc"\nsoils = ["wong_lete_sand"]\n'))
    assert (t.heights == 0.3).all() and t.soils[0].name == "wong_lete_sand"


@pytest.mark.parametrize(
    "text, match",
    [
        ('generator = "flat"\ncolour = "red"\n', r"unknown key.*'colour'"),
        ('generator = "flat"\n[soil_map]\ntype = "patchwork"\nsize = 2\n', r"soil_map.*unknown key.*'size'"),
        ('generator = "slope"\n[params]\nangel_deg = 5\n', r"unknown key.*'angel_deg'.*angle_deg"),
        ('generator = "slope"\n[params]\ncell_size = 0.1\n', "top level"),
        ('generator = "volcano"\n', r"volcano.*allowed"),
        ('generator = "slope"\n', "angle_deg"),
        ('generator = "flat"\nfile = "x.npz"\n', "exactly one"),
        ('file = "x.npz"\ncell_size = 0.1\n', "own grid"),
        ('generator = "flat"\nsoils = ["moon_cheese"]\n', r"moon_cheese.*available soils"),
        ('generator = "slope"\n[params]\nangle_deg = 95\n', r"angle_deg = 95.*-90 < angle_deg < 90"),
    ],
)
def test_toml_errors(tmp_path, text, match):
    with pytest.raises(TerrainError, match=match):
        load_terrain(write(tmp_path, text))


def test_unknown_terrain_name_lists_available():
    with pytest.raises(TerrainError, match=r"unknown terrain 'moon'.*slope_ramp"):
        load_terrain("moon")
