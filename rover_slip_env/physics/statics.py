"""Static equilibrium of the six contact forces by pseudo-inverse, with lift-off (docs/physics.md section 1).

For each rover, the 18 unknowns ``f = (Fn1, Ft1, Fl1, ..., Fn6, Ft6, Fl6)`` solve
``A f = w``: A is 6 x 18, the column of wheel i and component j is ``(e_ij, p_i x e_ij)``
with ``e_ij`` the j-th row (n, t, l) of the wheel's frame and ``p_i`` its contact point
relative to the centre of mass G. The Moore-Penrose solution is the minimum-norm one.
A wheel whose Fn comes out negative would pull on the soil: the most negative is dropped and
the system solved again (active set) until no loaded wheel has Fn < 0. A rover with fewer
than three loaded wheels cannot stand: it is reported (``stable = False``), its forces are
the least-squares best effort, and nothing divides by zero.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._kernels import cross

__all__ = ["ContactForces", "equilibrium_matrix", "contact_forces", "solve_contact_forces"]

#: A solved normal force below ``-FN_TOL * |w|`` counts as pulling (lift-off).
FN_TOL = 1e-12


@dataclass(frozen=True)
class ContactForces:
    """Result of :func:`solve_contact_forces` (leading shape ``...`` of the batch)."""

    forces: np.ndarray  # (..., 6, 3) N: (Fn, Ft, Fl) of each wheel in its own frame
    loaded: np.ndarray  # (..., 6) bool: wheel in the final active set
    stable: np.ndarray  # (...) bool: at least three loaded wheels and equilibrium reached
    residual: np.ndarray  # (...) N (mixed N, N m): ||A f - w||

    @property
    def n_loaded(self) -> np.ndarray:
        return self.loaded.sum(axis=-1)


def equilibrium_matrix(points, frames) -> np.ndarray:
    """The (..., 6, 18) matrix A of ``A f = w`` (forces rows 0-2, moments about G rows 3-5)."""
    p = np.asarray(points, dtype=float)
    e = np.asarray(frames, dtype=float)  # (..., 6, 3 comps, 3 xyz)
    mom = cross(p[..., :, None, :], e)  # (..., 6, 3, 3)
    cols = np.concatenate([e, mom], axis=-1)  # (..., 6, 3, 6)
    lead = cols.shape[:-3]
    return np.swapaxes(cols.reshape(*lead, 18, 6), -1, -2)


def _min_norm(A, w, free) -> np.ndarray:
    """Minimum-norm solution over the free components (other columns zeroed).

    ``f = A^T (A A^T + eps I)^-1 w``: for a full-rank A (three or more wheels in general
    position) this is the Moore-Penrose solution, to rounding (eps = 1e-13 of the trace);
    for a rank-deficient A it is its Tikhonov limit, finite and never a division by zero.
    A 6 x 6 solve per rover instead of an SVD of 6 x 18.
    """
    Am = A * free[..., None, :]  # free: (..., 18)
    M = Am @ np.swapaxes(Am, -1, -2)
    eps = 1e-13 * np.trace(M, axis1=-2, axis2=-1)[..., None, None] + 1e-300
    lam = np.linalg.solve(M + eps * np.eye(6), w[..., None])
    return (np.swapaxes(Am, -1, -2) @ lam)[..., 0]


def solve_contact_forces(points, frames, wrench, loaded=None, fixed=None, fixed_values=None) -> ContactForces:
    """Contact forces with the lift-off active set; see the module docstring.

    ``points`` (..., 6, 3) contact points relative to G [m]; ``frames`` (..., 6, 3, 3) rows
    n, t, l per wheel; ``wrench`` (..., 6) the force and moment about G [N, N m] that the
    contacts must produce; ``loaded`` (..., 6) optional initial mask (wheels touching).
    ``fixed`` (..., 6, 3) bool and ``fixed_values`` (..., 6, 3) N optionally impose some
    components (the stepper fixes the shear of a saturated wheel at what the soil can give);
    the others are solved for by minimum norm on the remaining wrench.
    """
    A = equilibrium_matrix(points, frames)
    w = np.asarray(wrench, dtype=float)
    lead = np.broadcast_shapes(A.shape[:-2], w.shape[:-1])
    A = np.broadcast_to(A, (*lead, 6, 18))
    w = np.broadcast_to(w, (*lead, 6))
    if loaded is None:
        active = np.ones((*lead, 6), dtype=bool)
    else:
        active = np.broadcast_to(np.asarray(loaded, dtype=bool), (*lead, 6)).copy()
    wn = np.linalg.norm(w, axis=-1)
    if fixed is None:
        fix = np.zeros((*lead, 6, 3), dtype=bool)
        fval = np.zeros((*lead, 6, 3))
    else:
        fix = np.broadcast_to(np.asarray(fixed, dtype=bool), (*lead, 6, 3))
        fval = np.where(fix, np.broadcast_to(np.asarray(fixed_values, dtype=float), (*lead, 6, 3)), 0.0)
    for _ in range(7):
        imposed = np.where(active[..., None], fval, 0.0).reshape(*lead, 18)
        rhs = w - (A @ imposed[..., None])[..., 0]
        free = (active[..., None] & ~fix).reshape(*lead, 18)
        f = (_min_norm(A, rhs, free) + imposed).reshape(*lead, 6, 3)
        fn = np.where(active, f[..., 0], np.inf)
        worst = np.argmin(fn, axis=-1)
        pulls = np.take_along_axis(fn, worst[..., None], axis=-1)[..., 0] < -FN_TOL * np.maximum(wn, 1.0)
        if not pulls.any():
            break
        drop = np.zeros_like(active)
        np.put_along_axis(drop, worst[..., None], True, axis=-1)
        active = active & ~(drop & pulls[..., None])
    f = np.where(active[..., None], f, 0.0)
    res = np.linalg.norm((A @ f.reshape(*lead, 18, 1))[..., 0] - w, axis=-1)
    n_loaded = active.sum(axis=-1)
    stable = (n_loaded >= 3) & (res <= 1e-6 * np.maximum(wn, 1.0))
    return ContactForces(forces=f, loaded=active, stable=stable, residual=res)


def contact_forces(points, frames, wrench, loaded=None) -> np.ndarray:
    """The (Fn, Ft, Fl) of each wheel, shape (..., 6, 3): :func:`solve_contact_forces`'s
    ``forces``. Use :func:`solve_contact_forces` for the loaded set and stability status."""
    return solve_contact_forces(points, frames, wrench, loaded).forces
