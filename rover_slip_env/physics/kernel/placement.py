"""The compiled placement: :meth:`..stepper.RoverSim.place` for one row (numba).

:func:`place_row` places one rover on its terrain exactly as the numpy reference does (the
same two passes of the rim contact search and hub-plane fit, the same edge refinement, dig-in,
nominal-load sinkage, depth-weighted contact normal, frames, soil labels and inside flag) and
writes a :data:`.layout.PLACEMENT_DTYPE` record. The rim contact search of a wheel is the
shared :func:`.._kernels.contact_search_wheel` (the numpy path runs the same compiled
function), the nominal sinkage the shared Newton iteration (:func:`.soil_law.sinkage_bekker`).
What differs from numpy is only the order of floating-point sums (numpy's pairwise sums, a
3x3 Gaussian elimination instead of LAPACK), which moves results by a few ulp: the tests hold
every field to 1e-12.

Exact planar fast path. Where the terrain around a hub is one plane (the planarity reach map
of :class:`.terrain.CompiledTerrain` covers the wheel's reach, ``ceil(R / cell) + 1`` cells),
the profile in the wheel plane is the line ``h(s) = h0 + m s`` (h0 the height at the hub, m
the slope along the heading) and the rim problem ``max_s h0 + m s + sqrt(R^2 - s^2)`` has the
closed-form solution ``z_hub = h0 + R sqrt(1 + m^2)`` at ``s* = m R / sqrt(1 + m^2)``. The
rim samples the contact normal needs are evaluated on that line (no terrain look-ups). The
general search returns the golden-section approximation of the same maximum, which lies below
it by ``|H''| delta^2 / 2`` (delta the final golden bracket, ``2 ds GOLD^iters`` with
``ds = 2 R / (K - 1)``; 14 iterations, K = 25: ~1e-10 m for the shipped wheels): the fast path
is the more accurate one, and the two placements differ by that amount (hub heights, origin,
attitude through the hub-plane fit), tested to 1e-9 m / 1e-8 rad. The contact normal on a plane
is the plane's in both (the depth-weighted line through points of one line), except for a
single-sample contact patch (very firm soil, nominal sinkage below the sample sag), where the
reference takes the direction to the hub from the golden-section s*: there the fast path runs
the general search for that wheel, so it reproduces the reference. ``planar=False`` when
building the terrain turns the fast path off.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from .._kernels import _bilinear, contact_search_wheel
from .layout import PLACEMENT_DTYPE
from .soil_law import sinkage_soil

__all__ = ["SCRATCH_SAMPLES", "SCRATCH_DTYPE", "placement_scratch", "place_row", "place_batch", "place"]


#: Rim samples a scratch record holds per wheel: the most that the sim's options allow
#: (``contact_samples`` and ``edge_samples`` <= 1001, stepper.SIM_OPTION_BOUNDS), so that one
#: record type (one compilation) serves every setting.
SCRATCH_SAMPLES = 1001

#: Working memory of one :func:`place_row` call (96 kB; one per thread or row block, not per
#: row: only the first K samples of each wheel are touched).
SCRATCH_DTYPE = np.dtype(
    [
        ("S", "f8", (6, SCRATCH_SAMPLES)),  # m, rim sample offsets s of the last search
        ("HS", "f8", (6, SCRATCH_SAMPLES)),  # m, hub heights H(s) of the samples
        ("hub_xy", "f8", (6, 2)),  # m, hub positions of the current pass
        ("z_hub", "f8", (6,)),  # m
        ("s_star", "f8", (6,)),  # m
        ("susp", "f8", (6,)),  # m
        ("reach", "u1", (6,)),
        ("plane", "u1", (6,)),  # the wheel took the planar fast path in the current pass
    ]
)


def placement_scratch(n: int = 1) -> np.ndarray:
    """(n,) :data:`SCRATCH_DTYPE` records for :func:`place_row` (one per thread or row block)."""
    return np.zeros(n, SCRATCH_DTYPE)


@nb.njit(cache=True)
def _near_edge(T, k, hub_xy, reach):
    """Some hub lies within ``reach`` (+ one cell for the nearest-node look-up) of an edge node
    (:meth:`..edges.EdgeStack.near`: nearest node by round-half-even, clamped)."""
    if not T.edge_any[k]:
        return False
    c = T.cell[k]
    ox, oy = T.origin[k, 0], T.origin[k, 1]
    ny, nx = T.shape[k, 0], T.shape[k, 1]
    r = reach + c
    for w in range(6):
        i = np.int64(min(max(np.rint((hub_xy[w, 0] - ox) / c), 0.0), nx - 1.0))
        j = np.int64(min(max(np.rint((hub_xy[w, 1] - oy) / c), 0.0), ny - 1.0))
        if T.edge_dist[k, j, i] <= r:
            return True
    return False


@nb.njit(cache=True)
def _planar_at(T, k, hx, hy, R):
    """The terrain within R of the hub (hx, hy) is one plane (planarity reach map)."""
    c = T.cell[k]
    fx = (hx - T.origin[k, 0]) / c
    fy = (hy - T.origin[k, 1]) / c
    if not (0.0 <= fx < T.shape[k, 1] - 1.0 and 0.0 <= fy < T.shape[k, 0] - 1.0):
        return False
    return T.planar_reach[k, int(fy), int(fx)] >= math.ceil(R / c) + 1


@nb.njit(cache=True)
def _node(coord, origin, cell, n):
    """:func:`..terrain.grid.node_index`: nearest node, rounded half up, clamped."""
    return np.int64(min(max(math.floor((coord - origin) / cell + 0.5), 0.0), n - 1.0))


@nb.njit(cache=True)
def _soil_label(T, k, x, y):
    """``TerrainStack.soil_label`` at (x, y) on terrain k."""
    c = T.cell[k]
    i = _node(x, T.origin[k, 0], c, T.shape[k, 1])
    j = _node(y, T.origin[k, 1], c, T.shape[k, 0])
    return T.labels[k, j, i]


@nb.njit(cache=True)
def _solve3(A, b):
    """x with A x = b (3x3, Gaussian elimination with partial pivoting; A, b overwritten)."""
    for col in range(3):
        p = col
        for r in range(col + 1, 3):
            if abs(A[r, col]) > abs(A[p, col]):
                p = r
        if p != col:
            for cc in range(3):
                A[col, cc], A[p, cc] = A[p, cc], A[col, cc]
            b[col], b[p] = b[p], b[col]
        for r in range(col + 1, 3):
            f = A[r, col] / A[col, col]
            for cc in range(col, 3):
                A[r, cc] -= f * A[col, cc]
            b[r] -= f * b[col]
    x2 = b[2] / A[2, 2]
    x1 = (b[1] - A[1, 2] * x2) / A[1, 1]
    x0 = (b[0] - A[0, 1] * x1 - A[0, 2] * x2) / A[0, 0]
    return x0, x1, x2


@nb.njit(cache=True)
def place_row(T, rover, opts, soils, pose, dig_in, out, scr):
    """Place one rover: :meth:`..stepper.RoverSim.place` for one row.

    Parameters
    ----------
    T : :class:`.terrain.CompiledTerrain` (built with the sim's ``edge_kink``)
    rover : one :data:`.layout.ROVER_DTYPE` record (its ``terrain`` picks the terrain,
        ``soil_override`` >= 0 the soil of every wheel)
    opts : the :data:`.layout.OPTIONS_DTYPE` record (``contact_samples``, ``edge_samples``,
        ``golden_iters``, ``edge_on``)
    soils : (S,) :data:`.layout.SOIL_DTYPE` soil table (``RoverSim.soils``: the terrains'
        soils, then one override slot per rover), for the nominal-load sinkage
    pose : (3,) x [m], y [m], yaw [rad] of the body reference B
    dig_in : (6,) m, each wheel's dig-in below the surface (the coupled model's
        ``STATE_DTYPE.dig_in``; zeros on EDRES, which leaves the placement unchanged)
    out : one :data:`.layout.PLACEMENT_DTYPE` record, written
    scr : one :data:`SCRATCH_DTYPE` record (:func:`placement_scratch`; working memory, overwritten)

    Planar patches take the exact fast path (module docstring) where the terrain's planarity
    map allows it; everywhere else the general search.
    """
    k = rover.terrain
    R = rover.radius
    travel = rover.travel
    K = opts.contact_samples
    Kf = opts.edge_samples
    iters = opts.golden_iters
    if max(K, Kf) > scr.S.shape[1]:
        raise ValueError("place_row: scratch too small for the options' sample counts")
    H = T.heights
    c = T.cell[k]
    ox, oy = T.origin[k, 0], T.origin[k, 1]
    ny, nx = T.shape[k, 0], T.shape[k, 1]
    x, y, yaw = pose[0], pose[1], pose[2]
    ex, ey = np.cos(yaw), np.sin(yaw)
    hub_xy = scr.hub_xy
    z_hub = scr.z_hub
    s_star = scr.s_star
    susp = scr.susp
    reach = scr.reach
    plane = scr.plane
    rot = out.rotation
    # body axes as columns: first Rz(yaw)
    rot[0, 0], rot[0, 1], rot[0, 2] = ex, -ey, 0.0
    rot[1, 0], rot[1, 1], rot[1, 2] = ey, ex, 0.0
    rot[2, 0], rot[2, 1], rot[2, 2] = 0.0, 0.0, 1.0
    for w in range(6):
        susp[w] = 0.0
        reach[w] = 1
    A = np.empty((3, 3))
    bvec = np.empty(3)
    Ku = K
    o2 = 0.0
    for ps in range(2):
        for w in range(6):
            hbx, hby, hbz = rover.hub_xy[w, 0], rover.hub_xy[w, 1], susp[w]
            hub_xy[w, 0] = x + (rot[0, 0] * hbx + rot[0, 1] * hby + rot[0, 2] * hbz)
            hub_xy[w, 1] = y + (rot[1, 0] * hbx + rot[1, 1] * hby + rot[1, 2] * hbz)
        Ku = K
        if Kf > K and opts.edge_on and _near_edge(T, k, hub_xy, R):
            Ku = Kf
        for w in range(6):
            hx, hy = hub_xy[w, 0], hub_xy[w, 1]
            if _planar_at(T, k, hx, hy, R):
                plane[w] = 1
                h0, gx, gy = _bilinear(H, c, ox, oy, ny, nx, k, hx, hy)
                m = gx * ex + gy * ey
                q = np.sqrt(1.0 + m * m)
                z_hub[w] = h0 + R * q
                s_star[w] = m * R / q
                if ps == 1:  # the samples feed the contact normal of the last pass only
                    for j in range(Ku):
                        s = R * (-1.0 + 2.0 * j / (Ku - 1))
                        scr.S[w, j] = s
                        scr.HS[w, j] = h0 + m * s + np.sqrt(max(R * R - s * s, 0.0))
            else:
                plane[w] = 0
                z_hub[w], s_star[w] = contact_search_wheel(
                    H, c, ox, oy, ny, nx, k, hx, hy, ex, ey, R, Ku, iters, scr.S[w], scr.HS[w]
                )
            z_hub[w] -= dig_in[w]
        # least-squares plane z = c0 + c1 dx + c2 dy through the in-reach hubs
        for i in range(3):
            bvec[i] = 0.0
            for j in range(3):
                A[i, j] = 0.0
        for w in range(6):
            if reach[w]:
                dx = hub_xy[w, 0] - x
                dy = hub_xy[w, 1] - y
                zw = z_hub[w]
                A[0, 0] += 1.0
                A[0, 1] += dx
                A[0, 2] += dy
                A[1, 1] += dx * dx
                A[1, 2] += dx * dy
                A[2, 2] += dy * dy
                bvec[0] += zw
                bvec[1] += dx * zw
                bvec[2] += dy * zw
        for i in range(3):
            A[i, i] += 1e-12
        A[1, 0] = A[0, 1]
        A[2, 0] = A[0, 2]
        A[2, 1] = A[1, 2]
        c0, c1, c2 = _solve3(A, bvec)
        nn = np.sqrt(c1 * c1 + c2 * c2 + 1.0)
        nz0, nz1, nz2 = -c1 / nn, -c2 / nn, 1.0 / nn
        d = ex * nz0 + ey * nz1
        t0, t1, t2 = ex - d * nz0, ey - d * nz1, -d * nz2
        tn = np.sqrt(t0 * t0 + t1 * t1 + t2 * t2)
        bx0, bx1, bx2 = t0 / tn, t1 / tn, t2 / tn
        rot[0, 0], rot[1, 0], rot[2, 0] = bx0, bx1, bx2
        rot[0, 1] = nz1 * bx2 - nz2 * bx1
        rot[1, 1] = nz2 * bx0 - nz0 * bx2
        rot[2, 1] = nz0 * bx1 - nz1 * bx0
        rot[0, 2], rot[1, 2], rot[2, 2] = nz0, nz1, nz2
        smax = -np.inf
        for w in range(6):
            s_ = (hub_xy[w, 0] - x) * nz0 + (hub_xy[w, 1] - y) * nz1 + (z_hub[w] - c0) * nz2
            susp[w] = s_
            if reach[w] and s_ > smax:
                smax = s_
        # a bump beyond the travel lifts the body; ground beyond the travel lets a wheel hang
        lift = max(smax - travel, 0.0)
        out.origin[0] = x + lift * nz0
        out.origin[1] = y + lift * nz1
        o2 = c0 + lift * nz2
        out.origin[2] = o2
        for w in range(6):
            s_ = susp[w] - lift
            reach[w] = 1 if s_ >= -travel else 0
            susp[w] = max(s_, -travel)
    o = out.origin
    for i in range(3):
        out.com[i] = o[i] + (rot[i, 0] * rover.com[0] + rot[i, 1] * rover.com[1] + rot[i, 2] * rover.com[2])
    # the nominal-load sinkage z0 on the soil under each hub (of the last pass)
    W0 = rover.mass * rover.g / 6.0
    so = rover.soil_override
    lat0x, lat0y = -ey, ex
    inside = True
    x1 = ox + (nx - 1) * c
    y1 = oy + (ny - 1) * c
    for w in range(6):
        hbx, hby, hbz = rover.hub_xy[w, 0], rover.hub_xy[w, 1], susp[w]
        for i in range(3):
            out.hubs[w, i] = o[i] + (rot[i, 0] * hbx + rot[i, 1] * hby + rot[i, 2] * hbz)
        out.in_reach[w] = reach[w]
        out.suspension[w] = susp[w]
        hx, hy = hub_xy[w, 0], hub_xy[w, 1]
        si0 = so if so >= 0 else _soil_label(T, k, hx, hy)
        z0 = sinkage_soil(W0, soils[si0], R, rover.width)
        # depth-weighted least-squares line through the profile points within z0 of the rim
        S = scr.S[w]
        HS = scr.HS[w]
        top = -np.inf
        for j in range(Ku):
            top = max(top, HS[j])
        thr = top - z0 - 1e-12
        wsum = sws = swp = 0.0
        for j in range(Ku):
            dep = max(HS[j] - thr, 0.0)
            prof = HS[j] - np.sqrt(max(R * R - S[j] * S[j], 0.0))
            wsum += dep
            sws += dep * S[j]
            swp += dep * prof
        s_c = sws / wsum
        p_c = swp / wsum
        var = cov = 0.0
        for j in range(Ku):
            dep = max(HS[j] - thr, 0.0)
            prof = HS[j] - np.sqrt(max(R * R - S[j] * S[j], 0.0))
            dsj = S[j] - s_c
            var += dep * dsj * dsj
            cov += dep * dsj * (prof - p_c)
        if var > 0:
            n_e, n_z = -cov, var
        else:
            # a single-point patch: the direction to the hub from the search's s*; on the fast
            # path the general search's (golden-section) s*, as the reference has it
            ss = s_star[w]
            if plane[w]:
                ss = contact_search_wheel(H, c, ox, oy, ny, nx, k, hx, hy, ex, ey, R, Ku, iters, S, HS)[1]
            n_e, n_z = -ss, np.sqrt(max(R * R - ss * ss, 0.0))
        nrm = math.hypot(n_e, n_z)
        n_e /= nrm
        n_z /= nrm
        cx = hx + s_c * ex
        cy = hy + s_c * ey
        h, gx, gy = _bilinear(H, c, ox, oy, ny, nx, k, cx, cy)
        out.contacts[w, 0] = cx
        out.contacts[w, 1] = cy
        out.contacts[w, 2] = h - dig_in[w]
        t0, t1, t2 = n_z * ex, n_z * ey, -n_e
        l0, l1, l2 = lat0x, lat0y, gx * lat0x + gy * lat0y
        n0 = t1 * l2 - t2 * l1
        n1 = t2 * l0 - t0 * l2
        n2 = t0 * l1 - t1 * l0
        nn = np.sqrt(n0 * n0 + n1 * n1 + n2 * n2)
        n0, n1, n2 = n0 / nn, n1 / nn, n2 / nn
        fr = out.frames[w]
        fr[0, 0], fr[0, 1], fr[0, 2] = n0, n1, n2
        fr[1, 0], fr[1, 1], fr[1, 2] = t0, t1, t2
        fr[2, 0] = n1 * t2 - n2 * t1
        fr[2, 1] = n2 * t0 - n0 * t2
        fr[2, 2] = n0 * t1 - n1 * t0
        out.soil_index[w] = so if so >= 0 else _soil_label(T, k, cx, cy)
        if not (cx >= ox and cx <= x1 and cy >= oy and cy <= y1):
            inside = False
    out.inside = inside


@nb.njit(cache=True)
def place_batch(T, rovers, opts, soils, poses, dig_in, out, scr):
    """:func:`place_row` for every row, serially (rows independent: row i reads only
    ``rovers[i]``, ``poses[i]``, ``dig_in[i]`` and writes ``out[i]``). ``opts`` is an (1,)
    OPTIONS_DTYPE array (``pack_options(sim).reshape(1)``), ``scr`` (>= 1,) scratch records
    (the first is used)."""
    o = opts[0]
    s = scr[0]
    for i in range(rovers.shape[0]):
        place_row(T, rovers[i], o, soils, poses[i], dig_in[i], out[i], s)


def place(sim, state, terrain=None) -> np.ndarray:
    """PLACEMENT_DTYPE records of ``sim.place(state)`` computed by :func:`place_batch`
    (a convenience for tests and comparisons; ``terrain`` defaults to
    ``CompiledTerrain.from_sim(sim)``)."""
    from .layout import pack_options, pack_rovers, pack_soils
    from .terrain import CompiledTerrain

    T = CompiledTerrain.from_sim(sim) if terrain is None else terrain
    opts = pack_options(sim).reshape(1)
    n = len(state.time)
    dig = np.zeros((n, 6))
    if state.dig_in is not None and sim.model == "coupled":
        dig = np.asarray(state.dig_in, dtype=float)
    out = np.zeros(n, PLACEMENT_DTYPE)
    place_batch(
        T, pack_rovers(sim), opts, pack_soils(sim.soils), np.ascontiguousarray(state.pose, dtype=float),
        np.ascontiguousarray(dig), out, placement_scratch(1),
    )
    return out
