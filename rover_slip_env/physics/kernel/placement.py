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

Cost (``python -m rover_slip_env.tools.bench_placement``, one thread, CPU time per row on a
loaded 2-core machine): general search ~21-29 us, planar fast path ~4-7 us (the numpy
reference ~220-480 us per row at N = 64).

Exact planar fast path. Where the terrain around a hub is one plane (the planarity reach map
of :class:`.terrain.CompiledTerrain` covers the wheel's reach, ``ceil(R / cell) + 1`` cells),
the profile in the wheel plane is the line ``h(s) = h0 + m s`` (h0 the height at the hub, m
the slope along the heading) and the rim problem ``max_s h0 + m s + sqrt(R^2 - s^2)`` has the
closed-form solution ``z_hub = h0 + R sqrt(1 + m^2)`` at ``s* = m R / sqrt(1 + m^2)``. The
rim samples the contact normal needs are evaluated on that line (no terrain look-ups). The
general search returns the golden-section approximation of the same maximum, which lies below
it by at most ``|H''| w^2 / 2 = (1 + m^2)^(3/2) w^2 / (2 R)`` (w the final golden bracket,
``2 ds GOLD^iters`` with ``ds = 2 R / (K - 1)``; at the defaults K = 25, 14 iterations: at most
~3e-9 m for the shipped wheels on slopes up to 25 deg, ~6e-11 m seen): the fast path is the
more accurate one, and the two placements differ by that amount (hub heights, origin, and the
attitude through the hub-plane fit), which the tests hold them to. The contact normal on a plane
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

#: Working memory of one :func:`place_row` call (~130 kB; one per thread or row block, not per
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
        ("s_tab", "f8", (SCRATCH_SAMPLES,)),  # m, the sample offsets s_j of the row's K
        ("rim_tab", "f8", (SCRATCH_SAMPLES,)),  # m, sqrt(R^2 - s_j^2)
        ("dep", "f8", (SCRATCH_SAMPLES,)),  # m, depth of each sample in the contact patch (one wheel)
        ("prof", "f8", (SCRATCH_SAMPLES,)),  # m, terrain height of each sample (one wheel)
    ]
)


def placement_scratch(n: int = 1) -> np.ndarray:
    """(n,) :data:`SCRATCH_DTYPE` records for :func:`place_row` (one per thread or row block)."""
    return np.zeros(n, SCRATCH_DTYPE)


# The helpers take the arrays they read, not the CompiledTerrain, and are inlined: passing a
# tuple of arrays to a compiled call costs a reference-count update per array.


@nb.njit(cache=True, inline="always")
def _near_edge(edge_dist, k, c, ox, oy, ny, nx, hub_xy, reach):
    """Some hub lies within ``reach`` (+ one cell for the nearest-node look-up) of an edge node
    of terrain k (:meth:`..edges.EdgeStack.near`: nearest node by round-half-even, clamped)."""
    r = reach + c
    for w in range(6):
        i = np.int64(min(max(np.rint((hub_xy[w, 0] - ox) / c), 0.0), nx - 1.0))
        j = np.int64(min(max(np.rint((hub_xy[w, 1] - oy) / c), 0.0), ny - 1.0))
        if edge_dist[k, j, i] <= r:
            return True
    return False


@nb.njit(cache=True, inline="always")
def _planar_at(planar_reach, k, c, ox, oy, ny, nx, r_need, hx, hy):
    """The terrain k within ``r_need`` cells of the cell under the hub (hx, hy) is one plane."""
    fx = (hx - ox) / c
    fy = (hy - oy) / c
    if not (0.0 <= fx < nx - 1.0 and 0.0 <= fy < ny - 1.0):
        return False
    return planar_reach[k, int(fy), int(fx)] >= r_need


@nb.njit(cache=True, inline="always")
def _node(coord, origin, cell, n):
    """:func:`..terrain.grid.node_index`: nearest node, rounded half up, clamped."""
    return np.int64(min(max(math.floor((coord - origin) / cell + 0.5), 0.0), n - 1.0))


@nb.njit(cache=True, inline="always")
def _soil_label(labels, k, c, ox, oy, ny, nx, x, y):
    """``TerrainStack.soil_label`` at (x, y) on terrain k."""
    return labels[k, _node(y, oy, c, ny), _node(x, ox, c, nx)]


@nb.njit(cache=True)
def _solve3(a00, a01, a02, a10, a11, a12, a20, a21, a22, b0, b1, b2):
    """x with A x = b (3x3; Gaussian elimination with partial pivoting, on scalars)."""
    # pivot column 0
    if abs(a10) > abs(a00) and abs(a10) >= abs(a20):
        a00, a01, a02, b0, a10, a11, a12, b1 = a10, a11, a12, b1, a00, a01, a02, b0
    elif abs(a20) > abs(a00):
        a00, a01, a02, b0, a20, a21, a22, b2 = a20, a21, a22, b2, a00, a01, a02, b0
    f = a10 / a00
    a11 -= f * a01
    a12 -= f * a02
    b1 -= f * b0
    f = a20 / a00
    a21 -= f * a01
    a22 -= f * a02
    b2 -= f * b0
    # pivot column 1
    if abs(a21) > abs(a11):
        a11, a12, b1, a21, a22, b2 = a21, a22, b2, a11, a12, b1
    f = a21 / a11
    a22 -= f * a12
    b2 -= f * b1
    x2 = b2 / a22
    x1 = (b1 - a12 * x2) / a11
    x0 = (b0 - a01 * x1 - a02 * x2) / a00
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
    labels = T.labels
    planar_reach = T.planar_reach
    edge_dist = T.edge_dist
    edge_any = opts.edge_on and T.edge_any[k]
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
    hub_b = rover.hub_xy
    origin = out.origin
    hubs = out.hubs
    contacts = out.contacts
    frames = out.frames
    r_need = math.ceil(R / c) + 1  # cells of one plane the fast path needs around a hub
    # body axes as columns: first Rz(yaw)
    rot[0, 0], rot[0, 1], rot[0, 2] = ex, -ey, 0.0
    rot[1, 0], rot[1, 1], rot[1, 2] = ey, ex, 0.0
    rot[2, 0], rot[2, 1], rot[2, 2] = 0.0, 0.0, 1.0
    for w in range(6):
        susp[w] = 0.0
        reach[w] = 1
    Ku = K
    tab_K = -1  # the sample count of the tables s_tab, rim_tab (the same s_j and sqrt(R^2 - s_j^2)
    # as the general search computes, so both paths see the same samples)
    s_tab = scr.s_tab
    rim_tab = scr.rim_tab
    S_all = scr.S
    HS_all = scr.HS
    dep = scr.dep
    prof = scr.prof
    for ps in range(2):
        for w in range(6):
            hbx, hby, hbz = hub_b[w, 0], hub_b[w, 1], susp[w]
            hub_xy[w, 0] = x + (rot[0, 0] * hbx + rot[0, 1] * hby + rot[0, 2] * hbz)
            hub_xy[w, 1] = y + (rot[1, 0] * hbx + rot[1, 1] * hby + rot[1, 2] * hbz)
        Ku = K
        if Kf > K and edge_any and _near_edge(edge_dist, k, c, ox, oy, ny, nx, hub_xy, R):
            Ku = Kf
        if ps == 1 and Ku != tab_K:
            for j in range(Ku):
                sj = R * (-1.0 + 2.0 * j / (Ku - 1))
                s_tab[j] = sj
                rim_tab[j] = np.sqrt(max(R * R - sj * sj, 0.0))
            tab_K = Ku
        for w in range(6):
            hx, hy = hub_xy[w, 0], hub_xy[w, 1]
            if _planar_at(planar_reach, k, c, ox, oy, ny, nx, r_need, hx, hy):
                plane[w] = 1
                h0, gx, gy = _bilinear(H, c, ox, oy, ny, nx, k, hx, hy)
                m = gx * ex + gy * ey
                q = np.sqrt(1.0 + m * m)
                z_hub[w] = h0 + R * q
                s_star[w] = m * R / q
                if ps == 1:  # the samples feed the contact normal of the last pass only
                    for j in range(Ku):
                        S_all[w, j] = s_tab[j]
                        HS_all[w, j] = h0 + m * s_tab[j] + rim_tab[j]
            else:
                plane[w] = 0
                z_hub[w], s_star[w] = contact_search_wheel(
                    H, c, ox, oy, ny, nx, k, hx, hy, ex, ey, R, Ku, iters, S_all[w], HS_all[w]
                )
            z_hub[w] -= dig_in[w]
        # least-squares plane z = c0 + c1 dx + c2 dy through the in-reach hubs
        a00 = a01 = a02 = a11 = a12 = a22 = b0 = b1 = b2 = 0.0
        for w in range(6):
            if reach[w]:
                dx = hub_xy[w, 0] - x
                dy = hub_xy[w, 1] - y
                zw = z_hub[w]
                a00 += 1.0
                a01 += dx
                a02 += dy
                a11 += dx * dx
                a12 += dx * dy
                a22 += dy * dy
                b0 += zw
                b1 += dx * zw
                b2 += dy * zw
        a00 += 1e-12
        a11 += 1e-12
        a22 += 1e-12
        c0, c1, c2 = _solve3(a00, a01, a02, a01, a11, a12, a02, a12, a22, b0, b1, b2)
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
        origin[0] = x + lift * nz0
        origin[1] = y + lift * nz1
        origin[2] = c0 + lift * nz2
        for w in range(6):
            s_ = susp[w] - lift
            reach[w] = 1 if s_ >= -travel else 0
            susp[w] = max(s_, -travel)
    o = origin
    com_b = rover.com
    com = out.com
    for i in range(3):
        com[i] = o[i] + (rot[i, 0] * com_b[0] + rot[i, 1] * com_b[1] + rot[i, 2] * com_b[2])
    # the nominal-load sinkage z0 on the soil under each hub (of the last pass)
    W0 = rover.mass * rover.g / 6.0
    so = rover.soil_override
    lat0x, lat0y = -ey, ex
    inside = True
    x1 = ox + (nx - 1) * c
    y1 = oy + (ny - 1) * c
    last_soil = -1
    z0 = 0.0
    for w in range(6):
        hbx, hby, hbz = hub_b[w, 0], hub_b[w, 1], susp[w]
        for i in range(3):
            hubs[w, i] = o[i] + (rot[i, 0] * hbx + rot[i, 1] * hby + rot[i, 2] * hbz)
        out.in_reach[w] = reach[w]
        out.suspension[w] = susp[w]
        hx, hy = hub_xy[w, 0], hub_xy[w, 1]
        si0 = so if so >= 0 else _soil_label(labels, k, c, ox, oy, ny, nx, hx, hy)
        if si0 != last_soil:  # (the same inputs give the same sinkage: one solve per soil)
            z0 = sinkage_soil(W0, soils[si0], R, rover.width)
            last_soil = si0
        # depth-weighted least-squares line through the profile points within z0 of the rim
        S = S_all[w]
        HS = HS_all[w]
        top = -np.inf
        for j in range(Ku):
            top = max(top, HS[j])
        thr = top - z0 - 1e-12
        wsum = sws = swp = 0.0
        for j in range(Ku):
            dep[j] = max(HS[j] - thr, 0.0)
            prof[j] = HS[j] - rim_tab[j]
            wsum += dep[j]
            sws += dep[j] * S[j]
            swp += dep[j] * prof[j]
        s_c = sws / wsum
        p_c = swp / wsum
        var = cov = 0.0
        for j in range(Ku):
            dsj = S[j] - s_c
            var += dep[j] * dsj * dsj
            cov += dep[j] * dsj * (prof[j] - p_c)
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
        contacts[w, 0] = cx
        contacts[w, 1] = cy
        contacts[w, 2] = h - dig_in[w]
        t0, t1, t2 = n_z * ex, n_z * ey, -n_e
        l0, l1, l2 = lat0x, lat0y, gx * lat0x + gy * lat0y
        n0 = t1 * l2 - t2 * l1
        n1 = t2 * l0 - t0 * l2
        n2 = t0 * l1 - t1 * l0
        nn = np.sqrt(n0 * n0 + n1 * n1 + n2 * n2)
        n0, n1, n2 = n0 / nn, n1 / nn, n2 / nn
        frames[w, 0, 0], frames[w, 0, 1], frames[w, 0, 2] = n0, n1, n2
        frames[w, 1, 0], frames[w, 1, 1], frames[w, 1, 2] = t0, t1, t2
        frames[w, 2, 0] = n1 * t2 - n2 * t1
        frames[w, 2, 1] = n2 * t0 - n0 * t2
        frames[w, 2, 2] = n0 * t1 - n1 * t0
        out.soil_index[w] = so if so >= 0 else _soil_label(labels, k, c, ox, oy, ny, nx, cx, cy)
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
    from .layout import pack_options, pack_rovers, pack_soil_table
    from .terrain import CompiledTerrain

    T = CompiledTerrain.from_sim(sim) if terrain is None else terrain
    opts = pack_options(sim).reshape(1)
    n = len(state.time)
    dig = np.zeros((n, 6))
    if state.dig_in is not None and sim.model == "coupled":
        dig = np.asarray(state.dig_in, dtype=float)
    out = np.zeros(n, PLACEMENT_DTYPE)
    soils = pack_soil_table(sim._soil_batch)
    pose = np.ascontiguousarray(state.pose, dtype=float)
    place_batch(T, pack_rovers(sim), opts, soils, pose, np.ascontiguousarray(dig), out, placement_scratch(1))
    return out
