"""Reward terms and episode ends, as plain functions on per-row numpy arrays.

Written in the style of Gymnasium's MuJoCo v5 envs (``reward = sum of named terms``, each
term in ``info["reward_terms"]``). Each rule is defined once, as a per-row function compiled
by numba (``*_row``: floats and small arrays in, floats out or written into a preallocated
row; no Python objects inside), which the env's compiled step (:mod:`.step_kernel`) and a
compiled stepper can call; the batched functions below (on (N,) numpy arrays) loop over rows
calling them, and the dict forms (:func:`reward_terms`, :func:`weigh`) are built outside
from the (N, 5) array, in the order of :data:`TERM_NAMES`. ``f.py_func`` is the plain
Python version of a compiled ``f`` (the tests check that both agree).

Reward (each raw term below times its weight from ``[reward]``, ``configs/envs/*.toml``):

* ``progress`` [m]: the task's progress of the step (:meth:`~.tasks.Task.progress`);
* ``energy`` [m]: minus the motor work of the step over the weight, ``-E / (M g)`` ("equivalent
  lift"); ``E = sum |tau_i omega_i| dt`` at the actual wheel rates, no regeneration. For
  EDRES the axle torque is ``R F_t^s`` (the raw traction), so ``E = sum |F_t^s R omega| dt``;
* ``slip`` [s or m]: minus the mean |slip| of the loaded wheels times the step's exposure;
* ``sinkage`` [s or m]: minus the mean sinkage of the loaded wheels over R times the exposure.

The exposure (:func:`penalty_exposure_row`) is set by ``penalty_basis``: ``"time"`` (the -v0
ids, 0.1.0): ``dt`` [s], so the two penalties also act as a time penalty (a rover standing
still pays its last step's slip every second); ``"travel"`` (the -v1 ids): the wheel rim
travel ``R mean_i |omega_i| dt`` [m], so the slip term is the wheel travel lost to slip and a
rover pays per metre its wheels turn, not per second it exists.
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

import numba as nb
import numpy as np

from .config import PENALTY_BASES, REWARD_TERMS

__all__ = [
    "REASONS",
    "TERM_NAMES",
    "TIME_LIMIT",
    "blocked",
    "blocked_row",
    "end_reason",
    "loaded_means",
    "loaded_means_row",
    "motor_energy",
    "motor_energy_row",
    "PENALTY_BASIS_CODES",
    "penalty_exposure_row",
    "reward_terms",
    "reward_terms_array",
    "reward_terms_row",
    "stall_time",
    "stall_time_row",
    "termination",
    "termination_row",
    "tipped",
    "tipped_row",
    "weigh",
    "weigh_row",
]

#: termination reason codes -> names (code 0: not terminated)
REASONS = ("", "success", "tipped", "out_of_map", "blocked")
#: how :func:`end_reason` names a truncation
TIME_LIMIT = "time_limit"
#: the columns of :func:`reward_terms_array` (and of ``weights`` in :func:`weigh_row`)
TERM_NAMES = ("progress", "energy", "slip", "sinkage", "terminal")
if TERM_NAMES != REWARD_TERMS:  # pragma: no cover - a guard for whoever edits one of them
    raise RuntimeError(f"rewards.TERM_NAMES {TERM_NAMES} != config.REWARD_TERMS {REWARD_TERMS}")
N_TERMS = len(TERM_NAMES)


# --- per-row rules (compiled; the one definition of each) -----------------------------------


@nb.njit(cache=True)
def motor_energy_row(motor_power, dt):
    """J: the work the motors deliver in ``dt`` [s], ``sum |power| dt`` (no regeneration),
    from one row's (6,) ``motor_power`` [W]."""
    s = 0.0
    for w in range(motor_power.shape[0]):
        s += abs(motor_power[w])
    return s * dt


@nb.njit(cache=True)
def loaded_means_row(slip, sinkage, loaded):
    """(mean |slip| [-], mean sinkage [m]) over the loaded wheels of one row (0 with none)."""
    n = 0
    a = 0.0
    z = 0.0
    for w in range(slip.shape[0]):
        if loaded[w]:
            n += 1
            a += abs(slip[w])
            z += sinkage[w]
    n = max(n, 1)
    return a / n, z / n


#: ``penalty_basis`` -> the code :func:`penalty_exposure_row` takes
PENALTY_BASIS_CODES = {b: i for i, b in enumerate(PENALTY_BASES)}  # "time": 0, "travel": 1


@nb.njit(cache=True)
def penalty_exposure_row(basis, dt, radius, wheel_rates):
    """What one step's slip and sinkage penalties are charged per (module docstring): with
    ``basis`` 0 (``"time"``) ``dt`` [s]; with 1 (``"travel"``) the wheel rim travel
    ``radius x mean |wheel_rates| x dt`` [m] (``wheel_rates`` (6,) rad/s, the commanded rates)."""
    if basis == 0:
        return dt
    s = 0.0
    for w in range(wheel_rates.shape[0]):
        s += abs(wheel_rates[w])
    return radius * (s / wheel_rates.shape[0]) * dt


@nb.njit(cache=True)
def reward_terms_row(progress, energy, weight, mean_slip, mean_sinkage, radius, dt, success, failure, out):
    """The raw (unweighted) reward terms of one row, written into ``out`` (5,) in the order
    of :data:`TERM_NAMES`: see the module docstring. ``progress`` m, ``energy`` J, ``weight``
    N, ``mean_slip`` -, ``mean_sinkage`` m, ``radius`` m (wheel), ``dt`` the step's penalty
    exposure (:func:`penalty_exposure_row`: s, or m of wheel travel), ``success``/``failure``
    bool."""
    out[0] = progress
    out[1] = -energy / weight
    out[2] = -mean_slip * dt
    out[3] = -mean_sinkage / radius * dt
    out[4] = (1.0 if success else 0.0) - (1.0 if failure else 0.0)


@nb.njit(cache=True)
def weigh_row(raw, weights, out):
    """The reward of one row: each raw term ``raw`` (5,) times its weight ``weights`` (5,),
    written into ``out`` (5,), and their sum (added in the order of :data:`TERM_NAMES`)."""
    reward = 0.0
    for k in range(raw.shape[0]):
        out[k] = weights[k] * raw[k]
        reward += out[k]
    return reward


@nb.njit(cache=True)
def stall_time_row(stall, immobilised, dt):
    """The stall timer [s] after a step of ``dt`` [s]: grows while immobilised, else 0."""
    return stall + dt if immobilised else 0.0


@nb.njit(cache=True)
def tipped_row(roll, pitch, in_reach, max_roll, max_pitch):
    """A tip-over: |roll| > ``max_roll`` or |pitch| > ``max_pitch`` [rad], or fewer than 3
    wheels within reach of the ground (``in_reach`` (6,) bool). (With >= 3 wheels in reach
    and no static equilibrium the rover stalls, which the immobilisation rule catches.)"""
    n = 0
    for w in range(in_reach.shape[0]):
        if in_reach[w]:
            n += 1
    return abs(roll) > max_roll or abs(pitch) > max_pitch or n < 3


@nb.njit(cache=True)
def blocked_row(stall, immobilised_time):
    """Immobilised for ``immobilised_time`` [s] (stall timer ``stall`` [s])."""
    return stall >= immobilised_time - 1e-9


@nb.njit(cache=True)
def termination_row(success, tipped, out, blocked, steps, time_limit):
    """(terminated, truncated, reason code) of one row, the code indexing :data:`REASONS`:
    the first raised flag in that order (0 when not terminated, truncated or not).
    ``time_limit``: steps (int; 0: no step limit of the env's own)."""
    terminated = success or tipped or out or blocked
    truncated = time_limit > 0 and steps >= time_limit
    if success:
        reason = 1
    elif tipped:
        reason = 2
    elif out:
        reason = 3
    elif blocked:
        reason = 4
    else:
        reason = 0
    return terminated, truncated, reason


# --- batched forms (N,) arrays, looping over the rows -------------------------------------


@nb.njit(cache=True)
def _motor_energy(motor_power, dt):
    out = np.empty(motor_power.shape[0])
    for i in range(out.shape[0]):
        out[i] = motor_energy_row(motor_power[i], dt)
    return out


def motor_energy(motor_power, dt):
    """(N,) J: the work the motors deliver in ``dt`` [s], ``sum |power| dt`` (no regeneration),
    from the stepper's (N, 6) ``motor_power`` [W]."""
    return _motor_energy(np.ascontiguousarray(motor_power, dtype=float), float(dt))


@nb.njit(cache=True)
def _loaded_means(slip, sinkage, loaded):
    n = slip.shape[0]
    ms, mz = np.empty(n), np.empty(n)
    for i in range(n):
        ms[i], mz[i] = loaded_means_row(slip[i], sinkage[i], loaded[i])
    return ms, mz


def loaded_means(slip, sinkage, loaded):
    """(mean |slip| [-], mean sinkage [m]) over the loaded wheels of each row (0 with none)."""
    return _loaded_means(np.asarray(slip, float), np.asarray(sinkage, float), np.asarray(loaded, bool))


@nb.njit(cache=True)
def _reward_terms(progress, energy, weight, mean_slip, mean_sinkage, radius, dt, success, failure):
    out = np.empty((progress.shape[0], N_TERMS))
    for i in range(progress.shape[0]):
        reward_terms_row(
            progress[i], energy[i], weight[i], mean_slip[i], mean_sinkage[i], radius, dt, success[i],
            failure[i], out[i],
        )
    return out


def reward_terms_array(progress, energy, weight, mean_slip, mean_sinkage, radius, dt, success, failure):
    """(N, 5) raw reward terms, columns :data:`TERM_NAMES` (arguments of :func:`reward_terms`)."""
    n = np.shape(progress)[0]

    def f(x, dtype=float):
        return np.broadcast_to(np.asarray(x, dtype), (n,))

    return _reward_terms(
        f(progress), f(energy), f(weight), f(mean_slip), f(mean_sinkage), float(radius), float(dt),
        f(success, bool), f(failure, bool),
    )


def reward_terms(progress, energy, weight, mean_slip, mean_sinkage, radius, dt, success, failure):
    """The raw (unweighted) reward terms of one step, each (N,): see the module docstring.

    ``progress`` m, ``energy`` J, ``weight`` N, ``mean_slip`` -, ``mean_sinkage`` m,
    ``radius`` m (wheel), ``dt`` s, ``success``/``failure`` bool. A dict by term name (the
    columns of :func:`reward_terms_array`).
    """
    raw = reward_terms_array(progress, energy, weight, mean_slip, mean_sinkage, radius, dt, success, failure)
    return {k: raw[:, i] for i, k in enumerate(TERM_NAMES)}


@nb.njit(cache=True)
def _weigh(raw, weights):
    out = np.empty_like(raw)
    reward = np.empty(raw.shape[0])
    for i in range(raw.shape[0]):
        reward[i] = weigh_row(raw[i], weights, out[i])
    return reward, out


def weigh(raw: Mapping[str, np.ndarray], weights: Mapping[str, float]):
    """(reward, weighted terms): each term times its weight; the reward is their sum, added in
    the order of ``REWARD_TERMS``."""
    cols = np.stack([np.asarray(raw[k], float) for k in TERM_NAMES], -1)
    reward, terms = _weigh(np.atleast_2d(cols), np.array([float(weights[k]) for k in TERM_NAMES]))
    shape = np.shape(raw["progress"])
    return reward.reshape(shape), {k: terms[:, i].reshape(shape) for i, k in enumerate(TERM_NAMES)}


def stall_time(stall, immobilised, dt):
    """The stall timers [s] after a step of ``dt`` [s]: grow while immobilised, else 0."""
    pairs = zip(stall, immobilised, strict=True)
    return np.array([stall_time_row(float(s), bool(m), float(dt)) for s, m in pairs], dtype=float)


def tipped(roll, pitch, in_reach, max_roll, max_pitch):
    """(N,) bool, a tip-over per row (:func:`tipped_row`); ``in_reach`` (N, 6) bool."""
    in_reach = np.asarray(in_reach, bool)
    return np.array(
        [tipped_row(float(a), float(b), in_reach[i], float(max_roll), float(max_pitch))
         for i, (a, b) in enumerate(zip(roll, pitch, strict=True))],
        dtype=bool,
    )


def blocked(stall, immobilised_time):
    """(N,) bool: immobilised for ``immobilised_time`` [s] (stall timers ``stall`` [s])."""
    return np.array([blocked_row(float(s), float(immobilised_time)) for s in stall], dtype=bool)


def termination(success, tipped, out, blocked, steps, time_limit):
    """(terminated, truncated, reason code) per row, reason codes indexing :data:`REASONS`.

    ``success``/``tipped``/``out``/``blocked`` (N,) bool; ``steps`` (N,) int against
    ``time_limit`` (int, or None: no step limit of the env's own). A step can raise several
    flags; the reason is the first in the order of :data:`REASONS` (0 when not terminated,
    truncated or not).
    """
    lim = int(time_limit or 0)
    rows = [
        termination_row(bool(a), bool(b), bool(c), bool(d), int(s), lim)
        for a, b, c, d, s in zip(success, tipped, out, blocked, steps, strict=True)
    ]
    n = len(rows)
    term = np.array([r[0] for r in rows], dtype=bool).reshape(n)
    trunc = np.array([r[1] for r in rows], dtype=bool).reshape(n)
    return term, trunc, np.array([r[2] for r in rows], dtype=np.int64).reshape(n)


def end_reason(info: Mapping, truncated: bool) -> str:
    """How an episode ended: ``info["termination"]`` (a termination), else ``"time_limit"``
    when the step was ``truncated`` (by the env's step limit or Gymnasium's TimeLimit wrapper),
    else ``""`` (not ended)."""
    return info["termination"] or (TIME_LIMIT if truncated else "")
