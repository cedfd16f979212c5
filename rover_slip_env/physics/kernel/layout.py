"""Record layouts of the compiled stepper (:mod:`rover_slip_env.physics.kernel`).

The compiled step reads and writes numpy *structured* arrays, one record per rover (row), so
that a field is read by name (``rover.radius``, ``pl.frames[w, 1]``) inside numba code and a
whole batch crosses the Python/numba boundary as a handful of arguments. Units are SI, as in
the numpy reference (:mod:`..stepper`), whose names the fields keep.

Numba cannot hold a ``bool`` sub-array inside a record, so per-wheel flags are ``u1`` (0/1);
scalar flags are ``bool``.

Layouts
-------
ROVER_DTYPE     one row's rover and world parameters (packed once, from a RoverSim)
OPTIONS_DTYPE   the simulator options (one record, shared by all rows)
SOIL_DTYPE      one soil of the soil table (terrain soils, then one override slot per rover)
STATE_DTYPE     what a rover carries from step to step (pose, time, dig-in, warm start)
PLACEMENT_DTYPE one row's :class:`..stepper.Placement`
EVAL_DTYPE      one quasi-static evaluation: contact forces, wheel response, hub velocities,
                twist, drive (the fields of :class:`..stepper.Evaluation` flattened)
"""

from __future__ import annotations

import numpy as np

from ..soil import WR_PARAMS

#: Rover-model codes (``OPTIONS_DTYPE.model``), in the order of ``stepper.MODELS``.
MODEL_EDRES, MODEL_COUPLED = 0, 1
#: Wheel-soil law codes (``SOIL_DTYPE.law``), in the order of ``soil.LAWS``.
LAW_BEKKER_JANOSI, LAW_WONG_REECE = 0, 1

ROVER_DTYPE = np.dtype(
    [
        ("mass", "f8"),  # kg
        ("com", "f8", (3,)),  # m, body frame
        ("radius", "f8"),  # m, wheel radius R
        ("width", "f8"),  # m, wheel width b
        ("hub_xy", "f8", (6, 2)),  # m, body frame
        ("max_wheel_rate", "f8"),  # rad/s
        ("travel", "f8"),  # m, suspension travel
        ("stall_torque", "f8"),  # N m (inf: no limit)
        ("no_load_speed", "f8"),  # rad/s (inf: no limit)
        ("motor_power", "f8"),  # W (inf: no limit)
        ("g", "f8"),  # m/s^2
        ("terrain", "i8"),  # index into the terrain stack
        ("soil_override", "i8"),  # index into the soil table, -1: the terrain's soil map
        ("coarse_substep", "f8"),  # m, largest hub displacement per coarse sub-step
    ]
)

OPTIONS_DTYPE = np.dtype(
    [
        ("model", "i8"),  # MODEL_EDRES or MODEL_COUPLED
        ("slide_speed", "f8"),  # m/s
        ("max_substeps", "i8"),
        ("contact_samples", "i8"),
        ("golden_iters", "i8"),
        ("traction_iters", "i8"),
        ("v_eps", "f8"),  # m/s
        ("edge_on", "?"),  # edge refinement enabled (edge_kink is not None)
        ("edge_kink", "f8"),  # -, slope change per cell that makes an edge node
        ("edge_samples", "i8"),
        ("edge_substep", "f8"),  # m
        ("edge_max_substeps", "i8"),
        ("edge_slowdown", "f8"),  # -, stepper.EDGE_SLOWDOWN
        ("substep_reuse", "?"),  # EDRES on one horizontal plane: sub-steps reuse the first evaluation
        # the dig-in law (sinkage_state.DigInParams)
        ("drive_coeff", "f8"),
        ("drive_exponent", "f8"),
        ("brake_coeff", "f8"),
        ("brake_exponent", "f8"),
        ("brake_cap", "f8"),
        ("static_cap", "f8"),
        ("compaction_fraction", "f8"),
        ("relaxation_lengths", "f8"),
    ]
)

SOIL_DTYPE = np.dtype(
    [
        ("c", "f8"),  # Pa
        ("phi_deg", "f8"),  # deg
        ("rho", "f8"),  # kg/m^3
        ("n", "f8"),  # -
        ("k_c", "f8"),  # N/m^(n+1)
        ("k_phi", "f8"),  # N/m^(n+2)
        ("K", "f8"),  # m, shear deformation modulus
        ("phi", "f8"),  # rad
        ("tan_phi", "f8"),  # -
        ("K_p", "f8"),  # -, passive earth pressure coefficient
        ("shape_factor", "f8"),  # -, the Bekker wheel's sqrt(pi) G(n+1) / (sqrt(2) G(n+3/2)) (soil_law)
        ("side_wall", "?"),
        ("law", "i8"),  # LAW_BEKKER_JANOSI or LAW_WONG_REECE
    ]
    + [(p, "f8") for p in WR_PARAMS]
)

STATE_DTYPE = np.dtype(
    [
        ("pose", "f8", (3,)),  # x [m], y [m], yaw [rad]
        ("time", "f8"),  # s
        ("dig_in", "f8", (6,)),  # m (coupled model; 0 on EDRES)
        # the coupled model's warm start (RoverSim._warm_*) and the edge rule's memory
        ("warm_q", "f8", (12,)),
        ("warm_ok", "?"),
        ("warm_cmd", "f8", (6,)),  # rad/s
        ("warm_mlim", "u1", (6,)),
        ("edge_speed", "f8"),  # m/s, fastest hub speed at the last evaluation
    ]
)

PLACEMENT_DTYPE = np.dtype(
    [
        ("origin", "f8", (3,)),  # m, body reference point B
        ("rotation", "f8", (3, 3)),  # body axes as columns (bx, by, nz)
        ("com", "f8", (3,)),  # m
        ("hubs", "f8", (6, 3)),  # m
        ("contacts", "f8", (6, 3)),  # m
        ("frames", "f8", (6, 3, 3)),  # rows n, t, l of each wheel
        ("in_reach", "u1", (6,)),
        ("suspension", "f8", (6,)),  # m
        ("soil_index", "i8", (6,)),  # index into the soil table
        ("inside", "?"),
    ]
)

EVAL_DTYPE = np.dtype(
    [
        # contact forces (statics.ContactForces)
        ("forces", "f8", (6, 3)),  # N, (Fn, Ft, Fl) per wheel
        ("loaded", "u1", (6,)),
        ("stable", "?"),
        ("residual", "f8"),
        # wheel response (wheel.WheelResponse on EDRES, wheel_forward.WheelForces coupled)
        ("sinkage", "f8", (6,)),  # m
        ("R_r", "f8", (6,)),  # N
        ("R_b", "f8", (6,)),  # N
        ("F_t_shear", "f8", (6,)),  # N
        ("F_l_shear", "f8", (6,)),  # N
        ("xi", "f8", (6,)),  # rad (EDRES)
        ("sigma", "f8", (6,)),  # -
        ("slip", "f8", (6,)),  # -
        ("lateral_slip", "f8", (6,)),  # -
        ("saturated", "u1", (6,)),
        ("v_t", "f8", (6,)),  # m/s (EDRES)
        ("v_l", "f8", (6,)),  # m/s (EDRES)
        # kinematics
        ("hub_velocity", "f8", (6, 3)),  # m/s, world frame
        ("twist", "f8", (6,)),  # V at G [m/s], Omega [rad/s], world frame
        ("traction_limited", "?"),
        # drive (stepper.Drive)
        ("torque", "f8", (6,)),  # N m
        ("wheel_rate", "f8", (6,)),  # rad/s
        ("power", "f8", (6,)),  # W
        ("motor_limited", "u1", (6,)),
        ("newton_iterations", "i8"),
        ("dig_in_target", "f8", (6,)),  # m
        ("dig_in_speed", "f8", (6,)),  # m/s
        ("dig_in_length", "f8", (6,)),  # m
        ("dig_in_capped", "u1", (6,)),
    ]
)


def pack_rovers(sim, rows=None) -> np.ndarray:
    """ROVER_DTYPE records of a :class:`..stepper.RoverSim`'s rovers, or of rows ``rows``
    (indices) only (copied: later changes of the sim's soils, gravity or terrain index need a
    new pack of the rows they touch, :meth:`.sim.CompiledStepper.invalidate`)."""
    rb = sim.rover
    idx = np.arange(sim.n) if rows is None else np.asarray(rows, dtype=np.int64)
    out = np.zeros(len(idx), ROVER_DTYPE)
    for f in ("mass", "com", "radius", "width", "hub_xy", "max_wheel_rate", "travel"):
        out[f] = getattr(rb, f)[idx]
    out["stall_torque"] = rb.stall_torque[idx]
    out["no_load_speed"] = rb.no_load_speed[idx]
    out["motor_power"] = rb.motor_power[idx]
    out["g"] = sim.g[idx]
    out["terrain"] = sim.terrain_index[idx]
    nt = len(sim.world.soils)
    out["soil_override"] = np.where(sim._override[idx], nt + idx, -1)
    out["coarse_substep"] = rb.radius[idx] / 4 if sim.max_substep is None else sim.max_substep
    return out


def pack_options(sim) -> np.ndarray:
    """The OPTIONS_DTYPE record (shape ()) of a RoverSim."""
    from ..stepper import EDGE_SLOWDOWN, MODELS

    o = np.zeros((), OPTIONS_DTYPE)
    o["model"] = list(MODELS).index(sim.model)
    for f in ("slide_speed", "max_substeps", "contact_samples", "golden_iters", "traction_iters", "v_eps"):
        o[f] = getattr(sim, f)
    o["edge_on"] = sim.edge_kink is not None
    o["edge_kink"] = np.nan if sim.edge_kink is None else sim.edge_kink
    o["edge_samples"] = sim.edge_samples
    o["edge_substep"] = sim.edge_substep
    o["edge_max_substeps"] = sim.edge_max_substeps
    o["edge_slowdown"] = EDGE_SLOWDOWN
    o["substep_reuse"] = getattr(sim, "_substep_reuse", True)
    d = sim.dig_in
    for f in (
        "drive_coeff", "drive_exponent", "brake_coeff", "brake_exponent", "brake_cap", "static_cap",
        "compaction_fraction", "relaxation_lengths",
    ):
        o[f] = getattr(d, f)
    return o


def pack_soils(soils) -> np.ndarray:
    """SOIL_DTYPE records of a sequence of Soil (e.g. ``RoverSim.soils``: the terrains' soils
    then the per-rover overrides, the table ``Placement.soil_index`` indexes)."""
    from ..soil import SoilBatch

    return pack_soil_table(SoilBatch.stack(soils))


def pack_soil_table(batch, index=None) -> np.ndarray:
    """SOIL_DTYPE records of a (S,) :class:`..soil.SoilBatch` (``RoverSim._soil_batch``, the
    table of ``RoverSim.soils``), or of its entries ``index`` only: array operations, no
    Python per soil."""
    from ..soil import LAWS
    from .soil_law import shape_factors

    idx = np.arange(batch.shape[0]) if index is None else np.asarray(index, dtype=np.int64)
    out = np.zeros(len(idx), SOIL_DTYPE)
    for name in SOIL_DTYPE.names:
        if name == "law":
            names, inv = np.unique(batch.law[idx], return_inverse=True)
            out[name] = np.array([LAWS.index(str(v)) for v in names], dtype=np.int64)[inv.ravel()]
        elif name == "shape_factor":
            out[name] = shape_factors(np.ascontiguousarray(batch.n[idx], dtype=np.float64))
        else:
            out[name] = getattr(batch, name)[idx]
    return out


def placement_to_records(pl) -> np.ndarray:
    """PLACEMENT_DTYPE records of a numpy :class:`..stepper.Placement` (for tests and for
    feeding a numpy placement to the compiled evaluation)."""
    out = np.zeros(len(pl.origin), PLACEMENT_DTYPE)
    for name in PLACEMENT_DTYPE.names:
        out[name] = getattr(pl, name)
    return out


def placement_from_records(rec: np.ndarray):
    """The numpy :class:`..stepper.Placement` of PLACEMENT_DTYPE records."""
    from ..stepper import Placement

    kw = {name: np.array(rec[name]) for name in PLACEMENT_DTYPE.names}
    kw["in_reach"] = kw["in_reach"].astype(bool)
    return Placement(**kw)


def placement_views(rec: np.ndarray):
    """A numpy :class:`..stepper.Placement` whose arrays are views of the PLACEMENT_DTYPE
    records ``rec`` (no copy: it follows what is written into them; ``in_reach`` as bool)."""
    from ..stepper import Placement

    kw = {name: rec[name] for name in PLACEMENT_DTYPE.names}
    kw["in_reach"] = kw["in_reach"].view(np.bool_)
    return Placement(**kw)


def state_records(state, sim=None) -> np.ndarray:
    """STATE_DTYPE records of a :class:`..stepper.RoverState` (with the sim's warm start and
    edge memory when ``sim`` is given)."""
    out = np.zeros(len(state.time), STATE_DTYPE)
    out["pose"] = state.pose
    out["time"] = state.time
    if state.dig_in is not None:
        out["dig_in"] = state.dig_in
    if sim is not None:
        out["warm_q"] = sim._warm_q
        out["warm_ok"] = sim._warm_ok
        out["warm_cmd"] = sim._warm_cmd
        out["warm_mlim"] = sim._warm_mlim
        out["edge_speed"] = sim._edge_speed
    return out
