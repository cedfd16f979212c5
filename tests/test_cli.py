"""The ``rover-slip`` command line: help of every subcommand, one small run each, one-line errors.

The convention (rover_slip_env._cli): a user error is ONE line ``rover-slip CMD: error: ...``
on stderr naming the bad value and the allowed ones, exit code 2. The bench's small run is
in test_bench.py (through ``cli.main``, as the others here).
"""

from __future__ import annotations

import importlib
import json
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

import rover_slip_env
from rover_slip_env import _cli, cli

ROOT = Path(__file__).resolve().parents[1]


def _one_line_error(capsys, rc, *needles):
    err = capsys.readouterr().err.strip().splitlines()
    # progress bars and notices may precede it; the error is the last line and only one
    assert rc == 2
    errors = [ln for ln in err if ": error: " in ln]
    assert len(errors) == 1, err
    assert err[-1] == errors[0]
    for n in needles:
        assert n in errors[0], errors[0]
    return errors[0]


def test_top_level_help_lists_every_subcommand_and_version():
    out = subprocess.run(
        [sys.executable, "-m", "rover_slip_env.cli", "--help"], cwd=ROOT, capture_output=True, text=True
    )
    assert out.returncode == 0, out.stderr
    for name in ("demo", "validate", "limits", "eval", "bench"):
        assert f"    {name} " in out.stdout, out.stdout
    assert set(cli.COMMANDS) == {"demo", "validate", "limits", "eval", "bench"}


def test_version(capsys):
    with pytest.raises(SystemExit) as e:
        cli.main(["--version"])
    assert e.value.code == 0
    assert capsys.readouterr().out.strip() == f"rover-slip {rover_slip_env.__version__}"


def test_top_level_help_imports_no_subcommand_numpy_or_gymnasium():
    """``rover-slip --help`` (the real command, ``-X importtime`` lists every module it imports)."""
    out = subprocess.run(
        [sys.executable, "-X", "importtime", "-m", "rover_slip_env.cli", "--help"],
        cwd=ROOT,
        capture_output=True,
        text=True,
    )
    assert out.returncode == 0, out.stderr
    lines = [ln for ln in out.stderr.splitlines() if ln.startswith("import time:")]
    imported = {ln.rsplit("|", 1)[1].strip() for ln in lines}
    assert {"rover_slip_env", "rover_slip_env._cli", "argparse"} <= imported  # the parse worked
    heavy = ("numpy", "scipy", "numba", "gymnasium", "rover_slip_env.physics", "rover_slip_env.envs")
    heavy += tuple(module for module, _ in cli.COMMANDS.values())
    assert not {m for m in imported if m.startswith(heavy)}


@pytest.mark.parametrize("name", sorted(cli.COMMANDS))
def test_every_subcommand_has_help_with_defaults(name, capsys):
    with pytest.raises(SystemExit) as e:
        cli.main([name, "--help"])
    assert e.value.code == 0
    out = capsys.readouterr().out
    assert out.startswith(f"usage: rover-slip {name}")
    # its own parser's help: every option it defines is listed
    parser = importlib.import_module(cli.COMMANDS[name][0]).build_parser(f"rover-slip {name}")
    options = [o for act in parser._actions for o in act.option_strings]
    assert len(options) >= 4
    for opt in options:
        assert f"  {opt}" in out or f", {opt}" in out, (name, opt)


def test_every_option_of_our_parsers_has_help_and_the_shared_formatter():
    for name, (module, _) in cli.COMMANDS.items():
        p = importlib.import_module(module).build_parser(f"rover-slip {name}")
        assert p.formatter_class is _cli.HelpFormatter
        for act in p._actions:
            assert act.help, (p.prog, act.option_strings)
            # a None default must say in words what "not given" means (no bare "default: None")
            if act.default is None:
                assert "default" in act.help or "instead" in act.help, (p.prog, act.option_strings)
        assert "(default: " in p.format_help()


def test_unknown_subcommand_is_a_usage_error(capsys):
    with pytest.raises(SystemExit) as e:
        cli.main(["nosuch"])
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert "invalid choice: 'nosuch'" in err and "demo" in err and "limits" in err


@pytest.mark.parametrize(
    "argv, needles",
    [
        (["limits", "--rover", "curiosity"], ["'curiosity'", "iares", "exomars"]),
        (["limits", "--soils", "dry_snad"], ["'dry_snad'", "dry_sand", "marssim_sand"]),
        (["limits", "--angles", "0:x:1"], ["--angles", "start:stop:step"]),
        (["limits", "--g", "-3"], ["--g", "> 0"]),
        (["demo", "--policy", "nosuch.zip"], ["'nosuch.zip'", "SB3 model .zip"]),
        (["demo", "--steps", "0"], ["--steps 0", ">= 1"]),
        (["bench", "--envs", "RoverSlip/Foo-v0"], ["RoverSlip/Foo-v0", "RoverSlip/FlatTraction-v0"]),
        (["bench", "--sizes", "1,x"], ["--sizes '1,x'", "integers >= 1"]),
        (["bench", "--repeats", "0"], ["--repeats 0", ">= 1"]),
        (["validate", "--data", "nosuch.csv"], ["nosuch.csv"]),
        (["eval", "--scenarios", "nosuch_set"], ["nosuch_set"]),
    ],
)
def test_user_errors_are_one_line_exit_2(argv, needles, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # nothing may be written in the working folder on an error
    rc = cli.main(argv)
    line = _one_line_error(capsys, rc, *needles)
    assert line.startswith(f"rover-slip {argv[0]}: error: ")
    assert not any(tmp_path.iterdir())


def test_missing_extra_names_the_extra(capsys, monkeypatch, tmp_path):
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # import matplotlib -> ModuleNotFoundError
    rc = cli.main(["demo", "--out", str(tmp_path / "d.png"), "--no-progress"])
    _one_line_error(capsys, rc, "'matplotlib'", "pip install 'rover-slip-env[plots]'")
    assert not (tmp_path / "d.png").exists()


def test_demo_small_run_writes_the_picture(capsys, tmp_path):
    out = tmp_path / "sub" / "demo.png"
    assert cli.main(["demo", "--steps", "3", "--no-progress", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "demo summary: iares on dry_sand" in text and "in 1.5 s" in text  # 3 steps of 0.5 s
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_demo_default_output_is_under_results(tmp_path, monkeypatch):
    from rover_slip_env.tools.demo import DEFAULT_OUT, build_parser

    assert build_parser().parse_args([]).out == DEFAULT_OUT
    assert Path(DEFAULT_OUT).parts[0] == "results"


def test_demo_bar_ends_at_the_steps_run_when_the_episode_ends_early(capsys):
    from rover_slip_env.tools.demo import run_demo

    # a step right in front of the start and a short immobilisation window: blocked early
    s = run_demo(out=None, progress=True, immobilised_time=1.0, task_options={"step_x": 2.7})
    assert s["end"] == "blocked" and s["steps"] < 200
    err = capsys.readouterr().err.replace("\r", "\n")
    # (tqdm shows "s/step" instead of "step/s" when a step takes over a second: a loaded machine)
    last = [ln for ln in err.splitlines() if any(u in ln for u in ("step/s", "s/step", "it/s", "s/it"))][-1]
    assert f"{s['steps']}/{s['steps']} " in last and "100%" in last, last


def _limits_rows(tmp_path, capsys, heights):
    """``rover-slip limits`` on dry sand and MarsSim sand, slopes 0 and 10 deg: the JSON rows by
    soil, after checking the table and that the JSON is JSON (null, not NaN, beyond the grid)."""
    js = tmp_path / "out" / "limits.json"
    argv = ["limits", "--soils", "dry_sand,marssim_sand", "--angles", "0,10", "--heights", heights]
    assert cli.main(argv + ["--json", str(js), "--no-progress"]) == 0
    text = capsys.readouterr().out
    assert "| dry_sand | 9.81 |" in text and "> grid" in text
    raw = js.read_text()
    assert "NaN" not in raw
    return {r["soil"]: r for r in json.loads(raw)}


def test_limits_small_run_table_and_json(tmp_path, capsys):
    rows = _limits_rows(tmp_path, capsys, "0.25")
    # dry sand stalls between 0 and 10 deg (IARES stops near 8 deg at 9.81 m/s^2);
    # marssim_sand at Mars gravity climbs 10 deg: beyond the grid is null; both climb 0.25 R
    assert rows["dry_sand"]["critical_slope_deg"] == 10.0
    assert rows["marssim_sand"]["critical_slope_deg"] is None
    assert rows["dry_sand"]["blocking_step_R"] is None and rows["marssim_sand"]["blocking_step_R"] is None
    assert rows["marssim_sand"]["g"] == pytest.approx(3.711)
    assert 0 < rows["marssim_sand"]["flat_slip"] < rows["dry_sand"]["flat_slip"] < 1


@pytest.mark.slow
def test_limits_run_with_a_blocking_step(tmp_path, capsys):
    rows = _limits_rows(tmp_path, capsys, "0.25,1.5")
    # dry sand stalls between 0 and 10 deg (a slope of ~8 deg stops IARES at 9.81 m/s^2) and
    # is blocked by a step of 1.5 R; marssim_sand at Mars gravity climbs 10 deg and 1.5 R:
    # beyond the grid is null
    assert rows["dry_sand"]["critical_slope_deg"] == 10.0
    assert rows["dry_sand"]["blocking_step_R"] == 1.5
    assert rows["marssim_sand"]["critical_slope_deg"] is None
    assert rows["marssim_sand"]["g"] == pytest.approx(3.711)
    assert 0 < rows["dry_sand"]["flat_slip"] < 1


@pytest.mark.slow  # ~20-40 s; test_validate.py runs the same write_report(quick=True)
def test_validate_small_run(tmp_path, capsys):
    out = tmp_path / "report"
    assert cli.main(["validate", "--quick", "--out", str(out)]) == 0
    assert "validation report written to" in capsys.readouterr().out
    assert any(out.glob("*.md")) and any(out.glob("*.png"))


def test_validate_passes_its_options_to_the_report(tmp_path, capsys, monkeypatch):
    """The command line -> write_report (the report itself: test_validate.py; a real run: slow)."""
    from rover_slip_env.physics.soil import LAWS
    from rover_slip_env.tools import validate

    calls = []

    def fake_report(out, data=None, quick=False, laws=LAWS):
        calls.append((out, data, quick, laws))
        return Path(out) / "report.md"

    monkeypatch.setattr(validate, "write_report", fake_report)
    data = tmp_path / "wheel.csv"
    data.write_text("x\n")
    argv = ["validate", "--quick", "--no-progress", "--out", str(tmp_path), "--law", "wong_reece"]
    assert cli.main(argv) == 0
    assert cli.main(["validate", "--no-progress", "--data", str(data)]) == 0
    assert calls == [
        (str(tmp_path), None, True, ("wong_reece",)),
        ("results/validation", str(data), False, LAWS),
    ]
    assert f"validation report written to {tmp_path / 'report.md'}" in capsys.readouterr().out


def test_a_missing_extra_at_import_of_the_subcommand_is_the_install_hint(capsys, monkeypatch):
    # the subcommand module itself needs the extra: the import runs inside _cli.run too
    # not installed (its submodules too: one already imported would be found in sys.modules)
    for name in ["stable_baselines3", *(m for m in sys.modules if m.startswith("stable_baselines3."))]:
        monkeypatch.setitem(sys.modules, name, None)
    monkeypatch.delitem(sys.modules, "rover_slip_env.wrappers.sb3", raising=False)  # imported afresh
    monkeypatch.setitem(cli.COMMANDS, "sb3", ("rover_slip_env.wrappers.sb3", "needs the train extra"))
    rc = cli.run_command("sb3", [])
    _one_line_error(capsys, rc, "'stable_baselines3'", "pip install 'rover-slip-env[train]'")


def test_a_missing_module_that_is_no_extra_keeps_its_traceback(monkeypatch):
    def go():
        import rover_slip_nosuch_module  # noqa: F401

    with pytest.raises(ModuleNotFoundError, match="rover_slip_nosuch_module"):
        _cli.run("rover-slip x", go)


def test_every_extra_of_the_install_hint_installs_that_module():
    """_cli.EXTRAS against pyproject.toml's optional dependencies and the installed distributions."""
    import re
    from importlib.metadata import packages_distributions

    try:
        import tomllib
    except ModuleNotFoundError:  # Python 3.10
        import tomli as tomllib

    extras = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["optional-dependencies"]
    dists = packages_distributions()
    norm = lambda name: re.sub(r"[-_.]+", "-", name).lower()  # noqa: E731  (PEP 503 names)
    for module, extra in _cli.EXTRAS.items():
        assert extra in extras, (module, extra)
        wanted = {norm(re.split(r"[<>=!~;\[ ]", req, maxsplit=1)[0]) for req in extras[extra]}
        if module in dists:  # installed here: the distribution that provides it is in the extra
            assert {norm(d) for d in dists[module]} & wanted, (module, extra, dists[module])


def test_eval_small_run(tmp_path, capsys):
    sc = tmp_path / "tiny.toml"
    sc.write_text(
        textwrap.dedent(
            """
            [set]
            episodes = 1

            [[scenario]]
            name = "tiny"
            env_id = "RoverSlip/FlatTraction-v0"
            seed = 1
            """
        )
    )
    out = tmp_path / "res"
    argv = ["eval", "--scenarios", str(sc), "--controllers", "open_loop", "--max-steps", "2"]
    rc = cli.main(argv + ["--workers", "1", "--no-plots", "--no-progress", "--out", str(out)])
    assert rc == 0, capsys.readouterr().err
    lines = (out / "episodes.csv").read_text().strip().splitlines()
    assert len(lines) == 2 and "tiny" in lines[1]


def test_busy_line_closes_and_stops_its_thread_on_an_error(capsys):
    import threading

    from rover_slip_env._cli import busy

    def ours():  # tqdm's own monitor thread (TMonitor) may start with the first bar
        return {t for t in threading.enumerate() if type(t).__name__ != "TMonitor"}

    before = ours()
    with pytest.raises(RuntimeError), busy("working", interval=0.01):
        raise RuntimeError("boom")
    assert ours() == before
    err = capsys.readouterr().err
    assert err.endswith("\n") and "working: 00:00" in err


def test_cli_run_hides_gymnasium_v0_warning_when_gymnasium_is_imported_inside():
    """The ids import gymnasium lazily, inside the command, and gymnasium's import puts its own
    "once" filter in front of ours: the "-v0 is out of date" line must still not be printed,
    while another warning of the same command still is."""
    code = (
        "import warnings\n"
        "from rover_slip_env import _cli\n"
        "def f():\n"
        "    import gymnasium as gym\n"
        "    import rover_slip_env\n"
        "    gym.make('RoverSlip/ObstacleCrossing-v0').close()\n"
        "    warnings.warn('another warning', DeprecationWarning)\n"
        "raise SystemExit(_cli.run('x', f))\n"
    )
    cmd = [sys.executable, "-W", "default", "-c", code]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert "out of date" not in out.stderr
    assert "another warning" in out.stderr
