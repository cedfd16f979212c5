"""The benchmark runs in a tiny configuration, so that it cannot rot (no timing asserted)."""

import json

import numpy as np

from rover_slip_env import cli
from rover_slip_env.tools.bench import format_table, run_benchmark, vector_autoreset_rate


def test_benchmark_tiny_configuration(tmp_path):
    res = run_benchmark(
        ["RoverSlip/FlatTraction-v0"],
        vector_sizes=(1, 4),
        single_steps=3,
        vector_steps=2,
        repeats=1,
        progress=False,
        compile_time=False,
    )
    assert res["single_env_steps_per_s"]["RoverSlip/FlatTraction-v0"] > 0
    assert set(res["vector_env_steps_per_s"]) == {"1", "4"}
    assert all(v > 0 for v in res["raw_stepper_steps_per_s"].values())
    m = res["memory"]
    assert m["n_envs"] == 4 and m["peak_bytes"] > 0 and m["shared_terrain_bytes"] > 0
    assert 0 < res["startup_s"] < 120
    r = res["memory_rss"]
    # the episode arrays alone hold more than 1 kB per row (forces, waypoints, diagnostics)
    assert r["n_envs"] == 4 and r["row_buffer_bytes_per_env"] > 1000
    assert r["rss_marginal_from"] == 2 and np.isfinite(r["rss_marginal_bytes_per_env"])
    assert set(res["env_layer_s_per_step"]) == {"single_N1", "vector_N4"}
    assert all(v > 0 for v in res["env_layer_s_per_step"].values())
    assert res["single_env_threads"] == 1 and res["vector_env_steps_per_s_per_core"]["4"] > 0
    a = res["vector_env_autoreset"]
    assert a["n_envs"] == 4 and a["episode_steps"] == 50 and a["env_steps_per_s"] > 0
    table = format_table(res)
    assert "vector env, N = 4" in table and "kB per sub-env" in table and "per core" in table
    assert "episodes of 50 steps" in table and "marginal resident growth" in table


def test_autoreset_rate_counts_the_episode_ends():
    # 4 envs truncated every 3 steps: about 4 / 3 episode ends per step (fewer with the
    # reset step of Gymnasium's next-step autoreset), never none
    a = vector_autoreset_rate("RoverSlip/FlatTraction-v0", 4, 6, 1, episode_steps=3)
    assert 0.5 <= a["episode_ends_per_step"] <= 4 / 3 + 1e-12 and a["env_steps_per_s"] > 0


def test_benchmark_cli_writes_json(tmp_path):
    out = tmp_path / "bench.json"
    assert (
        cli.main(
            [
                "bench",
                "--envs",
                "RoverSlip/FlatTraction-v0",
                "--sizes",
                "2",
                "--single-steps",
                "2",
                "--vector-steps",
                "2",
                "--repeats",
                "1",
                "--no-progress",
                "--no-compile-time",
                "--info",
                "lean",
                "--json",
                str(out),
            ]
        )
        == 0
    )
    data = json.loads(out.read_text())
    assert data["vector_env_steps_per_s"]["2"] > 0
    assert data["info"] == "lean" and "info='lean'" in format_table(data)


def test_row_buffer_bytes_counts_each_per_row_buffer_once():
    from rover_slip_env.envs.core import RoverSlipCore
    from rover_slip_env.tools.bench import row_buffer_bytes

    c3, c6 = RoverSlipCore(3, trajectory=False), RoverSlipCore(6, trajectory=False)
    b3, b6 = row_buffer_bytes(c3), row_buffer_bytes(c6)
    assert b6 == 2 * b3  # every counted buffer has one row per rover
    # at least the episode's per-wheel forces (6 x 3 float64) and the pose (3 float64) per row
    assert b3 >= 3 * (6 * 3 * 8 + 3 * 8)
    # the trajectory ring buffer (history x 3 float64 per row) is counted when kept
    assert row_buffer_bytes(RoverSlipCore(3)) - b3 == 3 * c3.history * 3 * 8


def test_backend_flag_errors_clearly_without_the_option():
    import inspect

    import pytest

    from rover_slip_env._cli import UserError
    from rover_slip_env.physics import RoverSim
    from rover_slip_env.tools.bench import check_backend

    check_backend(None)
    with pytest.raises(UserError, match="allowed: numpy, numba"):
        check_backend("cuda")
    if "backend" not in inspect.signature(RoverSim.__init__).parameters:
        with pytest.raises(UserError, match="no 'backend' option yet"):
            check_backend("numba")
    else:
        check_backend("numba")
