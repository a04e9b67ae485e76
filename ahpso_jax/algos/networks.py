"""Flax actor and critic, and the action distributions they parameterise.

The actor and critic are separate modules with separate parameter pytrees, so
the swarm can treat the actor alone as a particle. The paper's actor has one
hidden layer and a tanh output (section 5.2); widths and depth are config.

Hidden layers use `ACTIVATIONS[network.activation]` (tanh by default, as the paper
and PureJaxRL; relu and swish for the per-task settings that use them). The
continuous head's output squash stays tanh whatever the hidden activation.

Continuous head: a Gaussian whose mean is `low + (high - low) * (tanh(z) + 1) / 2`
(the paper's tanh output, scaled to the action bounds) and whose log-std is a
learned, state-independent vector. Samples are not squashed: the environment
clips them to the bounds (`Env.step`), and log-probabilities are those of the
unclipped Gaussian sample, as in CleanRL/PureJaxRL. The deterministic action is
the mean, which is always inside the bounds.
"""

from __future__ import annotations

from typing import Callable, Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np

from ahpso_jax.kernels import dense_dot, pairwise_dot  # noqa: F401  (pairwise_dot: the swarm's actor)


ACTIVATIONS = {"tanh": jnp.tanh, "relu": jax.nn.relu, "swish": jax.nn.swish}


def orthogonal(scale: float):
    """Flax's orthogonal initializer, computed one matrix at a time under `jax.vmap`.

    jaxlib 0.10 runs a batched LAPACK call (here `geqrf`, the QR behind
    `jax.random.orthogonal`) on XLA's intra-op thread pool: `ParallelBatchMap`
    schedules chunks of the batch on the pool and blocks its own thread until
    they finish. When every pool thread is such a waiting kernel (the seeds'
    actor and critic QRs running side by side on a 2-core machine) nothing is
    left to run the chunks: the process hangs for good. That is what 4+ vmapped
    seeds with a 64x64 layer did; the same jaxlib deadlock is reported for
    batched `det` on 4 cores (qiskit-community/ffsim PR 684, "works fine with
    0.9.2"). Under `sequential_vmap` each call sees a batch of one, which
    jaxlib runs inline on the calling thread. The values are the same as the
    batched QR's (it was one LAPACK call per matrix there too); initialisation
    is a negligible part of a run.
    """
    base = nn.initializers.orthogonal(scale)

    def init(key, shape, dtype=jnp.float32):
        return jax.custom_batching.sequential_vmap(lambda k: base(k, shape, dtype))(key)

    return init


def _dense(features: int, scale: float, dot_general=dense_dot) -> nn.Dense:
    return nn.Dense(features, kernel_init=orthogonal(scale), bias_init=nn.initializers.zeros,
                    dot_general=dot_general)


OBS_NORM_PARAMS = ("obs_mean", "obs_var", "obs_count")  # not trained, not swarmed: running statistics
OBS_COUNT_INIT = 1e-4  # the running count's start (gym's and PureJaxRL's RunningMeanStd epsilon)


def normalized(module: nn.Module, obs):
    """`(obs - mean) / sqrt(var + 1e-8)` with the running statistics held as the module's params
    `obs_mean`, `obs_var` (and `obs_count`): saved, checkpointed and loaded with the weights, so
    every caller of `apply` (training, the swarm's fitness, evaluation, `load_policy`) sees the
    same normalised observation. Gradients stop at them; `update_obs_norm` moves them."""
    size = obs.shape[-1]
    mean = module.param("obs_mean", nn.initializers.zeros, (size,))
    var = module.param("obs_var", nn.initializers.ones, (size,))
    module.param("obs_count", nn.initializers.constant(OBS_COUNT_INIT), ())
    return (obs - jax.lax.stop_gradient(mean)) * jax.lax.rsqrt(jax.lax.stop_gradient(var) + 1e-8)


def dense_layers(inner: dict) -> list[str]:
    """The names of a module's Dense layers (Flax's `Dense_0`, `Dense_1`, ...) in order, input first."""
    return sorted((name for name in inner if name.startswith("Dense_")), key=lambda name: int(name.split("_")[1]))


def update_obs_norm(params, obs, preserve: bool = False):
    """`params` (a module's, with `normalized`'s statistics) with the statistics updated by the
    batch `obs` [..., size]: Chan et al.'s parallel mean and variance, as gym's RunningMeanStd.

    `preserve` (`ppo.normalize_obs_preserve`): the first layer (kernel W [size, out], bias b) is
    rescaled so that the module computes the same function of the raw observation under the new
    statistics (Pop-Art's "preserving outputs precisely", van Hasselt et al. 2016, applied to the
    inputs): with s = sqrt(var + 1e-8), W' = diag(s' / s) W and b' = b + ((mean' - mean) / s) W,
    since (x - mean) / s = (s' / s) (x - mean') / s' + (mean' - mean) / s. Exact up to rounding."""
    inner = params["params"]
    batch = obs.reshape(-1, obs.shape[-1])
    b_mean, b_var, b_count = batch.mean(0), batch.var(0), jnp.float32(batch.shape[0])
    mean, var, count = inner["obs_mean"], inner["obs_var"], inner["obs_count"]
    delta, total = b_mean - mean, count + b_count
    new_var = (var * count + b_var * b_count + delta**2 * count * b_count / total) / total
    new_mean = mean + delta * b_count / total
    out = {**inner, "obs_mean": new_mean, "obs_var": new_var, "obs_count": total}
    if preserve:
        first = dense_layers(inner)[0]
        kernel, bias = inner[first]["kernel"], inner[first]["bias"]
        scale = jnp.sqrt(var + 1e-8)
        shift = jnp.dot((new_mean - mean) / scale, kernel, precision=jax.lax.Precision.HIGHEST)
        out[first] = {**inner[first], "kernel": kernel * (jnp.sqrt(new_var + 1e-8) / scale)[:, None],
                      "bias": bias + shift}
    return {**params, "params": out}


class Actor(nn.Module):
    """Returns logits (discrete) or (mean, log_std) (continuous).

    `dot_general`: the layers' matmul (`dense_dot`); the swarm's evaluation uses `pairwise_dot`.
    `normalize_obs`: observations normalised by running statistics first (`normalized`).
    """

    hidden: Sequence[int]
    num_actions: int | None
    action_size: int = 1
    action_low: float = -1.0
    action_high: float = 1.0
    init_log_std: float = 0.0
    dot_general: Callable = dense_dot
    normalize_obs: bool = False
    activation: str = "tanh"  # a key of ACTIVATIONS

    @nn.compact
    def __call__(self, obs):
        x = normalized(self, obs) if self.normalize_obs else obs
        for width in self.hidden:
            x = ACTIVATIONS[self.activation](_dense(width, np.sqrt(2), self.dot_general)(x))
        if self.num_actions is not None:
            return _dense(self.num_actions, 0.01, self.dot_general)(x)
        z = jnp.tanh(_dense(self.action_size, 0.01, self.dot_general)(x))
        mean = self.action_low + (self.action_high - self.action_low) * (z + 1.0) / 2.0
        log_std = self.param("log_std", nn.initializers.constant(self.init_log_std), (self.action_size,))
        return mean, jnp.broadcast_to(log_std, mean.shape)


class Critic(nn.Module):
    hidden: Sequence[int]
    normalize_obs: bool = False
    activation: str = "tanh"  # a key of ACTIVATIONS
    dot_general: Callable = dense_dot

    @nn.compact
    def __call__(self, obs):
        x = normalized(self, obs) if self.normalize_obs else obs
        for width in self.hidden:
            x = ACTIVATIONS[self.activation](_dense(width, np.sqrt(2), self.dot_general)(x))
        return _dense(1, 1.0, self.dot_general)(x)[..., 0]


# --- distributions over the actor's output -----------------------------------
# `discrete` is static (known from the Env), so each helper traces one branch.

_LOG_2PI = float(np.log(2 * np.pi))


def action_noise(key, shape, out_size: int, discrete: bool):
    """Noise for `sample_with_noise`, drawn in one batch ahead of a rollout.

    Gumbel noise per logit (discrete) or standard normals (continuous), for a
    batch `shape` of samples.
    """
    if discrete:
        return jax.random.gumbel(key, shape + (out_size,))
    return jax.random.normal(key, shape + (out_size,))


def sample_with_noise(noise, out, discrete: bool):
    """A policy sample from pre-drawn noise: Gumbel-max, or mean + std * eps."""
    if discrete:
        return jnp.argmax(out + noise, axis=-1).astype(jnp.int32)
    mean, log_std = out
    return mean + jnp.exp(log_std) * noise


def log_prob(out, action, discrete: bool):
    if discrete:
        logp = jax.nn.log_softmax(out)
        return jnp.take_along_axis(logp, action[..., None], axis=-1)[..., 0]
    mean, log_std = out
    z = (action - mean) * jnp.exp(-log_std)
    return jnp.sum(-0.5 * z**2 - log_std - 0.5 * _LOG_2PI, axis=-1)


def entropy(out, discrete: bool):
    if discrete:
        logp = jax.nn.log_softmax(out)
        return -jnp.sum(jnp.exp(logp) * logp, axis=-1)
    _, log_std = out
    return jnp.sum(log_std + 0.5 * (_LOG_2PI + 1.0), axis=-1)


def mode(out, discrete: bool):
    """The deterministic action: argmax, or the Gaussian mean."""
    if discrete:
        return jnp.argmax(out, axis=-1).astype(jnp.int32)
    return out[0]


def make_actor(env, network_cfg, normalize_obs: bool = False) -> Actor:
    return Actor(
        hidden=tuple(network_cfg.actor_hidden),
        num_actions=env.num_actions,
        action_size=env.action_size,
        action_low=env.action_low,
        action_high=env.action_high,
        init_log_std=network_cfg.init_log_std,
        normalize_obs=normalize_obs,
        activation=network_cfg.activation,
    )


def make_critic(network_cfg, normalize_obs: bool = False) -> Critic:
    return Critic(hidden=tuple(network_cfg.critic_hidden), normalize_obs=normalize_obs,
                  activation=network_cfg.activation)
