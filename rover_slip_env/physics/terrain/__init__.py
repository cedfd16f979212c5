"""Terrain package (transitional: everything still lives in :mod:`.grid`)."""

from .grid import *  # noqa: F401,F403
from .grid import __all__  # noqa: F401
