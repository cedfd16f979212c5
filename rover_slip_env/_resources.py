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


def read_toml(path, kind: str, error: type[Exception] = ValueError) -> dict:
    """The table of one TOML file; every failure raises ``error`` naming the file.

    The one reader of the project's TOML files (rovers, soils, env defaults, scenario sets):
    a missing file, a folder, invalid TOML or a non-UTF-8 file is refused with the path and
    what is wrong (``kind`` names what the file should hold, e.g. ``"rover"``).
    """
    try:
        import tomllib
    except ModuleNotFoundError:  # Python 3.10
        import tomli as tomllib  # type: ignore[no-redef]

    p = Path(path)
    if not p.exists():
        raise error(f"{kind} file {str(p)!r} does not exist")
    if p.is_dir():
        raise error(f"{kind} file {str(p)!r} is a folder, not a TOML file")
    try:
        with open(p, "rb") as fh:
            return tomllib.load(fh)
    except tomllib.TOMLDecodeError as e:
        raise error(f"{kind} file {str(p)!r}: not valid TOML: {e}") from None
    except UnicodeDecodeError as e:
        raise error(f"{kind} file {str(p)!r}: not a text (UTF-8 TOML) file: {e}") from None


def resolve_named(name_or_path, folder: Path, kind: str, error: type[Exception]) -> Path:
    """The path of a shipped ``<folder>/<name>.toml`` or of a given path.

    An unknown name raises ``error`` listing the available names.
    """
    p = Path(name_or_path)
    if p.suffix != ".toml" and not p.exists():
        p = folder / f"{name_or_path}.toml"
        if not p.exists():
            names = ", ".join(sorted(q.stem for q in folder.glob("*.toml")))
            raise error(f"unknown {kind} {str(name_or_path)!r}; available {kind}s: {names}")
    return p


def read_named_toml(name_or_path, folder: Path, kind: str, error: type[Exception]) -> tuple[dict, str]:
    """The TOML table of a shipped ``<folder>/<name>.toml`` or of a path, and its stem.

    An unknown name raises ``error`` listing the available names; a missing path names it.
    """
    p = resolve_named(name_or_path, folder, kind, error)
    return read_toml(p, kind, error), p.stem


def load_named_toml(name_or_path, folder: Path, kind: str, error: type[Exception], build):
    """``build(table, stem)`` of :func:`read_named_toml`'s table; an ``error`` raised while
    building (an unknown key, a value out of range) is re-raised prefixed with the file's path,
    so that every message names the file and the field."""
    p = resolve_named(name_or_path, folder, kind, error)
    data = read_toml(p, kind, error)
    try:
        return build(data, p.stem)
    except error as e:
        raise error(f"{kind} file {str(p)!r}: {e}") from None


@cache
def config_dir() -> Path:
    """The ``configs/`` folder (soils, rovers, scenarios, env defaults)."""
    return _find("configs")


@cache
def terrain_dir() -> Path:
    """The ``terrains/`` folder of shipped DEMs."""
    return _find("terrains")
