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
(``model="coupled"``; its per-row evaluation, kernel/coupled.py, is not merged yet). The
EDRES chain reads only the first-order fields of a soil whatever its ``law`` (as the numpy
reference does), so Wong-Reece soils need no fallback there.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from .layout import (
    EVAL_DTYPE,
    PLACEMENT_DTYPE,
    STATE_DTYPE,
    pack_options,
    pack_rovers,
    pack_soils,
    state_records,
)

__all__ = ["CompiledStepper", "unsupported_reason"]


def unsupported_reason(sim) -> str | None:
    """Why the compiled step cannot run ``sim`` (None: it can)."""
    try:
        from . import placement, terrain  # noqa: F401  (kplace's compiled placement, issue 13)
    except ImportError as e:
        return f"the compiled placement is not available ({e}): the step runs on numpy"
    if sim.model == "coupled":
        return (
            "model='coupled' runs on numpy: the coupled model's compiled evaluation "
            "(kernel/coupled.py, issue 13) is not merged yet"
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
        self.sim = sim
        self.terrain = CompiledTerrain.from_sim(sim)
        self._params = None
        self._cache = None  # (the Placement handed to sim._place_cache, its records)

    def invalidate(self) -> None:
        """Re-pack the rovers, options and soils at the next step (after set_soils,
        set_gravity, set_terrain_index)."""
        self._params = None

    def _pack(self):
        from .placement import placement_scratch

        sim = self.sim
        opts = pack_options(sim).reshape(1)
        N = sim.n
        self._params = (
            pack_rovers(sim),
            opts,
            pack_soils(sim.soils),
            np.zeros(N, PLACEMENT_DTYPE),
            placement_scratch(N),
        )
        return self._params

    def step(self, state, om: np.ndarray, dt: float):
        from ..stepper import Placement, RoverState, StepInfo
        from .step import PARALLEL_MIN_ROWS, step_batch, step_serial

        sim = self.sim
        N = sim.n
        rovers, opts, soils, pl_work, pscr = self._params if self._params is not None else self._pack()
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
            pl_cache = pl_work
            cache_ok = np.zeros(N, dtype=bool)
        out = np.zeros(N, STATE_DTYPE)
        ev = np.zeros(N, EVAL_DTYPE)
        pl_new = np.zeros(N, PLACEMENT_DTYPE)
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
        )
        sim._edge_speed[:] = out["edge_speed"]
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
