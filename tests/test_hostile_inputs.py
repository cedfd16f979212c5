"""Hostile inputs (issue 15): every malformed or out-of-domain input the issue lists is refused
with an error naming the field and the bad value (not checked word for word), nothing is
unpickled without trust, and a killed evaluation leaves no worker behind.

``CASES`` is the table: an id, a thunk that must raise, and the substrings (field, value)
its message must contain. The kill test is marked slow (it spawns an evaluation)."""

from __future__ import annotations

import base64
import importlib.util
import json
import os
import pickle
import shutil
import signal
import subprocess
import sys
import textwrap
import time
import zipfile
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import rover_slip_env  # noqa: F401
from rover_slip_env.physics import Rover, Soil, load_rover, load_soil
from rover_slip_env.physics.terrain import Terrain, flat, load_npz, load_terrain, save_npz

ROOT = Path(__file__).resolve().parents[1]
POLICY = ROOT / "rover_slip_env" / "assets" / "policy"
SOIL = dict(c=0.0, phi_deg=30.0, rho=1500.0, n=1.0, k_c=1000.0, k_phi=8e5, K=0.01)
IARES = load_rover("iares")
ROVER = {f: getattr(IARES, f) for f in ("mass", "com", "wheel_radius", "wheel_width", "hub_xy",
                                         "max_wheel_rate", "suspension_travel")}  # fmt: skip


def _train():
    name = "rover_slip_train_hostile"
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, ROOT / "train" / "train.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


def soil(**kw):
    return Soil(**{**SOIL, **kw})


def rover(**kw):
    return Rover(**{**ROVER, **kw})


def env(**kw):
    task = kw.pop("_id", "RoverSlip/FlatTraction-v0")
    return gym.make(task, **kw)


def sim(**opts):
    return env(sim_options=opts)


def step_with(action):
    e = env()
    e.reset(seed=0)
    return e.step(action)


def hp(**entry):
    return _train().validate_hyperparams("ppo", entry)


def hp_sac(**entry):
    return _train().validate_hyperparams("sac", entry)


def file_case(name, text_or_bytes, loader):
    """A thunk writing ``text_or_bytes`` to a temporary file ``name`` and loading it."""

    def run(tmp):
        p = tmp / name
        if isinstance(text_or_bytes, bytes):
            p.write_bytes(text_or_bytes)
        else:
            p.write_text(textwrap.dedent(text_or_bytes))
        return loader(p)

    run.needs_tmp = True
    run.fname = name
    return run


def scenario_file(body):
    from rover_slip_env.tools.evaluate import load_scenario_set

    text = 'env_id = "RoverSlip/FlatTraction-v0"\n' + body
    return file_case("hostile_set.toml", "[[scenario]]\n" + text, load_scenario_set)


def alias_bomb(levels=9):
    lines = ["default:", "  n_timesteps: 100", "  env_kwargs:", '    a0: &a0 ["lol","lol","lol","lol","lol"]']
    for i in range(1, levels):
        lines.append(f"    a{i}: &a{i} [" + ",".join([f"*a{i - 1}"] * 9) + "]")
    return "\n".join(lines) + "\n"


def truncated_npz(p):
    save_npz(flat(size=(2.0, 2.0)), p.with_suffix(".full.npz"))
    b = p.with_suffix(".full.npz").read_bytes()
    p.write_bytes(b[: len(b) // 3])
    return load_npz(p)


ZERO_TRACK = tuple((x, 0.3) for x, _y in IARES.hub_xy)

#: (id, thunk, substrings the error must contain). A thunk with ``needs_tmp`` gets tmp_path
#: and must also name its file (``fname``).
CASES = [
    # --- soil: types before values, physical-sanity bounds ---------------------------------
    ("soil k_c=0 k_phi=1e-300", lambda: soil(k_c=0.0, k_phi=1e-300), ["k_phi", "1e-300"]),
    ("soil k_phi=100 k_c=0", lambda: soil(k_c=0.0, k_phi=100.0), ["k_phi", "100"]),
    ("soil n=50", lambda: soil(n=50.0), ["'n'", "50"]),
    ("soil n=0", lambda: soil(n=0.0), ["'n'", "0.0"]),
    ("soil c<0", lambda: soil(c=-1.0), ["'c'", "-1"]),
    ("soil phi 95", lambda: soil(phi_deg=95.0), ["phi_deg", "95"]),
    ("soil rho 1e6", lambda: soil(rho=1e6), ["rho", "1000000"]),
    ("soil K=0", lambda: soil(K=0.0), ["'K'", "0.0"]),
    ("soil c string", lambda: soil(c="abc"), ["'c'", "'abc'"]),
    ("soil assumed str", lambda: Soil.from_mapping({**SOIL, "assumed": "rho"}), ["assumed", "'rho'"]),
    ("soil = 5", lambda: load_soil(5), ["soil", "5"]),
    ("soil TOML syntax", file_case("s.toml", "c = = 1\n", load_soil), ["s.toml", "TOML"]),
    ("soil binary file", file_case("b.toml", b"\x00\xff\xfe\x81", load_soil), ["b.toml"]),
    # --- rover -------------------------------------------------------------------------------
    ("rover mass 1e30", lambda: rover(mass=1e30), ["mass", "1e+30"]),
    ("rover wheel_radius 1e-6", lambda: rover(wheel_radius=1e-6), ["wheel_radius", "1e-06"]),
    ("rover zero track", lambda: rover(hub_xy=ZERO_TRACK), ["hub_xy", "track", "0 m"]),
    ("rover mass string", lambda: rover(mass="heavy"), ["mass", "'heavy'"]),
    ("rover com NaN", lambda: rover(com=(0.0, 0.0, float("nan"))), ["com", "nan"]),
    ("rover = 5", lambda: load_rover(5), ["rover", "5"]),
    ("rover TOML syntax", file_case("r.toml", "mass = [\n", load_rover), ["r.toml", "TOML"]),
    ("env rover = 5", lambda: env(rover=5), ["rover", "5"]),
    ("env zero-track rover", lambda: env(rover=rover(hub_xy=ZERO_TRACK)), ["hub_xy", "track"]),
    # --- terrain -----------------------------------------------------------------------------
    ("terrain height 1e15", lambda: Terrain(np.full((3, 3), 1e15), 0.1), ["heights", "1000000000000000.0"]),
    ("terrain size 1e5 x 1e5", lambda: flat(size=(1e5, 1e5)), ["size", "100000", "nodes"]),
    ("terrain cell 0", lambda: flat(cell_size=0.0), ["cell_size", "0"]),
    ("truncated npz", file_case("t.npz", b"", truncated_npz), ["t.npz"]),
    ("terrain TOML syntax", file_case("tt.toml", "name = [\n", load_terrain), ["tt.toml", "TOML"]),
    ("terrain binary", file_case("tb.toml", b"\xff\xfe\x00\x81", load_terrain), ["tb.toml"]),
    ("env terrain = 5", lambda: env(terrain=5), ["terrain", "5"]),
    # --- env keywords and sim_options ----------------------------------------------------------
    ("env soil = 5", lambda: env(soil=5), ["soil", "5"]),
    ("env reward_weights list", lambda: env(reward_weights=[1, 2]), ["reward_weights", "[1, 2]"]),
    ("env dt -1", lambda: env(dt=-1), ["dt", "-1"]),
    ("sim contact_samples 0", lambda: sim(contact_samples=0), ["contact_samples", "0"]),
    ("sim contact_samples 1", lambda: sim(contact_samples=1), ["contact_samples", "1"]),
    ("sim max_substep 0", lambda: sim(max_substep=0.0), ["max_substep", "0.0"]),
    ("sim max_substep <0", lambda: sim(max_substep=-0.01), ["max_substep", "-0.01"]),
    ("sim max_substeps 0", lambda: sim(max_substeps=0), ["max_substeps", "0"]),
    ("sim traction_iters 0", lambda: sim(traction_iters=0), ["traction_iters", "0"]),
    ("sim slide_speed <0", lambda: sim(slide_speed=-0.1), ["slide_speed", "-0.1"]),
    ("sim contact_samples str", lambda: sim(contact_samples="25"), ["contact_samples", "'25'"]),
    ("sim unknown option", lambda: sim(bogus=1), ["bogus"]),
    ("sim_options = 5", lambda: env(sim_options=5), ["sim_options", "5"]),
    (
        "angles_deg = 5.0",
        lambda: env(_id="RoverSlip/SlopeClimb-v0", task_options={"angles_deg": 5.0}),
        ["angles_deg", "5.0"],
    ),  # fmt: skip
    (
        "angles_deg = 'abc'",
        lambda: env(_id="RoverSlip/SlopeClimb-v0", task_options={"angles_deg": "abc"}),
        ["angles_deg", "'abc'"],
    ),  # fmt: skip
    ("task_options = 5", lambda: env(task_options=5), ["task_options", "5"]),
    (
        "SoilRandomized ranges reach k <= 0",
        lambda: env(
            _id="RoverSlip/SoilRandomized-v0",
            task_options={
                "ranges": {
                    "k_c": {"mode": "shift", "low": -1e9, "high": 0.0},
                    "k_phi": {"mode": "shift", "low": -1e10, "high": 0.0},
                }
            },
        ),  # fmt: skip
        ["ranges", "k_phi", "k_c"],
    ),
    ("complex action", lambda: step_with(np.ones(6, dtype=complex)), ["action", "complex"]),
    ("string action", lambda: step_with(np.array(["1"] * 6)), ["action", "<U1"]),
    ("object action", lambda: step_with(np.array([1.0] * 6, dtype=object)), ["action", "object"]),
    # --- scenario sets (rover-slip eval) --------------------------------------------------------
    ("scenario params = 5", scenario_file('name = "a"\nseed = 1\nparams = 5\n'), ["params", "5"]),
    ("scenario seed = -1", scenario_file('name = "a"\nseed = -1\n'), ["seed", "-1"]),
    ("scenario name newline", scenario_file('name = "a\\nb"\nseed = 1\n'), ["name", "'a\\nb'", "control"]),
    (
        "scenario soil tab",
        scenario_file('name = "a"\nseed = 1\nenv_kwargs = { soil = "dry\\tsand" }\n'),
        ["soil", "'dry\\tsand'"],
    ),  # fmt: skip
    ("scenario TOML syntax", scenario_file("name = \n"), ["hostile_set.toml", "TOML"]),
    (
        "scenario binary",
        file_case(
            "bin.toml",
            b"\xff\xfe\x00\x81",
            lambda p: __import__("rover_slip_env.tools.evaluate", fromlist=["x"]).load_scenario_set(p),
        ),
        ["bin.toml"],
    ),  # fmt: skip
    # --- hyperparameters (train/train.py) ----------------------------------------------------------
    ("learning_rate -1", lambda: hp(learning_rate=-1.0), ["learning_rate", "-1"]),
    ("learning_rate 0", lambda: hp(learning_rate=0.0), ["learning_rate", "0.0"]),
    ("learning_rate lin_-3", lambda: hp(learning_rate="lin_-3"), ["learning_rate", "lin_-3"]),
    ("ent_coef < 0", lambda: hp(ent_coef=-0.1), ["ent_coef", "-0.1"]),
    ("clip_range 0", lambda: hp(clip_range=0.0), ["clip_range", "0.0"]),
    ("clip_range < 0", lambda: hp(clip_range=-0.2), ["clip_range", "-0.2"]),
    ("max_grad_norm 0", lambda: hp(max_grad_norm=0.0), ["max_grad_norm", "0.0"]),
    ("clip_obs < 0", lambda: hp(normalize={"clip_obs": -1.0}), ["clip_obs", "-1"]),
    ("epsilon 0", lambda: hp(normalize={"epsilon": 0.0}), ["epsilon", "0.0"]),
    ("n_steps 1e12", lambda: hp(n_steps="1e12"), ["n_steps", "1e12"]),
    ("buffer_size 1e12", lambda: hp_sac(buffer_size="1e12"), ["buffer_size", "1e12"]),
    ("net_arch [1e9]", lambda: hp(policy_kwargs={"net_arch": ["1e9"]}), ["net_arch", "1000000000"]),
    ("gamma 1.5", lambda: hp(gamma=1.5), ["gamma", "1.5"]),
    (
        "YAML alias bomb",
        file_case("bomb.yml", alias_bomb(), lambda p: _train().load_hyperparams("ppo", "RoverSlip/X-v0", p)),
        ["bomb.yml", "alias"],
    ),
]


@pytest.mark.parametrize("case_id, thunk, needles", CASES, ids=[c[0] for c in CASES])
def test_hostile_input_is_refused_naming_field_and_value(case_id, thunk, needles, tmp_path):
    t0 = time.perf_counter()
    with pytest.raises((ValueError, FileNotFoundError)) as exc:
        thunk(tmp_path) if getattr(thunk, "needs_tmp", False) else thunk()
    msg = str(exc.value)
    assert "\n" not in msg.strip() or case_id.startswith("scenario TOML"), msg  # one line (TOML may quote)
    for n in needles:
        assert n in msg, f"{case_id}: {n!r} not in {msg!r}"
    assert time.perf_counter() - t0 < 20.0  # no 144 s alias expansion, no 29 TiB allocation


def test_table_counts():
    # the README / docs/reliability.md quote this count
    assert len(CASES) == 69


def test_shipped_configs_are_inside_the_bounds():
    from rover_slip_env.physics import available_soils
    from rover_slip_env.physics.rover import available_rovers

    for s in available_soils():
        load_soil(s)
    for r in available_rovers():
        load_rover(r)
    for eid in rover_slip_env.ENV_IDS:
        gym.make(eid).close()


# --- pickles -----------------------------------------------------------------------------------
class _Payload:
    """Unpickling this touches ``path`` (what an os.system payload would do, harmlessly)."""

    def __init__(self, path):
        self.path = str(path)

    def __reduce__(self):
        return (Path.touch, (Path(self.path),))


def _hostile_zip(src: Path, dst: Path, marker: Path, key: str) -> None:
    """A copy of the model zip whose data entry ``key`` is a pickle running the payload."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for item in zin.infolist():
            raw = zin.read(item.filename)
            if item.filename == "data":
                d = json.loads(raw)
                payload = base64.b64encode(pickle.dumps(_Payload(marker))).decode()
                d[key] = {":type:": "<class 'function'>", ":serialized:": payload}
                raw = json.dumps(d).encode()
            zout.writestr(item, raw)


def test_hostile_pickle_beside_a_model_is_not_loaded_without_trust(tmp_path):
    pytest.importorskip("stable_baselines3")
    from rover_slip_env.controllers import make_controller
    from rover_slip_env.serialization import PickleRefused
    from rover_slip_env.tools.evaluate import main

    marker = tmp_path / "PWNED"
    d = tmp_path / "m"
    d.mkdir()
    shutil.copy(POLICY / "model.zip", d / "model.zip")
    (d / "vecnormalize.pkl").write_bytes(pickle.dumps(_Payload(marker)))
    with pytest.raises(PickleRefused, match="vecnormalize.pkl"):
        make_controller(f"ppo:{d / 'model.zip'}")
    assert not marker.exists()
    # the eval CLI refuses it as a one-line user error
    rc = main(["--scenarios", str(ROOT / "configs/scenarios/slopes.toml"), "--controllers",
               f"ppo:{d / 'model.zip'}", "--out", str(tmp_path / "out"), "--no-progress"])  # fmt: skip
    assert rc == 2 and not marker.exists()
    # a pickled schedule inside the zip is replaced, never decoded
    z = tmp_path / "z"
    z.mkdir()
    _hostile_zip(POLICY / "model.zip", z / "sched.zip", marker, "lr_schedule")
    ctrl = make_controller(f"ppo:{z / 'sched.zip'}")
    assert ctrl.obs_mode == "sensors" and not marker.exists()
    # an entry it cannot rebuild is refused by name ... unless the user trusts the file
    _hostile_zip(POLICY / "model.zip", z / "evil.zip", marker, "evil_entry")
    with pytest.raises(PickleRefused, match="evil_entry"):
        make_controller(f"ppo:{z / 'evil.zip'}")
    assert not marker.exists()
    make_controller(f"ppo:{z / 'evil.zip'}", trust_pickle=True)
    assert marker.exists()  # proof that the payload is live: trust_pickle really runs it


def test_shipped_policy_is_pickle_free_and_loaded_once_per_process(tmp_path, monkeypatch):
    pytest.importorskip("stable_baselines3")
    from rover_slip_env import controllers
    from rover_slip_env.tools.evaluate import evaluate, load_scenario_set

    assert not list(POLICY.glob("*.pkl"))
    calls = []
    orig = controllers.SB3Policy.__init__

    def counting(self, *a, **k):
        calls.append(a)
        orig(self, *a, **k)

    monkeypatch.setattr(controllers.SB3Policy, "__init__", counting)
    controllers._POLICY_CACHE.clear()
    p = tmp_path / "s.toml"
    p.write_text('[[scenario]]\nname = "a"\nenv_id = "RoverSlip/SlopeClimb-v0"\nseed = 1\n'
                 'env_kwargs = { max_episode_steps = 3 }\n')  # fmt: skip
    res = evaluate([load_scenario_set(p)], [f"ppo:{POLICY / 'model.zip'}"], tmp_path / "o", episodes=3,
                   workers=1, progress=False, plots=False)  # fmt: skip
    assert res.n_run == 3 and len(calls) == 1  # one load for the check and all three episodes


# --- the evaluation CSV --------------------------------------------------------------------------
def _row(**kw):
    from rover_slip_env.tools.evaluate import COLUMNS

    r = dict.fromkeys(COLUMNS, "0")
    r.update(scenario="s", controller="c", episode="0", scenario_hash="h")
    r.update(kw)
    return r


def test_csv_quoted_newlines_are_data_only_a_truncated_last_record_is_dropped(tmp_path):
    import csv
    import io

    from rover_slip_env.tools.evaluate import COLUMNS, read_rows

    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=COLUMNS, lineterminator="\n")
    w.writeheader()
    for k, name in enumerate(["plain", "multi\nline", "tab\there"]):
        w.writerow(_row(scenario=name, episode=str(k)))
    good = buf.getvalue()
    p = tmp_path / "episodes.csv"
    p.write_text(good)
    rows = read_rows(p)
    assert [r["scenario"] for r in rows] == ["plain", "multi\nline", "tab\there"]
    assert p.read_text() == good  # nothing rewritten
    # a kill in the middle of an append: an unterminated quoted field, or a short record
    for tail in ('x,"cut\nshort', "a,b,c"):
        p.write_text(good + tail)
        assert len(read_rows(p)) == 3 and p.read_text() == good
    # a malformed record that is not the last one is an error, not silently dropped
    p.write_text(good.replace("tab\there", "x") + "a,b\n" + good.splitlines(keepends=True)[1])
    with pytest.raises(ValueError, match="record 5 has 2 fields"):
        read_rows(p)
    # a quoting error before the end is not mistaken for a truncation (nothing after it dropped)
    lines = good.splitlines(keepends=True)
    p.write_text(lines[0] + 'a,"b"c,d\n' + "".join(lines[1:]))
    with pytest.raises(ValueError, match="record 2 is malformed"):
        read_rows(p)
    # a header cut short counts as an empty file
    p.write_text(",".join(COLUMNS)[:20])
    assert read_rows(p) == [] and p.read_text() == ""


def test_atomic_write_keeps_the_old_file_when_interrupted(tmp_path):
    from rover_slip_env.serialization import atomic_path, atomic_write

    p = tmp_path / "f.txt"
    atomic_write(p, "old\n")
    with pytest.raises(RuntimeError):
        with atomic_path(p) as tmp:
            tmp.write_text("new, half")
            raise RuntimeError("killed")
    assert p.read_text() == "old\n" and sorted(x.name for x in tmp_path.iterdir()) == ["f.txt"]


def test_eval_refuses_dir_as_scenarios_and_file_as_out(tmp_path, capsys):
    from rover_slip_env.tools.evaluate import main

    (tmp_path / "f").write_text("x")
    assert main(["--scenarios", str(tmp_path), "--no-progress"]) == 2
    assert main(["--scenarios", "slopes", "--out", str(tmp_path / "f"), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and str(tmp_path) in err[0] and "is a file" in err[1]
    assert all(e.startswith("rover-slip eval: error:") for e in err)


# --- the model's validity ------------------------------------------------------------------------
def test_wheel_validity_flag_and_one_warning_per_episode():
    from rover_slip_env.physics.stepper import SINKAGE_VALIDITY

    e = gym.make("RoverSlip/FlatTraction-v0", soil="wong_snow_us")
    core = e.unwrapped.core
    for ep in range(2):
        with pytest.warns(RuntimeWarning, match="outside the model") as rec:
            _obs, info = e.reset(seed=ep)
            flags = [info["wheel_invalid"]]
            for _ in range(5):
                *_x, info = e.step(np.ones(6, dtype=np.float32))
                flags.append(info["wheel_invalid"])
        assert len([w for w in rec if "outside the model" in str(w.message)]) == 1
        f = np.array(flags)
        assert f.shape == (6, 6) and f.any()
        z = core.sinkage[0]
        np.testing.assert_array_equal(f[-1], core.loaded[0] & (z > SINKAGE_VALIDITY * core.R))
    # dry sand stays inside: no flag
    e2 = gym.make("RoverSlip/FlatTraction-v0", soil="dry_sand")
    _obs, info = e2.reset(seed=0)
    assert not info["wheel_invalid"].any()


# --- killing only the parent of an evaluation ------------------------------------------------------
def _children(pid: int) -> set[int]:
    out = set()
    for task in Path(f"/proc/{pid}/task").glob("*"):
        try:
            out |= {int(x) for x in (task / "children").read_text().split()}
        except OSError:
            pass
    return out


def _alive(pid: int) -> bool:
    try:
        st = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return st.rsplit(")", 1)[1].split()[0] != "Z"


@pytest.mark.slow
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_killing_only_the_parent_leaves_no_worker(tmp_path):
    code = textwrap.dedent(f"""
        import sys
        from rover_slip_env.tools.evaluate import main
        sys.exit(main(["--scenarios", {str(ROOT / "configs/scenarios/slopes.toml")!r},
                       "--controllers", "open_loop,slip_control", "--episodes", "50",
                       "--workers", "2", "--out", {str(tmp_path / "out")!r}, "--no-progress", "--no-plots"]))
    """)
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen([sys.executable, "-c", code], cwd=tmp_path, env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip
    seen: set[int] = set()
    try:
        deadline = time.monotonic() + 240
        while time.monotonic() < deadline:
            seen |= _children(proc.pid)
            for c in list(seen):
                seen |= _children(c)
            csv_p = tmp_path / "out" / "episodes.csv"
            # workers running episodes: at least one row written by them
            if len(seen) >= 3 and csv_p.exists() and len(csv_p.read_text().splitlines()) >= 2:
                break
            time.sleep(0.5)
        assert len(seen) >= 3, f"workers and resource tracker did not start: {seen}"
        os.kill(proc.pid, signal.SIGKILL)  # only the parent, as the OOM killer does
        proc.wait(timeout=30)
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and any(_alive(c) for c in seen):
            time.sleep(0.25)
        left = [c for c in seen if _alive(c)]
        assert not left, f"processes left after the parent died: {left}"
    finally:
        if proc.poll() is None:
            proc.kill()
        for c in seen:  # a failing run leaves no orphans behind
            if _alive(c):
                try:
                    os.kill(c, signal.SIGKILL)
                except OSError:
                    pass


@pytest.mark.parametrize("algo", ["sac", "td3", "a2c"])
def test_other_sb3_algorithms_load_without_pickle(algo, tmp_path):
    sb3 = pytest.importorskip("stable_baselines3")
    from rover_slip_env.controllers import make_controller

    e = gym.make("RoverSlip/FlatTraction-v0", obs_mode="sensors")
    kw = {} if algo == "a2c" else {"buffer_size": 1000}
    model = getattr(sb3, algo.upper())("MlpPolicy", e, device="cpu", seed=0, **kw)
    model.save(tmp_path / "m.zip")  # train_freq, replay/rollout buffer class, RMSprop: pickled
    ctrl = make_controller(f"{algo}:{tmp_path / 'm.zip'}")
    obs, _ = e.reset(seed=0)
    expect, _ = model.predict(obs, deterministic=True)
    np.testing.assert_allclose(ctrl.act(obs), np.clip(expect, -1, 1), rtol=1e-6)
