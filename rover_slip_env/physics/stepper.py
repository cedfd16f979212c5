"""The EDRES locomotion loop for N rovers at once (docs/physics.md sections 1 and 4).

``RoverSim(model="coupled")`` replaces the statics / inverse wheel law / twist fit of one
evaluation by the kinematically coupled model of :mod:`.coupled` (placement, sub-steps and
integration are shared); ``model="edres"`` (default) is the chain below.

One :meth:`RoverSim.step` runs, for every rover of the batch::

    placement on the DEM -> contact_forces (statics, lift-off) -> wheel_response per wheel
    (sinkage, R_r, R_b, shear direction, slip, hub velocity) -> least-squares twist at G
    -> pose integration over dt (sub-stepped so no hub moves more than ``max_substep``)

State is plain arrays (:class:`RoverState`): the planar pose ``(x, y, yaw)`` of the body
reference point B (centroid of the hubs at ride height) and the time. Height, roll and
pitch are not state: the quasi-static rover is placed anew on the DEM at each step.
The coupled model adds each wheel's dig-in (``RoverState.dig_in``, :mod:`.sinkage_state`): the
slip-induced sinkage beyond the static sinkage of the load, relaxed per sub-step by the
exact exponential of its law; placement lowers hubs and contacts by it.

Placement (ideal passive suspension). For each wheel, in its vertical plane (the body's
heading), the hub sits at the lowest height at which the rim clears the terrain profile:
``z_hub = max_s h(p + s e) + sqrt(R^2 - s^2)`` over ``s`` in [-R, R] (sampled, then refined
by golden-section search). The contact point is the maximiser; in the wheel plane the normal
points from it to the hub (so a step edge ahead tilts it backwards), and across the wheel it
follows the terrain's lateral slope. The body attitude is the least-squares plane through the
hubs; hubs move within ``+- suspension_travel`` of that plane along body z; a wheel whose
ground lies deeper than the travel hangs (unloaded); a bump higher than the travel lifts the
body. Two passes refine the hub positions for the fitted attitude.

Frames. World z up; wheel frame rows (n, t, l): n the contact normal, t forward along the
profile, l = n x t to the left. Wheel order FL, FR, ML, MR, RL, RR. Positive wheel rates
drive forward.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields, replace
from typing import NamedTuple

import numpy as np

from ._kernels import contact_search, cross
from .coupled import MotorLimits, _Ctx, _where_rows, fit_multipliers, solve_coupled
from .edges import EDGE_KINK, EdgeStack
from .kinematics import SLIDE_SPEED
from .motion import attitude, immobilised
from .rover import Rover, RoverBatch
from .sinkage_state import DEFAULT_DIG_IN, DigInParams, dig_in_target, relax, relaxation_length
from .soil import Soil, SoilBatch
from .statics import ContactForces, solve_contact_forces
from .wheel import WheelResponse, wheel_response
from .wheel_forward import V_EPS
from .wheel_soil import saturation_force, sinkage
from .world import TerrainStack

__all__ = ["MODELS", "BACKENDS", "RoverState", "Placement", "Drive", "Evaluation", "StepInfo", "RoverSim"]

#: Rover models of :class:`RoverSim`: the paper's chain and the kinematically coupled one.
MODELS = ("edres", "coupled")
#: Implementations of :meth:`RoverSim.step`: this module (the reference) and the compiled one.
BACKENDS = ("numpy", "numba")


@dataclass(frozen=True)
class RoverState:
    """Batched rover state: plain arrays, cheap to copy, index and stack.

    ``dig_in`` (coupled model only; None for EDRES, whose sinkage is static): each wheel's
    slip-induced sinkage beyond the static sinkage of its current load [m] (:mod:`.sinkage_state`);
    the total sinkage is ``z_s(Fn) + dig_in`` (``StepInfo.sinkage``). A coupled sim given a
    state without it starts from 0 (static sinkage)."""

    pose: np.ndarray  # (N, 3): x [m], y [m], yaw [rad] of the body reference B
    time: np.ndarray  # (N,) s
    dig_in: np.ndarray | None = None  # (N, 6) m, or None (static sinkage)

    def copy(self) -> RoverState:
        dig = None if self.dig_in is None else self.dig_in.copy()
        return RoverState(self.pose.copy(), self.time.copy(), dig)

    def __getitem__(self, idx) -> RoverState:
        idx = np.atleast_1d(np.arange(len(self.time))[idx])
        dig = None if self.dig_in is None else self.dig_in[idx].copy()
        return RoverState(self.pose[idx].copy(), self.time[idx].copy(), dig)

    @staticmethod
    def concatenate(states: Sequence[RoverState]) -> RoverState:
        dig = None
        if any(s.dig_in is not None for s in states):
            dig = np.concatenate(
                [np.zeros((len(s.time), 6)) if s.dig_in is None else s.dig_in for s in states]
            )
        return RoverState(
            np.concatenate([s.pose for s in states]), np.concatenate([s.time for s in states]), dig
        )

    @staticmethod
    def where(mask, a: RoverState, b: RoverState) -> RoverState:
        """Rows of ``a`` where ``mask`` (N,) holds, else of ``b`` (a missing dig-in counts as 0)."""
        m = np.asarray(mask, dtype=bool)
        dig = None
        if a.dig_in is not None or b.dig_in is not None:
            da = np.zeros(a.pose.shape[:1] + (6,)) if a.dig_in is None else a.dig_in
            db = np.zeros(b.pose.shape[:1] + (6,)) if b.dig_in is None else b.dig_in
            dig = np.where(m[:, None], da, db)
        return RoverState(np.where(m[:, None], a.pose, b.pose), np.where(m, a.time, b.time), dig)


@dataclass(frozen=True)
class Placement:
    """The rover placed on the DEM (leading axis N)."""

    origin: np.ndarray  # (N, 3) m, body reference B in the world
    rotation: np.ndarray  # (N, 3, 3) body axes as columns (x fwd, y left, z up) in the world
    com: np.ndarray  # (N, 3) m, centre of mass G in the world
    hubs: np.ndarray  # (N, 6, 3) m
    contacts: np.ndarray  # (N, 6, 3) m
    frames: np.ndarray  # (N, 6, 3, 3) rows n, t, l
    in_reach: np.ndarray  # (N, 6) bool, wheel touches the ground within the suspension travel
    suspension: np.ndarray  # (N, 6) m, hub offset along body z from the hub plane
    soil_index: np.ndarray  # (N, 6) int, index into RoverSim.soils of the soil under each wheel
    inside: np.ndarray  # (N,) bool, every wheel's contact lies on the terrain

    @property
    def roll(self) -> np.ndarray:
        """(N,) rad, positive with the left side up (:func:`.motion.roll_row`)."""
        return attitude(self.rotation)[0]

    @property
    def pitch(self) -> np.ndarray:
        """(N,) rad, positive nose up (a rover climbing a slope theta has pitch theta;
        :func:`.motion.pitch_row`)."""
        return attitude(self.rotation)[1]


@dataclass(frozen=True)
class Drive:
    """Wheel drive of an evaluation (leading axis N)."""

    torque: np.ndarray  # (N, 6) N m, axle torque the motor delivers (positive driving forward)
    wheel_rate: np.ndarray  # (N, 6) rad/s, actual wheel rate (the command unless a motor limit binds)
    power: np.ndarray  # (N, 6) W, tau omega (negative: the soil drives the wheel)
    motor_limited: np.ndarray  # (N, 6) bool, the wheel turns slower than commanded
    newton_iterations: np.ndarray  # (N,) int, coupled model's Newton iterations (0 for EDRES)
    # the dig-in law at this evaluation (:mod:`.sinkage_state`; EDRES: 0, 0, 0, False)
    dig_in_target: np.ndarray  # (N, 6) m, e* the dig-in relaxes towards
    dig_in_speed: np.ndarray  # (N, 6) m/s, max(|R omega|, |v_hub|): how fast the rut is swept
    dig_in_length: np.ndarray  # (N, 6) m, the rut length (one contact length at the target)
    dig_in_capped: np.ndarray  # (N, 6) bool, dig-in target capped (braking, or static_cap): outside the law


class Evaluation(NamedTuple):
    """One quasi-static evaluation at a pose (:meth:`RoverSim.evaluate`). ``wheels`` is a
    :class:`~.wheel.WheelResponse` (EDRES) or a :class:`~.wheel_forward.WheelForces`
    (coupled); both have ``slip``, ``lateral_slip``, ``sinkage``, ``R_r``, ``R_b`` and
    ``saturated``."""

    placement: Placement
    contacts: ContactForces
    wheels: WheelResponse
    hub_velocity: np.ndarray  # (N, 6, 3) m/s
    twist: np.ndarray  # (N, 6): V at G [m/s], Omega [rad/s]
    traction_limited: np.ndarray  # (N,) bool: the soil cannot hold the wrench (stuck, spinning)
    drive: Drive


@dataclass(frozen=True)
class StepInfo:
    """Diagnostics of one step, evaluated at the start of its last sub-step."""

    Fn: np.ndarray  # (N, 6) N, normal contact force
    Ft: np.ndarray  # (N, 6) N, longitudinal net contact force
    Fl: np.ndarray  # (N, 6) N, lateral net contact force
    slip: np.ndarray  # (N, 6) -, longitudinal slip in [-1, 1]
    lateral_slip: np.ndarray  # (N, 6) -
    sinkage: np.ndarray  # (N, 6) m
    R_r: np.ndarray  # (N, 6) N, compaction resistance
    R_b: np.ndarray  # (N, 6) N, bulldozing resistance
    saturated: np.ndarray  # (N, 6) bool
    loaded: np.ndarray  # (N, 6) bool
    hub_velocity: np.ndarray  # (N, 6, 3) m/s, world frame
    twist: np.ndarray  # (N, 6) (V at G [m/s], Omega [rad/s]), world frame
    n_loaded: np.ndarray  # (N,) int
    stable: np.ndarray  # (N,) bool, >= 3 loaded wheels and static equilibrium reached
    immobilised: np.ndarray  # (N,) bool, wheels turn but the rover makes (almost) no progress
    traction_limited: np.ndarray  # (N,) bool, the soil cannot hold the rover's wrench
    substeps: np.ndarray  # (N,) int
    placement: Placement  # at the new pose
    torque: np.ndarray  # (N, 6) N m, axle torque of each wheel (EDRES: R F_t^s, the raw traction)
    wheel_rate: np.ndarray  # (N, 6) rad/s, actual wheel rates (coupled: slower where a motor limit binds)
    motor_power: np.ndarray  # (N, 6) W, torque x wheel_rate (the motor's mechanical power)
    motor_limited: np.ndarray  # (N, 6) bool
    newton_iterations: np.ndarray  # (N,) int, summed over the step's sub-steps (0 for EDRES)
    dig_in_capped: np.ndarray  # (N, 6) bool, dig-in target capped (braking, or static_cap): outside the law


def _rot_yaw(yaw):
    c, s = np.cos(yaw), np.sin(yaw)
    z, o = np.zeros_like(yaw), np.ones_like(yaw)
    return np.stack([np.stack([c, -s, z], -1), np.stack([s, c, z], -1), np.stack([z, z, o], -1)], -2)


def _unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


#: Sinkage beyond which a wheel leaves the validity of the quasi-static Bekker / Wong-Reece
#: contact model, as a fraction of the wheel radius R: at z = 0.8 R the entry angle is 78 deg
#: and the rim is buried nearly to the hub (the model assumes a shallow rut). A stricter
#: 0.5 R would flag the shipped tasks' nominal runs (IARES at full command reaches 0.47 R on
#: flat dry sand, 0.50 R on SlopeClimb, 0.54 R on CrossSlope, 0.66 R at the ObstacleCrossing
#: step, 0.73 R on Traverse); snow sinks it 2.15 R. The env flags such wheels in
#: ``info["wheel_invalid"]``.
SINKAGE_VALIDITY = 0.8  # z / R


#: ``sim_options`` (RoverSim keywords): ``name -> (kind, low, high, unit, meaning)``, inclusive
#: bounds; ints must be integers, floats finite numbers (types are checked before values).
SIM_OPTION_BOUNDS: dict[str, tuple[str, float, float, str, str]] = {
    "slide_speed": ("float", 1e-6, 1.0, "m/s", "sliding speed a of a locked wheel"),
    "max_substep": ("float?", 1e-5, 1.0, "m", "largest hub displacement per sub-step (None: R / 4)"),
    "max_substeps": ("int", 1, 4096, "-", "most sub-steps per env step"),
    "contact_samples": ("int", 3, 1001, "-", "samples of the rim-profile contact search per wheel"),
    "golden_iters": ("int", 1, 100, "-", "golden-section iterations of the contact search"),
    "traction_iters": ("int", 1, 100, "-", "fixed-point iterations of the traction solve"),
    "v_eps": ("float", 1e-6, 0.1, "m/s", "regularisation speed of the coupled model's slip denominators"),
    "edge_kink": ("float?", 1e-3, 1e3, "-", "slope change per cell at a DEM edge (None: no edge refinement)"),
    "edge_samples": ("int", 3, 1001, "-", "samples of the contact search for a wheel near an edge"),
    "edge_substep": ("float", 1e-5, 1.0, "m", "largest hub displacement per sub-step near an edge"),
    "edge_max_substeps": ("int", 1, 65536, "-", "most sub-steps per env step near an edge"),
}


def check_sim_options(opts) -> None:
    """Validate RoverSim keywords against :data:`SIM_OPTION_BOUNDS`; a ValueError names the
    option, its value and the allowed range (unknown options list the allowed ones)."""
    if not isinstance(opts, dict):
        raise ValueError(
            f"sim_options = {opts!r} must be a table (mapping); allowed keys: {list(SIM_OPTION_BOUNDS)}"
        )
    for k, v in opts.items():
        if k == "dig_in":
            _dig_in_params(v, "sim_options.dig_in")
            continue
        if k == "model":
            if not isinstance(v, str) or v not in MODELS:
                raise ValueError(f"sim_options.model = {v!r} is not a rover model; allowed: {list(MODELS)}")
            continue
        if k == "backend":
            if not isinstance(v, str) or v not in BACKENDS:
                raise ValueError(
                    f"sim_options.backend = {v!r} is not a stepper backend; allowed: {list(BACKENDS)}"
                )
            continue
        if k not in SIM_OPTION_BOUNDS:
            raise ValueError(
                f"sim_options: unknown option {k!r}; "
                f"allowed: {['model', 'dig_in', 'backend', *SIM_OPTION_BOUNDS]}"
            )
        kind, lo, hi, unit, meaning = SIM_OPTION_BOUNDS[k]
        if kind.endswith("?") and v is None:
            continue
        rng = f"[{lo:g}, {hi:g}] {unit}".rstrip(" -")
        if kind.startswith("int"):
            ok_type = not isinstance(v, bool) and isinstance(v, (int, np.integer))
            what = "an integer"
        else:
            ok_type = not isinstance(v, bool) and isinstance(v, (int, float, np.integer, np.floating))
            what = "a finite number"
        if not ok_type:
            raise ValueError(f"sim_options.{k} = {v!r} ({meaning}) must be {what} in {rng}")
        if not (math.isfinite(float(v)) and lo <= v <= hi):
            raise ValueError(f"sim_options.{k} = {v!r} ({meaning}) is outside the allowed range {rng}")


def _dig_in_params(v, where="dig_in") -> DigInParams:
    """A :class:`.sinkage_state.DigInParams`, or a mapping of some of its fields over the
    shipped :data:`.sinkage_state.DEFAULT_DIG_IN` (a TOML table: ``[sim_options.dig_in]``,
    e.g. ``compaction_fraction = 0.3``); a bad key or value raises a ValueError naming it."""
    if isinstance(v, DigInParams):
        return v
    if not isinstance(v, Mapping):
        raise ValueError(f"{where} = {v!r} must be a table of DigInParams fields or a DigInParams")
    allowed = [f.name for f in fields(DigInParams) if f.name != "source"]
    bad = [k for k in v if k not in allowed]
    if bad:
        raise ValueError(f"{where}: unknown field {bad[0]!r}; allowed: {allowed}")
    try:
        return replace(DEFAULT_DIG_IN, **dict(v), source=f"{DEFAULT_DIG_IN.source}; overridden: {dict(v)}")
    except ValueError as e:
        raise ValueError(f"{where}: {e}") from None


class RoverSim:
    """Batched quasi-static simulator of N rovers, each with its own rover, terrain and soil.

    Parameters
    ----------
    rovers : Rover or sequence of N Rover
    terrains : a terrain (anything with ``heights``, ``cell_size``, ``origin``,
        ``soil_labels``, ``soils``) or a sequence of them
    terrain_index : (N,) int, which terrain each rover drives on (default all 0)
    soils : None (use the terrains' soil maps), a Soil for every rover, or a sequence of N
        ``Soil | None`` overriding the soil map rover by rover
    g : gravity [m/s^2], scalar or (N,)
    slide_speed : the sliding speed a of a locked wheel [m/s] (kinematics.SLIDE_SPEED)
    max_substep : largest hub displacement per sub-step [m] (default a quarter wheel radius)
    contact_samples : samples of the rim-profile search per wheel
    model : "edres" (the paper's chain: statics of the weight, slip from the forces) or
        "coupled" (:mod:`.coupled`: the twist at which the forward wheel-soil forces of the
        wheels turning at their rates balance the weight; wheel motors with limits)
    v_eps : the coupled model's regularisation speed [m/s] (:data:`.wheel_forward.V_EPS`)
    edge_kink, edge_samples, edge_substep, edge_max_substeps : adaptive contact accuracy
        (:mod:`.edges`, docs/physics.md section 4). A wheel whose hub lies within R (plus one
        cell) of a DEM edge node (slope change per cell > ``edge_kink``) is searched with
        ``edge_samples`` rim samples instead of ``contact_samples``; a rover with a hub within
        R plus one coarse sub-step of an edge that presses on it (a saturated wheel or
        slowing down) moves at most ``edge_substep`` per sub-step (at most
        ``edge_max_substeps`` per step) instead of ``max_substep``. Planar ground has no
        edge node, so it runs exactly the coarse rule. ``edge_kink=None`` turns this off (the
        behaviour before issue 11: blocking then depends on dt and wheel speed).
    dig_in : the coupled model's dig-in law (:class:`.sinkage_state.DigInParams`, default the K10
        fit :data:`.sinkage_state.DEFAULT_DIG_IN`, or a mapping of some of its fields over that
        default); EDRES keeps the static sinkage
    backend : "numpy" (default: this module, the readable reference) or "numba" (the
        compiled step of :mod:`.kernel`, one call per step, rows independent; same
        RoverState / StepInfo). What the compiled step does not cover runs on numpy for the
        whole sim, the reason in :attr:`backend_note` (:attr:`backend_in_use` says which runs).
        Only :meth:`step` is compiled; :meth:`place` and :meth:`evaluate` stay numpy.
    """

    def __init__(
        self,
        rovers: Rover | Sequence[Rover],
        terrains,
        terrain_index=None,
        soils: Soil | Sequence[Soil | None] | None = None,
        g=9.81,
        slide_speed: float = SLIDE_SPEED,
        max_substep: float | None = None,
        max_substeps: int = 32,
        contact_samples: int = 25,
        golden_iters: int = 14,
        traction_iters: int = 6,
        model: str = "edres",
        v_eps: float = V_EPS,
        edge_kink: float | None = EDGE_KINK,
        edge_samples: int = 61,
        edge_substep: float = 0.002,
        edge_max_substeps: int = 64,
        dig_in: DigInParams | Mapping = DEFAULT_DIG_IN,
        backend: str = "numpy",
    ):
        if not isinstance(backend, str) or backend not in BACKENDS:
            raise ValueError(f"backend = {backend!r} is not a stepper backend; allowed: {list(BACKENDS)}")
        if model not in MODELS:
            raise ValueError(f"model = {model!r} is not a rover model; allowed: {list(MODELS)}")
        v_eps = float(v_eps)
        if not (np.isfinite(v_eps) and v_eps > 0):
            raise ValueError(f"v_eps = {v_eps!r} must be a finite speed > 0 m/s")
        self.model = model
        self.v_eps = v_eps
        self.dig_in = _dig_in_params(dig_in)
        if isinstance(rovers, Rover):
            rovers = [rovers]
        self.rover = RoverBatch(rovers)
        N = self.n = len(self.rover)
        if not isinstance(terrains, (list, tuple)):
            terrains = [terrains]
        self.world = TerrainStack(terrains)
        ti = (
            np.zeros(N, dtype=np.int64)
            if terrain_index is None
            else np.asarray(terrain_index, dtype=np.int64)
        )
        if ti.shape != (N,) or ti.min() < 0 or ti.max() >= len(self.world):
            raise ValueError(f"terrain_index must be (N={N},) ints in [0, {len(self.world) - 1}], got {ti!r}")
        self.terrain_index = ti.copy()
        for k in np.unique(ti):
            for i in np.flatnonzero(ti == k):
                r = self.rover.rovers[i]
                self.world.terrains[k].require_size(*r.footprint, any_heading=True, rover=r.name)
        self._g = np.broadcast_to(np.asarray(g, dtype=float), (N,)).copy()
        if np.any(~np.isfinite(self._g)) or np.any(self._g <= 0):
            raise ValueError(f"g must be finite and > 0 m/s^2, got {g!r}")
        check_sim_options(
            dict(
                slide_speed=slide_speed,
                max_substep=max_substep,
                max_substeps=max_substeps,
                contact_samples=contact_samples,
                golden_iters=golden_iters,
                traction_iters=traction_iters,
                edge_kink=edge_kink,
                edge_samples=edge_samples,
                edge_substep=edge_substep,
                edge_max_substeps=edge_max_substeps,
            )
        )
        self.edge_kink = None if edge_kink is None else float(edge_kink)
        self.edge_samples = int(edge_samples)
        self.edge_substep = float(edge_substep)
        self.edge_max_substeps = int(edge_max_substeps)
        self._edge_speed = np.zeros(self.n)  # fastest hub speed at each rover's last evaluation [m/s]
        self.slide_speed = float(slide_speed)
        self.max_substep = None if max_substep is None else float(max_substep)
        self.max_substeps = int(max_substeps)
        self.contact_samples = int(contact_samples)
        self.golden_iters = int(golden_iters)
        self.traction_iters = int(traction_iters)
        # soils: the terrains' soils first, then one slot per rover for overrides
        self._override = np.zeros(N, dtype=bool)
        self._override_soils: list[Soil] = list(self.world.soils[:1]) * N
        self.motors = MotorLimits(self.rover.stall_torque, self.rover.no_load_speed, self.rover.motor_power)
        # coupled model: each rover's last solution (warm start) and its wheel commands
        self._warm_q = np.zeros((N, 12))
        self._warm_ok = np.zeros(N, dtype=bool)
        self._warm_cmd = np.zeros((N, 6))
        self._warm_mlim = np.zeros((N, 6), dtype=bool)
        self._compiled = None
        self._soil_batch: SoilBatch | None = None  # the table of self.soils (set_soils)
        self.set_soils(soils)
        self.backend = backend
        self.backend_note: str | None = None  # why backend="numba" runs on numpy (None: it does not)
        self._use_compiled = False
        self._repack()

    @property
    def backend_in_use(self) -> str:
        """The backend that :meth:`step` runs: ``backend``, or "numpy" where the compiled
        step does not cover this sim (:attr:`backend_note`)."""
        return "numba" if self._use_compiled else "numpy"

    def forget(self, rovers) -> None:
        """Clear the per-rover memory of ``rovers`` (indices): the coupled model's warm start
        and the edge rule's last hub speed, as a new sim has them. A rover that starts over
        (an env's reset) then steps exactly as in a fresh sim, whatever it did before."""
        idx = np.atleast_1d(np.asarray(rovers, dtype=np.int64))
        self._warm_ok[idx] = False
        self._edge_speed[idx] = 0.0
        self._place_cache = None

    # --- parameters -----------------------------------------------------------------------
    @property
    def g(self) -> np.ndarray:
        """(N,) gravity [m/s^2], read-only (use :meth:`set_gravity`)."""
        v = self._g.view()
        v.setflags(write=False)
        return v

    @property
    def soils(self) -> tuple[Soil, ...]:
        """All soils that ``Placement.soil_index`` refers to: the terrains', then the overrides."""
        return self.world.soils + tuple(self._override_soils)

    def soil_overrides(self, rovers=None) -> list[Soil | None]:
        """Each rover's soil override (the object given to :meth:`set_soils`), None where the
        rover runs on its terrain's soil map."""
        idx = range(self.n) if rovers is None else np.atleast_1d(np.asarray(rovers, dtype=np.int64))
        return [self._override_soils[i] if self._override[i] else None for i in idx]

    def set_soils(self, soils, rovers=None) -> None:
        """Override the soil map with one soil per rover (None: back to the terrain's map)."""
        idx = np.arange(self.n) if rovers is None else np.atleast_1d(np.asarray(rovers))
        if soils is None or isinstance(soils, Soil):
            soils = [soils] * len(idx)
        soils = list(soils)
        if len(soils) != len(idx):
            raise ValueError(f"soils: expected {len(idx)} entries (one per rover), got {len(soils)}")
        for i, s in zip(idx, soils, strict=True):
            if s is not None and not isinstance(s, Soil):
                raise TypeError(f"soils[{i}] must be a Soil or None, got {type(s).__name__}")
        new_override = self._override.copy()
        new_soils = list(self._override_soils)
        for i, s in zip(idx, soils, strict=True):
            new_override[i] = s is not None
            if s is not None:
                new_soils[i] = s
        nt = len(self.world.soils)
        if self._soil_batch is None or len(idx) >= self.n:
            batch = SoilBatch.stack(self.world.soils + tuple(new_soils))
        else:  # the rows' slots only (a partial reset: O(rows), not O(N))
            batch = self._soil_batch.replaced(nt + idx, SoilBatch.stack([new_soils[i] for i in idx]))
        self._override, self._override_soils, self._soil_batch = new_override, new_soils, batch
        self._place_cache = None
        self._warm_ok[idx] = False
        self._repack(idx)

    def set_terrain_index(self, rovers, k) -> None:
        k = np.broadcast_to(np.asarray(k, dtype=np.int64), np.shape(np.atleast_1d(rovers)))
        if k.min() < 0 or k.max() >= len(self.world):
            raise ValueError(f"terrain index {k!r} outside [0, {len(self.world) - 1}]")
        self.terrain_index[np.atleast_1d(rovers)] = k
        self._place_cache = None
        self._warm_ok[np.atleast_1d(rovers)] = False
        self._repack(np.atleast_1d(rovers))

    def set_gravity(self, g, rovers=None) -> None:
        """Gravity [m/s^2] of some rovers (default all), e.g. the body of a newly drawn soil."""
        idx = np.arange(self.n) if rovers is None else np.atleast_1d(np.asarray(rovers))
        g = np.broadcast_to(np.asarray(g, dtype=float), idx.shape)
        if np.any(~np.isfinite(g)) or np.any(g <= 0):
            raise ValueError(f"g = {g!r} must be finite and > 0 m/s^2")
        self._g[idx] = g
        self._place_cache = None
        self._warm_ok[idx] = False
        self._repack(idx)

    def _repack(self, rows=None) -> None:
        """After a change of soils, gravity or terrain index of rows ``rows`` (None: any):
        whether the compiled step covers the sim now (a soil override may bring a stress-law
        soil to a coupled sim), and its records of those rows re-packed."""
        if getattr(self, "backend", "numpy") != "numba":
            return
        from .kernel.sim import CompiledStepper, unsupported_reason

        self.backend_note = unsupported_reason(self)
        self._use_compiled = self.backend_note is None
        if self._use_compiled and self._compiled is None:
            self._compiled = CompiledStepper(self)
        elif self._compiled is not None:
            self._compiled.invalidate(rows)

    def initial_state(self, x=0.0, y=0.0, yaw=0.0) -> RoverState:
        pose = np.stack(np.broadcast_arrays(*(np.asarray(a, dtype=float) for a in (x, y, yaw))), -1)
        pose = np.broadcast_to(pose, (self.n, 3)).copy()
        dig = np.zeros((self.n, 6)) if self.model == "coupled" else None
        return RoverState(pose=pose, time=np.zeros(self.n), dig_in=dig)

    # --- placement ------------------------------------------------------------------------
    def _edges(self) -> EdgeStack | None:
        """The terrains' edge distances (:mod:`.edges`), built on first use; None when edge
        refinement is off."""
        if self.edge_kink is None:
            return None
        es = getattr(self, "_edge_stack", None)
        if es is None or es.kink != self.edge_kink:
            es = self._edge_stack = EdgeStack(self.world, self.edge_kink)
        return es

    def _near_edge(self, k, hub_xy, reach) -> np.ndarray:
        """(N,) bool: some hub (N, 6, 2) of the rover lies within ``reach`` [m] of a DEM edge."""
        es = self._edges()
        if es is None or not es.any[k].any():  # (planar ground: no edge on any rover's terrain)
            return np.zeros(len(k), dtype=bool)
        return es.near(k, hub_xy, reach)
    def _dig_of(self, state: RoverState):
        """The dig-in [m] the placement applies: the state's on the coupled model (None: 0),
        None on EDRES (static sinkage, placement unchanged)."""
        if self.model != "coupled":
            return None
        if state.dig_in is None:
            return np.zeros((len(state.time), 6))
        return state.dig_in

    def _contact_search(self, k, hub_xy, e, R):
        """Rim against the profile in the wheel plane: hub height, contact offset s* [m],
        and the profile samples (s, H) (compiled: :func:`._kernels.contact_search`).

        Rovers with a hub within R of a DEM edge are searched with ``edge_samples`` samples
        (every wheel of such a rover); the other rovers' sample arrays are padded to that
        width with samples at s = 0 far below the rim (H = -1e30 m), which carry no weight
        in the contact patch of :meth:`place`."""
        w = self.world
        R = np.ascontiguousarray(np.broadcast_to(R, hub_xy.shape[:2]), dtype=float)
        k = np.ascontiguousarray(k, dtype=np.int64)
        hub_xy = np.ascontiguousarray(hub_xy, dtype=float)
        e = np.ascontiguousarray(e, dtype=float)

        def search(rows, K):
            return contact_search(
                w.heights, w.cell, w.origin, w.shape, k[rows], hub_xy[rows], e[rows], R[rows], K,
                self.golden_iters,
            )

        K, Kf = self.contact_samples, self.edge_samples
        fine = self._near_edge(k, hub_xy, R.max(axis=-1)) if Kf > K else np.zeros(len(k), dtype=bool)
        if not fine.any():
            return search(slice(None), K)
        out_f = search(np.flatnonzero(fine), Kf)
        coarse = np.flatnonzero(~fine)
        N = len(k)
        z_hub, s_star = np.empty((N, 6)), np.empty((N, 6))
        S, HS = np.zeros((N, 6, Kf)), np.full((N, 6, Kf), -1e30)
        z_hub[fine], s_star[fine], S[fine], HS[fine] = out_f
        if len(coarse):
            zc, sc, Sc, Hc = search(coarse, K)
            z_hub[coarse], s_star[coarse] = zc, sc
            S[coarse, :, :K], HS[coarse, :, :K] = Sc, Hc
        return z_hub, s_star, S, HS

    def place(self, state: RoverState, rovers=None) -> Placement:
        """Place the rovers of ``state`` on the DEM (``rovers``: indices of the sim's rovers
        that the rows of ``state`` are, default all)."""
        idx = slice(None) if rovers is None else np.asarray(rovers)
        rb = self.rover
        k = self.terrain_index[idx]
        R = np.broadcast_to(rb.radius[idx][:, None], (len(k), 6))
        hub_b = np.concatenate([rb.hub_xy[idx], np.zeros((len(k), 6, 1))], -1)  # (N, 6, 3)
        travel = rb.travel[idx][:, None]
        x, y, yaw = state.pose[:, 0], state.pose[:, 1], state.pose[:, 2]
        heading = np.stack([np.cos(yaw), np.sin(yaw), np.zeros_like(yaw)], -1)
        e = heading[:, :2]
        rot = _rot_yaw(yaw)
        susp = np.zeros((len(k), 6))
        reach = np.ones((len(k), 6), dtype=bool)
        # coupled model: each wheel sits its dig-in below the surface (hub and contact point)
        dig = self._dig_of(state)
        for _ in range(2):
            hub_w = np.einsum("nij,nwj->nwi", rot, hub_b + susp[..., None] * np.array([0, 0, 1.0]))
            hub_xy = np.stack([x[:, None] + hub_w[..., 0], y[:, None] + hub_w[..., 1]], -1)
            z_hub, s_star, s_samp, H_samp = self._contact_search(k, hub_xy, e, R)
            if dig is not None:
                z_hub = z_hub - dig
            # least-squares plane z = c0 + c1 dx + c2 dy through the in-reach hubs
            dx = hub_xy[..., 0] - x[:, None]
            dy = hub_xy[..., 1] - y[:, None]
            wgt = reach.astype(float)
            Amat = np.stack([np.ones_like(dx), dx, dy], -1) * wgt[..., None]
            ATA = np.einsum("nwi,nwj->nij", Amat, Amat) + 1e-12 * np.eye(3)
            ATb = np.einsum("nwi,nw->ni", Amat, z_hub * wgt)
            coef = np.linalg.solve(ATA, ATb[..., None])[..., 0]
            nz = _unit(np.stack([-coef[:, 1], -coef[:, 2], np.ones_like(x)], -1))
            bx = _unit(heading - np.sum(heading * nz, -1, keepdims=True) * nz)
            by = cross(nz, bx)
            rot = np.stack([bx, by, nz], -1)
            origin = np.stack([x, y, coef[:, 0]], -1)
            hub_true = np.concatenate([hub_xy, z_hub[..., None]], -1)
            susp = np.einsum("nwi,ni->nw", hub_true - origin[:, None], nz)
            # a bump beyond the travel lifts the body; ground beyond the travel lets a wheel hang
            lift = np.maximum(np.max(np.where(reach, susp, -np.inf), axis=-1) - travel[:, 0], 0.0)
            origin = origin + lift[:, None] * nz
            susp = susp - lift[:, None]
            reach = susp >= -travel
            susp = np.maximum(susp, -travel)
        hubs = origin[:, None] + np.einsum(
            "nij,nwj->nwi", rot, hub_b + susp[..., None] * np.array([0, 0, 1.0])
        )
        # contacts and frames. The wheel sinks z0 (its sinkage at the nominal load M g / 6 on
        # the soil under it), so the rim meets the ground over every profile point within z0
        # of touching. The in-plane contact normal is that of the depth-weighted least-squares
        # line through those profile points: on a plane it is the plane's normal exactly; a step
        # lower than the rut only tilts it a little; on a high step edge the band holds the edge
        # face and the normal tilts backwards (docs/physics.md section 4).
        label0 = self.world.soil_label(k[:, None], hub_xy[..., 0], hub_xy[..., 1])
        over = self._override[idx]
        soil_index0 = np.where(over[:, None], len(self.world.soils) + np.arange(self.n)[idx][:, None], label0)
        soil0 = self._soil_batch.take(soil_index0)
        W0 = (rb.mass[idx] * self.g[idx])[:, None] / 6.0
        z0 = sinkage(W0, soil0, R, rb.width[idx][:, None])
        # (relative to the best sample, so the patch is never empty, however firm the soil)
        top = np.max(H_samp, axis=-1, keepdims=True)
        depth = np.maximum(H_samp - (top - z0[..., None] - 1e-12), 0.0)  # (N, 6, K) m
        prof = H_samp - np.sqrt(np.maximum(R[..., None] ** 2 - s_samp**2, 0.0))  # terrain heights
        wsum = depth.sum(-1)
        s_c = (depth * s_samp).sum(-1) / wsum
        p_c = (depth * prof).sum(-1) / wsum
        ds_ = s_samp - s_c[..., None]
        var = (depth * ds_**2).sum(-1)
        cov = (depth * ds_ * (prof - p_c[..., None])).sum(-1)
        # normal of the line h = p_c + slope (s - s_c): (-cov, var) normalised; a single-point
        # patch (var = 0, the firmest soils) falls back to the direction to the hub
        n_e = np.where(var > 0, -cov, -s_star)
        n_z = np.where(var > 0, var, np.sqrt(np.maximum(R**2 - s_star**2, 0.0)))
        nrm = np.hypot(n_e, n_z)
        n_e, n_z = n_e / nrm, n_z / nrm
        c_xy = hub_xy + s_c[..., None] * e[:, None, :]
        h, gx, gy = self.world.height_and_gradient(k[:, None], c_xy[..., 0], c_xy[..., 1])
        if dig is not None:
            h = h - dig
        contacts = np.concatenate([c_xy, h[..., None]], -1)
        t = np.concatenate([n_z[..., None] * e[:, None, :], -n_e[..., None]], -1)
        lat0 = np.stack([-e[:, 1], e[:, 0]], -1)[:, None, :]
        slope_l = gx * lat0[..., 0] + gy * lat0[..., 1]
        lvec = np.concatenate([np.broadcast_to(lat0, c_xy.shape), slope_l[..., None]], -1)
        n = _unit(cross(t, lvec))
        l = cross(n, t)
        frames = np.stack([n, t, l], -2)
        com = origin + np.einsum("nij,nj->ni", rot, rb.com[idx])
        label = self.world.soil_label(k[:, None], c_xy[..., 0], c_xy[..., 1])
        soil_index = np.where(over[:, None], len(self.world.soils) + np.arange(self.n)[idx][:, None], label)
        inside = np.all(self.world.inside(k[:, None], c_xy[..., 0], c_xy[..., 1]), axis=-1)
        return Placement(origin, rot, com, hubs, contacts, frames, reach, susp, soil_index, inside)

    # --- dynamics -------------------------------------------------------------------------
    def evaluate(self, state: RoverState, wheel_rates, rovers=None):
        """One quasi-static evaluation without moving: ``(placement, contact_forces,
        wheel_response, hub_velocity (N, 6, 3), twist (N, 6))`` for the rovers ``rovers``
        (default all) whose rows ``state`` holds."""
        idx = np.arange(self.n) if rovers is None else np.atleast_1d(np.asarray(rovers))
        return self._evaluate(state, np.asarray(wheel_rates, dtype=float), idx)

    def _cached_place(self, state: RoverState, idx) -> Placement:
        """``place``, reusing the placement that the last ``step`` computed for its new state
        (the usual next input) when the poses are the same and no setting changed since."""
        c = self._place_cache
        if (
            c is not None
            and len(idx) == self.n
            and np.array_equal(idx, np.arange(self.n))
            and np.array_equal(c[0], state.pose)
            and np.array_equal(c[2], self._dig_of(state))
        ):
            return c[1]
        return self.place(state, idx)

    def _evaluate(self, state: RoverState, omega, idx):
        if self.model == "coupled":
            return self._evaluate_coupled(state, omega, idx)
        return self._evaluate_edres(state, omega, idx)

    def _evaluate_coupled(self, state: RoverState, omega, idx, pl=None):
        """The coupled model (:func:`.coupled.solve_coupled`), warm-started from each rover's
        last solution, cold-started from the EDRES evaluation."""
        rb = self.rover
        pl = self._cached_place(state, idx) if pl is None else pl
        N = len(idx)
        mg = rb.mass[idx] * self.g[idx]
        wrench = np.zeros((N, 6))
        wrench[:, 2] = mg
        pts = pl.contacts - pl.com[:, None]
        cf0 = solve_contact_forces(pts, pl.frames, wrench, pl.in_reach)
        warm = self._warm_ok[idx]
        q0 = self._warm_q[idx].copy()
        rot = pl.rotation
        bx, by, nz = rot[..., 0], rot[..., 1], rot[..., 2]
        cold = np.flatnonzero(~warm)
        if len(cold):
            sub = RoverState(state.pose[cold], state.time[cold])
            ed = self._evaluate_edres(sub, omega[cold], idx[cold], take_rows(pl, cold))
            V, Om = ed.twist[:, :3], ed.twist[:, 3:]
            q0[cold, 0] = np.sum(V * bx[cold], -1)
            q0[cold, 1] = np.sum(V * by[cold], -1)
            q0[cold, 2] = np.sum(Om * nz[cold], -1)
            # multipliers whose minimum-norm loads best fit the EDRES loads
            Gc = _Ctx(take_rows(pl, cold), None, rb.radius[idx[cold]][:, None], rb.width[idx[cold]][:, None],
                      self.g[idx[cold]][:, None], rb.mass[idx[cold]], omega[cold], None, self.v_eps,
                      rb.max_wheel_rate[idx[cold]]).G
            q0[cold, 3:6] = fit_multipliers(Gc, ed.contacts.forces[..., 0], cf0.loaded[cold])
        keep = warm[:, None] & self._warm_mlim[idx] & (self._warm_cmd[idx] == omega)
        q0[:, 6:] = np.where(keep, q0[:, 6:], omega)
        soil = self._soil_batch.take(pl.soil_index)
        first_order = np.asarray(soil.law) != "wong_reece"
        dig = np.where(first_order, self._dig_of(state), 0.0)
        sol = solve_coupled(
            pl,
            soil,
            rb.radius[idx][:, None],
            rb.width[idx][:, None],
            self.g[idx][:, None],
            rb.mass[idx],
            omega,
            MotorLimits(*(getattr(self.motors, f)[idx] for f in ("stall_torque", "no_load_speed", "power"))),
            self.v_eps,
            rb.max_wheel_rate[idx],
            q0,
            cf0.loaded,
            self.slide_speed,
            Fn0=cf0.forces[..., 0],
            dig_in=dig,
            compaction_fraction=self.dig_in.compaction_fraction,
            rest_start=warm & np.any(self._warm_cmd[idx] != omega, -1),
        )
        self._warm_q[idx] = sol.q
        self._warm_ok[idx] = True
        self._warm_cmd[idx] = omega
        self._warm_mlim[idx] = sol.motor_limited
        V, Om = sol.twist[:, :3], sol.twist[:, 3:]
        v_hub = V[:, None] + cross(Om[:, None], pl.hubs - pl.com[:, None])
        v_hub = np.where(sol.loaded[..., None], v_hub, 0.0)
        cf = ContactForces(
            forces=sol.forces,
            loaded=sol.loaded,
            stable=(sol.loaded.sum(-1) >= 3) & ~sol.traction_limited,
            residual=sol.residual * mg,
        )
        # the dig-in law (sinkage_state.py): target from the slip (0 on the stress law, whose
        # slip-sinkage is part of the law, and off the ground), rut length at the target
        R = rb.radius[idx][:, None]
        on = sol.loaded & first_order
        z_static = np.where(sol.loaded, sol.wheels.sinkage - dig, 0.0)
        e_t, capped = dig_in_target(sol.wheels.slip, R, self.dig_in, z_static)
        e_t = np.where(on, e_t, 0.0)
        v_c = sol.v_contact
        speed = np.maximum(np.abs(R * sol.omega), np.hypot(v_c[..., 1], v_c[..., 2]))
        drive = Drive(
            torque=sol.wheels.torque,
            wheel_rate=sol.omega,
            power=sol.wheels.torque * sol.omega,
            motor_limited=sol.motor_limited,
            newton_iterations=sol.iterations,
            dig_in_target=e_t,
            dig_in_speed=np.where(on, speed, 0.0),
            dig_in_length=np.where(on, relaxation_length(z_static + e_t, R, self.dig_in), 0.0),
            dig_in_capped=capped & on,
        )
        return Evaluation(pl, cf, sol.wheels, v_hub, sol.twist, sol.traction_limited, drive)

    def _evaluate_edres(self, state: RoverState, omega, idx, pl=None):
        rb = self.rover
        pl = self._cached_place(state, idx) if pl is None else pl
        N = len(state.time)
        mg = rb.mass[idx] * self.g[idx]
        wrench = np.zeros((N, 6))
        wrench[:, 2] = mg
        pts = pl.contacts - pl.com[:, None]
        cf = solve_contact_forces(pts, pl.frames, wrench, pl.in_reach)
        soil = self._soil_batch.take(pl.soil_index)
        R = rb.radius[idx][:, None]
        b = rb.width[idx][:, None]
        g = self.g[idx][:, None]
        wr = wheel_response(
            cf.forces[..., 0], cf.forces[..., 1], cf.forces[..., 2], omega, soil, R, b, g, self.slide_speed
        )
        # Traction-limited statics: a saturated wheel gives only what the soil can, F(1, xi)
        # along its demand; the rest of the wrench goes to the other wheels (min-norm again),
        # which may saturate in turn. When the soil cannot hold the wrench at all (every
        # loaded wheel saturated and no equilibrium left), the rover keeps the normal loads
        # of its last balanced solution with the shear at capacity: it is stuck, wheels
        # spinning (``traction_limited``).
        fixed = np.zeros((N, 6), dtype=bool)
        balanced = cf
        limited = np.zeros(N, dtype=bool)
        # Each row iterates on its own: a row is done when it has no new saturation and its
        # capacities were refreshed at least once; done rows are frozen, so a row's result
        # never depends on its batch mates (it equals its own N = 1 evaluation).
        done = np.zeros(N, dtype=bool)
        for it in range(self.traction_iters):
            sat = wr.saturated & cf.loaded
            done = done | (~(sat & ~fixed).any(-1) & ((it > 1) | ~fixed.any(-1)))
            if done.all():
                break
            upd = ~done
            cf_old, balanced_old, wr_old = cf, balanced, wr
            fixed = fixed | (sat & upd[:, None])
            Fn = cf.forces[..., 0]
            Fs = np.hypot(wr.F_t_shear, wr.F_l_shear)
            cap = saturation_force(wr.xi, Fn, soil, R, b)
            unit_t = np.where(Fs > 0, wr.F_t_shear / np.where(Fs > 0, Fs, 1.0), 0.0)
            unit_l = np.where(Fs > 0, wr.F_l_shear / np.where(Fs > 0, Fs, 1.0), 0.0)
            Ft_cap = cap * unit_t - wr.R_r * np.sign(omega)
            Fl_cap = np.where(
                wr.F_l_shear != 0, cap * unit_l + np.sign(wr.F_l_shear) * wr.R_b, cf.forces[..., 2]
            )
            fval = np.stack([np.zeros_like(Ft_cap), Ft_cap, Fl_cap], -1)
            fmask = fixed[..., None] & np.array([False, True, True])
            trial = solve_contact_forces(pts, pl.frames, wrench, pl.in_reach, fmask, fval)
            ok = trial.stable | ~balanced.stable  # infeasible: fall back to the balanced loads
            limited = limited | (~ok & upd)
            forces = np.where(
                ok[:, None, None],
                trial.forces,
                np.concatenate(
                    [balanced.forces[..., :1], np.where(fixed[..., None], fval[..., 1:], 0.0)], -1
                ),
            )
            loaded = np.where(ok[:, None], trial.loaded, balanced.loaded)
            forces = np.where(loaded[..., None], forces, 0.0)
            cf = ContactForces(
                forces=forces,
                loaded=loaded,
                stable=np.where(ok, trial.stable, False),
                residual=np.where(ok, trial.residual, np.nan_to_num(trial.residual)),
            )
            balanced = ContactForces(
                forces=np.where(ok[:, None, None], trial.forces, balanced.forces),
                loaded=np.where(ok[:, None], trial.loaded, balanced.loaded),
                stable=np.where(ok, trial.stable, balanced.stable),
                residual=np.where(ok, trial.residual, balanced.residual),
            )
            wr = wheel_response(
                cf.forces[..., 0],
                cf.forces[..., 1],
                cf.forces[..., 2],
                omega,
                soil,
                R,
                b,
                g,
                self.slide_speed,
                saturated=fixed & cf.loaded,
            )
            cf = _where_rows(upd, cf, cf_old)
            balanced = _where_rows(upd, balanced, balanced_old)
            wr = _where_rows(upd, wr, wr_old)
        cf = replace(cf, stable=cf.stable & ~limited)
        n, t, l = pl.frames[..., 0, :], pl.frames[..., 1, :], pl.frames[..., 2, :]
        del n
        v_hub = wr.v_t[..., None] * t + wr.v_l[..., None] * l
        v_hub = np.where(cf.loaded[..., None], v_hub, 0.0)
        twist = self._twist(v_hub, pl.hubs - pl.com[:, None], cf.loaded)
        torque = R * wr.F_t_shear
        drive = Drive(
            torque=torque,
            wheel_rate=omega.copy(),
            power=torque * omega,
            motor_limited=np.zeros(omega.shape, dtype=bool),
            newton_iterations=np.zeros(N, dtype=np.int64),
            dig_in_target=np.zeros(omega.shape),
            dig_in_speed=np.zeros(omega.shape),
            dig_in_length=np.zeros(omega.shape),
            dig_in_capped=np.zeros(omega.shape, dtype=bool),
        )
        return Evaluation(pl, cf, wr, v_hub, twist, limited, drive)

    @staticmethod
    def _twist(v, r, loaded):
        """Least-squares rigid fit v_i = V + Omega x r_i over the loaded wheels (min-norm)."""
        N = v.shape[0]
        rx = np.zeros((N, 6, 3, 3))
        rx[..., 0, 1], rx[..., 0, 2] = r[..., 2], -r[..., 1]
        rx[..., 1, 0], rx[..., 1, 2] = -r[..., 2], r[..., 0]
        rx[..., 2, 0], rx[..., 2, 1] = r[..., 1], -r[..., 0]
        # Omega x r = -[r]x Omega: rows [I, -[r]x] per wheel; rx above is -[r]x
        A = np.concatenate([np.broadcast_to(np.eye(3), (N, 6, 3, 3)), rx], -1)
        A = A * loaded[..., None, None]
        A = A.reshape(N, 18, 6)
        b = (v * loaded[..., None]).reshape(N, 18)
        # normal equations, 6 x 6, with a relative Tikhonov floor (fewer than 3 wheels: the
        # minimum-norm twist's limit instead of a division by zero)
        AtA = np.swapaxes(A, -1, -2) @ A
        eps = 1e-12 * np.trace(AtA, axis1=-2, axis2=-1)[..., None, None] + 1e-300
        return np.linalg.solve(AtA + eps * np.eye(6), (np.swapaxes(A, -1, -2) @ b[..., None]))[..., 0]

    def step(self, state: RoverState, wheel_rates, dt: float) -> tuple[RoverState, StepInfo]:
        """Advance every rover by ``dt`` [s] at ``wheel_rates`` (N, 6) [rad/s]."""
        N = self.n
        om = np.asarray(wheel_rates, dtype=float)
        if om.shape != (N, 6):
            raise ValueError(f"wheel_rates must have shape ({N}, 6), got {om.shape}")
        if not np.all(np.isfinite(om)):
            bad = np.argwhere(~np.isfinite(om))[0]
            raise ValueError(
                f"wheel_rates[{bad[0]}, {bad[1]}] = {float(om[tuple(bad)])!r}: must be finite (rad/s)"
            )
        if not (np.isfinite(dt) and dt > 0):
            raise ValueError(f"dt = {dt!r} must be a finite number > 0 s")
        if self._use_compiled:
            return self._compiled.step(state, om, float(dt))
        idx = np.arange(N)
        ev = self._evaluate(state, om, idx)
        pose = state.pose.copy()
        dig = self._dig_of(state)
        dig = None if dig is None else dig.copy()
        last = ev
        newton = ev.drive.newton_iterations.copy()
        nsub = np.zeros(N, dtype=np.int64)
        plan = _SubstepPlan(self, ev, dt)
        act = idx
        first = True
        while len(act):
            if first:  # the first sub-step of every rover reuses ev
                cur, first = ev, False
            else:
                sub = RoverState(pose[act], state.time[act], None if dig is None else dig[act])
                cur = self._evaluate(sub, om[act], act)
                newton[act] += cur.drive.newton_iterations
                last = Evaluation(*(scatter_rows(a, b, act) for a, b in zip(last, cur, strict=True)))
                plan.update(cur, act, nsub)
            pl, twist = cur.placement, cur.twist
            h = plan.h[act]
            V, Om = twist[:, :3], twist[:, 3:]
            vb = V + cross(Om, pl.origin - pl.com)  # velocity of the reference point B
            pose[act, 0] += vb[:, 0] * h
            pose[act, 1] += vb[:, 1] * h
            pose[act, 2] += Om[:, 2] * h
            if dig is not None:  # the exact exponential of the dig-in law over the sub-step
                d = cur.drive
                dig[act] = relax(dig[act], d.dig_in_target, d.dig_in_speed * h[:, None], d.dig_in_length)
            nsub[act] += 1
            plan.advance(act)
            act = act[plan.left[act] > 0]
        pose[:, 2] = (pose[:, 2] + np.pi) % (2 * np.pi) - np.pi
        new = RoverState(pose=pose, time=state.time + dt, dig_in=dig)
        pl, cf, wr, v_hub, twist, limited, drive = last
        placement = self.place(new)
        dig_new = self._dig_of(new)
        self._place_cache = (new.pose.copy(), placement, None if dig_new is None else dig_new.copy())
        rb = self.rover
        immob = immobilised(twist, pl.hubs - pl.com[:, None], om, rb.radius, rb.max_wheel_rate)
        info = StepInfo(
            Fn=cf.forces[..., 0],
            Ft=cf.forces[..., 1],
            Fl=cf.forces[..., 2],
            slip=wr.slip,
            lateral_slip=wr.lateral_slip,
            sinkage=wr.sinkage,
            R_r=wr.R_r,
            R_b=wr.R_b,
            saturated=wr.saturated,
            loaded=cf.loaded,
            hub_velocity=v_hub,
            twist=twist,
            n_loaded=cf.n_loaded,
            stable=cf.stable,
            immobilised=immob,
            traction_limited=limited,
            substeps=nsub,
            placement=placement,
            torque=drive.torque,
            wheel_rate=drive.wheel_rate,
            motor_power=drive.power,
            motor_limited=drive.motor_limited,
            newton_iterations=newton,
            dig_in_capped=drive.dig_in_capped,
        )
        return new, info


class _SubstepPlan:
    """The sub-step rule of :meth:`RoverSim.step`, per rover: ``left`` sub-steps of ``h``
    seconds remain. Away from DEM edges a step of ``dt`` is cut into
    ``ceil(v dt / L)`` equal sub-steps (v: the fastest hub at the start of the step; L:
    ``max_substep``, default R / 4; at most ``max_substeps``), planned once, exactly as before
    edge refinement existed. A rover with a hub within R + L of an edge (:mod:`.edges`) that
    presses on it (a loaded wheel saturated, or its fastest hub :data:`EDGE_SLOWDOWN` slower
    than at its previous evaluation) is re-planned, at the start of any sub-step, over the
    time left with L = ``edge_substep`` (at most ``edge_max_substeps`` in the whole step),
    and back to the coarse length when that no longer holds: a sub-step cannot then carry a
    hub over a zero-speed band wider than ``edge_substep`` (docs/physics.md section 4). The
    zero-speed bands at step edges lie at the bottom of a speed dip some centimetres long in
    which wheels saturate (EXOMADER on dry sand, 0.5 R step: the dip is ~4 cm, the band
    ~4 mm), so the coarse sub-steps end in the dip, not past the band."""

    def __init__(self, sim: RoverSim, ev: Evaluation, dt: float):
        N = sim.n
        self.sim = sim
        self.coarse = sim.rover.radius / 4 if sim.max_substep is None else np.full(N, sim.max_substep)
        self.fine = np.zeros(N, dtype=bool)
        self.left = np.zeros(N, dtype=np.int64)
        self.h = np.zeros(N)
        self.remaining = np.full(N, float(dt))
        self._plan(ev, np.arange(N), np.zeros(N, dtype=np.int64), force=True)

    def _plan(self, ev, act, nsub, force=False):
        sim = self.sim
        speed = np.max(np.linalg.norm(ev.hub_velocity, axis=-1), axis=-1)
        near = sim._near_edge(
            sim.terrain_index[act], ev.placement.hubs[..., :2], sim.rover.radius[act] + self.coarse[act]
        )
        if near.any():
            # ... and pressing on it: a loaded wheel at the soil's limit, or slowing down
            sat = np.any(ev.wheels.saturated & ev.contacts.loaded, axis=-1)
            slowed = speed < (1.0 - EDGE_SLOWDOWN) * sim._edge_speed[act]
            near &= sat | slowed
        sim._edge_speed[act] = speed
        redo = near != self.fine[act]
        if force:
            redo[:] = True
        if not redo.any():
            return
        rows = act[redo]
        near = near[redo]
        L = np.where(near, sim.edge_substep, self.coarse[rows])
        cap = np.where(near, sim.edge_max_substeps, sim.max_substeps) - nsub[rows]
        n = np.clip(np.ceil(speed[redo] * self.remaining[rows] / L), 1, np.maximum(cap, 1)).astype(np.int64)
        self.fine[rows] = near
        self.left[rows] = n
        # (dt / n exactly for a plan made at the start of the step: the coarse rule as it was)
        self.h[rows] = self.remaining[rows] / n

    def update(self, ev, act, nsub):
        """Before a later sub-step of the rovers ``act`` (``ev``: their evaluation there)."""
        self._plan(ev, act, nsub)

    def advance(self, act):
        """After a sub-step of the rovers ``act``."""
        self.left[act] -= 1
        self.remaining[act] -= self.h[act]


#: Relative drop of a rover's fastest hub speed between two evaluations that, near a DEM edge,
#: switches it to the short sub-steps (with a saturated loaded wheel, the other trigger).
EDGE_SLOWDOWN = 0.02


def take_rows(full, rows):
    """Rows ``rows`` of an array or of a (nested) dataclass of arrays."""
    if isinstance(full, np.ndarray):
        return full[rows]
    return replace(full, **{f.name: take_rows(getattr(full, f.name), rows) for f in fields(full)})


def scatter_rows(full, part, rows):
    """A copy of ``full`` (an array or a nested dataclass of arrays) with its rows ``rows``
    replaced by ``part``."""
    if isinstance(full, np.ndarray):
        out = full.copy()
        out[rows] = part
        return out
    return replace(
        full,
        **{f.name: scatter_rows(getattr(full, f.name), getattr(part, f.name), rows) for f in fields(full)},
    )
