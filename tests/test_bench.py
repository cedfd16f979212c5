"""The benchmark runs in a tiny configuration, so that it cannot rot (no timing asserted)."""

import json

from rover_slip_env.tools.bench import format_table, main, run_benchmark


def test_benchmark_tiny_configuration(tmp_path):
    res = run_benchmark(
        ["RoverSlip/FlatTraction-v0"],
        vector_sizes=(1, 4),
        single_steps=3,
        vector_steps=2,
        repeats=1,
        progress=False,
    )
    assert res["single_env_steps_per_s"]["RoverSlip/FlatTraction-v0"] > 0
    assert set(res["vector_env_steps_per_s"]) == {"1", "4"}
    assert all(v > 0 for v in res["raw_stepper_steps_per_s"].values())
    m = res["memory"]
    assert m["n_envs"] == 4 and m["peak_bytes"] > 0 and m["shared_terrain_bytes"] > 0
    assert 0 < res["startup_s"] < 120
    table = format_table(res)
    assert "vector env, N = 4" in table and "kB per sub-env" in table


def test_benchmark_cli_writes_json(tmp_path):
    out = tmp_path / "bench.json"
    assert (
        main(
            [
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
                "--json",
                str(out),
            ]
        )
        == 0
    )
    data = json.loads(out.read_text())
    assert data["vector_env_steps_per_s"]["2"] > 0
