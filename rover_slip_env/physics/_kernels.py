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
def sinkage_newton(y, todo, lnA, lnB, n, lnF):
    """Newton in y = ln z on the convex f(y) = ln(A e^(n y) + B e^((n+1/2) y)) - ln F for the
    entries flagged ``todo``, from an upper bound y (so the iterates fall monotonically).
    Stops per entry on convergence (quadratic: a step below 1e-12 leaves ~1e-24, far under
    the rounding noise of f, which a tighter test would chase)."""
    out = y.copy()
    for i in range(y.shape[0]):
        if not todo[i]:
            continue
        yi, ni = out[i], n[i]
        for _ in range(200):
            ta = lnA[i] + ni * yi
            tb = lnB[i] + (ni + 0.5) * yi
            m = max(ta, tb)
            ea, eb = np.exp(ta - m), np.exp(tb - m)
            f = m + np.log(ea + eb) - lnF[i]
            df = (ni * ea + (ni + 0.5) * eb) / (ea + eb)
            step = f / df
            yi -= step
            if abs(step) <= 1e-12 * max(1.0, abs(yi)):
                break
        else:
            raise RuntimeError("sinkage: Newton iteration did not converge")
        out[i] = yi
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


@nb.njit(cache=True)
def contact_search(H, cell, origin, shape, k, hub_xy, e, R, K, iters):
    """Rim against the terrain profile in each wheel's vertical plane.

    For wheel w of rover r, ``H(s) = h(hub + s e) + sqrt(R^2 - s^2)`` over ``s`` in [-R, R]:
    sampled at K points, the best sample's bracket refined by ``iters`` golden-section steps.
    Returns the hub height ``max H`` (N, 6), the maximiser s* (N, 6), and the samples
    s (N, 6, K) and H (N, 6, K).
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
            Rw = R[r, w]
            hx, hy = hub_xy[r, w, 0], hub_xy[r, w, 1]
            best, jbest = -np.inf, 0
            for j in range(K):
                s = Rw * (-1.0 + 2.0 * j / (K - 1))
                hh = _bilinear(H, c, ox, oy, ny, nx, t, hx + s * ex, hy + s * ey)[0]
                val = hh + np.sqrt(max(Rw * Rw - s * s, 0.0))
                S[r, w, j] = s
                HS[r, w, j] = val
                if val > best:
                    best, jbest = val, j
            s0 = S[r, w, jbest]
            ds = 2.0 * Rw / (K - 1)
            lo = max(s0 - ds, -Rw)
            hi = min(s0 + ds, Rw)
            a = hi - _GOLD * (hi - lo)
            b = lo + _GOLD * (hi - lo)
            Ha = _bilinear(H, c, ox, oy, ny, nx, t, hx + a * ex, hy + a * ey)[0] + np.sqrt(
                max(Rw * Rw - a * a, 0.0)
            )
            Hb = _bilinear(H, c, ox, oy, ny, nx, t, hx + b * ex, hy + b * ey)[0] + np.sqrt(
                max(Rw * Rw - b * b, 0.0)
            )
            for _ in range(iters):
                if Ha > Hb:  # the max lies in [lo, b]
                    hi = b
                    b, Hb = a, Ha
                    a = hi - _GOLD * (hi - lo)
                    Ha = _bilinear(H, c, ox, oy, ny, nx, t, hx + a * ex, hy + a * ey)[0] + np.sqrt(
                        max(Rw * Rw - a * a, 0.0)
                    )
                else:
                    lo = a
                    a, Ha = b, Hb
                    b = lo + _GOLD * (hi - lo)
                    Hb = _bilinear(H, c, ox, oy, ny, nx, t, hx + b * ex, hy + b * ey)[0] + np.sqrt(
                        max(Rw * Rw - b * b, 0.0)
                    )
            if Ha > Hb:
                sc, Hc = a, Ha
            else:
                sc, Hc = b, Hb
            if best > Hc:  # never worse than the best sample
                z_hub[r, w], s_star[r, w] = best, s0
            else:
                z_hub[r, w], s_star[r, w] = Hc, sc
    return z_hub, s_star, S, HS
