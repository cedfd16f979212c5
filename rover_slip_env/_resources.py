"""Where the shipped data (``configs/``, ``terrains/``) lies, installed or in a checkout."""

from __future__ import annotations

from functools import cache
from pathlib import Path


def _find(name: str) -> Path:
    here = Path(__file__).resolve().parent
    # installed wheel: data copied into the package (see pyproject's package-dir mapping)
    for cand in (here / name, here.parent / name):
        if cand.is_dir():
            return cand
    raise FileNotFoundError(f"cannot find the shipped folder {name!r} next to {here}")


@cache
def config_dir() -> Path:
    """The ``configs/`` folder (soils, rovers, scenarios, env defaults)."""
    return _find("configs")


@cache
def terrain_dir() -> Path:
    """The ``terrains/`` folder of shipped DEMs."""
    return _find("terrains")
