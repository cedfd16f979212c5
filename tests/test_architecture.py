"""The physics package never imports gymnasium (docs/physics.md, conventions)."""

import ast
import pathlib

import rover_slip_env.physics as physics


def test_physics_modules_do_not_import_gymnasium():
    folder = pathlib.Path(physics.__file__).parent
    files = sorted(folder.rglob("*.py"))  # the terrain subpackage too
    assert len(files) >= 8
    for path in files:
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                names = [node.module or ""]
                if node.level:  # relative: must stay inside the physics package
                    assert node.level == 1 or not (node.module or "").startswith("envs"), (path, node.module)
            for n in names:
                assert not n.startswith(("gymnasium", "gym", "stable_baselines3")), (path.name, n)
