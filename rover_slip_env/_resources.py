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


def read_named_toml(name_or_path, folder: Path, kind: str, error: type[Exception]) -> tuple[dict, str]:
    """The TOML table of a shipped ``<folder>/<name>.toml`` or of a path, and its stem.

    An unknown name raises ``error`` listing the available names; a missing path names it.
    """
    try:
        import tomllib
    except ModuleNotFoundError:  # Python 3.10
        import tomli as tomllib  # type: ignore[no-redef]

    p = Path(name_or_path)
    if p.suffix != ".toml" and not p.exists():
        p = folder / f"{name_or_path}.toml"
        if not p.exists():
            names = ", ".join(sorted(q.stem for q in folder.glob("*.toml")))
            raise error(f"unknown {kind} {str(name_or_path)!r}; available {kind}s: {names}")
    if not p.exists():
        raise error(f"{kind} file {str(p)!r} does not exist")
    if p.is_dir():
        raise error(f"{kind} file {str(p)!r} is a folder, not a TOML file")
    try:
        with open(p, "rb") as fh:
            return tomllib.load(fh), p.stem
    except tomllib.TOMLDecodeError as e:
        raise error(f"{kind} file {str(p)!r}: not valid TOML: {e}") from None
    except UnicodeDecodeError as e:
        raise error(f"{kind} file {str(p)!r}: not a text (UTF-8 TOML) file: {e}") from None


@cache
def config_dir() -> Path:
    """The ``configs/`` folder (soils, rovers, scenarios, env defaults)."""
    return _find("configs")


@cache
def terrain_dir() -> Path:
    """The ``terrains/`` folder of shipped DEMs."""
    return _find("terrains")
