import numpy as np
import pytest

from rover_slip_env.physics import (
    compaction_resistance,
    hub_speed,
    load_soil,
    shear_force,
    single_wheel,
    sinkage,
    wheel_response,
)

R = B = 0.1


def test_rig_outputs_shapes_and_identities(dry_sand):
    s = np.linspace(-1, 1, 41)[:, None]
    beta = np.array([0.0, 5.0, 20.0])[None, :]
    out = single_wheel(dry_sand, R, B, 100.0, s, beta, 9.81)
    for name in ("drawbar_pull", "lateral_force", "sinkage", "torque"):
        assert getattr(out, name).shape == (41, 3)
        assert np.all(np.isfinite(getattr(out, name)))
    z = sinkage(100.0, dry_sand, R, B)
    np.testing.assert_allclose(out.sinkage, z)
    # zero slip angle: the longitudinal force is the shear law minus R_r, no lateral force
    s0 = s[:, 0]
    expect = shear_force(s0, 0.0, 100.0, dry_sand, R, B) - compaction_resistance(z, dry_sand, R, B)
    np.testing.assert_allclose(out.drawbar_pull[:, 0], expect, rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(out.lateral_force[:, 0], 0.0)
    # torque = R * (DP + R_r)
    np.testing.assert_allclose(out.torque, R * (out.drawbar_pull + out.compaction_resistance), rtol=1e-12)


def test_rig_monotone_and_lateral_force_opposes_slip_angle(dry_sand):
    s = np.linspace(0, 1, 101)
    dp = single_wheel(dry_sand, R, B, 100.0, s).drawbar_pull
    assert np.all(np.diff(dp) > 0)
    lat = single_wheel(dry_sand, R, B, 100.0, 0.2, np.array([2.0, 5.0, 10.0, 20.0])).lateral_force
    assert np.all(lat < 0) and np.all(np.diff(lat) < 0)
    lat_neg = single_wheel(dry_sand, R, B, 100.0, 0.2, np.array([-2.0, -5.0])).lateral_force
    np.testing.assert_allclose(lat_neg, -lat[:2], rtol=1e-12)


@pytest.mark.parametrize("soil_name", ["dry_sand", "wong_lete_sand", "lunar_nominal"])
def test_rig_forward_and_rover_inverse_agree(soil_name):
    """docs/physics.md section 3: the rover's inverse on the rig's forces gives back its motion."""
    soil = load_soil(soil_name)
    s = np.concatenate([np.linspace(-0.89, -0.01, 30), np.linspace(0.01, 0.95, 30)])[:, None]
    beta = np.array([0.0, 3.0, -10.0, 25.0])[None, :]
    load = 120.0
    rig = single_wheel(soil, R, B, load, s, beta, 9.81)
    omega = np.where(s >= 0, 1.0, 1.0 + s) / R  # the rig's normalisation
    inv = wheel_response(load, rig.drawbar_pull, rig.lateral_force, omega, soil, R, B, 9.81)
    ok = ~inv.saturated
    assert ok.mean() > 0.9
    np.testing.assert_allclose(inv.slip[ok], np.broadcast_to(s, ok.shape)[ok], rtol=1e-9, atol=1e-12)
    v_t = np.where(s >= 0, 1.0 - s, 1.0)
    np.testing.assert_allclose(inv.v_t[ok], np.broadcast_to(v_t, ok.shape)[ok], rtol=1e-9)
    v_l = v_t * np.tan(np.radians(beta))
    np.testing.assert_allclose(inv.v_l[ok], np.broadcast_to(v_l, ok.shape)[ok], rtol=1e-8, atol=1e-12)


def test_inverse_flat_ground_demand_is_rolling_resistance(dry_sand):
    """No net force on flat ground: the wheel still shears R_r forward, at positive slip."""
    inv = wheel_response(100.0, 0.0, 0.0, 1.0, dry_sand, R, B)
    assert inv.F_t_shear == pytest.approx(26.53, rel=1e-3)
    assert shear_force(inv.slip, 0.0, 100.0, dry_sand, R, B) == pytest.approx(inv.F_t_shear, rel=1e-10)
    assert inv.v_t == pytest.approx(hub_speed(inv.slip, 1.0, R), rel=1e-15)
    # a wheel that does not turn has no rolling resistance and does not move
    still = wheel_response(100.0, 0.0, 0.0, 0.0, dry_sand, R, B)
    assert still.F_t_shear == 0 and still.slip == 0 and still.v_t == 0 and still.v_l == 0


def test_inverse_saturation_spins_out_and_locked_wheel_slides(dry_sand):
    inv = wheel_response(100.0, 80.0, 0.0, 2.0, dry_sand, R, B)  # more than the soil gives
    assert inv.saturated and inv.slip == 1.0 and inv.v_t == 0.0
    # a locked wheel that the soil would have to hold back with 80 N: it slides forward at a
    locked = wheel_response(100.0, -80.0, 0.0, 0.0, dry_sand, R, B)
    assert locked.saturated and locked.slip == -1.0
    assert locked.v_t == pytest.approx(0.01) and locked.v_l == 0.0
    side = wheel_response(100.0, 0.0, -200.0, 1.0, dry_sand, R, B)  # lateral overload
    assert side.saturated and side.slip == 1.0 and side.lateral_slip == -1.0
    assert side.v_l == pytest.approx(R * 1.0)  # slides away from the lateral shear at rim speed
