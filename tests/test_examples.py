"""Every script in examples/ runs, in a tiny configuration (the long ones are marked slow).

Each is run in-process (``runpy``, as ``__main__``) with its own command-line options, from a
temporary working folder, so that what it writes lands there.
"""

from __future__ import annotations

import csv
import runpy
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def run_example(name, args, monkeypatch, tmp_path):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(sys, "argv", [str(EXAMPLES / name), *args])
    runpy.run_path(str(EXAMPLES / name), run_name="__main__")


def test_every_example_is_tested():
    tested = {
        "random_agent.py",
        "ppo_vector.py",
        "custom_controller.py",
        "soil_randomisation.py",
        "record_video.py",
        "compare_models.py",
    }
    assert {p.name for p in EXAMPLES.glob("*.py")} == tested


def test_random_agent(monkeypatch, tmp_path, capsys):
    run_example("random_agent.py", ["--max-steps", "3", "--episodes", "2"], monkeypatch, tmp_path)
    out = capsys.readouterr().out.splitlines()
    assert [ln.split(":")[0] for ln in out] == ["episode 0", "episode 1"]
    assert all(" 3 steps, return " in ln and "soil dry_sand" in ln for ln in out)


def test_soil_randomisation(monkeypatch, tmp_path, capsys):
    run_example("soil_randomisation.py", ["--episodes", "2", "--steps", "1"], monkeypatch, tmp_path)
    out = capsys.readouterr().out
    seeds = [ln for ln in out.splitlines() if ln.startswith("seed ")]
    assert len(seeds) == 2 and all("~, g " in ln for ln in seeds)  # perturbed soils
    assert "pinned: marssim_sand at g = 3.711 m/s^2" in out  # pinned, unperturbed, Mars gravity
    assert out.count("dry_sand perturbed: phi") == 3


def test_custom_controller(monkeypatch, tmp_path, capsys):
    out = tmp_path / "cc"
    run_example(
        "custom_controller.py",
        ["--episodes", "1", "--max-steps", "2", "--out", str(out)],
        monkeypatch,
        tmp_path,
    )
    with open(out / "episodes.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert sorted(r["controller"] for r in rows) == ["goal_seeker", "open_loop"]
    assert len({r["seed"] for r in rows}) == 1  # paired: the same episode seed for both
    assert all(r["steps"] == "2" for r in rows)
    assert "| goal_seeker |" in capsys.readouterr().out


@pytest.mark.slow
def test_record_video(monkeypatch, tmp_path):
    pytest.importorskip("moviepy")
    out = tmp_path / "video"
    run_example("record_video.py", ["--steps", "3", "--out", str(out)], monkeypatch, tmp_path)
    videos = list(out.glob("*.mp4"))
    assert len(videos) == 1 and videos[0].stat().st_size > 1000


@pytest.mark.slow
def test_ppo_vector(monkeypatch, tmp_path, capsys):
    pytest.importorskip("stable_baselines3")
    out = tmp_path / "ppo" / "m.zip"
    args = ["--n-envs", "2", "--steps", "64", "--n-steps", "32", "--out", str(out)]
    run_example("ppo_vector.py", args, monkeypatch, tmp_path)
    assert out.is_file() and not (out.parent / "vecnormalize.pkl").exists()
    from rover_slip_env.serialization import load_vecnormalize_stats

    load_vecnormalize_stats(out.parent / "vecnormalize.npz")  # pickle-free statistics beside the model
    assert "native vector env, 2 envs): 64 steps" in capsys.readouterr().out


def test_compare_models(monkeypatch, tmp_path, capsys):
    """The two rover models' table: equal rates agree; in the coupled model a left/right split
    costs energy and a locked middle pair brakes, where EDRES sees neither."""
    run_example("compare_models.py", [], monkeypatch, tmp_path)
    rows = {}
    for ln in capsys.readouterr().out.splitlines():
        cells = [c.strip() for c in ln.strip().strip("|").split("|")]
        if len(cells) == 11 and cells[0] in ("edres", "coupled"):
            rows[cells[0], cells[1]] = cells
    assert len(rows) == 10
    for case in ("all w", "all 3w / 2"):  # slip, v_x and energy/m: the same in both models
        assert [rows["edres", case][i] for i in (5, 6, 9)] == [rows["coupled", case][i] for i in (5, 6, 9)]
    split, equal = float(rows["coupled", "left w, right 0.5 w"][9]), float(rows["coupled", "all w"][9])
    assert split >= 1.1 * equal
    assert rows["edres", "left w, right 0.5 w"][9] == rows["edres", "all w"][9]
    # locked middle pair: EDRES keeps 2/3 of the speed, the coupled rover is braked by them
    v = {m: float(rows[m, "middle pair at 0"][6]) for m in ("edres", "coupled")}
    assert v["coupled"] <= 0.6 * v["edres"]
