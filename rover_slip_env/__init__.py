"""rover-slip-env: slip-aware locomotion of planetary rovers on loose soil.

``rover_slip_env.physics`` is the EDRES quasi-static terramechanics (no gymnasium import).
"""

__version__ = "0.1.0"

# Gymnasium environments: registered on import (idempotent); rover_slip_env.ENV_IDS lists them.
from .envs import ENV_IDS  # noqa: E402

__all__ = ["ENV_IDS", "__version__"]
