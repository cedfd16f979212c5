"""Compiled hot paths of the stepper (numba, cached on disk so start-up stays short).

These are the only implementations of what they compute: the numpy-facing methods of
:class:`~rover_slip_env.physics.world.TerrainStack` and the placement of
:class:`~rover_slip_env.physics.stepper.RoverSim` call them.
"""

from __future__ import annotations

import numba as nb
import numpy as np

_GOLD = 0.5 * (np.sqrt(5.0) - 1.0)


def cross(a, b):
    """``a x b`` over the last axis (length 3), broadcast: numpy's formula without the
    overhead of ``np.cross`` on small arrays."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


@nb.njit(cache=True, inline="always")
def _bilinear(H, cell, ox, oy, ny, nx, k, x, y):
    """Height and gradient of terrain k at (x, y). Outside the grid the height is clamped to
    the edge, so its derivative across that edge is 0."""
    fx = (x - ox) / cell
    fy = (y - oy) / cell
    inx = 1.0 if 0.0 <= fx <= nx - 1.0 else 0.0
    iny = 1.0 if 0.0 <= fy <= ny - 1.0 else 0.0
    fx = min(max(fx, 0.0), nx - 1.0)
    fy = min(max(fy, 0.0), ny - 1.0)
    i0 = min(int(fx), nx - 2)
    j0 = min(int(fy), ny - 2)
    u = fx - i0
    v = fy - j0
    h00 = H[k, j0, i0]
    h10 = H[k, j0, i0 + 1]
    h01 = H[k, j0 + 1, i0]
    h11 = H[k, j0 + 1, i0 + 1]
    a = h10 - h00
    b = h01 - h00
    c = h11 - h10 - h01 + h00
    return h00 + a * u + b * v + c * u * v, inx * (a + c * v) / cell, iny * (b + c * u) / cell


@nb.njit(cache=True)
def sinkage_newton1(y, lnA, lnB, n, lnF):
    """One entry of :func:`sinkage_newton`: Newton in y = ln z on the convex
    f(y) = ln(A e^(n y) + B e^((n+1/2) y)) - ln F from an upper bound y (the iterates fall
    monotonically). Stops on convergence (quadratic: a step below 1e-12 leaves ~1e-24, far
    under the rounding noise of f, which a tighter test would chase). The one implementation
    of this iteration: the numpy :func:`.wheel_soil.sinkage` (through :func:`sinkage_newton`)
    and the compiled stepper (:func:`.kernel.soil_law.sinkage_bekker`) both call it."""
    yi = y
    for _ in range(200):
        ta = lnA + n * yi
        tb = lnB + (n + 0.5) * yi
        m = max(ta, tb)
        ea, eb = np.exp(ta - m), np.exp(tb - m)
        f = m + np.log(ea + eb) - lnF
        df = (n * ea + (n + 0.5) * eb) / (ea + eb)
        step = f / df
        yi -= step
        if abs(step) <= 1e-12 * max(1.0, abs(yi)):
            return yi
    raise RuntimeError("sinkage: Newton iteration did not converge")


@nb.njit(cache=True)
def sinkage_newton(y, todo, lnA, lnB, n, lnF):
    """:func:`sinkage_newton1` for the entries flagged ``todo`` (the others keep y)."""
    out = y.copy()
    for i in range(y.shape[0]):
        if todo[i]:
            out[i] = sinkage_newton1(out[i], lnA[i], lnB[i], n[i], lnF[i])
    return out


@nb.njit(cache=True)
def bilinear(H, cell, origin, shape, k, x, y):
    """Vectorised :func:`_bilinear` over flat arrays k, x, y (NaN coordinates give NaN)."""
    n = x.shape[0]
    h = np.empty(n)
    gx = np.empty(n)
    gy = np.empty(n)
    for i in range(n):
        t = k[i]
        if np.isnan(x[i]) or np.isnan(y[i]):
            h[i] = gx[i] = gy[i] = np.nan
            continue
        h[i], gx[i], gy[i] = _bilinear(
            H, cell[t], origin[t, 0], origin[t, 1], shape[t, 0], shape[t, 1], t, x[i], y[i]
        )
    return h, gx, gy


@nb.njit(cache=True, inline="always")
def _rim(H, c, ox, oy, ny, nx, t, hx, hy, ex, ey, Rw, s):
    """``h(hub + s e) + sqrt(R^2 - s^2)``: the hub height at which the rim point at offset s
    touches the profile."""
    h = _bilinear(H, c, ox, oy, ny, nx, t, hx + s * ex, hy + s * ey)[0]
    return h + np.sqrt(max(Rw * Rw - s * s, 0.0))


@nb.njit(cache=True)
def contact_search_wheel(H, c, ox, oy, ny, nx, t, hx, hy, ex, ey, Rw, K, iters, S, HS):
    """One wheel of :func:`contact_search` (the one implementation: the numpy stepper through
    :func:`contact_search` and the compiled placement :func:`.kernel.placement.place_row` call
    it): terrain t (cell c, origin (ox, oy), ny x nx nodes), hub (hx, hy), heading (ex, ey),
    radius Rw. Writes the K samples s and H(s) into ``S[:K]``, ``HS[:K]`` and returns
    ``(max H, s*)``."""
    best, jbest = -np.inf, 0
    for j in range(K):
        s = Rw * (-1.0 + 2.0 * j / (K - 1))
        val = _rim(H, c, ox, oy, ny, nx, t, hx, hy, ex, ey, Rw, s)
        S[j] = s
        HS[j] = val
        if val > best:
            best, jbest = val, j
    s0 = S[jbest]
    ds = 2.0 * Rw / (K - 1)
    lo = max(s0 - ds, -Rw)
    hi = min(s0 + ds, Rw)
    a = hi - _GOLD * (hi - lo)
    b = lo + _GOLD * (hi - lo)
    Ha = _rim(H, c, ox, oy, ny, nx, t, hx, hy, ex, ey, Rw, a)
    Hb = _rim(H, c, ox, oy, ny, nx, t, hx, hy, ex, ey, Rw, b)
    for _ in range(iters):
        if Ha > Hb:  # the max lies in [lo, b]
            hi = b
            b, Hb = a, Ha
            a = hi - _GOLD * (hi - lo)
            Ha = _rim(H, c, ox, oy, ny, nx, t, hx, hy, ex, ey, Rw, a)
        else:
            lo = a
            a, Ha = b, Hb
            b = lo + _GOLD * (hi - lo)
            Hb = _rim(H, c, ox, oy, ny, nx, t, hx, hy, ex, ey, Rw, b)
    if Ha > Hb:
        sc, Hc = a, Ha
    else:
        sc, Hc = b, Hb
    if best > Hc:  # never worse than the best sample
        return best, s0
    return Hc, sc


@nb.njit(cache=True)
def contact_search(H, cell, origin, shape, k, hub_xy, e, R, K, iters):
    """Rim against the terrain profile in each wheel's vertical plane.

    For wheel w of rover r, ``H(s) = h(hub + s e) + sqrt(R^2 - s^2)`` over ``s`` in [-R, R]:
    sampled at K points, the best sample's bracket refined by ``iters`` golden-section steps
    (:func:`contact_search_wheel`). Returns the hub height ``max H`` (N, 6), the maximiser
    s* (N, 6), and the samples s (N, 6, K) and H (N, 6, K).
    """
    N = hub_xy.shape[0]
    z_hub = np.empty((N, 6))
    s_star = np.empty((N, 6))
    S = np.empty((N, 6, K))
    HS = np.empty((N, 6, K))
    for r in range(N):
        t = k[r]
        c, ox, oy, ny, nx = cell[t], origin[t, 0], origin[t, 1], shape[t, 0], shape[t, 1]
        ex, ey = e[r, 0], e[r, 1]
        for w in range(6):
            z_hub[r, w], s_star[r, w] = contact_search_wheel(
                H, c, ox, oy, ny, nx, t, hub_xy[r, w, 0], hub_xy[r, w, 1], ex, ey, R[r, w], K, iters,
                S[r, w], HS[r, w],
            )
    return z_hub, s_star, S, HS
