"""Layering: the physics runs without gymnasium; the library never imports the applications.

The real check runs interpreters in which gymnasium cannot be imported; the source-text
checks name the offending file and import when a module starts to break the layering.
"""

import ast
import pathlib
import subprocess
import sys
import textwrap

import pytest

import rover_slip_env

PACKAGE = pathlib.Path(rover_slip_env.__file__).parent
ROOT = PACKAGE.parent


def _python(code: str) -> subprocess.CompletedProcess:
    out = subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)], cwd=ROOT, capture_output=True, text=True, timeout=300
    )
    assert out.returncode == 0, out.stderr
    return out


def _imports(path: pathlib.Path):
    """(module, level) of every import statement of a file (level > 0: relative); for
    ``from M import a``, also ``M.a`` (``a`` may be a submodule)."""
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            yield from ((a.name, 0) for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            yield node.module or "", node.level
            for a in node.names:
                yield ".".join(filter(None, (node.module, a.name))), node.level


def test_physics_runs_where_gymnasium_cannot_be_imported_and_the_envs_follow_gymnasium():
    # one interpreter (each start imports the compiled physics: seconds):
    # 1. the package alone imports neither gymnasium nor numpy;
    # 2. a finder first on sys.meta_path refuses gymnasium, as if it were not installed: the
    #    physics imports and steps a rover on flat ground, the envs cannot be imported;
    # 3. gymnasium becomes importable and is imported AFTER the package: the ids are
    #    registered then (the other order, gymnasium first, is the next test), and the import
    #    hook leaves no trace on gymnasium or sys.meta_path.
    _python(
        """
        import sys

        import rover_slip_env

        assert "gymnasium" not in sys.modules and "numpy" not in sys.modules

        class NoGymnasium:
            def find_spec(self, name, path=None, target=None):
                if name.split(".")[0] in ("gymnasium", "gym"):
                    raise ModuleNotFoundError(f"No module named {name!r} (blocked)", name=name)
                return None

        blocker = NoGymnasium()
        sys.meta_path.insert(0, blocker)
        import rover_slip_env.physics as P

        rover = P.load_rover("iares")
        ground = P.terrain.flat(size=(20.0, 10.0), cell_size=0.1, origin=(-5.0, -5.0))
        sim = P.RoverSim([rover], ground)
        s0 = sim.initial_state(y=[0.0])
        s1, _ = sim.step(s0, [[0.5 * rover.max_wheel_rate] * 6], 0.5)
        x0, x1 = float(s0.pose[0, 0]), float(s1.pose[0, 0])
        assert x1 > x0, (x0, x1)  # it drove forward
        assert "gymnasium" not in sys.modules and "rover_slip_env.envs" not in sys.modules
        try:
            import rover_slip_env.envs  # noqa: F401
        except ModuleNotFoundError as e:
            assert e.name == "gymnasium", e
        else:
            raise AssertionError("gymnasium was not blocked")

        sys.meta_path.remove(blocker)
        import gymnasium

        assert set(rover_slip_env.ENV_IDS) <= set(gymnasium.registry), sorted(gymnasium.registry)
        assert type(gymnasium.__loader__).__name__ == "SourceFileLoader"
        assert gymnasium.__spec__.loader is gymnasium.__loader__
        assert not [f for f in sys.meta_path if "Gymnasium" in type(f).__name__]
        env = gymnasium.make("RoverSlip/FlatTraction-v1")
        obs, _ = env.reset(seed=0)
        assert env.observation_space.contains(obs)
        """
    )


def test_module_prefixed_id_imports_the_package_in_a_fresh_process():
    # gymnasium.make("module:id") imports the module first: what a subprocess needs that never
    # imported rover_slip_env (SubprocVecEnv with the forkserver / spawn start method); here
    # gymnasium is imported before the package, which then registers the ids at once
    _python(
        """
        import sys
        import gymnasium

        assert "rover_slip_env" not in sys.modules
        env = gymnasium.make("rover_slip_env:RoverSlip/FlatTraction-v0")
        assert "rover_slip_env" in sys.modules
        assert env.spec.id == "RoverSlip/FlatTraction-v0"
        obs, _ = env.reset(seed=1)
        assert env.observation_space.contains(obs)
        """
    )


@pytest.mark.slow  # ~50 s on 2 busy cores: each forkserver child imports the compiled physics
def test_subproc_vec_env_with_forkserver_on_the_module_prefixed_id():
    pytest.importorskip("stable_baselines3")
    # the parent never imports rover_slip_env; neither do the forkserver's children, until
    # gymnasium.make imports it for the "rover_slip_env:" id
    _python(
        """
        import functools
        import sys

        import gymnasium
        import numpy as np
        from stable_baselines3.common.vec_env import SubprocVecEnv

        if __name__ == "__main__":
            make = functools.partial(gymnasium.make, "rover_slip_env:RoverSlip/FlatTraction-v1")
            venv = SubprocVecEnv([make, make], start_method="forkserver")
            try:
                obs = venv.reset()
                assert obs.shape[0] == 2 and np.all(np.isfinite(obs))
                for _ in range(2):
                    obs, rew, done, infos = venv.step(np.zeros((2, *venv.action_space.shape), np.float32))
                assert np.all(np.isfinite(rew)) and len(infos) == 2
            finally:
                venv.close()
            assert "rover_slip_env" not in sys.modules
        """
    )


def test_physics_modules_do_not_import_gymnasium_or_the_layers_above():
    folder = PACKAGE / "physics"
    files = sorted(folder.rglob("*.py"))
    assert len(files) >= 8
    for path in files:
        depth = len(path.relative_to(folder).parts)  # 1: physics/x.py, 2: physics/sub/x.py
        for module, level in _imports(path):
            assert not module.startswith(("gymnasium", "gym", "stable_baselines3")), (path.name, module)
            assert not module.startswith("rover_slip_env.") or module.startswith("rover_slip_env.physics")
            # relative: inside the physics package, or a private helper of the root (_resources)
            if level > depth and module:  # (`from .. import x` is checked as module x)
                assert level == depth + 1 and module.startswith("_"), (path, level, module)


def test_the_library_never_imports_the_applications():
    # tools/ and cli.py are built on the library, never the other way round
    library = [PACKAGE / "__init__.py", *PACKAGE.glob("_*.py")]
    library += [p for sub in ("physics", "envs", "wrappers") for p in (PACKAGE / sub).rglob("*.py")]
    library += [PACKAGE / "controllers.py", PACKAGE / "render.py", PACKAGE / "serialization.py"]
    assert len(library) >= 20
    for path in library:
        package_depth = len(path.relative_to(PACKAGE).parts) - 1  # relative level that reaches the root
        for module, level in _imports(path):
            absolute = module if level == 0 else None
            if level == package_depth + 1:  # from the package root: `from ..tools import x`
                absolute = f"rover_slip_env.{module}"
            if absolute is None:
                continue
            assert not absolute.startswith(("rover_slip_env.tools", "rover_slip_env.cli")), (path, module)
