"""numba's on-disk cache of this package, invalidated by a change to any of its compiled sources.

numba stamps a cached function with its own file only (a content hash in numba 0.68, the
modification time before). A compiled kernel here calls functions of other modules and reads
their constants (the env step calls the placement, the coupled solver, the reward terms...),
and numba folds both into the cached machine code. An edit to one of those modules therefore
left the old code running until the caller's own file changed: numba's documented limitation
("Cache invalidation fails to recognize changes in symbols defined in a different file";
numba issue #1833). It is how a development checkout runs, and passes its tests, on code that
is no longer in its sources.

:func:`install` puts, ahead of numba's own cache locators, three that serve only the functions
defined in this package: numba's in-tree, ``NUMBA_CACHE_DIR`` and user-wide locators, whose
stamp is numba's stamp plus :func:`sources_digest`, the SHA-256 of every ``.py`` file under
``physics/`` and ``envs/`` (where every compiled function and every module they import lives).
Any edit there recompiles the package's kernels at the next run (about two and a half
minutes of CPU); an installed, unedited package loads its cache as before. Functions of
other packages keep numba's own locators. ``NUMBA_CACHE_LOCATOR_CLASSES``, when set, is the
user's choice and wins (numba reads it instead of the list this changes).

Importing this module calls :func:`install`; ``rover_slip_env.physics`` and
``rover_slip_env.envs`` import it first, before any of their modules defines a compiled
function (``tests/test_numba_cache.py`` checks that a change to a called function in another
module is seen). It uses numba's cache classes
(``numba.core.caching``), which are not a public API: where they are missing it does
nothing, and numba's own per-file stamps apply.
"""

from __future__ import annotations

import functools
import hashlib
import os
from pathlib import Path

__all__ = ["install", "sources_digest"]

_ROOT = Path(__file__).resolve().parent
#: the sub-packages whose sources the compiled functions are built from
SOURCE_DIRS = ("physics", "envs")
_state: dict = {"installed": False, "digest": None}


def sources_digest() -> str:
    """SHA-256 (hex) of the paths and contents of every ``.py`` file under :data:`SOURCE_DIRS`
    (computed once per process, when numba builds the first cached function's cache: at the
    decoration, during the import). A file that cannot be read (an editor's lock link, a file
    removed by a checkout meanwhile) enters by its path alone: the digest never fails."""
    if _state["digest"] is None:
        h = hashlib.sha256()
        for p in sorted(f for d in SOURCE_DIRS for f in (_ROOT / d).rglob("*.py")):
            h.update(p.relative_to(_ROOT).as_posix().encode())
            h.update(b"\0")
            try:
                h.update(p.read_bytes())
            except OSError:
                h.update(b"unreadable")
            h.update(b"\0")
        _state["digest"] = h.hexdigest()
    return _state["digest"]


@functools.cache
def _dir_inside(directory: str) -> bool:
    try:
        return Path(directory).resolve().is_relative_to(_ROOT)
    except (OSError, ValueError):
        return False


def _inside(py_file) -> bool:
    """Whether ``py_file`` lies in this package (resolved once per directory)."""
    return _dir_inside(os.path.dirname(os.path.abspath(py_file)))


class _PackageStamp:
    """Mixin for a numba cache locator: only for this package's files; stamp = numba's stamp
    plus :func:`sources_digest`."""

    @classmethod
    def from_function(cls, py_func, py_file):
        if not _inside(py_file):
            return None
        return super().from_function(py_func, py_file)

    def get_source_stamp(self):
        return (super().get_source_stamp(), sources_digest())


def install() -> None:
    """Put the package's locators first in numba's list (once per process; see the module
    docstring). Does nothing where numba's cache classes are not as expected."""
    if _state["installed"]:
        return
    _state["installed"] = True
    try:
        from numba.core import caching

        impl = getattr(caching, "CacheImpl", None) or caching._CacheImpl  # (older numba: _CacheImpl)
        current = list(impl._locator_classes)
    except (ImportError, AttributeError):
        return
    ours = []
    for name in ("UserProvidedCacheLocator", "InTreeCacheLocator", "UserWideCacheLocator"):
        base = getattr(caching, name, None) or getattr(caching, "_" + name, None)  # (older: _Name)
        if isinstance(base, type) and hasattr(base, "from_function"):
            ours.append(type(f"RoverSlip{name}", (_PackageStamp, base), {"__module__": __name__}))
    impl._locator_classes = ours + current


install()  # on import: ``rover_slip_env.physics`` and ``.envs`` import this module first
