"""AHPSO-PPO: the swarm switch, theta <- gbest, and honest env-step accounting."""

import csv

import jax
import jax.numpy as jnp
import numpy as np
from jax.flatten_util import ravel_pytree

from ahpso_jax import config, hybrid, networks, training

TINY = ["env=cartpole", "total_timesteps=5120", "ppo.num_envs=16", "ppo.num_steps=32", "eval_episodes=2",
        "swarm.interval=5", "swarm.num_particles=5", "swarm.iterations=3", "max_episode_steps=60"]


def run(overrides, keys=None):
    cfg = config.load(TINY + overrides)
    trainer = training.make_train(cfg)
    keys = training.seed_keys(cfg) if keys is None else keys
    return trainer, jax.tree.map(np.asarray, jax.jit(trainer.train)(keys))


def test_swarm_off_is_bit_identical_to_ppo():
    _, (ppo_state, ppo_metrics, ppo_final) = run(["algo=ppo", "seed=1"])
    _, (h_state, h_metrics, h_final) = run(["algo=ahpso_ppo", "swarm.iterations=0", "seed=1"])
    for k, v in ppo_metrics.items():
        np.testing.assert_array_equal(v, h_metrics[k], err_msg=k)
    for a, b in zip(jax.tree.leaves(ppo_state.params), jax.tree.leaves(h_state.ppo.params)):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(ppo_final, h_final)
    assert (h_metrics["env_steps_swarm_phase"] == 0).all()


def test_swarm_on_changes_the_run_and_is_traced_once_with_seeds_vmapped():
    longer = ["max_episode_steps=200"]  # so that the first phase has room to improve
    _, (_, ppo_metrics, _) = run(["algo=ppo", "seed=1", "num_seeds=2"] + longer)
    trainer, (state, metrics, final) = run(["algo=ahpso_ppo", "seed=1", "num_seeds=2"] + longer)
    assert len(trainer.traces) == 1
    assert metrics["return_mean"].shape == (10, 2) and final.shape == (2, 2)
    gain = metrics["swarm_gain"]
    np.testing.assert_array_equal(ppo_metrics["policy_loss"][:5], metrics["policy_loss"][:5])  # before any phase
    improved = gain[4] > 0
    assert improved.any()
    for s in np.flatnonzero(improved):  # a phase that moved the actor changes the PPO iterations after it
        assert not np.array_equal(ppo_metrics["policy_loss"][5:, s], metrics["policy_loss"][5:, s])
    assert np.isnan(gain[:4]).all() and np.isfinite(gain[4]).all() and np.isfinite(gain[9]).all()
    assert (gain[np.isfinite(gain)] >= 0).all()  # particle 0 is a candidate


def test_after_a_phase_the_actor_is_gbest_and_no_worse_than_particle_0():
    cfg = config.load(TINY + ["algo=ahpso_ppo"])
    env = training.make_env(cfg)
    _, _, phase = hybrid.make_hybrid(env, cfg, 10)
    actor = networks.make_actor(env, cfg.network)
    params = actor.init(jax.random.PRNGKey(0), jnp.zeros(env.obs_size))
    new_params, metrics, final, history = jax.jit(phase)(params, jax.random.PRNGKey(1))
    np.testing.assert_array_equal(ravel_pytree(new_params)[0], final.gbest)
    assert float(final.gbest_fitness) <= float(history["particle0_fitness"][0])
    assert float(metrics["swarm_best_return"]) >= float(metrics["swarm_start_return"])
    # swarm_start_return is the PPO actor's return on the phase's first episodes, replayed here
    from ahpso_jax.evaluation import make_evaluate

    k_run = jax.random.split(jax.random.PRNGKey(1))[1]  # run_population: (k_init, k_run)
    k_eval = jax.random.split(k_run, (cfg.swarm.iterations, 2))[0, 0]  # state.run: iteration 0's eval key
    replayed = make_evaluate(env, actor, deterministic=True)(params, k_eval, cfg.swarm.episodes).mean()
    np.testing.assert_allclose(float(metrics["swarm_start_return"]), float(replayed), rtol=1e-6)


def test_a_phase_changes_the_actor_only():
    """Critic, optimiser state, env states and PPO's key after a cycle are those of the same cycle without the swarm."""
    results = []
    for iterations in (3, 0):
        cfg = config.load(TINY + ["algo=ahpso_ppo", f"swarm.iterations={iterations}", "max_episode_steps=200"])
        init, cycle, _ = hybrid.make_hybrid(training.make_env(cfg), cfg, 10)
        state, _, _ = jax.jit(cycle)(init(jax.random.PRNGKey(4)))
        results.append(state.ppo)
    on, off = results
    for name in ("opt_state", "env_state", "key"):
        for a, b in zip(jax.tree.leaves(getattr(on, name)), jax.tree.leaves(getattr(off, name))):
            np.testing.assert_array_equal(a, b, err_msg=name)
    for a, b in zip(jax.tree.leaves(on.params["critic"]), jax.tree.leaves(off.params["critic"])):
        np.testing.assert_array_equal(a, b)
    assert not np.array_equal(ravel_pytree(on.params["actor"])[0], ravel_pytree(off.params["actor"])[0])


def test_gaussian_actor_log_std_is_left_out_of_the_particle():
    cfg = config.load(TINY + ["algo=ahpso_ppo", "env=inverted_pendulum", "max_episode_steps=20"])
    env = training.make_env(cfg)
    _, _, phase = hybrid.make_hybrid(env, cfg, 10)
    params = networks.make_actor(env, cfg.network).init(jax.random.PRNGKey(0), jnp.zeros(env.obs_size))
    params = {"params": {**params["params"], "log_std": jnp.array([-0.7])}}
    new_params, _, final, _ = jax.jit(phase)(params, jax.random.PRNGKey(1))
    np.testing.assert_array_equal(new_params["params"]["log_std"], np.float32([-0.7]))
    assert final.gbest.shape[0] == ravel_pytree(params)[0].shape[0] - 1


def test_env_step_accounting(trained, tmp_path):
    summary = trained(*TINY, "algo=ahpso_ppo", "swarm.episodes=2", "num_seeds=2")
    phases = 2  # 10 PPO iterations / interval 5
    per_phase = 5 * 2 * 60 * 3  # particles x episodes x episode length x iterations
    assert summary["swarm_phases"] == phases
    assert summary["env_steps_swarm_total"] == 2 * phases * per_phase  # x seeds
    assert summary["env_steps_ppo_total"] == 2 * 10 * 512
    assert summary["env_steps_total"] == summary["env_steps_swarm_total"] + summary["env_steps_ppo_total"]
    rows = [r for r in csv.DictReader(open(tmp_path / "run" / "metrics.csv")) if r["seed"] == "0"]
    assert [int(r["env_steps_swarm"]) for r in rows] == [0] * 4 + [per_phase] * 5 + [2 * per_phase]
    assert all(int(r["env_steps"]) == int(r["env_steps_ppo"]) + int(r["env_steps_swarm"]) for r in rows)
    assert rows[4]["swarm_gain"] != "" and rows[3]["swarm_gain"] == ""
