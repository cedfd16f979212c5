"""The wheel-soil closed forms against the check values of docs/physics.md and independent numerics."""

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.optimize import brentq

from rover_slip_env.physics import (
    Soil,
    SoilBatch,
    bekker_k,
    bulldozing_resistance,
    compaction_resistance,
    contact_length,
    load_soil,
    max_shear,
    normal_force,
    saturation_force,
    shear_force,
    single_wheel,
    sinkage,
    slip_from_shear,
)

R = B = 0.1  # m, the check-value wheel of docs/physics.md


def test_check_values_design_section_5(dry_sand):
    assert normal_force(0.010, dry_sand, R, B) == pytest.approx(32.147, rel=1e-3)
    z = sinkage(100.0, dry_sand, R, B)
    assert z == pytest.approx(23.93e-3, rel=1e-3)
    assert contact_length(z, R) == pytest.approx(69.2e-3, rel=1e-3)
    assert compaction_resistance(z, dry_sand, R, B) == pytest.approx(26.53, rel=1e-3)
    assert max_shear(100.0, dry_sand, R, B) == pytest.approx(61.13, rel=1e-3)
    assert bulldozing_resistance(z, dry_sand, R, B, 9.81) == pytest.approx(7.20, rel=1e-3)


def test_check_values_drawbar_pull_row(dry_sand):
    s = np.array([0.1, 0.2, 0.4, 0.6, 1.0])
    dpw = single_wheel(dry_sand, R, B, 100.0, s, 0.0, 9.81).drawbar_pull / 100.0
    # the check values are printed with three decimals (-0.017 carries only two significant digits), so the
    # check is agreement to the printed digits: |error| < half a unit in the last place
    np.testing.assert_array_equal(np.round(dpw, 3), [-0.119, -0.017, 0.107, 0.175, 0.240])
    np.testing.assert_allclose(dpw, [-0.119, -0.017, 0.107, 0.175, 0.240], rtol=0, atol=5e-4)


def _quad_normal_force(z, soil, radius, width):
    """Independent: integrate b k (z - x^2/2R)^n over the front contact x in [0, l_c]."""
    lc = np.sqrt(2 * radius * z)
    k = soil.k_c / min(width, lc) + soil.k_phi
    val, _ = quad(
        lambda x: width * k * max(z - x * x / (2 * radius), 0.0) ** soil.n,
        0.0,
        lc,
        epsabs=0,
        epsrel=1e-13,
        limit=200,
    )
    return val


@pytest.mark.parametrize("n", [0.2, 0.5, 0.9, 1.1, 1.6])
@pytest.mark.parametrize("z", [1e-3, 0.02, 0.049, 0.051, 0.2])  # l_c = b at z = b^2/2R = 0.05
def test_normal_force_equals_quadrature_both_sides_of_lc_equals_b(dry_sand, n, z):
    soil = dry_sand.replace(n=n)
    assert normal_force(z, soil, R, B) == pytest.approx(_quad_normal_force(z, soil, R, B), rel=1e-9)


@pytest.mark.parametrize("name", ["dry_sand", "wong_heavy_clay_wes", "wong_snow_us", "lunar_nominal"])
def test_sinkage_inverts_normal_force(name):
    soil = load_soil(name)
    for radius, width in [(0.1, 0.1), (0.058, 0.05), (0.1425, 0.12), (0.2, 0.05)]:
        z = np.geomspace(1e-7, 0.5, 400)
        back = sinkage(normal_force(z, soil, radius, width), soil, radius, width)
        np.testing.assert_allclose(back, z, rtol=1e-10, atol=0)


def test_sinkage_pure_kc_and_pure_kphi_soils():
    base = dict(c=1000.0, phi_deg=30.0, rho=1500.0, n=0.8, K=0.01)
    for kc, kphi in [(0.0, 8e5), (5e4, 0.0)]:
        soil = Soil(**base, k_c=kc, k_phi=kphi)
        z = np.geomspace(1e-6, 0.3, 50)
        np.testing.assert_allclose(sinkage(normal_force(z, soil, R, B), soil, R, B), z, rtol=1e-10)


def test_sinkage_broadcasts_over_soil_batches_and_is_monotone():
    soils = SoilBatch.stack([load_soil(n) for n in ("dry_sand", "wong_lete_sand", "dlr_mars_simulant")])
    Fn = np.linspace(0.0, 500.0, 101)[:, None]
    z = sinkage(Fn, soils, R, B)
    assert z.shape == (101, 3)
    assert np.all(z[0] == 0) and np.all(np.diff(z, axis=0) > 0)
    # firmest (LETE) sinks least at every load; under a rover's wheel loads (>= 50 N) the
    # loosest (DLR simulant, k_phi 180 kN/m^(n+2)) sinks most
    assert np.all(z[1:, 1] < z[1:, 0])
    heavy = Fn[:, 0] >= 50
    assert np.all(z[heavy, 2] > z[heavy, 0])
    for j, name in enumerate(("dry_sand", "wong_lete_sand", "dlr_mars_simulant")):
        np.testing.assert_array_equal(z[:, j], sinkage(Fn[:, 0], load_soil(name), R, B))


def test_compaction_resistance_is_the_work_of_compaction(dry_sand):
    """R_r = b k z^(n+1)/(n+1) = integral of the pressure b k z'^n dz' at the final k."""
    for z in [0.005, 0.03, 0.08]:
        k = bekker_k(z, dry_sand, R, B)
        val, _ = quad(lambda zz: B * k * zz**dry_sand.n, 0, z, epsrel=1e-13)
        assert compaction_resistance(z, dry_sand, R, B) == pytest.approx(val, rel=1e-10)


def test_bulldozing_matches_rankine_passive_force(dry_sand):
    """Integrate the Rankine passive pressure rho g y Kp^2 + 2 c Kp over depth y in [0, z]."""
    z = 0.03
    Kp2 = (1 + np.sin(dry_sand.phi)) / (1 - np.sin(dry_sand.phi))
    per_length, _ = quad(lambda y: dry_sand.rho * 9.81 * y * Kp2 + 2 * dry_sand.c * np.sqrt(Kp2), 0, z)
    expected = contact_length(z, R) * per_length
    assert bulldozing_resistance(z, dry_sand, R, B, 9.81) == pytest.approx(expected, rel=1e-12)


def test_shear_force_equals_janosi_hanamoto_patch_integral(dry_sand):
    """F(s, xi) = F_m / l_c * integral (1 - exp(-j(x)/K)) dx, j(x) = s x / cos(xi)."""
    Fn = 100.0
    z = sinkage(Fn, dry_sand, R, B)
    lc = contact_length(z, R)
    Fm = max_shear(Fn, dry_sand, R, B)
    for s in [1e-4, 0.05, 0.3, 1.0]:
        for xi in np.radians([0.0, 30.0, -60.0, 85.0]):
            val, _ = quad(lambda x: 1 - np.exp(-s * x / (dry_sand.K * np.cos(xi))), 0, lc, epsrel=1e-13)
            assert shear_force(s, xi, Fn, dry_sand, R, B) == pytest.approx(Fm * val / lc, rel=1e-10)


def test_shear_round_trip_over_slip_and_direction(dry_sand):
    s = np.geomspace(1e-8, 1.0, 400)[:, None]
    xi = np.radians(np.linspace(-89.9, 89.9, 361))[None, :]
    for Fn in [5.0, 100.0, 900.0]:
        F = shear_force(s, xi, Fn, dry_sand, R, B)
        back = slip_from_shear(F, xi, Fn, dry_sand, R, B)
        np.testing.assert_allclose(back, np.broadcast_to(s, back.shape), rtol=1e-10, atol=0)
        # odd in the force
        np.testing.assert_allclose(slip_from_shear(-F, xi, Fn, dry_sand, R, B), -back, rtol=0, atol=0)


def test_slip_from_shear_agrees_with_brentq(dry_sand):
    Fn = 100.0
    rng = np.random.default_rng(7)
    for xi in np.radians(rng.uniform(-89.0, 89.0, 20)):
        Fsat = saturation_force(xi, Fn, dry_sand, R, B)
        for frac in [1e-6, 0.01, 0.3, 0.9, 0.999999]:
            F = frac * Fsat
            ref = brentq(
                lambda s: shear_force(s, xi, Fn, dry_sand, R, B) - F, 0.0, 1.0, xtol=1e-15, rtol=1e-14
            )
            assert slip_from_shear(F, xi, Fn, dry_sand, R, B) == pytest.approx(ref, rel=1e-9)


def test_saturation_at_F_of_slip_one(dry_sand):
    Fn = 100.0
    xi = np.radians(np.array([0.0, 20.0, -45.0, 80.0]))
    Fsat = saturation_force(xi, Fn, dry_sand, R, B)
    assert np.all(Fsat < max_shear(Fn, dry_sand, R, B))  # F_m is reached only as s -> inf
    for f in [1.0, 1.0 + 1e-9, 1.5, 10.0]:
        np.testing.assert_array_equal(slip_from_shear(f * Fsat, xi, Fn, dry_sand, R, B), 1.0)
        np.testing.assert_array_equal(slip_from_shear(-f * Fsat, xi, Fn, dry_sand, R, B), -1.0)
    assert slip_from_shear(0.999 * Fsat, xi, Fn, dry_sand, R, B).max() < 1.0


def test_pure_lateral_shear_limit(dry_sand):
    Fn = 100.0
    Fm = max_shear(Fn, dry_sand, R, B)
    with np.errstate(all="raise"):
        s90 = slip_from_shear(np.array([0.0, 10.0, 0.5 * Fm]), np.pi / 2, Fn, dry_sand, R, B)
    np.testing.assert_array_equal(s90, 0.0)
    np.testing.assert_array_equal(slip_from_shear(Fm, -np.pi / 2, Fn, dry_sand, R, B), 1.0)
    # shear along 90 deg is fully developed for any slip and continuous from below 90 deg
    assert shear_force(0.3, np.pi / 2, Fn, dry_sand, R, B) == pytest.approx(Fm, rel=1e-15)
    assert shear_force(0.0, np.pi / 2, Fn, dry_sand, R, B) == 0.0
    near = slip_from_shear(0.5 * Fm, np.radians([89.0, 89.9, 89.999]), Fn, dry_sand, R, B)
    assert np.all(np.diff(near) < 0) and near[-1] < 1e-4


def test_zero_load_gives_zero_everything(dry_sand):
    with np.errstate(all="raise"):
        assert sinkage(0.0, dry_sand, R, B) == 0.0
        assert normal_force(0.0, dry_sand, R, B) == 0.0
        assert compaction_resistance(0.0, dry_sand, R, B) == 0.0
        assert shear_force(0.5, 0.0, 0.0, dry_sand, R, B) == 0.0
