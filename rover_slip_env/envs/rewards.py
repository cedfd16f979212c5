"""Reward terms and episode ends, as plain functions on per-row numpy arrays.

Written in the style of Gymnasium's MuJoCo v5 envs (``reward = sum of named terms``, each
term in ``info["reward_terms"]``) and kept to arrays and floats (no Python objects inside),
so that a compiled kernel can later run the same code.

Reward (each raw term below times its weight from ``[reward]``, ``configs/envs/*.toml``):

* ``progress`` [m]: the task's progress of the step (:meth:`~.tasks.Task.progress`);
* ``energy`` [m]: minus the motor work of the step over the weight, ``-E / (M g)`` ("equivalent
  lift"); ``E = sum |tau_i omega_i| dt`` at the actual wheel rates, no regeneration. For
  EDRES the axle torque is ``R F_t^s`` (the raw traction), so ``E = sum |F_t^s R omega| dt``;
* ``slip`` [s]: minus the mean |slip| of the loaded wheels times dt;
* ``sinkage`` [s]: minus the mean sinkage of the loaded wheels over R times dt;
* ``terminal`` [-]: +1 on success, -1 on a failure (tipped, left the map, blocked).

Terminations (:func:`termination`), one reason per row (``info["termination"]``), checked in
this order: ``"success"`` (every waypoint reached), ``"tipped"`` (roll or pitch beyond the
limits, or fewer than 3 wheels within reach of the ground), ``"out_of_map"`` (a wheel contact
off the terrain), ``"blocked"`` (immobilised for ``immobilised_time``); ``""`` otherwise. A
time limit is a truncation (the ``truncated`` flag), not a termination reason: Gymnasium's
``TimeLimit`` applies it outside the single env, so the env cannot name it, and the vector env
(which counts steps itself) names it alike; :func:`end_reason` gives ``"time_limit"`` for it.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from .config import REWARD_TERMS

__all__ = [
    "REASONS",
    "TIME_LIMIT",
    "blocked",
    "end_reason",
    "motor_energy",
    "loaded_means",
    "reward_terms",
    "stall_time",
    "termination",
    "tipped",
    "weigh",
]

#: termination reason codes -> names (code 0: not terminated)
REASONS = ("", "success", "tipped", "out_of_map", "blocked")
#: how :func:`end_reason` names a truncation
TIME_LIMIT = "time_limit"


def motor_energy(motor_power, dt):
    """(N,) J: the work the motors deliver in ``dt`` [s], ``sum |power| dt`` (no regeneration),
    from the stepper's (N, 6) ``motor_power`` [W]."""
    return np.sum(np.abs(motor_power), axis=-1) * dt


def loaded_means(slip, sinkage, loaded):
    """(mean |slip| [-], mean sinkage [m]) over the loaded wheels of each row (0 with none)."""
    nl = np.maximum(loaded.sum(-1), 1)
    return np.sum(np.abs(slip) * loaded, -1) / nl, np.sum(sinkage * loaded, -1) / nl


def reward_terms(progress, energy, weight, mean_slip, mean_sinkage, radius, dt, success, failure):
    """The raw (unweighted) reward terms of one step, each (N,): see the module docstring.

    ``progress`` m, ``energy`` J, ``weight`` N, ``mean_slip`` -, ``mean_sinkage`` m,
    ``radius`` m (wheel), ``dt`` s, ``success``/``failure`` bool.
    """
    return {
        "progress": progress,
        "energy": -energy / weight,
        "slip": -mean_slip * dt,
        "sinkage": -mean_sinkage / radius * dt,
        "terminal": success.astype(float) - failure.astype(float),
    }


def weigh(raw: Mapping[str, np.ndarray], weights: Mapping[str, float]):
    """(reward, weighted terms): each term times its weight; the reward is their sum, added in
    the order of ``REWARD_TERMS``."""
    terms = {k: weights[k] * raw[k] for k in REWARD_TERMS}
    reward = np.zeros(np.shape(raw["progress"]))
    for k in REWARD_TERMS:
        reward = reward + terms[k]
    return reward, terms


def stall_time(stall, immobilised, dt):
    """The stall timers [s] after a step of ``dt`` [s]: grow while immobilised, else 0."""
    return np.where(immobilised, stall + dt, 0.0)


def tipped(roll, pitch, in_reach, max_roll, max_pitch):
    """(N,) bool, a tip-over: |roll| > ``max_roll`` or |pitch| > ``max_pitch`` [rad], or fewer
    than 3 wheels within reach of the ground (``in_reach`` (N, 6) bool). (With >= 3 wheels in
    reach and no static equilibrium the rover stalls, which the immobilisation rule catches.)"""
    return (np.abs(roll) > max_roll) | (np.abs(pitch) > max_pitch) | (in_reach.sum(-1) < 3)


def blocked(stall, immobilised_time):
    """(N,) bool: immobilised for ``immobilised_time`` [s] (stall timers ``stall`` [s])."""
    return stall >= immobilised_time - 1e-9


def termination(success, tipped, out, blocked, steps, time_limit):
    """(terminated, truncated, reason code) per row, reason codes indexing :data:`REASONS`.

    ``success``/``tipped``/``out``/``blocked`` (N,) bool; ``steps`` (N,) int against
    ``time_limit`` (int, or None: no step limit of the env's own). A step can raise several
    flags; the reason is the first in the order of :data:`REASONS` (0 when not terminated,
    truncated or not).
    """
    terminated = success | tipped | out | blocked
    truncated = np.zeros(len(steps), dtype=bool) if not time_limit else steps >= time_limit
    reason = np.zeros(len(steps), dtype=np.int64)
    for code, flag in ((4, blocked), (3, out), (2, tipped), (1, success)):
        reason = np.where(flag, code, reason)
    return terminated, truncated, reason


def end_reason(info: Mapping, truncated: bool) -> str:
    """How an episode ended: ``info["termination"]`` (a termination), else ``"time_limit"``
    when the step was ``truncated`` (by the env's step limit or Gymnasium's TimeLimit wrapper),
    else ``""`` (not ended)."""
    return info["termination"] or (TIME_LIMIT if truncated else "")
