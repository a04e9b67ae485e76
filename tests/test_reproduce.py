"""experiments/reproduce.py --quick: every file of a figure is produced from a real (tiny) run."""

import json
import subprocess
import sys

import pytest

from conftest import ROOT

sys.path.insert(0, str(ROOT / "experiments"))
from common import read_csv  # noqa: E402


@pytest.mark.slow
def test_quick_fig5_writes_figure_table_and_per_seed_csvs(tmp_path):
    out = tmp_path / "fig5"
    # one ablation, the one with logic of its own (the others are config overrides, tested in test_hybrid)
    result = subprocess.run([sys.executable, "reproduce.py", "--figure", "fig5", "--quick", "--out", str(out),
                             "--ablations", "ppo:same_steps"],
                            cwd=ROOT / "experiments", capture_output=True, text=True, timeout=400)
    assert result.returncode == 0, result.stderr[-3000:]
    assert sorted(p.name for p in out.iterdir()) == [
        "ablations.png", "curves.csv.gz", "figure.png", "per_seed.csv", "robustness.csv", "robustness.md",
        "robustness.png", "table.md", "timing.json"]
    runs = ("ppo", "ahpso_ppo", "ddpg", "ppo:same_steps")
    table = (out / "table.md").read_text()
    assert table.startswith("> stamp: ")  # every file says what made it
    assert "## Holding the solved task, the sampling policy" in table
    assert "## Holding the solved task, the greedy policy" in table
    for name in runs:
        assert f"| {name} |" in table
    assert "Paired against PPO on the same seeds" in table
    for t in (400, 475):  # the robust metrics beside the first crossing
        assert f"## To a training return of {t}" in table
    assert "stays 10 iterations" in table and "stays 20 iterations" in table
    assert "## At fixed real-env-step budgets" in table and "| 50,000 |" in table
    stamp, rows = read_csv(out / "per_seed.csv")
    assert stamp["command"].startswith("python reproduce.py --figure fig5") and stamp["jax"]
    assert json.loads((out / "timing.json").read_text())["stamp"] == stamp
    assert [(r["run"], r["seed"]) for r in rows] == [(a, s) for a in runs for s in "01"]
    assert all(0 < float(r["final_return"]) <= 50 for r in rows)  # max_episode_steps=50 in --quick
    steps = {r["run"]: float(r["env_steps_total"]) for r in rows if r["seed"] == "0"}
    hybrid_mean = sum(float(r["env_steps_total"]) for r in rows if r["run"] == "ahpso_ppo") / 2
    # PPO given the hybrid's steps: its mean per seed, rounded up to whole iterations of 512
    assert steps["ppo:same_steps"] == -(-hybrid_mean // 512) * 512 > steps["ppo"]
    curves = read_csv(out / "curves.csv.gz")[1]
    assert {r["run"] for r in curves} == set(runs)
    hybrid = [r for r in curves if r["run"] == "ahpso_ppo" and r["seed"] == "0"]
    ppo = [r for r in curves if r["run"] == "ppo" and r["seed"] == "0"]
    assert int(hybrid[-1]["env_steps"]) > int(ppo[-1]["env_steps"])  # the swarm's real steps are counted
    # the deterministic evaluations during training: every 10th PPO iteration and the last
    evals = [r for r in ppo if r["eval_return"] != ""]
    assert [int(r["iteration"]) for r in evals] == [10, 16] and all(0 < float(r["eval_return"]) <= 50 for r in evals)
    numbers = {r["run"]: r for r in rows if r["seed"] == "0"}
    assert 0 < float(numbers["ppo"]["mean_eval_return"]) <= 50
    for run in runs:  # staying above a threshold can never come before first reaching it
        assert float(numbers[run]["iterations_stay10_400"]) >= float(numbers[run]["iterations_first_400"])

    robust = read_csv(out / "robustness.csv")[1]  # the final policies of the three algorithms
    settings = [("pole_length_scale", "1.0"), ("pole_length_scale", "0.5"), ("obs_noise", "0.0"), ("obs_noise", "0.1")]
    assert [(r["run"], r["perturbation"], r["value"], r["seed"]) for r in robust] == [
        (a, k, v, s) for a in runs[:3] for k, v in settings for s in "01"]
    assert all(0 < float(r["return_mean"]) <= 50 for r in robust)
    assert "P(an AHPSO-PPO seed beats a PPO seed on it)" in (out / "robustness.md").read_text()
