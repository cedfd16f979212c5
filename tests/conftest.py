import numpy as np
import pytest

from rover_slip_env.physics import Soil, load_soil

R_REF = 0.1  # m, the check-value wheel of docs/physics.md
B_REF = 0.1  # m


@pytest.fixture
def dry_sand() -> Soil:
    return load_soil("dry_sand")


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)
