"""The whole run as one jitted program: `make_train(cfg) -> train(keys)`.

`train` takes one PRNG key per seed (a leading seed axis) and returns the
final learner state, the stacked per-iteration metrics `[iterations, seeds]`
and the final deterministic evaluation `[seeds, eval_episodes]`. Inside, one
`lax.scan` runs the iterations; the seed axis is a `jax.vmap` *inside* the scan
body rather than around the whole `train`, so the progress callback fires once
per iteration with every seed's numbers, not once per seed. The two are the
same computation; users who want `jax.vmap(train)` over their own batch axis
can vmap `make_train(cfg).train_one`.

Nothing here touches files or the clock; the only host round-trip is the
optional `progress` callback (`jax.debug.callback`, unordered).
"""

from __future__ import annotations

from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp

from ahpso_jax import envs, networks, ppo
from ahpso_jax.evaluation import make_evaluate


PROGRESS_REPORTS = 256


class Trainer(NamedTuple):
    train: Callable  # keys [S] -> (state, metrics [I, S], final_returns [S, E])
    train_one: Callable  # key -> (state, metrics [I], final_returns [E])
    env: envs.Env
    actor: networks.Actor
    num_iterations: int
    steps_per_iteration: int
    traces: list  # one entry appended each time `train` is traced (compile-once check)


def sizes(cfg) -> tuple[int, int]:
    """(iterations, env steps per iteration per seed) of a run."""
    return ppo.num_iterations(cfg), cfg.ppo.num_envs * cfg.ppo.num_steps


def make_env(cfg) -> envs.Env:
    return envs.make(cfg.env, max_episode_steps=cfg.max_episode_steps)


def make_train(cfg, progress: Callable | None = None) -> Trainer:
    """Build the pure training function for `cfg` (algo `ppo`).

    `progress(iteration, return_mean_per_seed)` is called from the host after
    every `max(1, iterations // 256)`-th iteration and the last, if given.
    """
    env = make_env(cfg)
    actor = networks.make_actor(env, cfg.network)
    init, iteration = ppo.make_ppo(env, cfg)
    evaluate = make_evaluate(env, actor, deterministic=True)
    n_iterations, steps_per_iteration = sizes(cfg)
    # A host callback costs ~0.1 ms on this CPU: report at most ~256 times a run.
    # (`i` is the scan index, not batched over seeds, so this cond runs one branch.)
    progress_every = max(1, n_iterations // PROGRESS_REPORTS)

    def finish(state, key):
        return evaluate(state.params["actor"], key, cfg.eval_episodes)

    traces = []

    def train(keys):
        traces.append(keys.shape)  # runs at trace time only
        # One seed: no batch axis at all. The same numbers (tests/test_training.py),
        # but XLA's CPU code for size-1 batched matmuls is ~20% slower than plain ones.
        batched = keys.shape[0] > 1
        over_seeds = jax.vmap if batched else (lambda f: f)
        keys = keys if batched else keys[0]
        split = over_seeds(jax.random.split)(keys)  # [..., 2, key]
        k_init, k_eval = split[..., 0, :], split[..., 1, :]
        state = over_seeds(init)(k_init)

        def body(state, i):
            state, metrics = over_seeds(iteration)(state)
            if progress is not None:
                report = ((i + 1) % progress_every == 0) | (i == n_iterations - 1)
                jax.lax.cond(report, lambda: jax.debug.callback(progress, i, metrics["return_mean"], ordered=False),
                             lambda: None)
            return state, metrics

        state, metrics = jax.lax.scan(body, state, jnp.arange(n_iterations))
        final = over_seeds(finish)(state, k_eval)
        if not batched:  # restore the seed axis: state [1, ...], metrics [I, 1], final [1, E]
            state, final = jax.tree.map(lambda x: x[None], (state, final))
            metrics = jax.tree.map(lambda x: x[:, None], metrics)
        return state, metrics, final

    def train_one(key):
        k_init, k_eval = jax.random.split(key)
        state, metrics = jax.lax.scan(lambda s, _: iteration(s), init(k_init), None, n_iterations)
        return state, metrics, finish(state, k_eval)

    return Trainer(train, train_one, env, actor, n_iterations, steps_per_iteration, traces)


def seed_keys(cfg) -> jax.Array:
    """One key per seed: seeds `cfg.seed, cfg.seed + 1, ...`."""
    return jax.vmap(jax.random.PRNGKey)(jnp.arange(cfg.seed, cfg.seed + cfg.num_seeds))
