"""The trained networks' matmul as XLA:CPU runs it fast (chosen by `kernels.dense_dot` and
`kernels.pairwise_dot` on CPU only; the measurements: docs/performance.md)."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp

FEW_ROWS = 16
THIN_LAYER = 4


def pairwise(lhs, rhs):
    """`lhs @ rhs` as products summed pairwise: for many tiny per-particle matmuls.

    The swarm evaluates 20 particles (x seeds), each with its own weights, on
    one observation each: a batch of [1, k] x [k, n] products. XLA's CPU dot
    runs those one small matmul at a time (~28 us for 160 of 64 x 2), and a
    `sum` over k goes to its YNNPACK reduction, slower still; halving the
    products with strided adds is one fused loop (~4 us). Same result up to
    float summation order.
    """
    terms = lhs[..., :, None] * rhs  # [..., k, n]
    while terms.shape[-2] > 1:
        if terms.shape[-2] % 2:
            terms = jnp.concatenate([terms, jnp.zeros_like(terms[..., :1, :])], axis=-2)
        terms = terms[..., 0::2, :] + terms[..., 1::2, :]
    return terms[..., 0, :]


@jax.custom_jvp
def _matmul(x, kernel):
    return x @ kernel


@_matmul.defjvp
def _matmul_jvp(primals, tangents):
    """d(x k) = dx k + x dk, with x^T materialised for the weight gradient.

    Reverse mode transposes `x dk` into a dot contracting both operands' leading (row) axis,
    which XLA:CPU leaves to Eigen rather than YNNPACK, slowly at PPO's sizes. Written here as
    (x^T)^T dk with x^T copied out behind an optimization barrier, its transpose is the plain
    [k, rows] x [rows, n] matmul YNNPACK runs. A JVP rule (not a VJP) keeps forward-mode
    autodiff (`jax.jvp`) working through the networks.
    """
    x, kernel = primals
    dx, dkernel = tangents
    rows = x.reshape(-1, x.shape[-1])
    x_t = jax.lax.optimization_barrier(rows.T)
    d_weights = (x_t.T @ dkernel).reshape(x.shape[:-1] + kernel.shape[-1:])
    return x @ kernel, dx @ kernel + d_weights


def dense(lhs, rhs):
    """`lhs @ rhs` for a Dense layer: the plain dot with the weight gradient above, except where
    a few rows meet a thin layer: a rollout's policy pass over `num_envs` <= FEW_ROWS
    observations, through a first layer of <= THIN_LAYER inputs or an output of <= THIN_LAYER
    logits. A YNNPACK call there costs more than its few hundred products; `pairwise`'s fused loop
    does not (it gains on 4 and 16 rows, not on 64, so larger batches keep the dot, and so do
    the 64 x 64 layers, faster as dots even on 4 rows). Same values up to float summation order
    (~1e-7)."""
    if math.prod(lhs.shape[:-1]) <= FEW_ROWS and min(rhs.shape) <= THIN_LAYER:
        return pairwise(lhs, rhs)
    return _matmul(lhs, rhs)
