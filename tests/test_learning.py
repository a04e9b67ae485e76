"""Learning thresholds with fixed seeds and the shipped per-env defaults."""

import pytest


@pytest.mark.slow
def test_ppo_solves_cartpole(trained):
    # defaults: 150k env steps (the issue allows 500k)
    summary = trained("algo=ppo", "env=cartpole", "seed=0")
    assert summary["env_steps_per_seed"][0] <= 500_000
    assert summary["final_return"][0] >= 475, summary["final_return"]


@pytest.mark.slow
def test_ppo_solves_inverted_pendulum_and_its_policy_acts_in_env_units(trained, tmp_path):
    summary = trained("algo=ppo", "env=inverted_pendulum", "seed=0")
    assert summary["final_return"][0] >= 450, summary["final_return"]

    import numpy as np

    import ahpso_jax

    action = ahpso_jax.load_policy(tmp_path / "run")(np.array([0.0, 0.1, 0.0, 0.0]))
    assert action.shape == (1,) and -3.0 <= float(action[0]) <= 3.0  # in the env's force range


@pytest.mark.slow
def test_ahpso_ppo_solves_cartpole_within_the_ppo_iteration_budget(trained):
    summary = trained("algo=ahpso_ppo", "env=cartpole", "seed=0")
    assert summary["env_steps_ppo_total"] <= 150_000  # the PPO test's budget (iterations round down to cycles)
    assert summary["final_return"][0] >= 475, summary["final_return"]


@pytest.mark.slow
def test_ppo_learns_gymnax_acrobot_and_load_policy_plays_it_normalised(trained, tmp_path):
    """A gymnax task through the adapter, with its per-task defaults (Rejax's setting, observations
    normalised): a random policy scores about -500 (every episode runs to the limit); PPO reaches
    about -80 in 50k steps. Then `load_policy`, on gymnax's own env and raw observations, plays
    it at the return the run measured: the saved statistics are applied."""
    summary = trained("algo=ppo", "env=gymnax/Acrobot-v1", "seed=0", "total_timesteps=50000")
    assert summary["final_return"][0] >= -150, summary["final_return"]

    import gymnax
    import jax
    import numpy as np

    import ahpso_jax

    policy = ahpso_jax.load_policy(tmp_path / "run")
    env, params = gymnax.make("Acrobot-v1")
    reset, step = jax.jit(env.reset), jax.jit(env.step)
    returns = []
    for episode in range(5):
        key = jax.random.PRNGKey(100 + episode)
        obs, state = reset(key, params)
        total, done = 0.0, False
        while not done:
            key, key_step = jax.random.split(key)
            obs, state, reward, *ended, _ = step(key_step, state, policy(np.asarray(obs)), params)
            total += float(reward)
            done = any(bool(e) for e in ended)  # gymnax 1.0: terminated, truncated
        returns.append(total)
    assert np.mean(returns) >= -150 and abs(np.mean(returns) - summary["final_return"][0]) <= 40, returns
