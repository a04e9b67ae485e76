"""One program per run: determinism, tracing once, seeds as a vmapped axis."""

import csv
import dataclasses
import os

import jax
import numpy as np
import pytest

from ahpso_jax import config, envs, training
from conftest import OPT_LEVEL_FLAG

TINY = ["algo=ppo", "env=cartpole", "total_timesteps=2048", "ppo.num_envs=16", "ppo.num_steps=32", "eval_episodes=2"]


def test_the_suite_compiles_at_the_clis_optimisation_level():
    """conftest's XLA flag is the CLI's compiler option: in-process programs are the ones users run."""
    (name, value), = training.compiler_options().items()
    assert OPT_LEVEL_FLAG == f"--{name}={value}" and OPT_LEVEL_FLAG in os.environ["XLA_FLAGS"].split()


def run_tiny(*overrides):
    cfg = config.load(TINY + list(overrides))
    trainer = training.make_train(cfg)
    train = jax.jit(trainer.train)
    keys = training.seed_keys(cfg)
    out = jax.tree.map(np.asarray, train(keys))
    out2 = jax.tree.map(np.asarray, train(keys))  # a second call must not retrace
    return trainer, out, out2


@pytest.mark.slow
def test_the_plan_of_a_run_is_its_sizes_without_a_compile():
    """`training.plan`: iterations rounded down to whole cycles, evaluations per segment, the chunk
    length and the rows of a sweep, from the config alone."""
    cfg = config.load(["algo=ahpso_ppo", "total_timesteps=10000", "ppo.num_envs=4", "ppo.num_steps=128",
                       "swarm.interval=5", "eval_every=10", "num_seeds=2", "sweep.ppo.lr=[1e-4,3e-4,1e-3]"])
    # 10000 // 512 = 19 iterations, rounded down to 3 cycles of 5; one chunk holds ceil(3 / 16) = 1
    assert training.plan(cfg) == training.Plan(num_iterations=15, steps_per_iteration=512, iterations_per_segment=5,
                                               num_segments=3, eval_segments=2, segments_per_chunk=1, num_rows=6)
    ppo = training.plan(config.load(["algo=ppo", "total_timesteps=100000", "ppo.num_envs=4", "ppo.num_steps=128"]))
    assert (ppo.num_iterations, ppo.num_segments, ppo.segments_per_chunk, ppo.num_rows) == (195, 195, 13, 1)


def test_same_seed_same_metrics_different_seed_different():
    _, (_, m_a, r_a), again = run_tiny("seed=3")
    _, (_, m_b, r_b), _ = run_tiny("seed=3")
    _, (_, m_c, _), _ = run_tiny("seed=4")
    for k in m_a:
        np.testing.assert_array_equal(m_a[k], m_b[k], err_msg=k)
        np.testing.assert_array_equal(m_a[k], again[1][k], err_msg=k)
    np.testing.assert_array_equal(r_a, r_b)
    assert not np.allclose(m_a["policy_loss"], m_c["policy_loss"])


@pytest.mark.slow
def test_traced_once_and_four_seeds_are_one_program():
    trainer, (state, metrics, final), _ = run_tiny("num_seeds=4", "seed=0")
    assert len(trainer.traces) == 1
    keys = training.seed_keys(config.load(TINY + ["num_seeds=4"]))
    if len(jax.devices()) > 1:  # conftest gives one host device per core, as the CLI does
        assert len(keys.sharding.device_set) > 1  # the 4 seeds are spread over devices
    assert metrics["return_mean"].shape == (trainer.num_iterations, 4)
    assert final.shape == (4, 2)
    # seed 2 of the batch is the same run as seed 2 alone (up to float reassociation in batched matmuls)
    _, (_, alone, _), _ = run_tiny("num_seeds=1", "seed=2")
    np.testing.assert_allclose(metrics["policy_loss"][:, 2], alone["policy_loss"][:, 0], rtol=1e-4, atol=1e-6)
    # and the seeds differ from one another
    assert not np.allclose(metrics["policy_loss"][:, 0], metrics["policy_loss"][:, 1])


# the loops that step the env in one segment: PPO's rollout; `eval_every`'s episodes; the hybrid's
# rollout and its phase's three (the swarm's start evaluation, the evaluations in its move loop, the
# adopted actor's fresh episodes); with reuse the cycle's first iteration is a `lax.cond` of two
# rollouts (with and without the reused episodes) before the scan of the rest
@pytest.mark.parametrize("overrides, loops", [
    (["algo=ppo"], 1),
    (["algo=ppo", "eval_every=1"], 2),
    (["algo=ahpso_ppo", "swarm.interval=2", "swarm.num_particles=5", "swarm.iterations=3"], 4),
    (["algo=ahpso_ppo", "swarm.interval=2", "swarm.num_particles=5", "swarm.iterations=3",
      "swarm.skip_above=400", "swarm.reuse=ppo_batch"], 6),
])
def test_the_chunk_program_traces_each_env_loop_once(overrides, loops):
    """Start-up is mostly tracing (docs/performance.md): the chunk program must trace its segment
    once, not again to learn the metrics' shapes (nor the phase again for a skip's `lax.cond`)."""
    cfg = config.load(TINY + overrides)
    env, traced = envs.make("cartpole"), []
    env = dataclasses.replace(env, core_step=lambda s, a, step=env.core_step: (traced.append(1), step(s, a))[1])
    trainer = training.make_train(cfg, env=env)
    carry = jax.eval_shape(trainer.init, training.seed_keys(cfg))
    traced.clear()
    jax.jit(trainer.run_chunk).trace(carry, np.int32(0), np.int32(1))
    assert len(traced) == loops


@pytest.mark.slow
def test_cartpole_mjx_trains_as_one_program():
    """(The inverted pendulum's PPO program is the learning test's and the run-cut test's.)"""
    cfg = config.load(["algo=ppo", "env=cartpole_mjx", "total_timesteps=1024", "ppo.num_envs=8", "ppo.num_steps=16",
                       "eval_episodes=2", "max_episode_steps=50", "num_seeds=2"])
    trainer = training.make_train(cfg)
    _, metrics, final = jax.jit(trainer.train)(training.seed_keys(cfg))
    assert len(trainer.traces) == 1
    assert np.isfinite(np.asarray(metrics["policy_loss"])).all()
    assert ((np.asarray(final) >= 0) & (np.asarray(final) <= 50)).all()


@pytest.mark.parametrize("name, algo", [("gymnax/MountainCar-v0", "ahpso_ppo"), ("gymnax/Pendulum-v1", "ddpg")])
@pytest.mark.slow
def test_gymnax_envs_train_as_one_program(name, algo):
    """A Discrete and a Box action space (PPO on gymnax: test_learning.py's Acrobot). The hybrid
    plays the env's step in four episode loops: MountainCar's compiles in 70% of Acrobot's
    four-stage integrator's CPU time."""
    cfg = config.load([f"algo={algo}", f"env={name}", "total_timesteps=2048", "ppo.num_envs=8", "ppo.num_steps=16",
                       "ppo.num_minibatches=4", "eval_episodes=2", "max_episode_steps=40", "num_seeds=2", "swarm.interval=2",
                       "swarm.iterations=2", "swarm.num_particles=4", "ddpg.warmup_steps=256", "ddpg.num_envs=8"])
    trainer = training.make_train(cfg)
    _, metrics, final = jax.jit(trainer.train)(training.seed_keys(cfg))
    assert len(trainer.traces) == 1
    assert np.isfinite(np.asarray(metrics["return_mean"])[np.asarray(metrics["episodes"]) > 0]).all()
    assert metrics["return_mean"].shape == (trainer.num_iterations, 2) and final.shape == (2, 2)
    assert np.isfinite(np.asarray(final)).all()


@pytest.mark.parametrize("algo", ["ppo", "ahpso_ppo"])
@pytest.mark.slow
def test_eval_every_scores_the_actor_on_shared_fresh_episodes(algo):
    """`eval_every`: a deterministic evaluation every N PPO iterations and at the end (NaN between),
    from start states that depend on the PPO iteration alone (the same for every seed and
    algorithm); the last one scores the final actor. No eval_return at all without it."""
    extra = ["total_timesteps=5120", "swarm.num_particles=4", "swarm.iterations=2", "max_episode_steps=60"]
    cfg = config.load(TINY + extra + [f"algo={algo}", "eval_every=5", "num_seeds=2"])
    trainer = training.make_train(cfg)
    state, metrics, _ = jax.tree.map(np.asarray, jax.jit(trainer.train)(training.seed_keys(cfg)))
    evals = metrics["eval_return"]  # [10 iterations, 2 seeds]
    assert evals.shape == (10, 2)
    np.testing.assert_array_equal(np.isfinite(evals).all(axis=1), np.arange(10) % 5 == 4)
    assert np.isnan(evals[np.arange(10) % 5 != 4]).all()
    evaluate = training.make_evaluate(trainer.env, trainer.actor, deterministic=True)
    key = jax.random.fold_in(jax.random.PRNGKey(training.EVAL_KEY), trainer.num_iterations - 1)
    for seed in range(2):
        params = jax.tree.map(lambda x: x[seed], trainer.params_of(state)["actor"])
        expected = float(evaluate(params, key, cfg.eval_episodes).returns.mean())
        np.testing.assert_allclose(evals[-1, seed], expected, rtol=1e-5)
    assert "eval_return" not in run_tiny()[1][1]


# the quickstart notebook's tiny runs of the hybrid and the pendulum are the "null" runs here: on
# one worker, the suite compiles each once
@pytest.mark.parametrize("overrides", [
    ["env=inverted_pendulum", "algo=ppo", "total_timesteps=22528", "max_episode_steps=100"],  # 11 iterations:
    # calls of 3 leave 2 over
    ["env=cartpole", "algo=ahpso_ppo", "num_seeds=2", "total_timesteps=10240", "swarm.num_particles=5",
     "swarm.iterations=2", "max_episode_steps=100"],
], ids=["pendulum-ppo", "cartpole-ahpso_ppo"])
@pytest.mark.xdist_group("notebook_runs")
@pytest.mark.slow
def test_a_seeds_numbers_do_not_depend_on_how_the_run_is_cut(tmp_path, overrides):
    """The CLI cuts a run into calls of the chunk program (by time, and at checkpoints). With
    `checkpoint_every` 0, 1 and the default, a seed's metrics, final returns and params are
    the same bit for bit. (A padded last chunk once changed the pendulum's floats from iteration
    4.) `train`, the run as one program, is another XLA program (init, loop and evaluation
    compiled together): its last bits may differ.)"""
    import chex

    from ahpso_jax.run import run_dir as run_dir_lib
    from ahpso_jax.train import run

    base = overrides + ["eval_episodes=2", "progress=false"]
    runs = {}
    for every in ("0", "1", "null"):
        summary = run(config.load(base + [f"checkpoint_every={every}"]), tmp_path / every)
        rows = [{k: v for k, v in r.items() if k != "wall_time_s"} for r in csv.DictReader(open(tmp_path / every / "metrics.csv"))]
        runs[every] = (rows, summary["final_return"], run_dir_lib.load_params(tmp_path / every / run_dir_lib.PARAMS_FILE))
    rows, final, params = runs["0"]
    cfg = config.load(base)
    iterations = training.sizes(cfg)[0]
    assert len(rows) == iterations * cfg.num_seeds and iterations > 3
    for every, (other_rows, other_final, other_params) in runs.items():
        assert other_rows == rows and other_final == final, every
        chex.assert_trees_all_equal(other_params, params)
