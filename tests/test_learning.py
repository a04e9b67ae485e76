"""Learning thresholds with fixed seeds and the shipped per-env defaults."""

import json

import pytest


@pytest.mark.slow
def test_ppo_solves_cartpole(cli, tmp_path):
    # defaults: 150k env steps (the issue allows 500k)
    result = cli("algo=ppo", "env=cartpole", "seed=0", "run_dir=run", "progress=false")
    assert result.returncode == 0, result.stderr
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["env_steps_per_seed"] <= 500_000
    assert summary["final_return"][0] >= 475, summary["final_return"]


@pytest.mark.slow
def test_ppo_solves_inverted_pendulum(cli, tmp_path):
    result = cli("algo=ppo", "env=inverted_pendulum", "seed=0", "run_dir=run", "progress=false")
    assert result.returncode == 0, result.stderr
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["final_return"][0] >= 450, summary["final_return"]


@pytest.mark.slow
def test_ahpso_ppo_solves_cartpole_within_the_ppo_iteration_budget(cli, tmp_path):
    result = cli("algo=ahpso_ppo", "env=cartpole", "seed=0", "run_dir=run", "progress=false")
    assert result.returncode == 0, result.stderr
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["env_steps_ppo_total"] <= 150_000  # the PPO test's budget (iterations round down to cycles)
    assert summary["final_return"][0] >= 475, summary["final_return"]
