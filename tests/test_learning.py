"""Learning thresholds with fixed seeds and the shipped per-env defaults."""

import pytest


@pytest.mark.slow
def test_ppo_solves_cartpole(trained):
    # defaults: 150k env steps (the issue allows 500k)
    summary = trained("algo=ppo", "env=cartpole", "seed=0")
    assert summary["env_steps_per_seed"][0] <= 500_000
    assert summary["final_return"][0] >= 475, summary["final_return"]


@pytest.mark.slow
def test_ppo_solves_inverted_pendulum(trained):
    summary = trained("algo=ppo", "env=inverted_pendulum", "seed=0")
    assert summary["final_return"][0] >= 450, summary["final_return"]


@pytest.mark.slow
def test_ahpso_ppo_solves_cartpole_within_the_ppo_iteration_budget(trained):
    summary = trained("algo=ahpso_ppo", "env=cartpole", "seed=0")
    assert summary["env_steps_ppo_total"] <= 150_000  # the PPO test's budget (iterations round down to cycles)
    assert summary["final_return"][0] >= 475, summary["final_return"]


@pytest.mark.slow
def test_ppo_learns_gymnax_acrobot(trained):
    """A gymnax task through the adapter: a random policy scores about -500 (every episode runs to
    the limit); PureJaxRL's PPO settings (our defaults) reach about -80 in 50k steps."""
    summary = trained("algo=ppo", "env=gymnax/Acrobot-v1", "seed=0", "total_timesteps=50000")
    assert summary["final_return"][0] >= -150, summary["final_return"]
