"""One row's contact statics, compiled: :func:`..statics.solve_contact_forces` per rover.

The same algorithm as the numpy reference, step for step: the 6 x 18 equilibrium matrix
``A`` (column ``3 i + j``: ``(e_ij, p_i x e_ij)``), the minimum-norm solution over the free
components ``f = Am^T (Am Am^T + eps I)^-1 (w - A f_imposed)`` with ``eps = 1e-13 trace + 1e-300``,
the lift-off active set (drop the most negative Fn below ``-FN_TOL max(|w|, 1)``, at most 7
solves), the optional imposed components ``fmask``/``fval``, the residual ``||A f - w||`` and
``stable = (>= 3 loaded) and residual <= 1e-6 max(|w|, 1)``.

Departure (rounding only): the 6 x 6 system is solved by Cholesky here, by LU (LAPACK
``gesv``) in numpy. Both are backward stable on this symmetric positive definite matrix; with
three or more loaded wheels the forces agree to ~1e-14 relative. With fewer (``stable`` False)
the matrix is rank-deficient up to its Tikhonov floor and both results carry rounding noise
of ~1e-3 of the weight in the directions the floor fixes (the numpy reference's own
sensitivity to the summation order), so only stable rows can be held to 1e-12.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from ..statics import FN_TOL

__all__ = ["STATICS_WORK", "solve_contact_forces", "chol_solve6"]

#: float64 scratch that :func:`solve_contact_forces` needs (A 6x18, M 6x6, rhs, lam, imposed, f, the
#: free-column list).
STATICS_WORK = 6 * 18 + 36 + 6 + 6 + 18 + 18 + 18


@nb.njit(cache=True)
def chol_solve6(M, b, x):
    """Solve ``M x = b`` for a symmetric positive definite 6 x 6 ``M`` (its lower triangle is
    overwritten by the Cholesky factor; ``b`` is left alone)."""
    for j in range(6):
        d = M[j, j]
        for k in range(j):
            d -= M[j, k] * M[j, k]
        d = math.sqrt(d) if d > 0.0 else 1e-150
        M[j, j] = d
        for i in range(j + 1, 6):
            v = M[i, j]
            for k in range(j):
                v -= M[i, k] * M[j, k]
            M[i, j] = v / d
    for i in range(6):
        v = b[i]
        for k in range(i):
            v -= M[i, k] * x[k]
        x[i] = v / M[i, i]
    for i in range(5, -1, -1):
        v = x[i]
        for k in range(i + 1, 6):
            v -= M[k, i] * x[k]
        x[i] = v / M[i, i]


@nb.njit(cache=True)
def solve_contact_forces(contacts, com, frames, wrench, active, fmask, fval, forces, work):
    """Contact forces of one rover with the lift-off active set.

    ``contacts`` (6, 3) m and ``com`` (3,) m in the world (the points are ``contacts - com``);
    ``frames`` (6, 3, 3) rows n, t, l; ``wrench`` (6,) N, N m about G; ``active`` (6,) u1/bool,
    in: the wheels that may carry load (``in_reach``), out: the final loaded set; ``fmask``
    (6, 3) u1/bool and ``fval`` (6, 3) N: imposed components (all False: none); ``forces``
    (6, 3) N out, (Fn, Ft, Fl) per wheel, 0 on unloaded wheels; ``work``: STATICS_WORK floats.
    Returns ``(stable, residual)``."""
    A = work[0:108].reshape(6, 18)
    M = work[108:144].reshape(6, 6)
    rhs = work[144:150]
    lam = work[150:156]
    imposed = work[156:174]
    f = work[174:192]
    free = work[192:210]  # the free columns of the current active set, in order (as floats)
    for i in range(6):
        p0 = contacts[i, 0] - com[0]
        p1 = contacts[i, 1] - com[1]
        p2 = contacts[i, 2] - com[2]
        for j in range(3):
            e0, e1, e2 = frames[i, j, 0], frames[i, j, 1], frames[i, j, 2]
            c = 3 * i + j
            A[0, c] = e0
            A[1, c] = e1
            A[2, c] = e2
            A[3, c] = p1 * e2 - p2 * e1
            A[4, c] = p2 * e0 - p0 * e2
            A[5, c] = p0 * e1 - p1 * e0
    wn = 0.0
    for r in range(6):
        wn += wrench[r] * wrench[r]
    wn = math.sqrt(wn)
    for _ in range(7):
        nfree = 0
        for c in range(18):
            i = c // 3
            imposed[c] = fval[i, c % 3] if (active[i] and fmask[i, c % 3]) else 0.0
            if active[i] and not fmask[i, c % 3]:
                free[nfree] = c
                nfree += 1
        for r in range(6):
            acc = 0.0
            for c in range(18):
                acc += A[r, c] * imposed[c]
            rhs[r] = wrench[r] - acc
        # M = Am Am^T over the free columns, summed in column order (the reference's sum,
        # its skipped terms never visited)
        for r in range(6):
            for s in range(r + 1):
                acc = 0.0
                for k in range(nfree):
                    c = int(free[k])
                    acc += A[r, c] * A[s, c]
                M[r, s] = acc
                M[s, r] = acc
        tr = 0.0
        for r in range(6):
            tr += M[r, r]
        eps = 1e-13 * tr + 1e-300
        for r in range(6):
            M[r, r] += eps
        chol_solve6(M, rhs, lam)
        for c in range(18):
            i = c // 3
            v = 0.0
            if active[i] and not fmask[i, c % 3]:
                for r in range(6):
                    v += A[r, c] * lam[r]
            f[c] = v + imposed[c]
        worst = -1
        fmin = np.inf
        for i in range(6):
            if active[i] and f[3 * i] < fmin:
                fmin = f[3 * i]
                worst = i
        if worst >= 0 and fmin < -FN_TOL * max(wn, 1.0):
            active[worst] = 0
        else:
            break
    n_loaded = 0
    for i in range(6):
        if active[i]:
            n_loaded += 1
        for j in range(3):
            v = f[3 * i + j] if active[i] else 0.0
            f[3 * i + j] = v
            forces[i, j] = v
    res = 0.0
    for r in range(6):
        acc = 0.0
        for c in range(18):
            acc += A[r, c] * f[c]
        d = acc - wrench[r]
        res += d * d
    res = math.sqrt(res)
    stable = n_loaded >= 3 and res <= 1e-6 * max(wn, 1.0)
    return stable, res
