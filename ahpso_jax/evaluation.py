"""Episodic return of a policy: fixed-length, masked, vmapped episodes.

Every episode runs exactly `env.max_episode_steps` steps (no early exit); steps
after the first episode end are masked out. So the cost of an evaluation is
known in advance: `num_episodes * max_episode_steps` env steps. The swarm's
fitness (eq 6-21's f) and the final deterministic evaluation both use this.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from ahpso_jax import networks
from ahpso_jax.envs import Env


def make_evaluate(env: Env, actor, deterministic: bool = True):
    """Returns `evaluate(actor_params, key, num_episodes) -> returns [num_episodes]`."""

    def evaluate(actor_params, key, num_episodes: int):
        k_reset, k_run = jax.random.split(key)
        start = jax.vmap(env.reset)(jax.random.split(k_reset, num_episodes))
        noise_size = env.num_actions if env.discrete else env.action_size
        noise = None if deterministic else networks.action_noise(
            k_run, (env.max_episode_steps, num_episodes), noise_size, env.discrete)

        def step(carry, noise):
            state, alive, total = carry
            out = actor.apply(actor_params, state.obs)
            action = networks.mode(out, env.discrete) if noise is None else networks.sample_with_noise(
                noise, out, env.discrete)
            # After its first end an episode is masked out, so it may restart from its own start
            # state: no reset has to be drawn inside the loop.
            state, so = jax.vmap(env.step_with_reset)(state, action, start)
            total = total + jnp.where(alive, so.reward, 0.0)
            alive = alive & ~so.done
            return (state, alive, total), None

        init = (start, jnp.ones((num_episodes,), bool), jnp.zeros((num_episodes,)))
        (_, _, total), _ = jax.lax.scan(step, init, noise, length=env.max_episode_steps)
        return total

    return evaluate
