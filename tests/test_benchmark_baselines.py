"""train/benchmark.py: the normalisation, the learning-curve binning and the monitor reader
against hand calculations; a tiny end-to-end run (slow)."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "train"))

import benchmark as B  # noqa: E402


def test_normalised_scores():
    assert B.normalised(0.5, 0.2, 0.8) == pytest.approx(0.5)
    assert B.normalised(0.2, 0.2, 0.8) == 0.0 and B.normalised(0.8, 0.2, 0.8) == pytest.approx(1.0)
    assert B.normalised(-1.0, 0.0, -2.0) == pytest.approx(0.5)  # an oracle below open loop
    assert math.isnan(B.normalised(0.5, 0.3, 0.3)) and math.isnan(B.normalised(float("nan"), 0, 1))
    # a gap under 5 % of the larger magnitude is no scale (ObstacleCrossing's -9.6 vs -9.5)
    assert math.isnan(B.normalised(-2.0, -9.6, -9.5)) and B.normalised(-8.0, -10.0, -8.0) == 1.0


def test_monitor_and_binned_curve_against_hand_counts(tmp_path):
    f = tmp_path / "monitor.csv"
    f.write_text('#{"t_start": 0}\nr,l,t,is_success\n1.0,10,0.1,0\n3.0,30,0.2,1\n-2.0,20,0.3,0\n')
    steps, ret = B.read_monitor(f)
    assert steps.tolist() == [10, 40, 60] and ret.tolist() == [1.0, 3.0, -2.0]
    other = (np.array([5, 55]), np.array([4.0, 0.0]))
    x, mean, lo, hi = B.binned_curve([(steps, ret), other], budget=60, bins=2)
    assert x.tolist() == [15.0, 45.0]
    # bin [0, 30): seed 1 has 1.0 (step 10), seed 2 has 4.0 (step 5); bin [30, 60]: seed 1 the
    # mean of 3.0 and -2.0, seed 2 has 0.0
    np.testing.assert_allclose(mean, [2.5, 0.25])
    np.testing.assert_allclose(lo, [1.0, 0.0])
    np.testing.assert_allclose(hi, [4.0, 0.5])
    assert B.summarise([1.0, 3.0, float("nan")]) == (2.0, 1.0)


@pytest.mark.slow
def test_tiny_benchmark_writes_the_table_and_the_curves(tmp_path):
    docs = tmp_path / "docs" / "baselines.md"
    rc = B.main([
        "--ids", "RoverSlip/FlatTraction-v0", "--algos", "ppo", "--seeds", "0,1", "--steps", "512",
        "--eval-episodes", "1", "--out", str(tmp_path / "out"), "--docs", str(docs),
    ])  # fmt: skip
    assert rc == 0
    text = docs.read_text()
    for agent in (*B.REFERENCES, "PPO (2 seeds)"):
        assert f"| `RoverSlip/FlatTraction-v0` | {agent} |" in text
    assert (tmp_path / "docs" / "img" / "baselines_RoverSlip_FlatTraction-v0.png").is_file()
    # the open-loop row normalises to 0, the oracle's to 1 (or n/a where they tie)
    rows = {ln.split("|")[2].strip(): ln.split("|") for ln in text.splitlines() if ln.startswith("| `")}
    assert rows["open_loop"][7].strip() in ("0.00", "n/a")
    assert rows["oracle+heading"][7].strip() in ("1.00", "n/a")


def test_budgets_per_algorithm_and_their_errors():
    assert B.parse_budgets("2e5", ["ppo", "sac"]) == {"ppo": 200_000, "sac": 200_000}
    assert B.parse_budgets("sac=30000, PPO=100000", ["ppo", "sac"]) == {"ppo": 100_000, "sac": 30_000}
    with pytest.raises(ValueError, match=r"no budget for \['sac'\]"):
        B.parse_budgets("ppo=100", ["ppo", "sac"])
    with pytest.raises(ValueError, match="must be > 0"):
        B.parse_budgets("ppo=0", ["ppo"])
    with pytest.raises(ValueError, match="expected N or algo=N"):
        B.parse_budgets("ppo:100", ["ppo"])


def test_merge_joins_parts_and_refuses_different_budgets():
    def part(env_id, wall, budgets=None):
        return {
            "budgets": budgets or {"ppo": 10}, "seeds": [0], "eval_episodes": 1, "eval_seed": 5,
            "wall_s": wall, "train_s": {"ppo": [wall / 2]}, "commands": [f"cmd {env_id}"],
            "results": {env_id: {"open_loop": {}}}, "runs": {env_id: {"ppo": [f"/r/{env_id}"]}},
        }  # fmt: skip

    m = B.merge_parts([part("A", 10.0), part("B", 30.0)])
    assert list(m["results"]) == ["A", "B"] and m["runs"]["B"] == {"ppo": ["/r/B"]}
    assert m["wall_s"] == 40.0 and m["train_s"] == {"ppo": [5.0, 15.0]}
    assert m["commands"] == ["cmd A", "cmd B"]
    with pytest.raises(SystemExit, match=r"differ in \['budgets'\]"):
        B.merge_parts([part("A", 1.0), part("B", 1.0, {"ppo": 20})])


def test_budget_and_merge_errors_are_clear():
    with pytest.raises(ValueError, match="expected N or algo=N"):
        B.parse_budgets("ppo=inf", ["ppo"])
    part = {
        "budgets": {"ppo": 10}, "seeds": [0], "eval_episodes": 1, "eval_seed": 5, "wall_s": 1.0,
        "train_s": {"ppo": []}, "results": {"A": {}}, "runs": {"A": {}},
    }  # fmt: skip
    with pytest.raises(SystemExit, match=r"\['A'\] appear in more than one part"):
        B.merge_parts([part, part])
