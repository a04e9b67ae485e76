"""Learning thresholds with the shipped per-env defaults: four fixed seeds vmapped in one program.

One seed's run is not a property of the code: XLA's CPU code differs between AVX2 and AVX-512,
the floats differ in the last bit, and RL amplifies that into another run (DDPG's seed 0 on the
pendulum ends at 500 on one machine and at 151 on another). So each test trains seeds 0-3 in one
program, as cheap as one seed on 2 cores, and asserts what a user calls "it learns": most of the
4 seeds reach the threshold (3 or 2 of them, `CASES`). The margins, measured on 8 seeds on both kinds of CPU, are in
docs/development.md (`python experiments/learning_margins.py`). A failure reproduces on the
machine where it happened with the test's command (`CASES[name]` plus `SEEDS`).
"""

import numpy as np
import pytest

SEEDS = ["seed=0", "num_seeds=4"]

# name: (command-line arguments, threshold on a seed's final deterministic return, seeds of the 4
# that must reach it). The count is set from the margins measured on 8 seeds: where all 8 reached
# the threshold, 3 of 4; where 7 of 8 did, 2 of 4 (a seed rate of 7/8 fails that on < 1% of CPUs).
CASES = {
    "ppo_cartpole": (["algo=ppo", "env=cartpole"], 475.0, 3),
    "ppo_inverted_pendulum": (["algo=ppo", "env=inverted_pendulum"], 450.0, 3),
    "ahpso_ppo_cartpole": (["algo=ahpso_ppo", "env=cartpole"], 475.0, 2),
    "ppo_acrobot": (["algo=ppo", "env=gymnax/Acrobot-v1"], -150.0, 3),
    "ddpg_inverted_pendulum": (["algo=ddpg", "env=inverted_pendulum", "total_timesteps=40000"], 450.0, 2),
}


def learns(summary: dict, threshold: float, required: int) -> list[int]:
    """The seed indices that reached `threshold`; asserts that at least `required` of them did."""
    final = summary["final_return"]
    passed = [i for i, r in enumerate(final) if r >= threshold]
    assert len(final) == 4 and len(passed) >= required, \
        f"{len(passed)} of {len(final)} seeds >= {threshold} (at least {required} needed): {final}"
    return passed


def train_case(trained, name: str) -> tuple[dict, list[int]]:
    args, threshold, required = CASES[name]
    summary = trained(*args, *SEEDS)
    return summary, learns(summary, threshold, required)


@pytest.mark.slow
def test_ppo_solves_cartpole(trained):
    summary, _ = train_case(trained, "ppo_cartpole")  # defaults: 150k env steps (the issue allows 500k)
    assert summary["env_steps_per_seed"][0] <= 500_000


@pytest.mark.slow
def test_ppo_solves_inverted_pendulum_and_its_policy_acts_in_env_units(trained, tmp_path):
    _, passed = train_case(trained, "ppo_inverted_pendulum")
    import ahpso_jax

    action = ahpso_jax.load_policy(tmp_path / "run", passed[0])(np.array([0.0, 0.1, 0.0, 0.0]))
    assert action.shape == (1,) and -3.0 <= float(action[0]) <= 3.0  # in the env's force range


@pytest.mark.slow
def test_ahpso_ppo_solves_cartpole_within_the_ppo_iteration_budget(trained):
    summary, _ = train_case(trained, "ahpso_ppo_cartpole")
    # the PPO test's budget per seed (iterations round down to cycles)
    assert summary["env_steps_ppo_total"] / summary["num_seeds"] <= 150_000


@pytest.mark.slow
def test_ddpg_solves_inverted_pendulum(trained, tmp_path):
    _, passed = train_case(trained, "ddpg_inverted_pendulum")
    import ahpso_jax

    action = ahpso_jax.load_policy(tmp_path / "run", passed[0])(np.zeros(4))
    assert action.shape == (1,) and -3.0 <= float(action[0]) <= 3.0


@pytest.mark.slow
def test_ppo_learns_gymnax_acrobot_and_load_policy_plays_it_normalised(trained, tmp_path):
    """A gymnax task through the adapter, with its per-task defaults (Rejax's setting, observations
    normalised): a random policy scores about -500 (every episode runs to the limit); PPO reaches
    about -80 in 100k steps (its published budget). Then `load_policy`, on gymnax's own env and raw observations, plays
    a seed that learned at the return the run measured: the saved statistics are applied."""
    summary, passed = train_case(trained, "ppo_acrobot")

    import gymnax
    import jax

    import ahpso_jax

    seed = passed[0]
    policy = ahpso_jax.load_policy(tmp_path / "run", seed)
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
    assert np.mean(returns) >= -150 and abs(np.mean(returns) - summary["final_return"][seed]) <= 40, returns
