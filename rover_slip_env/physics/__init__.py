"""rover_slip_env.physics: the EDRES quasi-static terramechanics, batch-first, no gymnasium.

Public names (``docs/physics.md`` section 7): :class:`Soil`, :func:`load_soil`,
:func:`available_soils`, :func:`normal_force`, :func:`sinkage`,
:func:`compaction_resistance`, :func:`bulldozing_resistance`, :func:`shear_force`,
:func:`slip_from_shear`, :func:`slip_ratio`, :func:`hub_speed`, :func:`contact_forces`,
:func:`single_wheel`; the Wong-Reece stress law (:mod:`.wong_reece`,
:func:`wong_reece_wheel_forces`, :func:`wong_reece_single_wheel`, ``single_wheel(law=...)``)
and the soil fit :func:`fit_soil` (:mod:`.fit`). Rover models: ``RoverSim(model="edres")``
(the paper's chain) and ``RoverSim(model="coupled")`` (:mod:`.coupled`, with the forward
per-wheel law :func:`wheel_forces`; ``docs/coupled-model.md``).
"""

from .. import _numba_cache  # noqa: F401  (first: its import installs the cache locators)
from . import terrain
from .coupled import CoupledSolution, MotorLimits, energy_terms, motor_torque_limit, solve_coupled
from .fit import FitResult, check_wheel_table, fit_soil
from .kinematics import SLIDE_SPEED, hub_speed, slip_ratio
from .rover import DEFAULT_ROVER, WHEEL_NAMES, Rover, RoverBatch, RoverError, available_rovers, load_rover
from .sinkage_state import DEFAULT_DIG_IN, DigInParams, fit_dig_in
from .soil import (
    DEFAULT_SOIL,
    GRAVITY,
    LAWS,
    WR_PARAMS,
    Soil,
    SoilBatch,
    SoilError,
    available_soils,
    load_soil,
)
from .statics import ContactForces, contact_forces, equilibrium_matrix, solve_contact_forces
from .stepper import MODELS, Drive, Evaluation, Placement, RoverSim, RoverState, StepInfo
from .terrain import Terrain, TerrainError, available_terrains, load_terrain
from .wheel import SingleWheelResult, WheelResponse, single_wheel, wheel_response
from .wheel_forward import V_EPS, WheelForces, smooth_sign, wheel_forces
from .wheel_soil import (
    bekker_k,
    bulldozing_resistance,
    compaction_resistance,
    contact_length,
    max_shear,
    normal_force,
    resultant_slip_from_shear,
    saturation_force,
    shear_force,
    shear_ratio,
    shear_ratio_inverse,
    sinkage,
    slip_from_shear,
)
from .wong_reece import (
    WongReeceWheelForces,
    wong_reece_forces_at_sinkage,
    wong_reece_single_wheel,
    wong_reece_wheel_forces,
)

__all__ = [
    "available_rovers",
    "available_soils",
    "available_terrains",
    "bekker_k",
    "bulldozing_resistance",
    "compaction_resistance",
    "contact_forces",
    "contact_length",
    "ContactForces",
    "CoupledSolution",
    "Drive",
    "energy_terms",
    "DEFAULT_ROVER",
    "DEFAULT_SOIL",
    "equilibrium_matrix",
    "Evaluation",
    "fit_soil",
    "FitResult",
    "check_wheel_table",
    "LAWS",
    "WR_PARAMS",
    "WongReeceWheelForces",
    "wong_reece_forces_at_sinkage",
    "wong_reece_single_wheel",
    "wong_reece_wheel_forces",
    "GRAVITY",
    "hub_speed",
    "load_rover",
    "load_soil",
    "load_terrain",
    "max_shear",
    "MODELS",
    "motor_torque_limit",
    "MotorLimits",
    "normal_force",
    "Placement",
    "resultant_slip_from_shear",
    "Rover",
    "RoverBatch",
    "RoverError",
    "RoverSim",
    "RoverState",
    "DigInParams",
    "DEFAULT_DIG_IN",
    "fit_dig_in",
    "saturation_force",
    "shear_force",
    "shear_ratio",
    "shear_ratio_inverse",
    "single_wheel",
    "SingleWheelResult",
    "sinkage",
    "SLIDE_SPEED",
    "smooth_sign",
    "solve_coupled",
    "slip_from_shear",
    "slip_ratio",
    "Soil",
    "SoilBatch",
    "SoilError",
    "solve_contact_forces",
    "StepInfo",
    "terrain",
    "Terrain",
    "TerrainError",
    "V_EPS",
    "WHEEL_NAMES",
    "wheel_forces",
    "WheelForces",
    "wheel_response",
    "WheelResponse",
]
