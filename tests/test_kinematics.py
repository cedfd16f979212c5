import numpy as np
import pytest

from rover_slip_env.physics import SLIDE_SPEED, hub_speed, slip_ratio
from rover_slip_env.physics.kinematics import BRAKE_FLOOR

R = 0.1


def _grid():
    v = np.linspace(-0.5, 0.5, 201)
    om = np.linspace(-5.0, 5.0, 201)
    return np.meshgrid(v, om, indexing="ij")


def test_slip_ratio_formulas_and_range():
    v, om = _grid()
    s = slip_ratio(v, om, R)
    assert np.all(np.isfinite(s)) and s.min() >= -1 and s.max() <= 1
    assert slip_ratio(0.05, 1.0, R) == pytest.approx(0.5)  # driving: 1 - v/(R w)
    assert slip_ratio(0.2, 1.0, R) == pytest.approx(-0.5)  # braking: R w / v - 1
    assert slip_ratio(0.0, 0.0, R) == 0.0
    assert slip_ratio(0.1, 0.0, R) == -1.0  # locked wheel sliding
    assert slip_ratio(0.0, 1.0, R) == 1.0  # spinning in place
    assert slip_ratio(-0.05, 1.0, R) == 1.0  # opposite signs clamp
    assert slip_ratio(0.5, -1.0, R) == -1.0


def test_slip_ratio_symmetric_under_reversal():
    v, om = _grid()
    np.testing.assert_array_equal(slip_ratio(-v, -om, R), slip_ratio(v, om, R))


def test_slip_ratio_continuous_across_traction_braking_boundary():
    # approach |v| = |R w| from both sides, same signs: both formulas tend to 0
    for rw in [0.01, 0.1, -0.3]:
        eps = np.geomspace(1e-12, 1e-3, 10)
        inside = slip_ratio(rw * (1 - eps), rw / R, R)  # driving side
        outside = slip_ratio(rw * (1 + eps), rw / R, R)  # braking side
        assert np.all(inside >= 0) and np.all(outside < 0)
        np.testing.assert_allclose(inside, eps, rtol=1e-6, atol=1e-15)
        np.testing.assert_allclose(-outside, eps / (1 + eps), rtol=1e-6, atol=1e-15)
    # and a fine sweep of v through R w has no jump larger than the step
    v = np.linspace(0.05, 0.15, 100001)
    s = slip_ratio(v, 1.0, R)
    assert np.max(np.abs(np.diff(s))) < 2e-5


def test_hub_speed_inverts_slip_ratio():
    rng = np.random.default_rng(0)
    om = rng.uniform(-5, 5, 1000)
    s = rng.uniform(-1.0, 1.0, 1000)
    v = hub_speed(s, om, R)
    # exact inverse wherever the braking wheel is above the floor 1 + s >= BRAKE_FLOOR
    free = 1 + s >= BRAKE_FLOOR
    assert free.sum() > 900
    np.testing.assert_allclose(slip_ratio(v[free], om[free], R), s[free], atol=1e-12)
    # below: the hub moves at rim speed / BRAKE_FLOOR, in the sense of rotation
    capped = ~free
    np.testing.assert_allclose(v[capped], R * om[capped] / BRAKE_FLOOR)


def test_hub_speed_finite_everywhere_including_omega_zero():
    s = np.linspace(-1, 1, 401)[:, None]
    om = np.concatenate([np.linspace(-5, 5, 201), [0.0, 1e-300, -1e-300]])[None, :]
    with np.errstate(all="raise"):
        v = hub_speed(s, om, R)
    assert np.all(np.isfinite(v))
    # the paper's convention f_s(-1, 0) = a, documented as SLIDE_SPEED
    assert hub_speed(-1.0, 0.0, R) == SLIDE_SPEED
    assert hub_speed(-1.0, 0.0, R, slide_speed=0.03, direction=-1.0) == -0.03
    assert hub_speed(-0.5, 0.0, R) == 0.0  # a locked wheel below saturation holds
    # a braking wheel never outruns its rim by more than 1/BRAKE_FLOOR, plus a when sliding
    assert np.all(np.abs(v) <= np.abs(R * om) / BRAKE_FLOOR + SLIDE_SPEED + 1e-15)
    assert hub_speed(-1.0, 2.0, R) == pytest.approx(2.0 * R / BRAKE_FLOOR + SLIDE_SPEED)
