"""rover-slip-env: slip-aware locomotion of planetary rovers on loose soil.

``rover_slip_env.physics`` is the EDRES quasi-static terramechanics: it imports neither
gymnasium nor anything above it, and ``import rover_slip_env.physics`` works without
gymnasium installed.

The Gymnasium ids (``RoverSlip/...``, listed in ``rover_slip_env.ENV_IDS``) are registered
as soon as both this package and gymnasium are imported, in either order: at once when
gymnasium is already imported, otherwise right after gymnasium's own import (a one-shot
import hook). Importing this package alone therefore imports neither gymnasium nor numpy
(``rover-slip --help`` stays fast). ``gymnasium.make("rover_slip_env:RoverSlip/...")`` imports
the package itself, for processes that never imported it (SB3's SubprocVecEnv with the
``forkserver`` or ``spawn`` start method).
"""

from __future__ import annotations

import importlib
import sys
import warnings

__version__ = "0.1.0"

__all__ = ["ENV_IDS", "__version__"]

#: submodules that ``rover_slip_env.<name>`` imports on first access
_SUBMODULES = ("controllers", "envs", "physics", "render", "serialization", "tools", "wrappers")


def _register_envs() -> None:
    """Register the ids with gymnasium (importing ``rover_slip_env.envs`` registers them)."""
    if "rover_slip_env.envs" in sys.modules:  # imported, or being imported: it registers itself
        return
    try:
        importlib.import_module(".envs", __name__)
    except Exception as e:  # never break gymnasium's own import; say why the ids are missing
        warnings.warn(
            f"rover_slip_env: the RoverSlip/... environments are not registered: {type(e).__name__}: {e}",
            RuntimeWarning,
            stacklevel=2,
        )


class _LoaderThenRegister:
    """gymnasium's own loader, with the registration run after gymnasium's module has run."""

    def __init__(self, loader):
        self._loader = loader

    def create_module(self, spec):
        return self._loader.create_module(spec)

    def exec_module(self, module):
        # put the real loader back first: nothing after the import sees this wrapper
        module.__loader__ = self._loader
        if module.__spec__ is not None:
            module.__spec__.loader = self._loader
        self._loader.exec_module(module)
        _register_envs()

    def __getattr__(self, name):  # everything else (get_resource_reader, is_package, ...)
        return getattr(self._loader, name)


class _RegisterOnGymnasiumImport:
    """A ``sys.meta_path`` finder that only watches for ``import gymnasium``; it leaves
    ``sys.meta_path`` once gymnasium is found (not while it cannot be imported)."""

    _asking = False  # True while the other finders are asked (find_spec below recurses here)

    def find_spec(self, fullname, path=None, target=None):
        if fullname != "gymnasium" or self._asking:
            return None
        from importlib.util import find_spec

        self._asking = True
        try:
            spec = find_spec("gymnasium")  # the other finders: the real spec, None, or an error
        finally:
            self._asking = False
        if spec is None or spec.loader is None:
            return None
        _remove_hook()
        spec.loader = _LoaderThenRegister(spec.loader)
        return spec


def _remove_hook() -> None:
    # by class name: a reload of this package defines a new class
    sys.meta_path[:] = [f for f in sys.meta_path if type(f).__name__ != "_RegisterOnGymnasiumImport"]


if sys.modules.get("gymnasium") is not None:
    _register_envs()
else:
    _remove_hook()  # a re-import of this package installs one hook, not two
    sys.meta_path.insert(0, _RegisterOnGymnasiumImport())


def __getattr__(name: str):
    if name == "ENV_IDS":
        from .envs import ENV_IDS

        return ENV_IDS
    if name in _SUBMODULES:
        return importlib.import_module(f".{name}", __name__)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
