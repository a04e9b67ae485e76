"""PPO (paper section 2.2): rollout, GAE, the clipped loss (eq 4, 5), one iteration.

`make_ppo(env, cfg, num_iterations)` returns `(init, iteration)`: `init(key) -> PPOState` and
`iteration(state) -> (state, metrics)`, pure functions for one seed, to be
scanned over iterations and vmapped over seeds by the trainer (and reused as
they are by the hybrid). One iteration = a rollout of `num_steps` x `num_envs`
env steps, then `update_epochs` x `num_minibatches` Adam steps.

Truncation vs termination: the value target bootstraps from V(final_obs), the
state the step reached before auto-reset, unless the MDP terminated; the GAE
recursion is cut at every episode end (eq: delta_t = r_t + gamma (1 - term_t)
V(s'_t) - V(s_t), A_t = delta_t + gamma lambda (1 - done_t) A_{t+1}).

Where this PPO and the paper (or PureJaxRL) differ, on purpose (docs/ahpso.md):
- Advantages are normalised per minibatch (not in eq 4; PureJaxRL, CleanRL
  and SB3 all do it).
- The value loss is eq 5's squared error, with no 1/2 factor and no clipping,
  by default; `ppo.clip_value=true` gives PureJaxRL's
  0.5 * max((V - R)^2, (V_clip - R)^2), V_clip = V_old + clip(V - V_old, +-eps).
- `ppo.normalize_obs` (off by default): the actor and critic see observations
  normalised by running statistics (`networks.normalized`), as Brax's PPO and
  PureJaxRL's continuous-control wrappers do. The statistics are updated once an
  iteration, after the update, from the rollout's observations, so the rollout,
  its log-probabilities and the update all use the same ones (Brax updates them
  before its update; PureJaxRL's wrapper at every env step).
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import optax
import jax.flatten_util
from flax import struct

from ahpso_jax import kernels
from ahpso_jax.algos import networks
from ahpso_jax.envs import Env, EnvState


@struct.dataclass
class PPOState:
    params: Any  # {"actor": ..., "critic": ...}
    opt_state: Any
    env_state: EnvState  # batched over num_envs
    key: jax.Array


def shuffle(key, n: int) -> jax.Array:
    """A random permutation of `range(n)` (the minibatch order), from one sort of packed keys.

    `jax.random.permutation` sorts (random key, index) pairs; XLA's CPU sort of
    two arrays calls a compiled comparator per comparison: a large share of a
    PureJaxRL-config run (docs/performance.md, "The minibatch shuffle").
    Here the index lives in the low ceil(log2 n) bits of a random uint32, so the
    sort is of one integer array, which XLA sorts natively. Equal random high
    bits (about n^2 / 2^(33 - log2 n) pairs a call: ~1 for n = 2048) keep their
    index order; every other pair is ordered uniformly at random. Past n = 2^16
    (fewer than 16 random bits) it falls back to `jax.random.permutation`.
    """
    bits = max(1, (n - 1).bit_length())
    if bits > 16:
        return jax.random.permutation(key, n)
    low = jnp.uint32((1 << bits) - 1)
    packed = (jax.random.bits(key, (n,), jnp.uint32) & ~low) | jnp.arange(n, dtype=jnp.uint32)
    return (jnp.sort(packed) & low).astype(jnp.int32)


def gae(rewards, values, next_values, terminated, done, gamma: float, lam: float):
    """Generalised advantage estimation over a time-major rollout [T, ...].

    `next_values[t]` is V of the state reached by step t (before any reset).
    Returns (advantages, value targets).
    """
    deltas = rewards + gamma * (1.0 - terminated) * next_values - values

    def backward(carry, x):
        delta, d = x
        carry = delta + gamma * lam * (1.0 - d) * carry
        return carry, carry

    _, adv = jax.lax.scan(backward, jnp.zeros_like(deltas[0]), (deltas, done), reverse=True)
    return adv, adv + values


def clipped_surrogate(ratio, advantages, clip_eps: float):
    """Eq 4, per sample: min(r A, clip(r, 1 - eps, 1 + eps) A)."""
    return jnp.minimum(ratio * advantages, jnp.clip(ratio, 1.0 - clip_eps, 1.0 + clip_eps) * advantages)


def value_loss(value, old_value, target, clip_eps: float, clip_value: bool):
    """Eq 5's (V - V_target)^2, averaged; or, with `clip_value`, PureJaxRL's clipped form (with its 1/2)."""
    if not clip_value:
        return jnp.mean((value - target) ** 2)
    clipped = old_value + jnp.clip(value - old_value, -clip_eps, clip_eps)
    return 0.5 * jnp.mean(jnp.maximum((value - target) ** 2, (clipped - target) ** 2))


def loss(params, minibatch, actor, critic, discrete: bool, p):
    """The negated eq 5 for one minibatch, to minimise: -surrogate + c1 * value loss - c2 * entropy.

    `minibatch` = (obs, action, old log-prob, advantage, value target, old value);
    `p` = the `ppo` config. Returns (total, stats).
    """
    obs, action, old_logp, adv, target, old_value = minibatch
    out = actor.apply(params["actor"], obs)
    logp = networks.log_prob(out, action, discrete)
    log_ratio = logp - old_logp
    ratio = jnp.exp(log_ratio)
    adv = (adv - adv.mean()) / (adv.std() + 1e-8)
    policy_loss = -clipped_surrogate(ratio, adv, p.clip_eps).mean()
    v_loss = value_loss(critic.apply(params["critic"], obs), old_value, target, p.clip_eps, p.clip_value)
    ent = networks.entropy(out, discrete).mean()
    total = policy_loss + p.vf_coef * v_loss - p.ent_coef * ent
    stats = {
        "policy_loss": policy_loss,
        "value_loss": v_loss,
        "entropy": ent,
        "approx_kl": jnp.mean((ratio - 1.0) - log_ratio),
        "clip_frac": jnp.mean(jnp.abs(ratio - 1.0) > p.clip_eps),
    }
    return total, stats


def learning_rate(p, num_iterations: int):
    """PPO's learning rate as a function of Adam's update count: `p.lr`, falling linearly to 0
    over the run's `num_iterations` if `p.anneal_lr` (`p` = the `ppo` config)."""
    if not p.anneal_lr:
        return lambda count: p.lr
    updates_per_iteration = p.update_epochs * p.num_minibatches
    return lambda count: p.lr * (1.0 - (count // updates_per_iteration) / num_iterations)


def update_count(opt_state) -> jax.Array:
    """How many Adam steps an optimiser state of `make_optimizer` has taken."""
    return optax.tree_utils.tree_get(opt_state, "count", filtering=lambda path, _: "ScaleByAdamState" in str(path))


def make_optimizer(cfg, num_iterations: int) -> optax.GradientTransformation:
    """Adam with global-norm clipping, at `learning_rate` (linear decay to 0 if `anneal_lr`)."""
    p = cfg.ppo
    lr = learning_rate(p, num_iterations) if p.anneal_lr else p.lr
    return optax.chain(optax.clip_by_global_norm(p.max_grad_norm), optax.adam(lr, eps=1e-5))


def make_ppo(env: Env, cfg, num_iterations: int):
    p = cfg.ppo
    actor = networks.make_actor(env, cfg.network, p.normalize_obs)
    critic = networks.make_critic(cfg.network, p.normalize_obs)
    discrete = env.discrete
    optimizer = make_optimizer(cfg, num_iterations)
    batch_size = p.num_envs * p.num_steps
    minibatch_size = batch_size // p.num_minibatches

    def init(key) -> PPOState:
        k_actor, k_critic, k_env, key = jax.random.split(key, 4)
        obs = jnp.zeros((env.obs_size,))
        params = {"actor": actor.init(k_actor, obs), "critic": critic.init(k_critic, obs)}
        env_state = jax.vmap(env.reset)(jax.random.split(k_env, p.num_envs))
        return PPOState(params, optimizer.init(jax.flatten_util.ravel_pytree(params)[0]), env_state, key)

    out_size = env.num_actions if discrete else env.action_size

    def rollout(actor_params, env_state, key):
        """`num_steps` env steps with the sampling policy.

        All randomness (action noise, reset states) is drawn in one batch before
        the scan, and values are computed after it, in one batch: the scan body
        is only the actor's forward pass and the physics. The env state crosses
        steps packed on CPU (`kernels.scan`).
        """
        k_noise, k_reset = jax.random.split(key)
        noise = networks.action_noise(k_noise, (p.num_steps, p.num_envs), out_size, discrete)
        if env.reset_pool:  # a large state: one start state per env for the rollout (core.Env)
            pool = jax.vmap(env.reset)(jax.random.split(k_reset, p.num_envs))
            xs, with_reset = noise, lambda noise: (noise, pool)
        else:
            xs = (noise, jax.vmap(jax.vmap(env.reset))(jax.random.split(k_reset, (p.num_steps, p.num_envs))))
            with_reset = lambda xs: xs  # noqa: E731

        def step(env_state, xs):
            noise, reset = with_reset(xs)
            obs = env_state.obs
            out = actor.apply(actor_params, obs)
            action = networks.sample_with_noise(noise, out, discrete)
            logp = networks.log_prob(out, action, discrete)
            env_state, so = jax.vmap(env.step_with_reset)(env_state, action, reset)
            # Only what the update needs leaves the loop: each stacked output costs a copy per step.
            return env_state, (obs, action, logp, so.reward, so.terminated, so.done, so.final_obs, so.episode_return)

        return kernels.scan(step, env_state, xs)

    def update_epoch(carry, perm):
        flat, opt_state, batch, unravel_like = carry
        _, unravel = jax.flatten_util.ravel_pytree(unravel_like)
        grad_fn = jax.grad(lambda f, mb: loss(unravel(f), mb, actor, critic, discrete, p), has_aux=True)

        def update_minibatch(carry, mb):
            flat, opt_state = carry
            grads, stats = grad_fn(flat, mb)
            updates, opt_state = optimizer.update(grads, opt_state, flat)
            return (flat + updates, opt_state), stats

        minibatches = jax.tree.map(lambda x: x[perm].reshape((p.num_minibatches, minibatch_size) + x.shape[1:]), batch)
        (flat, opt_state), stats = jax.lax.scan(update_minibatch, (flat, opt_state), minibatches)
        return (flat, opt_state, batch, unravel_like), stats

    def iteration(state: PPOState):
        key, k_roll, k_epochs = jax.random.split(state.key, 3)
        env_state, traj = rollout(state.params["actor"], state.env_state, k_roll)
        obs, action, logp, reward, terminated, done, final_obs, episode_return = traj
        values = critic.apply(state.params["critic"], obs)
        next_values = critic.apply(state.params["critic"], final_obs)
        terminated = terminated.astype(jnp.float32)
        done = done.astype(jnp.float32)
        adv, target = gae(reward, values, next_values, terminated, done, p.gamma, p.gae_lambda)
        flat = lambda x: x.reshape((batch_size,) + x.shape[2:])
        batch = jax.tree.map(flat, (obs, action, logp, adv, target, values))
        flat, unravel = jax.flatten_util.ravel_pytree(state.params)
        # every epoch's minibatch order in one batched sort, ahead of the epochs (one sort op, not one an epoch)
        perms = jax.vmap(lambda k: shuffle(k, batch_size))(jax.random.split(k_epochs, p.update_epochs))
        (flat, opt_state, _, _), stats = jax.lax.scan(update_epoch, (flat, state.opt_state, batch, state.params), perms)
        params = unravel(flat)
        if p.normalize_obs:  # after the update, which used the statistics the rollout acted with
            params = {name: networks.update_obs_norm(params[name], obs) for name in ("actor", "critic")}
        episodes = done.sum()
        metrics = {k: v.mean() for k, v in stats.items()}
        metrics["episodes"] = episodes
        metrics["return_mean"] = jnp.where(episodes > 0, (episode_return * done).sum() / jnp.maximum(episodes, 1), jnp.nan)
        return PPOState(params, opt_state, env_state, key), metrics

    return init, iteration
