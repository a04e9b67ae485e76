"""One functional environment API over gymnax and MJX.

An `Env` is a frozen bundle of pure functions. `reset(key)` and
`step(key, state, action)` take and return explicit state, so they jit, vmap
and scan. `step` auto-resets: when an episode ends, the returned state already
holds the first observation of the next episode, and `StepOutput` carries what
the learner needs about the episode that just ended:

- `terminated`: the MDP reached a terminal state (value of the next state is 0);
- `truncated`: the time limit cut the episode (bootstrap from `final_obs`);
- `final_obs`: the observation reached by this step, before any reset;
- `episode_return`/`episode_length`: totals of the episode, valid where `done`.

Backends only provide `core_reset(key) -> (core_state, obs)` and
`core_step(core_state, action) -> (core_state, obs, reward, terminated)`;
time limits and auto-reset live here, once, for every backend.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Callable

import jax
import jax.numpy as jnp
from flax import struct


@struct.dataclass
class EnvState:
    core: Any
    obs: jax.Array
    episode_return: jax.Array
    episode_length: jax.Array


@struct.dataclass
class StepOutput:
    reward: jax.Array
    terminated: jax.Array
    truncated: jax.Array
    final_obs: jax.Array
    episode_return: jax.Array
    episode_length: jax.Array

    @property
    def done(self) -> jax.Array:
        return jnp.logical_or(self.terminated, self.truncated)


@dataclasses.dataclass(frozen=True, eq=False)
class Env:
    """A vmappable environment with auto-reset and a time limit.

    `num_actions` is set for discrete action spaces (actions are int32 in
    [0, num_actions)); for continuous ones it is None and actions are float
    vectors of `action_size` in [action_low, action_high] (the env's own units,
    a scalar or one bound per dimension; `step` clips to the bounds).

    `reset_pool`: the state is large (Brax's), so a rollout draws one start
    state per env and reuses it for every episode that env begins within the
    rollout, instead of one fresh start state per env per step (`ppo.rollout`,
    `ddpg`).

    `max_step_reward`: an upper bound on one step's reward, where the task has a known one (1 on
    the balancing tasks); None where it has none or it is not known (it is never guessed). With
    it, `max_return` bounds an episode's return, and a swarm phase stops once its best particle
    scores it: nothing after that can be adopted (docs/ahpso.md).

    `progress(core) -> []`: how far along the task's known axis of progress a state is, in [0, 1]
    (MountainCar's position from the left wall to the flag, DeepSea's column), for the swarm's
    behaviour term (`swarm.progress_weight`); None where the task declares none.
    """

    name: str
    obs_size: int
    action_size: int
    num_actions: int | None
    action_low: Any  # float, or an array [action_size]
    action_high: Any
    max_episode_steps: int
    core_reset: Callable[[jax.Array], tuple[Any, jax.Array]]
    core_step: Callable[[Any, jax.Array], tuple[Any, jax.Array, jax.Array, jax.Array]]
    reset_pool: bool = False
    max_step_reward: float | None = None
    progress: Callable[[Any], jax.Array] | None = None

    @property
    def discrete(self) -> bool:
        return self.num_actions is not None

    @property
    def max_return(self) -> float | None:
        """The best return an episode can score (`max_step_reward` a step, `max_episode_steps`
        steps); None where the task declares no bound."""
        return None if self.max_step_reward is None else self.max_step_reward * self.max_episode_steps

    def reset(self, key: jax.Array) -> EnvState:
        """A start state, with no weakly typed leaf (gymnax's `time=0` is one): a stepped state has
        none, so a jitted function called again on its own output does not compile again."""
        core, obs = self.core_reset(key)
        core = jax.tree.map(lambda x: jnp.asarray(x, jnp.result_type(x)), core)
        return EnvState(core, obs, jnp.zeros((), jnp.float32), jnp.zeros((), jnp.int32))

    def step(self, key: jax.Array, state: EnvState, action: jax.Array) -> tuple[EnvState, StepOutput]:
        """One step; if the episode ends, the next state is a fresh reset drawn with `key`."""
        return self.step_with_reset(state, action, self.reset(key))

    def step_with_reset(self, state: EnvState, action: jax.Array, reset: EnvState) -> tuple[EnvState, StepOutput]:
        """One step; if the episode ends, continue from `reset` (a state from `reset()`).

        Taking the reset state as an argument lets a caller draw the resets of a
        whole rollout in one batch, outside the sequential `lax.scan`: random
        number generation inside a scan body is slow on CPU (threefry is a
        rolled loop there).
        """
        if not self.discrete:
            action = jnp.clip(action, self.action_low, self.action_high)
        core, obs, reward, terminated = self.core_step(state.core, action)
        reward = jnp.asarray(reward, jnp.float32)
        terminated = jnp.asarray(terminated, bool)
        episode_return = state.episode_return + reward
        episode_length = state.episode_length + 1
        truncated = jnp.logical_and(episode_length >= self.max_episode_steps, ~terminated)
        done = jnp.logical_or(terminated, truncated)
        stepped = EnvState(core, obs, episode_return, episode_length)
        next_state = jax.tree.map(lambda r, c: jnp.where(done, r, c), reset, stepped)
        out = StepOutput(reward, terminated, truncated, obs, episode_return, episode_length)
        return next_state, out


def with_noise(env: Env, obs_noise: float = 0.0, action_noise: float = 0.0) -> Env:
    """`env` with sensor and actuator noise (robustness evaluation; training never uses it).

    - `obs_noise`: Gaussian noise of this standard deviation, in the observation's own units,
      added to every observation the agent sees (the physics and its termination test keep
      the true state);
    - `action_noise`: continuous actions get Gaussian noise of standard deviation
      `action_noise x` half the action range, then are clipped to the bounds; a discrete action
      is replaced, with probability `action_noise`, by a uniformly random one.

    The noise key lives in the core state, drawn from the reset key with `fold_in`, so the
    episode's start state is the same as the noiseless env's for the same key.
    """
    if obs_noise == 0 and action_noise == 0:
        return env
    half_range = (env.action_high - env.action_low) / 2

    def core_reset(key):
        core, obs = env.core_reset(key)
        noise_key = jax.random.fold_in(key, 0x6E6F6973)
        noise_key, k_obs = jax.random.split(noise_key)
        return (core, noise_key), obs + obs_noise * jax.random.normal(k_obs, obs.shape)

    def core_step(state, action):
        core, noise_key = state
        noise_key, k_act, k_pick, k_obs = jax.random.split(noise_key, 4)
        if env.discrete:
            random_action = jax.random.randint(k_pick, jnp.shape(action), 0, env.num_actions, jnp.asarray(action).dtype)
            action = jnp.where(jax.random.uniform(k_act) < action_noise, random_action, action)
        else:
            noisy = action + action_noise * half_range * jax.random.normal(k_act, jnp.shape(action))
            action = jnp.clip(noisy, env.action_low, env.action_high)
        core, obs, reward, terminated = env.core_step(core, action)
        return (core, noise_key), obs + obs_noise * jax.random.normal(k_obs, obs.shape), reward, terminated

    progress = None if env.progress is None else (lambda state: env.progress(state[0]))
    return dataclasses.replace(env, core_reset=core_reset, core_step=core_step, progress=progress)
