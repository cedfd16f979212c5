"""rover_slip_env.physics: the EDRES quasi-static terramechanics, batch-first, no gymnasium.

Public names (``shared/DESIGN.md`` section 7): :class:`Soil`, :func:`load_soil`,
:func:`available_soils`, :func:`normal_force`, :func:`sinkage`,
:func:`compaction_resistance`, :func:`bulldozing_resistance`, :func:`shear_force`,
:func:`slip_from_shear`, :func:`slip_ratio`, :func:`hub_speed`, :func:`contact_forces`,
:func:`single_wheel`.
"""

from .kinematics import SLIDE_SPEED, hub_speed, slip_ratio
from .soil import DEFAULT_SOIL, GRAVITY, Soil, SoilBatch, SoilError, available_soils, load_soil
from .statics import ContactForces, contact_forces, equilibrium_matrix, solve_contact_forces
from .wheel import SingleWheelResult, WheelResponse, single_wheel, wheel_response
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

__all__ = [
    "DEFAULT_SOIL",
    "GRAVITY",
    "SLIDE_SPEED",
    "ContactForces",
    "SingleWheelResult",
    "Soil",
    "SoilBatch",
    "SoilError",
    "WheelResponse",
    "available_soils",
    "bekker_k",
    "bulldozing_resistance",
    "compaction_resistance",
    "contact_forces",
    "contact_length",
    "equilibrium_matrix",
    "hub_speed",
    "load_soil",
    "max_shear",
    "normal_force",
    "resultant_slip_from_shear",
    "saturation_force",
    "shear_force",
    "shear_ratio",
    "shear_ratio_inverse",
    "single_wheel",
    "sinkage",
    "slip_from_shear",
    "slip_ratio",
    "solve_contact_forces",
    "wheel_response",
]

from .rover import DEFAULT_ROVER, WHEEL_NAMES, Rover, RoverBatch, RoverError, available_rovers, load_rover  # noqa: E402
from .stepper import Evaluation, Placement, RoverSim, RoverState, StepInfo  # noqa: E402

__all__ += [
    "DEFAULT_ROVER",
    "WHEEL_NAMES",
    "Evaluation",
    "Placement",
    "Rover",
    "RoverBatch",
    "RoverError",
    "RoverSim",
    "RoverState",
    "StepInfo",
    "available_rovers",
    "load_rover",
]

from . import terrain  # noqa: E402
from .terrain import Terrain, TerrainError, available_terrains, load_terrain  # noqa: E402

__all__ += ["Terrain", "TerrainError", "available_terrains", "load_terrain", "terrain"]
