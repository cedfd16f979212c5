"""The evaluation harness: scenario sets, reproducibility, resume, CLI errors."""

import csv
import textwrap

import numpy as np
import pytest

from rover_slip_env.tools.evaluate import (
    COLUMNS,
    episode_seed,
    evaluate,
    load_scenario_set,
    load_scenarios,
    main,
    read_rows,
)

TINY = """
[set]
description = "tiny test set"
episodes = 2
trace = "flat-dry"

[[scenario]]
name = "flat-dry"
group = "flat"
env_id = "RoverSlip/FlatTraction-v0"
seed = 11
env_kwargs = { soil = "dry_sand" }

[[grid]]
name = "step-{soil}-{step_height_R}R"
group = "step {soil}"
env_id = "RoverSlip/ObstacleCrossing-v0"
seed = 20
env_kwargs = { rover = "iares", task_options = { start_yaw_deg = [0.0, 0.0] } }

[grid.axes]
soil = ["dry_sand"]
step_height_R = [0.25, 0.5]
"""


@pytest.fixture
def tiny(tmp_path):
    p = tmp_path / "tiny.toml"
    p.write_text(TINY)
    return load_scenarios([p])


def _write(tmp_path, text, name="bad.toml"):
    p = tmp_path / name
    p.write_text(textwrap.dedent(text))
    return p


def test_shipped_sets_load():
    sets = load_scenarios(["blocking", "slopes", "randomized"])
    by = {s.name: s for s in sets}
    blk = by["blocking"].scenarios
    assert len(blk) == 45 and {s.params["rover"] for s in blk} == {"iares", "exomars", "exomader"}
    # step heights in wheel radii become metres for each rover
    ex = next(s for s in blk if s.name == "step-exomars-dry_sand-0.5R")
    assert ex.env_kwargs["task_options"]["step_heights"] == [pytest.approx(0.5 * 0.1425)]
    slopes = by["slopes"].scenarios
    assert {s.env_id for s in slopes} == {"RoverSlip/SlopeClimb-v0", "RoverSlip/CrossSlope-v0"}
    assert all(s.env_kwargs["task_options"]["angles_deg"] == [s.params["slope_deg"]] for s in slopes)
    assert {s.env_id for s in by["randomized"].scenarios} == {"RoverSlip/SoilRandomized-v0"}
    names = [s.name for st in sets for s in st.scenarios]
    assert len(names) == len(set(names))


def test_tiny_set_expands(tiny):
    (st,) = tiny
    assert [s.name for s in st.scenarios] == ["flat-dry", "step-dry_sand-0.25R", "step-dry_sand-0.5R"]
    assert [s.seed for s in st.scenarios] == [11, 20, 21]
    assert st.scenarios[2].env_kwargs["task_options"] == {"start_yaw_deg": [0.0, 0.0], "step_heights": [0.05]}


def test_episode_seed_is_documented_formula():
    s = episode_seed(1000, 3)
    assert s == int(np.random.SeedSequence([1000, 3]).generate_state(1)[0])
    assert s != episode_seed(1000, 4) and s != episode_seed(1001, 3)


@pytest.mark.parametrize(
    "text, match",
    [
        ("[sets]\n", "unknown key 'sets'"),
        ("[[scenario]]\nname='a'\nenv_id='RoverSlip/FlatTraction-v0'\nseed=1\nsed=2\n", "unknown key 'sed'"),
        (
            "[[scenario]]\nname='a'\nenv_id='RoverSlip/FlatTraction-v0'\nseed=1\nenv_kwargs={soill='x'}\n",
            "unknown key 'soill'",
        ),
        (
            "[[scenario]]\nname='a'\nenv_id='RoverSlip/FlatTraction-v0'\nseed=1\nenv_kwargs={obs_mode='state'}\n",
            "unknown key 'obs_mode'",
        ),
        ("[[scenario]]\nname='a'\nenv_id='RoverSlip/Nope-v0'\nseed=1\n", "env_id 'RoverSlip/Nope-v0'"),
        ("[[scenario]]\nname='a'\nenv_id='RoverSlip/FlatTraction-v0'\n", "missing key 'seed'"),
        ("[[scenario]]\nname='a'\nenv_id='RoverSlip/FlatTraction-v0'\nseed='1'\n", "must be an integer"),
        (
            "[[grid]]\nname='g{x}'\nenv_id='RoverSlip/FlatTraction-v0'\nseed=1\n[grid.axes]\nslope=[1.0]\n",
            "unknown axis 'slope'",
        ),
        (
            "[[grid]]\nname='g{nope}'\nenv_id='RoverSlip/SlopeClimb-v0'\nseed=1\n[grid.axes]\nslope_deg=[1.0]\n",
            "no axis named 'nope'",
        ),
        (
            "[set]\nepisods=3\n[[scenario]]\nname='a'\nenv_id='RoverSlip/FlatTraction-v0'\nseed=1\n",
            "'episods'",
        ),
        ("[set]\ntrace='zz'\n[[scenario]]\nname='a'\nenv_id='RoverSlip/FlatTraction-v0'\nseed=1\n", "'zz'"),
        (
            "[[scenario]]\nname='a'\nenv_id='RoverSlip/FlatTraction-v0'\nseed=1\n"
            "[[scenario]]\nname='a'\nenv_id='RoverSlip/FlatTraction-v0'\nseed=2\n",
            "duplicate scenario name 'a'",
        ),
        ("x = = 1", "not valid TOML"),
    ],
)
def test_scenario_validation_errors(tmp_path, text, match):
    p = _write(tmp_path, text)
    with pytest.raises(ValueError, match=match) as e:
        load_scenario_set(p)
    assert str(p) in str(e.value)


def _sorted_rows(path):
    rows = read_rows(path)
    return sorted(tuple(r[c] for c in COLUMNS) for r in rows)


def test_same_seeds_same_results(tiny, tmp_path):
    kw = dict(episodes=2, max_steps=12, progress=False, plots=False)
    ctrls = ["open_loop", "slip_control+heading"]
    a = evaluate(tiny, ctrls, tmp_path / "a", workers=2, **kw)
    b = evaluate(tiny, ctrls, tmp_path / "b", workers=1, **kw)
    assert a.n_run == b.n_run == 3 * 2 * 2
    ra, rb = _sorted_rows(a.csv_path), _sorted_rows(b.csv_path)
    assert ra == rb and len(ra) == 12
    # the two episodes of a scenario differ in seed (and the noise the sensors see)
    rows = read_rows(a.csv_path)
    seeds = {(r["scenario"], r["episode"]): r["seed"] for r in rows}
    assert seeds[("flat-dry", "0")] != seeds[("flat-dry", "1")]
    assert seeds[("flat-dry", "0")] == str(episode_seed(11, 0))


def test_resume_runs_nothing_twice(tiny, tmp_path):
    out = tmp_path / "r"
    runs = []
    kw = dict(episodes=2, max_steps=10, progress=False, workers=1, on_result=runs.append)
    first = evaluate(tiny, ["open_loop"], out, **kw)
    assert first.n_run == 6 and len(runs) == 6
    full = (out / "episodes.csv").read_text()
    assert (out / "summary.md").exists() and (out / "success.png").exists()
    assert (out / "traces" / "flat-dry__open_loop.csv").exists() and (out / "slip_traces.png").exists()
    runs.clear()
    again = evaluate(tiny, ["open_loop"], out, **kw)
    assert again.n_run == 0 and again.n_skipped == 6 and runs == []
    assert (out / "episodes.csv").read_text() == full
    # an interrupted run: two rows kept, the third cut mid-line; the rerun completes it
    lines = full.splitlines(keepends=True)
    (out / "episodes.csv").write_text("".join(lines[:3]) + lines[3][:20])
    resumed = evaluate(tiny, ["open_loop"], out, **kw)
    assert resumed.n_run == 4 and len(runs) == 4
    assert sorted((out / "episodes.csv").read_text().splitlines()) == sorted(full.splitlines())
    # more episodes later: only the new ones run
    runs.clear()
    more = evaluate(tiny, ["open_loop"], out, **{**kw, "episodes": 3})
    assert more.n_run == 3 and len(read_rows(out / "episodes.csv")) == 9


def test_changed_scenario_is_refused(tiny, tmp_path):
    out = tmp_path / "c"
    evaluate(tiny, ["open_loop"], out, episodes=1, max_steps=3, progress=False, plots=False, workers=1)
    changed = _write(tmp_path, TINY.replace("seed = 11", "seed = 12"), "tiny.toml")
    with pytest.raises(ValueError, match="different definition"):
        evaluate(
            load_scenarios([changed]), ["open_loop"], out, episodes=1, max_steps=3, progress=False, workers=1
        )


def test_cli(tmp_path, capsys):
    p = tmp_path / "tiny.toml"
    p.write_text(TINY)
    out = tmp_path / "cli"
    rc = main(
        ["--scenarios", str(p), "--controllers", "open_loop", "--controllers", "oracle", "--episodes", "1"]
        + ["--max-steps", "5", "--out", str(out), "--workers", "1", "--no-progress", "--no-plots"]
    )
    assert rc == 0
    rows = read_rows(out / "episodes.csv")
    assert {r["controller"] for r in rows} == {"open_loop", "oracle"} and len(rows) == 6
    assert all(r["termination"] == "max_steps" and r["steps"] == "5" for r in rows)
    summary = (out / "summary.md").read_text()
    assert "rover-slip eval --scenarios" in summary and "| tiny | oracle |" in summary
    assert main(["--scenarios", str(p), "--controllers", "nope", "--out", str(out), "--no-progress"]) == 2
    assert "unknown controller 'nope'" in capsys.readouterr().err
    bad = _write(tmp_path, "[[scenario]]\nname='a'\nenv_id='RoverSlip/FlatTraction-v0'\nseed=1\ncolour=2\n")
    assert main(["--scenarios", f"{p},{bad}", "--out", str(out), "--no-progress"]) == 2
    assert "unknown key 'colour'" in capsys.readouterr().err
    assert main(["--scenarios", "no_such_set", "--out", str(out), "--no-progress"]) == 2
    assert "not found" in capsys.readouterr().err


def test_sb3_policy_in_evaluation(tiny, tmp_path):
    sb3 = pytest.importorskip("stable_baselines3")
    import gymnasium as gym

    env = gym.make("RoverSlip/FlatTraction-v0", obs_mode="sensors", max_episode_steps=64)
    model = sb3.PPO("MlpPolicy", env, n_steps=128, batch_size=64, n_epochs=1, seed=0, device="cpu")
    model.learn(total_timesteps=256)
    model.save(tmp_path / "ppo_tiny.zip")
    spec = f"ppo:{tmp_path / 'ppo_tiny.zip'}"
    res = evaluate(
        tiny, [spec, "open_loop"], tmp_path / "sb3", episodes=1, max_steps=6, progress=False, workers=1
    )
    rows = read_rows(res.csv_path)
    assert sum(r["controller"] == spec for r in rows) == 3
    with open(res.csv_path, newline="") as fh:
        assert next(csv.reader(fh)) == list(COLUMNS)


def test_bad_env_kwargs_fail_before_running(tmp_path):
    p = _write(
        tmp_path,
        "[[scenario]]\nname='mud'\nenv_id='RoverSlip/FlatTraction-v0'\nseed=1\nenv_kwargs={soil='mud'}\n",
    )
    with pytest.raises(ValueError, match=r"scenario 'mud' .*mud"):
        evaluate(load_scenarios([p]), ["open_loop"], tmp_path / "o", episodes=1, progress=False, workers=1)
    assert not (tmp_path / "o" / "episodes.csv").exists()


def test_version_moves_every_scenario_to_the_v1_id(tiny, tmp_path):
    """``--version v1``: each scenario runs on its ``-v1`` id with its own keywords (same
    episode as that id made directly: the coupled model, the -v1 reward); a non-RoverSlip id is
    refused with the scenario's name."""
    import gymnasium as gym

    from rover_slip_env.tools.evaluate import episode_seed, run_episode, with_version

    moved = with_version(tiny, "v1")
    assert [sc.env_id for sc in moved[0].scenarios] == [
        sc.env_id.replace("-v0", "-v1") for sc in tiny[0].scenarios
    ]
    assert [sc.env_kwargs for sc in moved[0].scenarios] == [sc.env_kwargs for sc in tiny[0].scenarios]
    assert with_version(moved, "v0")[0].scenarios == tiny[0].scenarios  # round trip
    sc = moved[0].scenarios[0]
    row, _ = run_episode(sc, "open_loop", 0, max_steps=4)
    env = gym.make(sc.env_id, max_episode_steps=4, **sc.env_kwargs)
    env.reset(seed=episode_seed(sc.seed, 0))
    ret = 0.0
    for _ in range(4):
        _, r, *_ = env.step(np.ones(6, dtype=np.float32))
        ret += r
    assert env.unwrapped.core.sim.model == "coupled"
    env.close()
    assert float(row["return"]) == pytest.approx(ret, rel=1e-5)  # the CSV's 6 significant digits
    v0_row, _ = run_episode(tiny[0].scenarios[0], "open_loop", 0, max_steps=4)
    assert float(v0_row["return"]) != pytest.approx(ret, rel=0.05)  # the -v0 episode differs
    from dataclasses import replace

    odd = replace(tiny[0], scenarios=(replace(sc, name="odd", env_id="CartPole-v1"),))
    with pytest.raises(ValueError, match="scenario 'odd'"):  # (load_scenarios refuses it already)
        with_version([odd], "v1")


def test_outside_model_steps_are_counted_not_warned(tiny):
    """A -v1 episode that sinks a wheel beyond the model's validity (IARES on the DLR Mars
    simulant at Earth g, full rate): its row counts the steps the env flagged in
    info["wheel_invalid"], and the env's warning does not reach the console."""
    import warnings
    from dataclasses import replace

    import gymnasium as gym

    from rover_slip_env.envs import OutsideModelWarning
    from rover_slip_env.tools.evaluate import episode_seed, run_episode, with_version

    sc = with_version(tiny, "v1")[0].scenarios[0]
    sc = replace(sc, env_kwargs={"soil": "dlr_mars_simulant", "g": 9.81})
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        row, _ = run_episode(sc, "open_loop", 0, max_steps=12)
    assert not [w for w in rec if issubclass(w.category, OutsideModelWarning)]
    env = gym.make(sc.env_id, max_episode_steps=12, **sc.env_kwargs)
    with pytest.warns(OutsideModelWarning):  # the env itself warns (and run_episode left no filter)
        _, info = env.reset(seed=episode_seed(sc.seed, 0))
        flagged = int(info["wheel_invalid"].any())
        for _ in range(12):
            _, _, term, trunc, info = env.step(np.ones(6, dtype=np.float32))
            flagged += bool(info["wheel_invalid"].any())
            if term or trunc:
                break
    env.close()
    assert flagged > 0  # the case is outside the model (else this test shows nothing)
    assert int(row["outside_model_steps"]) == flagged


def test_writer_refuses_a_row_of_other_columns(tmp_path):
    """A row that lacks a column (a Ray worker on an older version) or has an unknown one is
    refused, not written with an empty field."""
    from rover_slip_env.tools.evaluate import COLUMNS, append_row

    row = {k: "1" for k in COLUMNS}
    append_row(tmp_path / "ok.csv", row)
    assert len(read_rows(tmp_path / "ok.csv")) == 1
    short = {k: v for k, v in row.items() if k != "outside_model_steps"}
    with pytest.raises(ValueError, match="missing \\['outside_model_steps'\\]"):
        append_row(tmp_path / "bad.csv", short)
    with pytest.raises(ValueError, match="unknown \\['colour'\\]"):
        append_row(tmp_path / "bad.csv", {**row, "colour": "red"})
