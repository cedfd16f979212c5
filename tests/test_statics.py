import numpy as np
import pytest

from rover_slip_env.physics import contact_forces, equilibrium_matrix, solve_contact_forces

M, G = 150.0, 9.81
W = np.array([0.0, 0.0, M * G, 0.0, 0.0, 0.0])
# IARES-like footprint: three axles 0.5 m apart, track 1.0 m, contacts 0.4 m below G
PTS = np.array([[x, y, -0.4] for x in (0.5, 0.0, -0.5) for y in (0.5, -0.5)])


def _frames(normals, heading=(1.0, 0.0, 0.0)):
    n = np.asarray(normals, float)
    n = n / np.linalg.norm(n, axis=-1, keepdims=True)
    h = np.broadcast_to(np.asarray(heading, float), n.shape)
    t = h - np.sum(h * n, -1, keepdims=True) * n
    t /= np.linalg.norm(t, axis=-1, keepdims=True)
    l = np.cross(n, t)
    return np.stack([n, t, l], axis=-2)


def _residual(points, frames, f, w):
    A = equilibrium_matrix(points, frames)
    return np.linalg.norm(A @ f.reshape(*f.shape[:-2], 18, 1)[..., 0] - w, axis=-1)


def test_flat_ground_symmetric_rover_shares_weight():
    frames = _frames(np.tile([0, 0, 1.0], (6, 1)))
    res = solve_contact_forces(PTS, frames, W)
    assert res.loaded.all() and res.stable
    assert res.forces[:, 0].sum() == pytest.approx(M * G, rel=1e-12)
    np.testing.assert_allclose(res.forces[:, 0], M * G / 6, rtol=1e-12)
    np.testing.assert_allclose(res.forces[:, 1:], 0.0, atol=1e-9)


def test_equals_minimum_norm_lstsq_and_residual_when_no_wheel_lifts(rng):
    for _ in range(50):
        normals = np.column_stack([rng.normal(0, 0.2, (6, 2)), np.ones(6)])
        pts = PTS + rng.normal(0, 0.03, PTS.shape)
        frames = _frames(normals, heading=(1.0, rng.normal(0, 0.3), 0.0))
        w = W + np.r_[rng.normal(0, 50, 3), rng.normal(0, 10, 3)] * [1, 1, 0, 1, 1, 1]
        res = solve_contact_forces(pts, frames, w)
        A = equilibrium_matrix(pts, frames)
        ref = np.linalg.lstsq(A, w, rcond=None)[0].reshape(6, 3)
        if res.loaded.all():
            np.testing.assert_allclose(res.forces, ref, rtol=1e-9, atol=1e-9 * M * G)
        assert res.residual <= 1e-9 * np.linalg.norm(w)
        assert _residual(pts, frames, res.forces, w) <= 1e-9 * np.linalg.norm(w)
        assert np.all(res.forces[:, 0] >= 0)


def test_lift_off_active_set_no_pulling_wheels():
    # a large pitching moment: the unconstrained solution pulls on the rear wheels
    frames = _frames(np.tile([0, 0, 1.0], (6, 1)))
    w = W.copy()
    w[4] = 0.45 * M * G  # N m about y: loads the front/rear strongly unevenly
    raw = np.linalg.lstsq(equilibrium_matrix(PTS, frames), w, rcond=None)[0].reshape(6, 3)
    assert raw[:, 0].min() < 0  # the test is meaningful
    res = solve_contact_forces(PTS, frames, w)
    assert np.all(res.forces[:, 0] >= 0)
    assert not res.loaded.all() and res.n_loaded >= 3 and res.stable
    assert res.residual <= 1e-9 * np.linalg.norm(w)
    np.testing.assert_array_equal(res.forces[~res.loaded], 0.0)


def test_fewer_than_three_loaded_wheels_is_reported_not_divided():
    frames = _frames(np.tile([0, 0, 1.0], (6, 1)))
    with np.errstate(all="raise"):
        res = solve_contact_forces(PTS, frames, W, loaded=[True, True, False, False, False, False])
    assert not res.stable and res.n_loaded <= 2
    assert np.all(np.isfinite(res.forces))


def test_batched_equals_looped(rng):
    N = 16
    normals = np.concatenate([rng.normal(0, 0.3, (N, 6, 2)), np.ones((N, 6, 1))], -1)
    frames = _frames(normals)
    pts = PTS + rng.normal(0, 0.05, (N, 6, 3))
    w = np.tile(W, (N, 1))
    w[:, 3:5] += rng.normal(0, 60, (N, 2))
    batch = contact_forces(pts, frames, w)
    assert batch.shape == (N, 6, 3)
    for i in range(N):
        np.testing.assert_allclose(batch[i], contact_forces(pts[i], frames[i], w[i]), rtol=1e-12, atol=1e-10)
