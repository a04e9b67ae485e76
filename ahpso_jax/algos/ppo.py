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


def episodes_gae(values, final_values, episodes, gamma: float, lam: float):
    """`gae` over recorded episodes (`evaluation.Episodes`, [steps, episodes], padded past each
    episode's end): `values` [steps, episodes] = V(obs), `final_values` [episodes] = V(final_obs).
    The next state's value is the following row's, and at an episode's last step V(final_obs),
    which counts only where the time limit cut it. Returns (advantages, value targets); padding
    rows carry no meaning (the recursion is cut at each end)."""
    done = episodes.done
    next_values = jnp.where(done, final_values[None], jnp.concatenate([values[1:], values[-1:]]))
    terminated = (done & episodes.terminated[None]).astype(jnp.float32)
    return gae(episodes.reward, values, next_values, terminated, done.astype(jnp.float32), gamma, lam)


def clipped_surrogate(ratio, advantages, clip_eps: float):
    """Eq 4, per sample: min(r A, clip(r, 1 - eps, 1 + eps) A)."""
    return jnp.minimum(ratio * advantages, jnp.clip(ratio, 1.0 - clip_eps, 1.0 + clip_eps) * advantages)


def weighted_mean(x, weight=None):
    """`x.mean()`, or with per-sample weights the weighted mean (a batch with padding: weight 0)."""
    if weight is None:
        return jnp.mean(x)
    return jnp.where(weight > 0, weight * x, 0.0).sum() / jnp.maximum(weight.sum(), 1e-8)


def value_loss(value, old_value, target, clip_eps: float, clip_value: bool, weight=None):
    """Eq 5's (V - V_target)^2, averaged; or, with `clip_value`, PureJaxRL's clipped form (with its 1/2)."""
    if not clip_value:
        return weighted_mean((value - target) ** 2, weight)
    clipped = old_value + jnp.clip(value - old_value, -clip_eps, clip_eps)
    return 0.5 * weighted_mean(jnp.maximum((value - target) ** 2, (clipped - target) ** 2), weight)


def loss(params, minibatch, actor, critic, discrete: bool, p):
    """The negated eq 5 for one minibatch, to minimise: -surrogate + c1 * value loss - c2 * entropy.

    `minibatch` = (obs, action, old log-prob, advantage, value target, old value), and optionally
    a per-sample weight last (a padded batch: 1 for a sample, 0 for padding; every mean, the
    advantage's normalisation included, is then over the weighted samples). `p` = the `ppo`
    config. Returns (total, stats).
    """
    obs, action, old_logp, adv, target, old_value = minibatch[:6]
    w = minibatch[6] if len(minibatch) > 6 else None
    mean = lambda x: weighted_mean(x, w)  # noqa: E731
    out = actor.apply(params["actor"], obs)
    logp = networks.log_prob(out, action, discrete)
    log_ratio = logp - old_logp
    ratio = jnp.exp(log_ratio)
    if w is None:
        adv = (adv - adv.mean()) / (adv.std() + 1e-8)
    else:
        centred = adv - mean(adv)
        adv = centred / (jnp.sqrt(mean(centred**2)) + 1e-8)
    policy_loss = -mean(clipped_surrogate(ratio, adv, p.clip_eps))
    v_loss = value_loss(critic.apply(params["critic"], obs), old_value, target, p.clip_eps, p.clip_value, w)
    ent = mean(networks.entropy(out, discrete))
    total = policy_loss + p.vf_coef * v_loss - p.ent_coef * ent
    stats = {
        "policy_loss": policy_loss,
        "value_loss": v_loss,
        "entropy": ent,
        "approx_kl": mean((ratio - 1.0) - log_ratio),
        "clip_frac": mean(jnp.abs(ratio - 1.0) > p.clip_eps),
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

        size = perm.shape[0] // p.num_minibatches  # minibatch_size, or more with a reused batch
        minibatches = jax.tree.map(lambda x: x[perm].reshape((p.num_minibatches, size) + x.shape[1:]), batch)
        (flat, opt_state), stats = jax.lax.scan(update_minibatch, (flat, opt_state), minibatches)
        return (flat, opt_state, batch, unravel_like), stats

    def reused_batch(params, episodes):
        """Recorded episodes (`evaluation.Episodes` with actions) of the actor `params` holds, as
        extra samples of this iteration's batch: GAE per episode, the log-probabilities and values of
        the iteration's start (the policy that played them), and weight 0 on the padding rows."""
        values = critic.apply(params["critic"], episodes.obs)
        adv, target = episodes_gae(values, critic.apply(params["critic"], episodes.final_obs), episodes,
                                   p.gamma, p.gae_lambda)
        logp = networks.log_prob(actor.apply(params["actor"], episodes.obs), episodes.action, discrete)
        flat = lambda x: x.reshape((-1,) + x.shape[2:])  # noqa: E731
        return jax.tree.map(flat, (episodes.obs, episodes.action, logp, adv, target, values,
                                   episodes.valid.astype(jnp.float32)))

    def iteration(state: PPOState, reused=None, train_actor=None):
        """One PPO iteration. `reused`: recorded episodes of the current actor (the hybrid's
        `swarm.reuse=ppo_batch`), trained on beside the rollout in the same epochs and minibatches
        (the minibatches grow; their number, and so Adam's step count, stays). `train_actor`: a
        traced bool (the hybrid's `swarm.actor_hold`); where false the actor's weights are put back
        after the epochs as they were before them (its steps within the epochs are dropped), so only
        the critic moves; Adam's state, the global-norm clip over both networks' gradients and the
        observation statistics step as always. None: both learn, as PPO does."""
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
        n = batch_size
        if reused is not None:  # weight 1 on the rollout; the union padded to whole minibatches
            extra = reused_batch(state.params, reused)
            pad = -(batch_size + extra[0].shape[0]) % p.num_minibatches
            batch = batch + (jnp.ones((batch_size,)),)
            batch = jax.tree.map(lambda a, b: jnp.concatenate([a, b, jnp.zeros((pad,) + b.shape[1:], b.dtype)]),
                                 batch, extra)
            n = batch[0].shape[0]
        flat, unravel = jax.flatten_util.ravel_pytree(state.params)
        # every epoch's minibatch order in one batched sort, ahead of the epochs (one sort op, not one an epoch)
        perms = jax.vmap(lambda k: shuffle(k, n))(jax.random.split(k_epochs, p.update_epochs))
        flat_before = flat
        (flat, opt_state, _, _), stats = jax.lax.scan(update_epoch, (flat, state.opt_state, batch, state.params), perms)
        if train_actor is not None:
            is_actor = jax.flatten_util.ravel_pytree(
                {"actor": jax.tree.map(jnp.ones_like, state.params["actor"]),
                 "critic": jax.tree.map(jnp.zeros_like, state.params["critic"])})[0] > 0
            flat = jnp.where(is_actor & ~train_actor, flat_before, flat)
        params = unravel(flat)
        if p.normalize_obs:  # after the update, which used the statistics the rollout acted with
            params = {name: networks.update_obs_norm(params[name], obs, p.normalize_obs_preserve)
                      for name in ("actor", "critic")}
        episodes = done.sum()
        metrics = {k: v.mean() for k, v in stats.items()}
        metrics["episodes"] = episodes
        metrics["return_mean"] = jnp.where(episodes > 0, (episode_return * done).sum() / jnp.maximum(episodes, 1), jnp.nan)
        return PPOState(params, opt_state, env_state, key), metrics

    return init, iteration
