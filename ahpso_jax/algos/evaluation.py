"""Episodic return of a policy: batches of episodes that stop once every one has ended.

An evaluation plays `num_episodes` episodes side by side for at most
`env.max_episode_steps` steps each. Steps after an episode's first end are
masked out (the episode restarts from its own start state, so no reset is
drawn inside the loop). The steps run in chunks of `chunk_steps` (per env,
`CHUNK_STEPS_BY_ENV`) inside a
`lax.while_loop` that stops after the first chunk in which no episode is left
running: a batch of short episodes (a fresh policy) costs a few chunks, not
`max_episode_steps` steps. With `chunk_steps >= max_episode_steps` it is one
fixed-length masked scan. The results do not depend on the chunk size.

Two step counts come with the returns:
- `lengths`: the steps of each episode up to and including its end, i.e. what
  a real environment would have served (`env_steps_swarm` in the hybrid);
- `simulated_steps`: what was computed, whole chunks for the whole batch.

The swarm's fitness (eq 6-21's f) and the final deterministic evaluation both
use this. With `record=True` the per-step data come back too (`Episodes`), for
the hybrid's critic update and, with `swarm.reuse=ppo_batch`, PPO's next batch.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
from flax import struct

from ahpso_jax import kernels
from ahpso_jax.algos import networks
from ahpso_jax.envs import Env

# Steps per chunk, chosen by experiments/lab/bench_hybrid.py's sweep (its results: docs/performance.md).
# Each chunk costs a fixed overhead, more with seeds sharded over devices (the loop's predicate is
# reduced over the whole batch, seeds included). On the MJX envs a vector step of 20 particles
# costs far more than that overhead, so short chunks pay. On gymnax cartpole a vector step is cheap
# and some particle nearly always balances for the whole episode, even around a fresh actor, so the
# batch runs to the end anyway: no chunk size beat one chunk (a fixed-length scan), and one is used.
CHUNK_STEPS = 10
CHUNK_STEPS_BY_ENV = {"cartpole": 500}


def chunk_steps_for(env: Env) -> int:
    return CHUNK_STEPS_BY_ENV.get(env.name, CHUNK_STEPS)


@struct.dataclass
class Episodes:
    """A batch of episodes: per step `obs` [steps, episodes, obs_size] and `reward` [steps, episodes];
    per episode its `length` (steps up to and including its end), whether that end was a
    termination (`terminated`, else the time limit truncated it) and the observation the last
    step reached (`final_obs`, before any reset: the truncation bootstrap's state). Rows at or
    past an episode's length are padding and carry no meaning. `action` [steps, episodes, ...]:
    the actions played (recorded evaluations; None where not needed).
    """

    obs: jax.Array
    reward: jax.Array
    length: jax.Array
    terminated: jax.Array
    final_obs: jax.Array
    action: jax.Array | None = None

    @property
    def valid(self) -> jax.Array:  # [steps, episodes]: the steps that belong to the episode
        return jnp.arange(self.obs.shape[0])[:, None] < self.length[None]

    @property
    def done(self) -> jax.Array:  # [steps, episodes]: the episode's last step
        return jnp.arange(self.obs.shape[0])[:, None] == self.length[None] - 1


@struct.dataclass
class Evaluation:
    returns: jax.Array  # [episodes]
    lengths: jax.Array  # [episodes] int32: steps up to and including the end
    simulated_steps: jax.Array  # [] int32: episodes x steps computed (whole chunks)
    episodes: Episodes | None  # with record=True
    progress: jax.Array | None = None  # [episodes]: the furthest `Env.progress` reached (with progress=True)


def no_episodes(env: Env, num_episodes: int, steps: int | None = None) -> Episodes:
    """All-padding `Episodes` [steps (default max_episode_steps), num_episodes]: nothing valid."""
    steps = env.max_episode_steps if steps is None else steps
    action = (jnp.zeros((steps, num_episodes), jnp.int32) if env.discrete
              else jnp.zeros((steps, num_episodes, env.action_size)))
    return Episodes(jnp.zeros((steps, num_episodes, env.obs_size)), jnp.zeros((steps, num_episodes)),
                    jnp.zeros((num_episodes,), jnp.int32), jnp.zeros((num_episodes,), bool),
                    jnp.zeros((num_episodes, env.obs_size)), action)


def make_evaluate(env: Env, actor, deterministic: bool = True, record: bool = False,
                  chunk_steps: int | None = None, progress: bool = False):
    """Returns `evaluate(actor_params, key, num_episodes) -> Evaluation`; `chunk_steps` None: the env's.
    With `progress`, each episode's furthest `env.progress` over the states it acted from (its start
    to the state before its last step) comes back too (the swarm's behaviour term)."""
    if progress and env.progress is None:
        raise ValueError(f"{env.name} declares no progress (Env.progress)")
    max_steps = env.max_episode_steps
    chunk_steps = chunk_steps_for(env) if chunk_steps is None else chunk_steps
    chunk = min(chunk_steps, max_steps)
    num_chunks = math.ceil(max_steps / chunk)
    noise_size = env.num_actions if env.discrete else env.action_size

    def evaluate(actor_params, key, num_episodes: int) -> Evaluation:
        k_reset, k_run = jax.random.split(key)
        start = jax.vmap(env.reset)(jax.random.split(k_reset, num_episodes))
        # all noise is drawn up front (as for fixed-length episodes), then sliced per chunk
        noise = None
        if not deterministic:  # drawn for max_steps rows (as fixed-length episodes did), padded to whole chunks
            noise = networks.action_noise(k_run, (max_steps, num_episodes), noise_size, env.discrete)
            noise = jnp.pad(noise, [(0, num_chunks * chunk - max_steps)] + [(0, 0)] * (noise.ndim - 1))

        def step(carry, noise):
            state, alive, total, length, end, reach = carry
            if progress:
                reach = jnp.maximum(reach, jnp.where(alive, jax.vmap(env.progress)(state.core), 0.0))
            out = actor.apply(actor_params, state.obs)
            action = networks.mode(out, env.discrete) if noise is None else networks.sample_with_noise(
                noise, out, env.discrete)
            next_state, so = jax.vmap(env.step_with_reset)(state, action, start)
            total = total + jnp.where(alive, so.reward, 0.0)
            length = length + alive
            row = None
            if record:  # per step only obs, action and reward; the end's facts once per episode
                row = (state.obs, so.reward, action)
                ends = alive & so.done
                end = (jnp.where(ends, so.terminated, end[0]), jnp.where(ends[:, None], so.final_obs, end[1]))
            return (next_state, alive & ~so.done, total, length, end, reach), row

        def run_chunk(carry):
            episode, c, rows = carry
            xs = None if noise is None else jax.lax.dynamic_slice_in_dim(noise, c * chunk, chunk)
            episode, chunk_rows = kernels.scan(step, episode, xs, length=chunk)  # the carry packed: cheaper steps
            if record:
                rows = jax.tree.map(lambda buf, r: jax.lax.dynamic_update_slice_in_dim(buf, r, c * chunk, 0),
                                    rows, chunk_rows)
            return episode, c + 1, rows

        def running(carry):
            (_, alive, *_), c, _ = carry
            return jnp.any(alive) & (c < num_chunks)

        empty = no_episodes(env, num_episodes, num_chunks * chunk)
        end = (empty.terminated, empty.final_obs) if record else None
        episode = (start, jnp.ones((num_episodes,), bool), jnp.zeros((num_episodes,)),
                   jnp.zeros((num_episodes,), jnp.int32), end, jnp.zeros((num_episodes,)) if progress else None)
        rows = (empty.obs, empty.reward, empty.action) if record else None
        (_, _, total, length, end, reach), c, rows = jax.lax.while_loop(running, run_chunk, (episode, jnp.int32(0), rows))
        episodes = (Episodes(rows[0][:max_steps], rows[1][:max_steps], length, *end, rows[2][:max_steps])
                    if record else None)
        return Evaluation(total, length, c * chunk * num_episodes, episodes, reach)

    return evaluate
