"""DDPG, the paper's off-policy baseline (section 5), as pure functions for one seed.

`make_ddpg(env, cfg, num_iterations)` returns `(init, iteration)` with the same
shape as PPO's, so the trainer scans and vmaps it the same way. One iteration
takes the same number of env steps as a PPO iteration (`ppo.num_envs x
ppo.num_steps`), so the paper's epoch axis lines up; it is
`steps_per_iteration / ddpg.num_envs` vector steps, each followed by
`ddpg.updates_per_step` gradient updates (once the buffer holds
`ddpg.warmup_steps` transitions; before that, actions are uniform random).

- Actions live in [-1, 1]^A inside DDPG. Continuous envs get them scaled to
  their bounds. CartPole gets action 1 when a > 0 and 0 otherwise, the usual
  way to run DDPG on a two-action task.
- Exploration: Gaussian noise N(0, `ddpg.noise`^2) in [-1, 1] units, clipped;
  and, with probability `ddpg.random_action_prob` per env step, a uniform
  random action instead (epsilon-random). The second is what a discrete task
  needs: CartPole's action is the sign of a tanh output that saturates near
  +-1, where 0.1 noise almost never flips it (60% of the last 100k stored
  actions had |a| > 0.9 after 150k steps), so Gaussian noise alone explores
  little; an epsilon-random action flips it half the time.
  `configs/cartpole.yaml` sets it to 0.2 (chosen on seeds 100-107:
  experiments/lab/tune_ddpg_cartpole.py; within DDPG's seed spread there).
- The output layer starts at U[-3e-3, 3e-3] (Lillicrap et al.), weights and bias.
- Critic target: r + gamma (1 - terminated) Q'(s', mu'(s')), where s' is the
  state the step reached before any auto-reset, so it bootstraps through
  truncation and stops only at termination.
- Target networks follow by Polyak averaging: theta' <- tau theta + (1 - tau) theta'.
- The replay buffer is a fixed-size ring of arrays inside the jitted program.
"""

from __future__ import annotations

from typing import Any, Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp
import optax
from flax import struct

from ahpso_jax.envs import Env, EnvState


def symmetric_uniform(scale: float):
    """U[-scale, scale) (flax's `uniform(scale)` is U[0, scale): every output weight would start positive)."""
    return lambda key, shape, dtype=jnp.float32: jax.random.uniform(key, shape, dtype, -scale, scale)


class DDPGActor(nn.Module):
    """mu(s) in [-1, 1]^A (two tanh hidden layers, as the paper's DDPG).

    `__call__` returns the actor output in the form `networks.mode` reads (logits
    [-a, a] for two discrete actions, so argmax is 1 iff a > 0; or (mean in env
    units, zeros)), so evaluation and `load_policy` treat it like PPO's actor.
    `unit` returns the raw [-1, 1] action DDPG trains on.
    """

    hidden: Sequence[int]
    action_size: int
    discrete: bool
    action_low: float = -1.0
    action_high: float = 1.0

    def setup(self):
        self.layers = [nn.Dense(w) for w in self.hidden]
        self.out = nn.Dense(self.action_size, kernel_init=symmetric_uniform(3e-3), bias_init=symmetric_uniform(3e-3))

    def unit(self, obs):
        x = obs
        for layer in self.layers:
            x = jnp.tanh(layer(x))
        return jnp.tanh(self.out(x))

    def __call__(self, obs):
        a = self.unit(obs)
        if self.discrete:
            return jnp.concatenate([-a, a], axis=-1)
        return to_env_action(a, self.action_low, self.action_high, False), jnp.zeros_like(a)


class QCritic(nn.Module):
    hidden: Sequence[int]

    @nn.compact
    def __call__(self, obs, action):
        x = jnp.concatenate([obs, action], axis=-1)
        for width in self.hidden:
            x = nn.relu(nn.Dense(width)(x))
        return nn.Dense(1)(x)[..., 0]


def to_env_action(a, low: float, high: float, discrete: bool):
    if discrete:
        return (a[..., 0] > 0).astype(jnp.int32)
    return low + (high - low) * (a + 1.0) / 2.0


def make_actor(env: Env, cfg) -> DDPGActor:
    return DDPGActor(tuple(cfg.ddpg.actor_hidden), env.action_size, env.discrete, env.action_low, env.action_high)


@struct.dataclass
class ReplayBuffer:
    obs: jax.Array
    action: jax.Array
    reward: jax.Array
    next_obs: jax.Array
    terminated: jax.Array
    size: jax.Array  # filled slots
    pos: jax.Array  # next slot to write


def buffer_init(capacity: int, obs_size: int, action_size: int) -> ReplayBuffer:
    z = lambda *shape: jnp.zeros((capacity,) + shape)
    return ReplayBuffer(z(obs_size), z(action_size), z(), z(obs_size), z(), jnp.int32(0), jnp.int32(0))


def buffer_add(buf: ReplayBuffer, obs, action, reward, next_obs, terminated) -> ReplayBuffer:
    """Write a batch [B, ...] at the ring position, wrapping around the end."""
    capacity = buf.reward.shape[0]
    idx = (buf.pos + jnp.arange(reward.shape[0])) % capacity
    put = lambda field, x: field.at[idx].set(x)
    return ReplayBuffer(put(buf.obs, obs), put(buf.action, action), put(buf.reward, reward),
                        put(buf.next_obs, next_obs), put(buf.terminated, terminated),
                        jnp.minimum(buf.size + reward.shape[0], capacity), (buf.pos + reward.shape[0]) % capacity)


def buffer_sample(buf: ReplayBuffer, u: jax.Array):
    """Uniform over the filled slots only; `u` [batch] are uniforms in [0, 1) drawn by the caller."""
    idx = jnp.minimum((u * buf.size).astype(jnp.int32), jnp.maximum(buf.size - 1, 0))
    return buf.obs[idx], buf.action[idx], buf.reward[idx], buf.next_obs[idx], buf.terminated[idx]


def polyak(target, online, tau: float):
    return jax.tree.map(lambda t, o: tau * o + (1.0 - tau) * t, target, online)


def critic_targets(reward, terminated, next_q, gamma: float):
    """y = r + gamma (1 - terminated) Q'(s', mu'(s')), with the bootstrap *selected* away at termination.

    The MJX envs end an episode when the observation goes non-finite, and that observation is
    stored as s'; `(1 - 1) * NaN` is NaN and would poison the critic for good. For finite values
    this is bit-identical to the product form.
    """
    return reward + jnp.where(terminated > 0, 0.0, gamma * next_q)


@struct.dataclass
class DDPGState:
    actor: Any
    critic: Any
    target_actor: Any
    target_critic: Any
    actor_opt: Any
    critic_opt: Any
    buffer: ReplayBuffer
    env_state: EnvState
    steps: jax.Array  # env steps taken so far
    key: jax.Array

    @property
    def params(self):
        return {"actor": self.actor, "critic": self.critic}


def make_ddpg(env: Env, cfg, num_iterations: int):
    d = cfg.ddpg
    steps_per_iteration = cfg.ppo.num_envs * cfg.ppo.num_steps
    vector_steps = max(1, steps_per_iteration // d.num_envs)
    actor = make_actor(env, cfg)
    critic = QCritic(tuple(d.critic_hidden))
    actor_opt = optax.adam(d.actor_lr)
    critic_opt = optax.adam(d.critic_lr)
    A = env.action_size

    def init(key) -> DDPGState:
        k_a, k_c, k_env, key = jax.random.split(key, 4)
        obs = jnp.zeros((env.obs_size,))
        pa = actor.init(k_a, obs)
        pc = critic.init(k_c, obs, jnp.zeros((A,)))
        env_state = jax.vmap(env.reset)(jax.random.split(k_env, d.num_envs))
        return DDPGState(pa, pc, pa, pc, actor_opt.init(pa), critic_opt.init(pc),
                         buffer_init(d.buffer_size, env.obs_size, A), env_state, jnp.int32(0), key)

    def critic_loss(pc, pa_target, pc_target, batch):
        obs, action, reward, next_obs, terminated = batch
        next_q = critic.apply(pc_target, next_obs, actor.apply(pa_target, next_obs, method=DDPGActor.unit))
        y = jax.lax.stop_gradient(critic_targets(reward, terminated, next_q, d.gamma))
        q = critic.apply(pc, obs, action)
        return jnp.mean((q - y) ** 2), q.mean()

    def actor_loss(pa, pc, obs):
        return -jnp.mean(critic.apply(pc, obs, actor.apply(pa, obs, method=DDPGActor.unit)))

    def update(state: DDPGState, u):
        batch = buffer_sample(state.buffer, u)
        (c_loss, q_mean), g = jax.value_and_grad(critic_loss, has_aux=True)(
            state.critic, state.target_actor, state.target_critic, batch)
        up, critic_opt_state = critic_opt.update(g, state.critic_opt)
        pc = optax.apply_updates(state.critic, up)
        a_loss, g = jax.value_and_grad(actor_loss)(state.actor, pc, batch[0])
        up, actor_opt_state = actor_opt.update(g, state.actor_opt)
        pa = optax.apply_updates(state.actor, up)
        state = state.replace(actor=pa, critic=pc, actor_opt=actor_opt_state, critic_opt=critic_opt_state,
                              target_actor=polyak(state.target_actor, pa, d.tau),
                              target_critic=polyak(state.target_critic, pc, d.tau))
        return state, (c_loss, a_loss, q_mean)

    def vector_step(state: DDPGState, xs, pool):
        noise, random_action, explore, reset, u_sample = xs
        reset = pool if reset is None else reset
        obs = state.env_state.obs
        a = actor.apply(state.actor, obs, method=DDPGActor.unit)
        a = jnp.clip(a + d.noise * noise, -1.0, 1.0)
        a = jnp.where((state.steps < d.warmup_steps) | explore[:, None], random_action, a)
        env_action = to_env_action(a, env.action_low, env.action_high, env.discrete)
        env_state, so = jax.vmap(env.step_with_reset)(state.env_state, env_action, reset)
        buf = buffer_add(state.buffer, obs, a, so.reward, so.final_obs, so.terminated.astype(jnp.float32))
        state = state.replace(env_state=env_state, buffer=buf, steps=state.steps + d.num_envs)

        def learn(state):
            state, (c, a_l, q) = jax.lax.scan(update, state, u_sample)
            return state, (c.mean(), a_l.mean(), q.mean())

        def wait(state):
            return state, (jnp.float32(jnp.nan), jnp.float32(jnp.nan), jnp.float32(jnp.nan))

        # `steps` is per seed: under the seed vmap this cond runs both branches (a select); the
        # updates are the cost of DDPG anyway, and warm-up is a small share of a run.
        state, losses = jax.lax.cond(state.steps >= d.warmup_steps, learn, wait, state)
        done = so.done.astype(jnp.float32)
        return state, (losses, done.sum(), (so.episode_return * done).sum())

    def iteration(state: DDPGState):
        """One iteration's vector steps in a `lax.scan`.

        All randomness (exploration noise, warm-up actions, reset states, replay
        samples) is drawn in one batch before the scan, as in PPO's rollout:
        threefry inside a scan body is a rolled loop on CPU, and per-update
        draws were a large share of an update's cost.
        """
        key, k_noise, k_random, k_reset, k_sample = jax.random.split(state.key, 5)
        shape = (vector_steps, d.num_envs, A)
        # the epsilon coin has a key of its own (fold_in), so the other draws are the same with it on or
        # off; drawn even at epsilon 0 (never below it), as a sweep may trace epsilon
        explore = jax.random.uniform(jax.random.fold_in(k_random, 1), (vector_steps, d.num_envs)) < d.random_action_prob
        xs = (jax.random.normal(k_noise, shape),
              jax.random.uniform(k_random, shape, minval=-1.0, maxval=1.0), explore,
              None if env.reset_pool else jax.vmap(jax.vmap(env.reset))(jax.random.split(k_reset, (vector_steps, d.num_envs))),
              jax.random.uniform(k_sample, (vector_steps, d.updates_per_step, d.batch_size)))
        pool = jax.vmap(env.reset)(jax.random.split(k_reset, d.num_envs)) if env.reset_pool else None  # core.Env
        state, (losses, episodes, return_sum) = jax.lax.scan(lambda s, x: vector_step(s, x, pool), state.replace(key=key), xs)
        c_loss, a_loss, q_mean = losses
        n = episodes.sum()
        metrics = {
            "return_mean": jnp.where(n > 0, return_sum.sum() / jnp.maximum(n, 1), jnp.nan),
            "episodes": n,
            "critic_loss": jnp.nanmean(c_loss),
            "actor_loss": jnp.nanmean(a_loss),
            "q_mean": jnp.nanmean(q_mean),
        }
        return state, metrics

    return init, iteration
