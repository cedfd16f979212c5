"""The info of the core's rows at a reset or after a step (docs/envs.md, Info).

Built outside the compiled step from its per-row results (:data:`~.step_kernel.RESULT_DTYPE`)
and the episode arrays, as arrays with one entry per row and key (:func:`info_arrays`): the
vector env hands them over as they are (each key with its ``_key`` mask, the layout of
gymnasium's ``VectorEnv._add_info``, so the infos equal ``SyncVectorEnv``'s key for key,
dtype for dtype), the single env converts its one row to Python scalars (:func:`row_dict`).
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np

from ..physics.stepper import SINKAGE_VALIDITY
from .rewards import REASONS, TERM_NAMES
from .step_kernel import RESULT_DTYPE, info_values_rows

__all__ = [
    "INFO_KEYS",
    "OutsideModelWarning",
    "LEAN_INFO_KEYS",
    "info_arrays",
    "lean_info_arrays",
    "lean_row_dict",
    "reset_results",
    "row_dict",
    "sinkage_validity",
    "vector_info",
]

class OutsideModelWarning(RuntimeWarning):
    """A wheel of this episode left the contact model's range of validity (``info["wheel_invalid"]``):
    sunk beyond ``SINKAGE_VALIDITY`` R, or (``-v1``) with a dig-in target capped. Warned once per
    episode and row. Its own class so that a run with warnings as errors (``-W error``, a CI's
    ``check_env``) can let it through by name:
    ``-W ignore::rover_slip_env.envs.OutsideModelWarning``, or
    ``warnings.simplefilter("ignore", OutsideModelWarning)``."""


#: the keys of every info, in order (docs/envs.md, Info); ``reward_terms`` is a dict by term
INFO_KEYS = (
    "reward_terms",
    "is_success",
    "blocked",
    "tipped",
    "out_of_map",
    "termination",
    "distance_to_goal",
    "waypoint",
    "progress",
    "energy",
    "mean_slip",
    "max_sinkage",
    "stall_time",
    "pose",
    "sim_time",
    "soil",
    "terrain",
    "g",
    "obs_clipped",
    "action_clipped",
    "wheel_invalid",
)
#: the keys of the lean info (``info="lean"``): the same values as the full info's
LEAN_INFO_KEYS = ("is_success", "termination")
_REASONS = np.array(REASONS, dtype=object)


def reset_results(core, rows) -> np.ndarray:
    """The per-row results of a reset (no reward, no flags; the info values of the start)."""
    res = np.zeros(len(rows), RESULT_DTYPE)
    ep = core._ep
    goal = np.empty((len(rows), 2))
    info_values_rows(
        np.asarray(rows, np.int64), core.state.pose, ep.waypoints, ep.waypoint, ep.sinkage, ep.loaded,
        SINKAGE_VALIDITY * core.R, goal, res,
    )  # fmt: skip
    return res


def info_arrays(core, rows, res, clipped, stepped: bool) -> dict[str, Any]:
    """The infos of ``rows`` as arrays (len(rows), ...) by key (``reward_terms``: a dict of
    arrays by term), dtypes as gymnasium's ``_add_info`` batches the single env's values:
    float64, int64, bool, object (strings). ``res``: the rows' :data:`RESULT_DTYPE` results,
    ``clipped`` their observation clipping, ``stepped``: False at a reset (no clipped actions)."""
    ep, st = core._ep, core.state
    terms = res["terms"]
    return {
        "reward_terms": {k: terms[:, i].copy() for i, k in enumerate(TERM_NAMES)},
        "is_success": res["success"].copy(),
        "blocked": res["blocked"].copy(),
        "tipped": res["tipped"].copy(),
        "out_of_map": res["out_of_map"].copy(),
        "termination": _REASONS[res["reason"]],
        "distance_to_goal": res["distance_to_goal"].copy(),
        "waypoint": ep.waypoint[rows],
        "progress": res["progress"].copy(),
        "energy": res["energy"].copy(),
        "mean_slip": res["mean_slip"].copy(),
        "max_sinkage": res["max_sinkage"].copy(),
        "stall_time": ep.stall[rows],
        "pose": st.pose[rows],
        "sim_time": st.time[rows],
        "soil": ep.soil_names[rows],
        "terrain": core.terrain_names[core.sim.terrain_index[rows]],
        "g": core.sim.g[rows],
        "obs_clipped": np.asarray(clipped, dtype=bool).copy(),
        "action_clipped": core.action_clipped[rows] if stepped else np.zeros(len(rows), dtype=np.int64),
        "wheel_invalid": sinkage_validity(core, rows, res["wheel_invalid"].astype(bool)),
    }


_RESULT_NAMES = RESULT_DTYPE.names
# positions in a result record's ``item()`` tuple (row_dict reads it by position, not by a dict)
(_SUCCESS, _BLOCKED, _TIPPED, _OUT, _REASON, _DIST, _PROGRESS, _ENERGY, _SLIP, _SINK, _TERMS, _INVALID) = (
    _RESULT_NAMES.index(k)
    for k in (
        "success", "blocked", "tipped", "out_of_map", "reason", "distance_to_goal", "progress", "energy",
        "mean_slip", "max_sinkage", "terms", "wheel_invalid",
    )
)  # fmt: skip
_NO_INVALID = bytes(6)


def row_dict(core, r: int, res, clipped: bool, stepped: bool) -> dict[str, Any]:
    """The info dict of row ``r`` (its :data:`RESULT_DTYPE` record ``res``) with Python
    scalars (what gymnasium's ``_add_info`` batches into :func:`info_arrays`' dtypes)."""
    ep = core._ep
    v = res.item()  # one conversion to Python values (sub-arrays stay arrays)
    raw_invalid = v[_INVALID]
    invalid = raw_invalid.astype(bool)
    if raw_invalid.tobytes() != _NO_INVALID:  # (a bytes compare: cheaper than .any() on 6 values)
        invalid = sinkage_validity(core, [r], invalid[None])[0]
    pose, time = core.pose_time(r)
    return {
        "reward_terms": dict(zip(TERM_NAMES, v[_TERMS].tolist(), strict=True)),
        "is_success": v[_SUCCESS],
        "blocked": v[_BLOCKED],
        "tipped": v[_TIPPED],
        "out_of_map": v[_OUT],
        "termination": REASONS[v[_REASON]],
        "distance_to_goal": v[_DIST],
        "waypoint": int(ep.waypoint[r]),
        "progress": v[_PROGRESS],
        "energy": v[_ENERGY],
        "mean_slip": v[_SLIP],
        "max_sinkage": v[_SINK],
        "stall_time": float(ep.stall[r]),
        "pose": pose,
        "sim_time": time,
        "soil": str(ep.soil_names[r]),
        "terrain": core.terrain_names[core.sim.terrain_index[r]],
        "g": float(core.sim._g[r]),
        "obs_clipped": bool(clipped),
        "action_clipped": int(core.action_clipped[r]) if stepped else 0,
        "wheel_invalid": invalid,
    }


def lean_row_dict(core, r: int, res) -> dict[str, Any]:
    """Row ``r``'s lean info (:data:`LEAN_INFO_KEYS`; ``info="lean"``). The once-per-episode
    warning of a wheel outside the model's validity is still given."""
    raw_invalid = res["wheel_invalid"]
    if raw_invalid.tobytes() != _NO_INVALID:
        sinkage_validity(core, [r], raw_invalid.astype(bool)[None])
    return {"is_success": bool(res["success"]), "termination": REASONS[res["reason"]]}


def lean_info_arrays(core, rows, res) -> dict[str, Any]:
    """The lean infos of ``rows`` as arrays (:func:`info_arrays`' dtypes), with the warning of
    :func:`lean_row_dict`."""
    sinkage_validity(core, rows, res["wheel_invalid"].astype(bool))
    return {"is_success": res["success"].copy(), "termination": _REASONS[res["reason"]]}


def vector_info(n: int, parts) -> dict[str, Any]:
    """The vector env's info from ``parts``: (rows, :func:`info_arrays`) pairs covering all
    ``n`` sub-envs once: each key's (n, ...) array followed by its ``_key`` mask (all True:
    every sub-env reports every key), as ``VectorEnv._add_info`` lays them out."""
    whole = len(parts) == 1 and len(parts[0][0]) == n and _is_identity(parts[0][0])  # (once, not per key)

    def merge(arrays_by_part):
        first = arrays_by_part[0][1]
        if whole:
            return first
        out = np.empty((n, *first.shape[1:]), dtype=first.dtype)
        for rows, a in arrays_by_part:
            out[rows] = a
        return out

    info: dict[str, Any] = {}
    keys = parts[0][1].keys()
    true = np.ones(n, dtype=bool)  # every mask a copy of it (one array per key, as _add_info makes)
    for k in keys:
        if k == "reward_terms":
            sub: dict[str, Any] = {}
            for t in TERM_NAMES:
                sub[t] = merge([(rows, a[k][t]) for rows, a in parts])
                sub["_" + t] = true.copy()
            info[k] = sub
        else:
            info[k] = merge([(rows, a[k]) for rows, a in parts])
        info["_" + k] = true.copy()
    return info


def _is_identity(rows) -> bool:
    rows = np.asarray(rows)
    return bool(rows[0] == 0 and np.all(np.diff(rows) == 1))


def sinkage_validity(core, rows, invalid) -> np.ndarray:
    """(len(rows), 6) bool ``invalid``: loaded wheels outside the contact model's validity,
    either sunk beyond ``SINKAGE_VALIDITY`` R or (``-v1``) with a dig-in target capped
    (``StepInfo.dig_in_capped``: a braking target at ``DigInParams.brake_cap`` R, beyond the
    braking law's fitted range, or one beyond ``DigInParams.static_cap`` times the static
    sinkage where that option is set); the first such step of an episode warns (once per episode and
    row), naming which of the two it is."""
    if invalid.any():
        ep = core._ep
        for j, r in enumerate(rows):
            if invalid[j].any() and not ep.validity_warned[r]:
                ep.validity_warned[r] = True
                z = float(np.max(ep.sinkage[r]))
                if z > SINKAGE_VALIDITY * core.R:
                    what = (
                        f"wheel sinkage {z:.3g} m = {z / core.R:.2f} R exceeds {SINKAGE_VALIDITY:g} R, "
                        "the limit of the contact model's validity"
                    )
                else:
                    what = (
                        "a wheel's dig-in target is capped (StepInfo.dig_in_capped: a braking slip "
                        "beyond the braking law's fitted range, or a target beyond the static "
                        "sinkage, outside the K10 calibration)"
                    )
                warnings.warn(
                    f"{core.rover.name} on {ep.soil_names[r]}: {what} (info['wheel_invalid']); "
                    "results of this episode are outside the model (warned once per episode)",
                    OutsideModelWarning,
                    stacklevel=4,  # the env's step / reset
                )
    return invalid
