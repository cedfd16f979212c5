"""The compiled ``RoverSim.step`` (``RoverSim(..., backend="numba")``): packing and dispatch.

:class:`CompiledStepper` holds one sim's packed records (:mod:`.layout`: rovers, options,
soil table; the terrain as :class:`.terrain.CompiledTerrain`, built once per sim) and runs
:func:`.step.step_batch` on them. It returns the same :class:`..stepper.RoverState` and
:class:`..stepper.StepInfo` as the numpy stepper; the StepInfo arrays are views of freshly
allocated output records (one set per step, never written again), and the sim's own memory
(``_edge_speed``, the placement cache) is kept as the numpy stepper keeps it, so the two
backends can be mixed on one sim (``sim.evaluate`` and ``sim.place`` stay numpy).

What the kernel does not cover falls back to numpy for the whole sim, with the reason in
:attr:`..stepper.RoverSim.backend_note` (:func:`unsupported_reason`): the coupled model
with a stress-law (Wong-Reece) soil in use (the compiled coupled evaluation covers the
first-order law). The
EDRES chain reads only the first-order fields of a soil whatever its ``law`` (as the numpy
reference does), so Wong-Reece soils need no fallback there.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from .dispatch import BoundCall
from .layout import (
    EVAL_DTYPE,
    PLACEMENT_DTYPE,
    STATE_DTYPE,
    pack_options,
    pack_rovers,
    pack_soil_table,
    state_records,
)

__all__ = ["CompiledStepper", "InPlaceStepper", "unsupported_reason"]


def unsupported_reason(sim) -> str | None:
    """Why the compiled step cannot run ``sim`` (None: it can)."""
    try:
        from . import placement, terrain  # noqa: F401  (kplace's compiled placement, issue 13)
    except ImportError as e:
        return f"the compiled placement is not available ({e}): the step runs on numpy"
    if sim.model == "coupled":
        # the soils in use: the terrains' and the rovers' overrides (sim._soil_batch is the
        # table of sim.soils: the terrains' soils, then one slot per rover)
        nt = len(sim.world.soils)
        used = sim._soil_batch.law == "wong_reece"
        used[nt:] &= sim._override
        stress = sorted({sim.soils[i].name for i in np.flatnonzero(used)})
        if stress:
            return (
                f"model='coupled' with stress-law soils {stress} runs on numpy: the compiled "
                "coupled evaluation covers the first-order law only"
            )
    return None


def _bool_view(a: np.ndarray) -> np.ndarray:
    return a.view(np.bool_)


class CompiledStepper:
    """Packed records of a :class:`..stepper.RoverSim` and its compiled step."""

    def __init__(self, sim):
        from .terrain import CompiledTerrain

        reason = unsupported_reason(sim)
        if reason is not None:
            raise ValueError(reason)
        from .coupled import CTX_DTYPE, ITER_DTYPE

        self.sim = sim
        self.terrain = CompiledTerrain.from_sim(sim)
        T = self._threads = max(int(nb.config.NUMBA_NUM_THREADS), 1)  # scratch: one per thread
        self._scratch = (np.zeros(T, EVAL_DTYPE), np.zeros(T, CTX_DTYPE), np.zeros((T, 4), ITER_DTYPE))
        self._params = None
        self._pending: list[np.ndarray] = []  # rows changed since the last pack (invalidate)
        self._cache = None  # (the Placement handed to sim._place_cache, its records)
        self._active_all = np.ones(sim.n, dtype=bool)  # every row steps (RoverSim.step)

    def params(self):
        """(rovers, options, soils, placement work, placement scratch), packed if stale (the
        rows changed since the last call re-packed in place, :meth:`invalidate`)."""
        if self._params is None:
            return self._pack()
        if self._pending:
            self._repack_rows()
        return self._params

    def invalidate(self, rows=None) -> None:
        """After set_soils, set_gravity or set_terrain_index: re-pack the rovers, options and
        soils at the next step (``rows`` None), or only the records of rows ``rows`` (their
        rover records and override soils), in place, at the next :meth:`params`: an env's
        partial reset costs O(rows), not O(N), and its three calls (terrain, soil, gravity)
        one re-pack. In place keeps the packed arrays the objects that the bound step calls
        hold; the result is the full pack's, field for field (tests/test_kernel_repack.py)."""
        if rows is None or self._params is None:
            self._params = None
            self._pending = []
            return
        self._pending.append(np.asarray(rows, dtype=np.int64).ravel())

    def _repack_rows(self) -> None:
        rows = np.unique(np.concatenate(self._pending))
        self._pending = []
        if rows.size == 0:
            return
        sim = self.sim
        rovers, _, soils = self._params[:3]
        nt = len(sim.world.soils)
        rovers[rows] = pack_rovers(sim, rows)
        soils[nt + rows] = pack_soil_table(sim._soil_batch, nt + rows)

    def _pack(self):
        from .placement import placement_scratch

        sim = self.sim
        opts = pack_options(sim).reshape(1)
        self._pending = []
        self._params = (
            pack_rovers(sim),
            opts,
            pack_soil_table(sim._soil_batch),
            np.zeros(self._threads, PLACEMENT_DTYPE),  # scratch per thread (~130 kB each), not per row
            placement_scratch(self._threads),
        )
        return self._params

    def step(self, state, om: np.ndarray, dt: float):
        from ..stepper import Placement, RoverState, StepInfo
        from .step import PARALLEL_MIN_ROWS, step_batch, step_serial

        sim = self.sim
        N = sim.n
        rovers, opts, soils, pl_work, pscr = self.params()
        if len(state.time) != N or np.shape(state.pose) != (N, 3):
            raise ValueError(
                f"state must hold N = {N} rovers (pose (N, 3), time (N,)), got pose {np.shape(state.pose)}"
            )
        st = state_records(state, sim)
        coupled = sim.model == "coupled"
        # the placement the last step left (numpy's _cached_place, decided per row)
        c = sim._place_cache
        if c is not None and self._cache is not None and self._cache[0] is c[1]:
            pl_cache = self._cache[1]
            cache_ok = np.all(c[0] == st["pose"], axis=-1)
            if coupled:
                cache_ok &= np.all(c[2] == st["dig_in"], axis=-1)
        else:
            pl_cache = None
            cache_ok = np.zeros(N, dtype=bool)
        out = np.zeros(N, STATE_DTYPE)
        ev = np.zeros(N, EVAL_DTYPE)
        pl_new = np.zeros(N, PLACEMENT_DTYPE)
        if pl_cache is None:
            pl_cache = pl_new  # (read by no row: cache_ok is False everywhere)
        substeps = np.zeros(N, dtype=np.int64)
        newton = np.zeros(N, dtype=np.int64)
        immob = np.zeros(N, dtype=np.bool_)
        om = np.ascontiguousarray(om, dtype=float)
        run = step_batch if (N >= PARALLEL_MIN_ROWS and nb.get_num_threads() > 1) else step_serial
        run(
            self.terrain,
            rovers,
            opts,
            soils,
            st,
            om,
            self._active_all,
            float(dt),
            cache_ok,
            pl_cache,
            out,
            ev,
            pl_new,
            pl_work,
            pscr,
            substeps,
            newton,
            immob,
            *self._scratch,
        )
        sim._edge_speed[:] = out["edge_speed"]
        if coupled:  # the warm start the numpy stepper would have left
            sim._warm_q[:] = out["warm_q"]
            sim._warm_ok[:] = out["warm_ok"]
            sim._warm_cmd[:] = out["warm_cmd"]
            sim._warm_mlim[:] = out["warm_mlim"].view(np.bool_)
        dig = out["dig_in"].copy() if coupled else None
        new = RoverState(pose=out["pose"].copy(), time=out["time"].copy(), dig_in=dig)
        kw = {name: pl_new[name] for name in PLACEMENT_DTYPE.names}
        kw["in_reach"] = _bool_view(kw["in_reach"])
        placement = Placement(**kw)
        sim._place_cache = (new.pose.copy(), placement, None if dig is None else dig.copy())
        self._cache = (placement, pl_new)
        loaded = _bool_view(ev["loaded"])
        forces = ev["forces"]
        info = StepInfo(
            Fn=forces[..., 0],
            Ft=forces[..., 1],
            Fl=forces[..., 2],
            slip=ev["slip"],
            lateral_slip=ev["lateral_slip"],
            sinkage=ev["sinkage"],
            R_r=ev["R_r"],
            R_b=ev["R_b"],
            saturated=_bool_view(ev["saturated"]),
            loaded=loaded,
            hub_velocity=ev["hub_velocity"],
            twist=ev["twist"],
            n_loaded=loaded.sum(axis=-1),
            stable=ev["stable"],
            immobilised=immob,
            traction_limited=ev["traction_limited"],
            substeps=substeps,
            placement=placement,
            torque=ev["torque"],
            wheel_rate=ev["wheel_rate"],
            motor_power=ev["power"],
            motor_limited=_bool_view(ev["motor_limited"]),
            newton_iterations=newton,
            dig_in_capped=_bool_view(ev["dig_in_capped"]),
        )
        return new, info


class InPlaceStepper:
    """The compiled step on persistent per-row records, stepped in place: the envs' hot path.

    :meth:`CompiledStepper.step` returns a fresh ``RoverState`` and ``StepInfo`` per call (the
    ``RoverSim.step`` contract: what it returns is never written again), which costs about ten
    allocations of structured arrays (~10 us each) and as many views per step. This class keeps
    one set of records for the life of its owner (``states`` STATE_DTYPE, the placement
    ``pl`` PLACEMENT_DTYPE, the last evaluation ``ev`` EVAL_DTYPE, all (N,)) and steps them in
    place with the same compiled :func:`.step.step_serial` / :func:`.step.step_batch` (a row
    reads its input before writing its output), so a step allocates nothing. The views below
    (``pose``, ``Fn``, ``twist``, ...) are fixed arrays over those records: they always hold the
    current values, and are overwritten by the next step.

    The state, the coupled model's warm start and the edge rule's memory live in ``states``,
    not in the sim's own arrays (``sim._warm_*``, ``sim._edge_speed``); :meth:`sync_sim` writes
    them back when the owner leaves this path (a later ``sim.step`` on numpy then continues
    exactly). ``placement_records``: (N,) PLACEMENT_DTYPE records to step in (the owner's own,
    e.g. the env's episode placement); the rows must be placed again (``cache_ok`` False) until
    :meth:`evaluate` or :meth:`step` has run on them.
    """

    def __init__(self, compiled: CompiledStepper, state, placement_records: np.ndarray):
        sim = compiled.sim
        N = sim.n
        if placement_records.dtype != PLACEMENT_DTYPE or placement_records.shape != (N,):
            raise ValueError(f"placement_records must be ({N},) PLACEMENT_DTYPE records")
        self.compiled = compiled
        self.coupled = sim.model == "coupled"
        self.states = state_records(state, sim)
        self.pl = placement_records
        self.cache_ok = np.zeros(N, dtype=bool)
        self.ev = np.zeros(N, EVAL_DTYPE)
        self.substeps = np.zeros(N, dtype=np.int64)
        self.newton = np.zeros(N, dtype=np.int64)
        self.immobilised = np.zeros(N, dtype=np.bool_)
        self.all_rows = np.ones(N, dtype=bool)
        self._calls: dict[bool, BoundCall] = {}  # the step's compiled call, serial / threaded
        # the last all-rows call: (params, om, dt, parallel, entry point, arguments), repeated as
        # it is while the caller steps every row with the same rate buffer (the envs' cores)
        self._repeat = None
        st, ev = self.states, self.ev
        self.pose, self.time, self.dig_in = st["pose"], st["time"], st["dig_in"]
        forces = ev["forces"]
        self.Fn, self.Ft, self.Fl = forces[..., 0], forces[..., 1], forces[..., 2]
        self.forces, self.twist = forces, ev["twist"]
        self.torque, self.motor_power = ev["torque"], ev["power"]
        self.slip, self.lateral_slip, self.sinkage = ev["slip"], ev["lateral_slip"], ev["sinkage"]
        self.loaded = _bool_view(ev["loaded"])
        self.dig_in_capped = _bool_view(ev["dig_in_capped"])

    def state(self):
        """The current :class:`..stepper.RoverState` (copies)."""
        from ..stepper import RoverState

        return RoverState(self.pose.copy(), self.time.copy(), self.dig_in.copy() if self.coupled else None)

    def set_rows(self, rows, pose, time, dig_in=None) -> None:
        """Rows ``rows`` start over at ``pose`` (M, 3), ``time`` (M,) and ``dig_in`` (M, 6) m
        (None: 0), their memory cleared as ``RoverSim.forget`` clears it (no warm start, no edge
        speed); their placement is recomputed at the next evaluation or step."""
        st = self.states
        st["warm_ok"][rows] = False
        st["edge_speed"][rows] = 0.0
        self.pose[rows] = pose
        self.time[rows] = time
        self.dig_in[rows] = 0.0 if dig_in is None or not self.coupled else dig_in
        self.cache_ok[rows] = False

    def saved(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Copies of the records a new stepper needs to continue exactly as this one (the
        state with its warm start and edge memory, which rows' placements are current, the last
        evaluation); :meth:`restore` takes them. The placement records are the owner's."""
        return self.states.copy(), self.cache_ok.copy(), self.ev.copy()

    def restore(self, saved) -> None:
        """Refill the records from :meth:`saved` (same N)."""
        states, cache_ok, ev = saved
        np.copyto(self.states, states)
        np.copyto(self.cache_ok, cache_ok)
        np.copyto(self.ev, ev)

    def sync_sim(self) -> None:
        """Write the warm start and the edge memory back into the sim (and drop its placement
        cache), for a caller that steps on with ``RoverSim.step`` from :meth:`state`."""
        sim, st = self.compiled.sim, self.states
        sim._edge_speed[:] = st["edge_speed"]
        sim._warm_q[:] = st["warm_q"]
        sim._warm_ok[:] = st["warm_ok"]
        sim._warm_cmd[:] = st["warm_cmd"]
        sim._warm_mlim[:] = st["warm_mlim"].view(np.bool_)
        sim._place_cache = None

    def step(self, om: np.ndarray, dt: float, active: np.ndarray | None = None) -> None:
        """Advance the ``active`` rows (default all) by ``dt`` [s] at ``om`` (N, 6) rad/s, in place."""
        from .step import PARALLEL_MIN_ROWS, step_batch, step_serial

        c = self.compiled
        packed = c.params()
        N = len(self.cache_ok)
        parallel = N >= PARALLEL_MIN_ROWS and nb.get_num_threads() > 1
        rep = self._repeat
        if active is None and rep is not None:
            p0, om0, dt0, par0, entry, args = rep
            if p0 is packed and om0 is om and dt0 == dt and par0 == parallel:
                entry(*args)  # the very objects of the call that resolved it: nothing to check
                self.cache_ok[:] = True
                return
        rovers, opts, soils, pl_work, pscr = packed
        st, pl = self.states, self.pl
        args = (
            c.terrain, rovers, opts, soils, st, om, self.all_rows if active is None else active, float(dt),
            self.cache_ok, pl, st, self.ev, pl, pl_work, pscr, self.substeps, self.newton, self.immobilised,
            *c._scratch,
        )  # fmt: skip
        call = self._calls.get(parallel)
        if call is None:  # the first call resolves the overload (BoundCall: no per-call dispatch after)
            kernel = step_batch if parallel else step_serial
            call = self._calls[parallel] = BoundCall(kernel, args, check=(5, 6))
        else:
            call(*args)
        if active is None:
            if om.dtype == np.float64 and om.ndim == 2 and om.flags.c_contiguous and om.flags.writeable:
                self._repeat = (packed, om, float(dt), parallel, call.entry_for(args), args)
            self.cache_ok[:] = True
        else:
            self.cache_ok[active] = True

    def evaluate(self, rows: np.ndarray, om: np.ndarray) -> None:
        """Place and evaluate rows ``rows`` at ``om`` (len(rows), 6) rad/s without moving
        (``RoverSim.evaluate``): results in ``pl[rows]`` and ``ev[rows]``."""
        from .step import evaluate_rows

        c = self.compiled
        rovers, opts, soils, _, pscr = c.params()
        evaluate_rows(
            c.terrain, rovers, opts, soils, self.states, rows, om, self.pl, self.ev, self.cache_ok, pscr,
            *c._scratch,
        )  # fmt: skip
