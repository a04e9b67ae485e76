"""The swarm's random numbers: Philox2x32-10, two words per evaluation, both used.

A move needs ~3 random numbers per particle and dimension every iteration,
inside the run's `lax.scan`, and on CPU drawing them was most of a move's time:

- threefry (JAX's default) lowers to a rolled loop there;
- `jax.random.uniform` with JAX's Philox keys runs one whole Philox
  evaluation per 32-bit number (it XORs the output words together);
- XLA's CPU fusion recomputes an elementwise producer inside every fused
  consumer, so numbers drawn as one block and sliced apart are computed once
  per slice, and again in every later fusion that uses them.

Here one evaluation of Philox2x32-10 (Salmon et al. 2011, "Parallel random
numbers: as easy as 1, 2, 3"; the Random123 generator, BigCrush-clean at 10
rounds) per particle and dimension gives two independent 32-bit words, so r1,
r2 and the crossover coin of one particle and dimension come from one
evaluation, inside the fused loop that uses them. Checked against Random123's
known-answer vectors in the tests.

Counters: element i of a draw of stream s under key (k0, k1) uses Philox key
k0 and counter (i + s * 2^28, k1), so no two (key, stream, element) share a
counter.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

from ahpso_jax.kernels import trig

_M = np.uint32(0xD256D193)  # Random123's Philox2x32 multiplier
_W = np.uint32(0x9E3779B9)  # Weyl key increment
_ROUNDS = 10
_STREAM_BITS = 28  # elements per draw < 2^28; streams 0..15


def mulhi(x: jax.Array) -> jax.Array:
    """The high 32 bits of the 64-bit product `_M * x`, via a uint64 multiply.

    `jax.lax.mulhi` gives the same bits, but Shardy (JAX's partitioner) cannot lower it
    ("Unable to convert MHLO to StableHLO", JAX 0.10.2), so a program with seeds sharded over
    devices had to switch the whole process to the deprecated GSPMD partitioner. 64-bit types
    are enabled only while this product is traced. Against `lax.mulhi` on the standalone swarm
    (experiments/bench_swarm.py) it measured no slower.
    """
    with jax.enable_x64(True):
        return ((x.astype(jnp.uint64) * np.uint64(_M)) >> np.uint64(32)).astype(jnp.uint32)


def philox2x32(k, x0, x1):
    """Philox2x32-10 of counter (x0, x1) under key k (uint32 arrays, broadcast) -> 2 uint32 words."""
    k, x0, x1 = (jnp.asarray(a, jnp.uint32) for a in (k, x0, x1))
    for r in range(_ROUNDS):
        if r:
            k = k + _W
        x0, x1 = mulhi(x0) ^ k ^ x1, _M * x0
    return x0, x1


def key_words(key) -> tuple[jax.Array, jax.Array]:
    """The two uint32 words of a JAX key (typed or raw threefry/philox key data)."""
    data = jax.random.key_data(key) if jnp.issubdtype(key.dtype, jax.dtypes.prng_key) else key
    if data.shape[-1:] != (2,):
        raise ValueError(f"swarm keys must hold 2 uint32 words (threefry or philox keys); got key data of shape "
                         f"{data.shape}")
    data = data.astype(jnp.uint32)
    return data[..., 0], data[..., 1]


def bits(key, shape: tuple[int, ...], stream: int) -> tuple[jax.Array, jax.Array]:
    """Two independent uint32 arrays of `shape`, one Philox evaluation per element."""
    size = math.prod(shape)
    if size >= 2**_STREAM_BITS or not 0 <= stream < 2 ** (32 - _STREAM_BITS):
        raise ValueError(f"a draw holds < 2^{_STREAM_BITS} numbers (got {size}) and stream is in 0..15 "
                         f"(got {stream})")
    k0, k1 = key_words(key)
    index = jax.lax.iota(jnp.uint32, size).reshape(shape) + np.uint32(stream << _STREAM_BITS)
    return philox2x32(k0, index, k1)


def to_unit(word: jax.Array) -> jax.Array:
    """uint32 -> float32 uniform on [0, 1) from the top 23 bits (as `jax.random.uniform` does)."""
    return jax.lax.bitcast_convert_type((word >> 9) | np.uint32(0x3F800000), jnp.float32) - 1.0


def coin(word: jax.Array) -> jax.Array:
    """A fair coin from the lowest bit, which `to_unit` does not use: independent of `to_unit(word)`."""
    return (word & np.uint32(1)) == 1


def standard_cauchy(u: jax.Array) -> jax.Array:
    """Standard Cauchy by inversion, tan(pi (u - 1/2)), for uniforms u on [0, 1) from `to_unit`.

    tan = sin / cos, both as `trig.sin_pi` polynomials (XLA's CPU `tan` is a
    scalar library call per element, ~10x slower). u is moved by half a step
    of `to_unit`'s grid onto (0, 1), so the result is finite and symmetric
    about 0.
    """
    t = u + 2.0**-24 - 0.5  # in [-1/2 + 2^-24, 1/2 - 2^-24], exactly
    a = jnp.abs(t)
    return jnp.sign(t) * trig.sin_pi(a) / trig.sin_pi(0.5 - a)
