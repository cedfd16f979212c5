"""numba's cache of the package follows every change to its compiled sources (``_numba_cache``):
numba alone stamps a cached function with its own file, so a change to a function it calls
from another module left the old machine code running."""

import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import rover_slip_env
from rover_slip_env import _numba_cache

CALLER = """\
import numba as nb

from .callee import g


@nb.njit(cache=True)
def f():
    return g()
"""
CALLEE = """\
import numba as nb


@nb.njit(cache=True)
def g():
    return {value}
"""
RUN = textwrap.dedent("""\
    from pkg.physics.caller import f
    print(f(), sum(f.stats.cache_hits.values()))
""")


def _run(root: Path) -> tuple[int, int]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("NUMBA_CACHE")}
    cmd = [sys.executable, "-c", RUN]
    out = subprocess.run(cmd, cwd=root, env=env, capture_output=True, text=True, check=True)
    value, hits = out.stdout.split()
    return int(value), int(hits)


def test_a_change_to_a_called_function_in_another_module_recompiles_the_caller(tmp_path):
    """A package laid out as this one (its ``_numba_cache`` imported first by ``physics``): the
    caller's cache is reused while nothing changes, and a change to the callee's module alone,
    not to the caller's file, gives the new result."""
    pkg = tmp_path / "pkg"
    (pkg / "physics").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    shutil.copy(Path(_numba_cache.__file__), pkg / "_numba_cache.py")
    (pkg / "physics" / "__init__.py").write_text("from .. import _numba_cache  # noqa: F401\n")
    (pkg / "physics" / "caller.py").write_text(CALLER)
    callee = pkg / "physics" / "callee.py"
    callee.write_text(CALLEE.format(value=1))
    assert _run(tmp_path) == (1, 0)  # compiled and cached
    assert _run(tmp_path) == (1, 1)  # unchanged: loaded from the cache
    callee.write_text(CALLEE.format(value=2))
    assert _run(tmp_path)[0] == 2  # numba's own stamp (caller.py unchanged) would load 1 again
    assert _run(tmp_path) == (2, 1)


def test_the_package_kernels_are_stamped_with_the_sources_digest():
    from rover_slip_env.envs.step_kernel import post_step
    from rover_slip_env.physics.kernel.step import step_serial

    for kernel in (step_serial, post_step):  # one under physics/, one under envs/
        locator = kernel._cache._impl._locator
        assert type(locator).__module__ == "rover_slip_env._numba_cache", type(locator)
        stamp = locator.get_source_stamp()
        assert stamp[1] == _numba_cache.sources_digest()
    root = Path(rover_slip_env.__file__).parent
    dirs = [root / d for d in _numba_cache.SOURCE_DIRS]
    files = {p.relative_to(root).as_posix() for d in dirs for p in d.rglob("*.py")}
    assert "physics/kernel/coupled.py" in files and "envs/rewards.py" in files


def test_an_unreadable_source_enters_the_digest_by_its_path(tmp_path, monkeypatch):
    """An editor's lock link (``.#name.py`` -> a missing target) or a file removed meanwhile
    must not break the import: the digest takes its path alone."""
    pkg = tmp_path / "pkg"
    (pkg / "physics").mkdir(parents=True)
    (pkg / "physics" / "a.py").write_text("x = 1\n")
    monkeypatch.setattr(_numba_cache, "_ROOT", pkg)
    monkeypatch.setitem(_numba_cache._state, "digest", None)
    clean = _numba_cache.sources_digest()
    (pkg / "physics" / ".#a.py").symlink_to(pkg / "physics" / "missing")
    monkeypatch.setitem(_numba_cache._state, "digest", None)
    assert _numba_cache.sources_digest() != clean  # computed, and the link counted
