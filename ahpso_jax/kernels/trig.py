"""sin and cos as polynomials, because XLA's CPU `sin`, `cos` and `tan` are not.

On CPU, XLA lowers `jnp.sin/cos/tan` to one scalar library call per element
(~4 ns for cos, more for tan): at D = 500 the 10,000 cosines of one Rastrigin
evaluation of a 20-particle swarm cost more than the whole AHPSO move. These
polynomials are plain multiply-adds, which XLA vectorises and fuses.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


def sin_pi(t: jax.Array) -> jax.Array:
    """sin(pi t) for |t| <= 1/2: Taylor series to t^13 (relative error < 1e-7 in float32)."""
    a = jnp.pi * t
    a2 = a * a
    return a * (1 + a2 * (-1 / 6 + a2 * (1 / 120 + a2 * (-1 / 5040 + a2 * (1 / 362880 + a2 * (-1 / 39916800))))))


def cos_2pi(x: jax.Array) -> jax.Array:
    """cos(2 pi x) for any x: reduced exactly to |x - round(x)| <= 1/2, then sin_pi.

    More accurate than `jnp.cos(2 * jnp.pi * x)`, whose product 2 pi x is rounded first.
    """
    a = jnp.abs(x - jnp.round(x))  # cos(2 pi x) = cos(2 pi a), a in [0, 1/2]
    return sin_pi(0.5 - 2.0 * a)  # cos(2 pi a) = sin(pi (1/2 - 2a))
