"""The info dict of one row of the core, at a reset or after a step (docs/envs.md, Info)."""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np

from ..physics.stepper import SINKAGE_VALIDITY
from .config import REWARD_TERMS
from .rewards import REASONS

__all__ = ["row_info", "sinkage_validity"]


def row_info(core, r, clipped, step=None, j=0) -> dict[str, Any]:
    """The info dict of row ``r`` of a :class:`~.core.RoverSlipCore` (docs/envs.md, Info);
    ``step``: the step's per-row arrays, ``j`` the row's index in them (None at a reset: zero
    terms, no flags)."""
    ep, e = core._ep, {} if step is None else {k: v[j] for k, v in step.items() if k != "terms"}
    terms = {k: 0.0 if step is None else float(step["terms"][k][j]) for k in REWARD_TERMS}
    return {
        "reward_terms": terms,
        "is_success": bool(e.get("success", False)),
        "blocked": bool(e.get("blocked", False)),
        "tipped": bool(e.get("tipped", False)),
        "out_of_map": bool(e.get("out", False)),
        "termination": REASONS[e.get("termination", 0)],
        "distance_to_goal": float(np.linalg.norm(ep.current_waypoint(r) - core.state.pose[r, :2])),
        "waypoint": int(ep.waypoint[r]),
        "progress": float(e.get("progress", 0.0)),
        "energy": float(e.get("energy", 0.0)),
        "mean_slip": float(e.get("mean_slip", 0.0)),
        "max_sinkage": float(np.max(np.where(ep.loaded[r], ep.sinkage[r], 0.0))),
        "stall_time": float(ep.stall[r]),
        "pose": core.state.pose[r].copy(),
        "sim_time": float(core.state.time[r]),
        "soil": str(ep.soil_names[r]),
        "terrain": core.terrains[int(core.sim.terrain_index[r])].name,
        "g": float(core.sim.g[r]),
        "obs_clipped": bool(clipped),
        "action_clipped": int(core.action_clipped[r]) if step is not None else 0,
        "wheel_invalid": sinkage_validity(core, r),
    }


def sinkage_validity(core, r) -> np.ndarray:
    """(6,) bool, loaded wheels sunk beyond the contact model's validity (warned once per
    episode and row)."""
    ep = core._ep
    invalid = ep.loaded[r] & (ep.sinkage[r] > SINKAGE_VALIDITY * core.R)
    if invalid.any() and not ep.validity_warned[r]:
        ep.validity_warned[r] = True
        z = float(np.max(ep.sinkage[r]))
        warnings.warn(
            f"{core.rover.name} on {ep.soil_names[r]}: wheel sinkage {z:.3g} m "
            f"= {z / core.R:.2f} R exceeds {SINKAGE_VALIDITY:g} R, the limit of "
            "the contact model's validity (info['wheel_invalid']); results of this episode are "
            "outside the model (warned once per episode)",
            RuntimeWarning,
            stacklevel=4,  # the core's step_rows / reset_rows
        )
    return invalid
