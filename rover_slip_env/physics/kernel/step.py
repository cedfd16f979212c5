"""One row's rover step, compiled: :meth:`..stepper.RoverSim.step` per rover, and the batch.

Per row, as the numpy reference does it for that row alone (rows never read each other):

1. the first evaluation on the cached placement (the one the last step left at this pose) or
   a new one (:func:`.placement.place_row`);
2. the sub-step plan of ``stepper._SubstepPlan``: ``ceil(v dt / L)`` coarse sub-steps (v the
   fastest hub, L ``coarse_substep``, at most ``max_substeps``); near a DEM edge (a hub within
   R + L of an edge node) and pressing on it (a loaded wheel saturated, or the fastest hub
   ``edge_slowdown`` slower than at the row's previous evaluation, ``STATE_DTYPE.edge_speed``)
   re-planned over the time left with ``edge_substep`` (at most ``edge_max_substeps`` in the
   step), and back when that no longer holds;
3. per sub-step: placement and evaluation (from the second on), the pose update by the
   velocity of B ``V + Omega x (B - G)`` and the yaw rate, the coupled model's dig-in
   relaxation (the exact exponential of :func:`..sinkage_state.relax`). On EDRES, while all
   six contacts lie on one horizontal plane of one soil (:func:`_on_one_horizontal_plane`, at
   the first placement and at each later one), a later sub-step does not evaluate again: it
   reuses the first evaluation with its world-frame vectors (twist, hub velocities) turned by
   the yaw gained since (:func:`_turn_evaluation`). EDRES forces come from the weight and the
   contact geometry alone, both invariant under a horizontal translation and a turn about the
   vertical on such a plane, so this is the same evaluation up to rounding (the numpy
   reference evaluates every sub-step; tests/test_kernel_step.py compares them). The coupled
   model's dig-in evolves within the step, so it always evaluates;
4. the yaw wrapped to [-pi, pi), the time advanced, the placement at the new pose, the
   StepInfo quantities (the last sub-step's evaluation, the immobilisation flag of
   :func:`..motion.immobilised_row`, the sub-step and Newton counts).

The evaluation is :func:`.edres.evaluate_edres_row` on EDRES and :func:`.coupled.coupled_eval_row`
on the coupled model (cold-started from the EDRES evaluation at the same placement when the
row has no warm start, as ``RoverSim._evaluate_coupled`` does; its warm start lives in the
row's out-state record and is updated at every sub-step). A coupled sim with a stress-law
(Wong-Reece) soil runs on numpy (:func:`.sim.unsupported_reason`).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from .._kernels import _bilinear
from ..motion import IMMOBILISED_MIN_COMMAND, IMMOBILISED_SPEED_FRACTION, immobilised_row
from .coupled import OK, coupled_eval_row
from .edres import EDRES_FLAGS, EDRES_WORK, evaluate_edres_row
from .layout import MODEL_COUPLED
from .placement import _near_edge, _planar_at, _soil_label, place_row

__all__ = [
    "STEP_WORK",
    "STEP_FLAGS",
    "PARALLEL_MIN_ROWS",
    "copy_placement",
    "step_row",
    "step_batch",
    "step_serial",
    "evaluate_rows",
]

#: float64 scratch of :func:`step_row` (the evaluation's, the lever arms, the first
#: evaluation's twist and hub velocities for the sub-step reuse, the pose of the placement).
STEP_WORK = EDRES_WORK + 18 + 24 + 3
#: Tolerance of "horizontal" and "one plane" of :func:`_on_one_horizontal_plane` (the placement's
#: regularised plane fit leaves a tilt of ~1e-13 on a level plane).
PLANE_TOL = 1e-10
#: uint8 scratch of :func:`step_row`.
STEP_FLAGS = EDRES_FLAGS
#: Fewest rows for which :class:`.sim.CompiledStepper` runs the threaded :func:`step_batch`
#: (below, and on one numba thread, :func:`step_serial`): a thread-pool launch costs more than
#: a few hundred rows gain on two cores (measured: benchmarks/stepper_speed.py).
PARALLEL_MIN_ROWS = 256


@nb.njit(cache=True)
def copy_placement(src, dst):
    """Copy one PLACEMENT_DTYPE record into another, field by field."""
    for a in range(3):
        dst.origin[a] = src.origin[a]
        dst.com[a] = src.com[a]
        for c in range(3):
            dst.rotation[a, c] = src.rotation[a, c]
    for w in range(6):
        for a in range(3):
            dst.hubs[w, a] = src.hubs[w, a]
            dst.contacts[w, a] = src.contacts[w, a]
            for c in range(3):
                dst.frames[w, a, c] = src.frames[w, a, c]
        dst.in_reach[w] = src.in_reach[w]
        dst.suspension[w] = src.suspension[w]
        dst.soil_index[w] = src.soil_index[w]
    dst.inside = src.inside


@nb.njit(cache=True)
def _evaluate(rover, opts, soils, pl, omega, ev, work, flags, state, ed, ctx, its):
    """One evaluation into ``ev``: EDRES, or the coupled model warm-started from ``state``'s
    ``warm_*`` (which it updates), cold-started from the EDRES evaluation (into ``ed``)."""
    if opts.model == MODEL_COUPLED:
        if not state.warm_ok:
            evaluate_edres_row(rover, opts, soils, pl, omega, ed, work, flags)
        if coupled_eval_row(rover, opts, soils, pl, state, omega, ed, ev, ctx, its) != OK:
            raise ValueError("kernel.step: a stress-law soil under a coupled row (runs on numpy)")
        return
    evaluate_edres_row(rover, opts, soils, pl, omega, ev, work, flags)


@nb.njit(cache=True)
def _on_one_horizontal_plane(T, rover, pl):
    """All six wheels in reach, their contacts on one horizontal plane (contact normals and
    body z vertical, equal contact heights, within :data:`PLANE_TOL`) inside the terrain's
    planar patches (the planarity map around every hub), on one soil."""
    if not pl.inside:
        return False
    rot = pl.rotation
    if abs(rot[2, 0]) > PLANE_TOL or abs(rot[2, 1]) > PLANE_TOL:
        return False
    k = rover.terrain
    c = T.cell[k]
    ox, oy = T.origin[k, 0], T.origin[k, 1]
    ny, nx = T.shape[k, 0], T.shape[k, 1]
    r_need = math.ceil(rover.radius / c) + 1
    z0 = pl.contacts[0, 2]
    s0 = pl.soil_index[0]
    for w in range(6):
        if not pl.in_reach[w] or pl.soil_index[w] != s0:
            return False
        if abs(pl.contacts[w, 2] - z0) > PLANE_TOL * (1.0 + abs(z0)) or pl.frames[w, 0, 2] < 1.0 - PLANE_TOL:
            return False
        if not _planar_at(T.planar_reach, k, c, ox, oy, ny, nx, r_need, pl.hubs[w, 0], pl.hubs[w, 1]):
            return False
    return True


@nb.njit(cache=True)
def _moved_on_plane(T, rover, src, frm, to, z0, s0, dst):
    """``dst`` = the placement ``src`` at pose ``frm`` (3,) moved rigidly to pose ``to`` (a
    horizontal translation and a turn about the vertical; ``dst`` may be ``src``). True when the
    moved rover is still on the level plane at contact height ``z0`` of soil ``s0``: every hub
    inside the terrain's planar patches, the terrain under every contact at ``z0`` and level
    (within :data:`PLANE_TOL`), soil ``s0`` under every hub and contact, every contact on the
    map; then ``dst`` is what :func:`.placement.place_row` gives there, up to rounding (on such
    a plane the placement depends on the pose only through that rigid motion). False: ``dst``
    is not a placement; place the rover."""
    dyaw = to[2] - frm[2]
    ca, sa = math.cos(dyaw), math.sin(dyaw)
    fx, fy, tx, ty = frm[0], frm[1], to[0], to[1]
    for a in range(3):  # body axes (columns)
        x, y = src.rotation[0, a], src.rotation[1, a]
        dst.rotation[0, a] = ca * x - sa * y
        dst.rotation[1, a] = sa * x + ca * y
        dst.rotation[2, a] = src.rotation[2, a]
    x, y = src.origin[0] - fx, src.origin[1] - fy
    dst.origin[0], dst.origin[1], dst.origin[2] = ca * x - sa * y + tx, sa * x + ca * y + ty, src.origin[2]
    x, y = src.com[0] - fx, src.com[1] - fy
    dst.com[0], dst.com[1], dst.com[2] = ca * x - sa * y + tx, sa * x + ca * y + ty, src.com[2]
    k = rover.terrain
    c = T.cell[k]
    ox, oy = T.origin[k, 0], T.origin[k, 1]
    ny, nx = T.shape[k, 0], T.shape[k, 1]
    x1, y1 = ox + (nx - 1) * c, oy + (ny - 1) * c
    r_need = math.ceil(rover.radius / c) + 1
    so = rover.soil_override
    ok = True
    for w in range(6):
        x, y = src.hubs[w, 0] - fx, src.hubs[w, 1] - fy
        hx, hy = ca * x - sa * y + tx, sa * x + ca * y + ty
        dst.hubs[w, 0], dst.hubs[w, 1], dst.hubs[w, 2] = hx, hy, src.hubs[w, 2]
        x, y = src.contacts[w, 0] - fx, src.contacts[w, 1] - fy
        cx, cy = ca * x - sa * y + tx, sa * x + ca * y + ty
        dst.contacts[w, 0], dst.contacts[w, 1], dst.contacts[w, 2] = cx, cy, src.contacts[w, 2]
        for r in range(3):  # frame rows n, t, l
            x, y = src.frames[w, r, 0], src.frames[w, r, 1]
            dst.frames[w, r, 0] = ca * x - sa * y
            dst.frames[w, r, 1] = sa * x + ca * y
            dst.frames[w, r, 2] = src.frames[w, r, 2]
        dst.in_reach[w] = src.in_reach[w]
        dst.suspension[w] = src.suspension[w]
        dst.soil_index[w] = src.soil_index[w]
        if not ok:
            continue
        if not (cx >= ox and cx <= x1 and cy >= oy and cy <= y1):
            ok = False
        elif not _planar_at(T.planar_reach, k, c, ox, oy, ny, nx, r_need, hx, hy):
            ok = False
        elif so < 0 and (
            _soil_label(T.labels, k, c, ox, oy, ny, nx, hx, hy) != s0
            or _soil_label(T.labels, k, c, ox, oy, ny, nx, cx, cy) != s0
        ):
            ok = False
        else:
            h, gx, gy = _bilinear(T.heights, c, ox, oy, ny, nx, k, cx, cy)
            if abs(h - z0) > PLANE_TOL * (1.0 + abs(z0)) or abs(gx) > PLANE_TOL or abs(gy) > PLANE_TOL:
                ok = False
    dst.inside = ok  # (all contacts on the map when ok; else place the rover)
    return ok


@nb.njit(cache=True)
def _turn_evaluation(ev, first, dyaw):
    """``ev``'s world-frame vectors set to those of the first evaluation ``first`` (24,: twist,
    then the six hub velocities) turned by ``dyaw`` [rad] about the vertical."""
    ca, sa = math.cos(dyaw), math.sin(dyaw)
    for a in (0, 3):
        x, y = first[a], first[a + 1]
        ev.twist[a] = ca * x - sa * y
        ev.twist[a + 1] = sa * x + ca * y
        ev.twist[a + 2] = first[a + 2]
    for w in range(6):
        x, y = first[6 + 3 * w], first[7 + 3 * w]
        ev.hub_velocity[w, 0] = ca * x - sa * y
        ev.hub_velocity[w, 1] = sa * x + ca * y
        ev.hub_velocity[w, 2] = first[8 + 3 * w]


@nb.njit(cache=True)
def _max_hub_speed(ev):
    v = 0.0
    for w in range(6):
        a = ev.hub_velocity[w, 0]
        b = ev.hub_velocity[w, 1]
        c = ev.hub_velocity[w, 2]
        v = max(v, math.sqrt(a * a + b * b + c * c))
    return v


@nb.njit(cache=True)
def _near_and_pressing(T, rover, opts, pl, ev, speed, edge_speed, coarse):
    """The edge rule's trigger: a hub within R + coarse of an edge node, and a loaded wheel
    saturated or the fastest hub slower than ``(1 - edge_slowdown)`` of the last one."""
    k = rover.terrain
    if not (opts.edge_on and T.edge_any[k]):
        return False
    ox, oy = T.origin[k, 0], T.origin[k, 1]
    ny, nx = T.shape[k, 0], T.shape[k, 1]
    if not _near_edge(T.edge_dist, k, T.cell[k], ox, oy, ny, nx, pl.hubs, rover.radius + coarse):
        return False
    sat = False
    for w in range(6):
        if ev.saturated[w] and ev.loaded[w]:
            sat = True
    slowed = speed < (1.0 - opts.edge_slowdown) * edge_speed
    return sat or slowed


@nb.njit(cache=True)
def step_row(
    T,
    rover,
    opts,
    soils,
    state,
    omega,
    dt,
    cache_ok,
    pl_cache,
    out_state,
    ev,
    pl_new,
    pl_work,
    pscr,
    work,
    flags,
    ed,
    ctx,
    its,
):
    """Advance one rover by ``dt`` [s] at ``omega`` (6,) rad/s.

    ``T`` the :class:`.terrain.CompiledTerrain`; ``rover``, ``opts``, ``soils``: its
    ROVER_DTYPE record, the OPTIONS_DTYPE record, the SOIL_DTYPE table; ``state``: the
    STATE_DTYPE record in, ``out_state`` the record out (pose, time, dig-in, edge speed; the
    warm-start fields copied); ``cache_ok``: ``pl_cache`` (PLACEMENT_DTYPE) is the placement at
    ``state``'s pose and dig-in; ``ev`` (EVAL_DTYPE) out: the evaluation at the start of the
    last sub-step; ``pl_new`` out: the placement at the new pose; ``pl_work``, ``pscr``
    (placement scratch), ``work`` (STEP_WORK floats), ``flags`` (STEP_FLAGS uint8), ``ed``
    (EVAL_DTYPE record), ``ctx``, ``its`` (:func:`.coupled.make_scratch`): scratch.
    Returns ``(substeps, newton_iterations, immobilised)``."""
    coupled = opts.model == MODEL_COUPLED
    pose = out_state.pose
    dig = out_state.dig_in
    for a in range(3):
        pose[a] = state.pose[a]
    for w in range(6):
        dig[w] = state.dig_in[w] if coupled else 0.0
    for q in range(12):
        out_state.warm_q[q] = state.warm_q[q]
    out_state.warm_ok = state.warm_ok
    for w in range(6):
        out_state.warm_cmd[w] = state.warm_cmd[w]
        out_state.warm_mlim[w] = state.warm_mlim[w]
    ework = work[:EDRES_WORK]
    lever = work[EDRES_WORK : EDRES_WORK + 18].reshape(6, 3)
    first_ev = work[EDRES_WORK + 18 : EDRES_WORK + 42]
    at = work[EDRES_WORK + 42 : EDRES_WORK + 45]
    if cache_ok:
        copy_placement(pl_cache, pl_work)
    else:
        place_row(T, rover, opts, soils, pose, dig, pl_work, pscr)
    _evaluate(rover, opts, soils, pl_work, omega, ev, ework, flags, out_state, ed, ctx, its)
    newton = ev.newton_iterations
    # EDRES on one horizontal plane: later sub-steps reuse this evaluation, turned
    reuse = opts.substep_reuse and not coupled and _on_one_horizontal_plane(T, rover, pl_work)
    yaw0, z0, s0 = pose[2], pl_work.contacts[0, 2], pl_work.soil_index[0]
    if reuse:
        for a in range(6):
            first_ev[a] = ev.twist[a]
        for w in range(6):
            for a in range(3):
                first_ev[6 + 3 * w + a] = ev.hub_velocity[w, a]
    # the sub-step plan (stepper._SubstepPlan), forced at the start of the step
    coarse = rover.coarse_substep
    edge_speed = state.edge_speed
    remaining = dt
    nsub = 0
    speed = _max_hub_speed(ev)
    near = _near_and_pressing(T, rover, opts, pl_work, ev, speed, edge_speed, coarse)
    edge_speed = speed
    L = opts.edge_substep if near else coarse
    cap = (opts.edge_max_substeps if near else opts.max_substeps) - nsub
    n = min(max(np.ceil(speed * remaining / L), 1.0), float(max(cap, 1)))
    left = np.int64(n)
    h = remaining / left
    fine = near
    first = True
    while left > 0:
        if not first:
            if reuse and _moved_on_plane(T, rover, pl_work, at, pose, z0, s0, pl_work):
                _turn_evaluation(ev, first_ev, pose[2] - yaw0)
            else:
                reuse = False
                place_row(T, rover, opts, soils, pose, dig, pl_work, pscr)
                _evaluate(rover, opts, soils, pl_work, omega, ev, ework, flags, out_state, ed, ctx, its)
            newton += ev.newton_iterations
            speed = _max_hub_speed(ev)
            near = _near_and_pressing(T, rover, opts, pl_work, ev, speed, edge_speed, coarse)
            edge_speed = speed
            if near != fine:
                L = opts.edge_substep if near else coarse
                cap = (opts.edge_max_substeps if near else opts.max_substeps) - nsub
                n = min(max(np.ceil(speed * remaining / L), 1.0), float(max(cap, 1)))
                left = np.int64(n)
                h = remaining / left
                fine = near
        first = False
        for a in range(3):  # the pose pl_work was placed at
            at[a] = pose[a]
        V0, V1 = ev.twist[0], ev.twist[1]
        O0, O1, O2 = ev.twist[3], ev.twist[4], ev.twist[5]
        b0 = pl_work.origin[0] - pl_work.com[0]
        b1 = pl_work.origin[1] - pl_work.com[1]
        b2 = pl_work.origin[2] - pl_work.com[2]
        vb0 = V0 + (O1 * b2 - O2 * b1)
        vb1 = V1 + (O2 * b0 - O0 * b2)
        pose[0] += vb0 * h
        pose[1] += vb1 * h
        pose[2] += O2 * h
        if coupled:  # the exact exponential of the dig-in law over the sub-step
            for w in range(6):
                length = ev.dig_in_length[w]
                x = ev.dig_in_speed[w] * h / length if length > 0 else np.inf
                et = ev.dig_in_target[w]
                dig[w] = et + (dig[w] - et) * math.exp(-x)
        nsub += 1
        left -= 1
        remaining -= h
    pose[2] = (pose[2] + math.pi) % (2 * math.pi) - math.pi
    out_state.time = state.time + dt
    out_state.edge_speed = edge_speed
    for w in range(6):
        for a in range(3):
            lever[w, a] = pl_work.hubs[w, a] - pl_work.com[a]
    immob = immobilised_row(
        ev.twist,
        lever,
        omega,
        rover.radius,
        rover.max_wheel_rate,
        IMMOBILISED_SPEED_FRACTION,
        IMMOBILISED_MIN_COMMAND,
    )
    if not (reuse and _moved_on_plane(T, rover, pl_work, at, pose, z0, s0, pl_new)):
        place_row(T, rover, opts, soils, pose, dig, pl_new, pscr)
    return nsub, newton, immob


@nb.njit(cache=True, parallel=True)
def step_batch(
    T,
    rovers,
    opts1,
    soils,
    states,
    omega,
    active,
    dt,
    cache_ok,
    pl_cache,
    out_states,
    evs,
    pl_new,
    pl_work,
    pscr,
    substeps,
    newton,
    immob,
    eds,
    ctxs,
    itss,
):
    """:func:`step_row` for every row, rows in parallel (``nb.prange``; each row reads only its
    own inputs and writes only its own outputs; the scratch ``pl_work``, ``pscr`` holds one
    record per thread, ``nb.get_thread_id()``). Rows not ``active`` (N,) bool are skipped
    (their outputs left as they are). ``states`` and ``out_states`` may be the same array, and
    so may ``pl_cache`` and ``pl_new`` (a row reads its input before it writes its output:
    :class:`.sim.InPlaceStepper` steps in place). ``opts1``: (1,) OPTIONS_DTYPE; ``cache_ok``
    (N,) bool; ``substeps``,
    ``newton`` (N,) int64 and ``immob`` (N,) bool out; ``eds`` EVAL_DTYPE (T,), ``ctxs``
    CTX_DTYPE (T,), ``itss`` ITER_DTYPE (T, 4): the coupled scratch of each of T threads."""
    for r in nb.prange(states.shape[0]):
        if not active[r]:
            continue
        work = np.empty(STEP_WORK)
        flags = np.empty(STEP_FLAGS, dtype=np.uint8)
        t = nb.get_thread_id()
        ns, nt, im = step_row(
            T,
            rovers[r],
            opts1[0],
            soils,
            states[r],
            omega[r],
            dt,
            cache_ok[r],
            pl_cache[r],
            out_states[r],
            evs[r],
            pl_new[r],
            pl_work[t],
            pscr[t],
            work,
            flags,
            eds[t],
            ctxs[t : t + 1],
            itss[t],
        )
        substeps[r] = ns
        newton[r] = nt
        immob[r] = im


@nb.njit(cache=True)
def step_serial(
    T,
    rovers,
    opts1,
    soils,
    states,
    omega,
    active,
    dt,
    cache_ok,
    pl_cache,
    out_states,
    evs,
    pl_new,
    pl_work,
    pscr,
    substeps,
    newton,
    immob,
    eds,
    ctxs,
    itss,
):
    """:func:`step_batch` on the calling thread, row after row (no thread-pool launch: the
    faster one for small batches)."""
    work = np.empty(STEP_WORK)
    flags = np.empty(STEP_FLAGS, dtype=np.uint8)
    for r in range(states.shape[0]):
        if not active[r]:
            continue
        ns, nt, im = step_row(
            T,
            rovers[r],
            opts1[0],
            soils,
            states[r],
            omega[r],
            dt,
            cache_ok[r],
            pl_cache[r],
            out_states[r],
            evs[r],
            pl_new[r],
            pl_work[0],
            pscr[0],
            work,
            flags,
            eds[0],
            ctxs[0:1],
            itss[0],
        )
        substeps[r] = ns
        newton[r] = nt
        immob[r] = im


@nb.njit(cache=True)
def evaluate_rows(T, rovers, opts1, soils, states, rows, omega, pl, evs, cache_ok, pscr, eds, ctxs, itss):
    """One evaluation without moving (:meth:`..stepper.RoverSim.evaluate`) of rows ``rows``:
    each row placed at its ``states`` pose and dig-in into ``pl[r]`` (then ``cache_ok[r]``)
    and evaluated at ``omega[j]`` (len(rows), 6) rad/s into ``evs[r]``; the coupled model's warm
    start is read from and written to ``states[r]`` (as the numpy ``evaluate`` updates the
    sim's). Scratch as :func:`step_serial`'s (thread 0)."""
    work = np.empty(STEP_WORK)
    flags = np.empty(STEP_FLAGS, dtype=np.uint8)
    opts = opts1[0]
    for j in range(rows.shape[0]):
        r = rows[j]
        st = states[r]
        place_row(T, rovers[r], opts, soils, st.pose, st.dig_in, pl[r], pscr[0])
        cache_ok[r] = True
        _evaluate(rovers[r], opts, soils, pl[r], omega[j], evs[r], work[:EDRES_WORK], flags, st, eds[0],
                  ctxs[0:1], itss[0])  # fmt: skip
