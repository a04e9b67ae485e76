"""Every backend switch in one place: faster forms for XLA:CPU, JAX's plain ops elsewhere.

On CPU (`jax.default_backend()` when a program is traced), four operations take forms measured
faster on XLA:CPU (docs/performance.md):

- `dense_dot`: the trained networks' matmul, with a weight gradient YNNPACK runs and a
  pairwise-sum form for a rollout's few rows (`dots.dense`);
- `pairwise_dot`: the swarm's per-particle matmuls as pairwise sums (`dots.pairwise`);
- `scan`: a `lax.scan` whose carry crosses iterations packed (`packed_scan`);
- `random_words`, `standard_cauchy`: the swarm's random numbers from Philox2x32-10 with a
  polynomial tangent (`philox`).

Every other backend gets `lax.dot_general`, `lax.scan`, `jax.random.bits` and `jnp.tan`. All the
networks' matmuls run at `PRECISION` on every backend, so PPO's rollout and update, the swarm's
fitness episodes and the final evaluation compute one policy: on a GPU JAX's default float32
matmul is TF32 (10 mantissa bits), which would make the swarm judge, to ~1e-3, a slightly
different policy from the one it hands to PPO.

`forced(backend)` builds programs as for another backend (the tests check that no CPU form is
traced for a GPU); `TRACED` collects the names of the CPU forms traced so far.
"""

from __future__ import annotations

import contextlib

import jax
import jax.numpy as jnp
import numpy as np

from ahpso_jax.kernels import dots, packed_scan, philox

PRECISION = jax.lax.Precision.HIGHEST
TRACED: set = set()  # names of the CPU forms traced in this process (tests)
_forced: list = []


def backend() -> str:
    """The backend programs are built for: `jax.default_backend()`, unless `forced`."""
    return _forced[-1] if _forced else jax.default_backend()


def cpu() -> bool:
    return backend() == "cpu"


@contextlib.contextmanager
def forced(name: str):
    """Trace as if the default backend were `name` (e.g. "gpu"), whatever runs the program."""
    _forced.append(name)
    try:
        yield
    finally:
        _forced.pop()


def _uses(name: str) -> bool:
    if cpu():
        TRACED.add(name)
        return True
    return False


def _check(lhs, rhs, dimension_numbers):
    (lhs_contract, rhs_contract), batch = dimension_numbers
    assert lhs_contract == (lhs.ndim - 1,) and rhs_contract == (0,) and batch == ((), ()), dimension_numbers


def _dot(name: str, cpu_form, lhs, rhs, dimension_numbers, preferred_element_type):
    _check(lhs, rhs, dimension_numbers)
    if _uses(name):
        return cpu_form(lhs, rhs)
    return jax.lax.dot_general(lhs, rhs, dimension_numbers, precision=PRECISION,
                               preferred_element_type=preferred_element_type)


def dense_dot(lhs, rhs, dimension_numbers, precision=None, preferred_element_type=None):
    """The trained networks' `x @ kernel` (Flax Dense's `dot_general`): `dots.dense` on CPU."""
    return _dot("dense_dot", dots.dense, lhs, rhs, dimension_numbers, preferred_element_type)


def pairwise_dot(lhs, rhs, dimension_numbers, precision=None, preferred_element_type=None):
    """The swarm's per-particle `x @ kernel` (each particle its own weights): `dots.pairwise` on CPU."""
    return _dot("pairwise_dot", dots.pairwise, lhs, rhs, dimension_numbers, preferred_element_type)


def scan(f, init, xs, length=None):
    """`jax.lax.scan` for a small carry (an env state): its carry packed between iterations on CPU."""
    if _uses("packed_scan"):
        return packed_scan.scan(f, init, xs, length)
    return jax.lax.scan(f, init, xs, length)


def random_words(key, shape: tuple[int, ...], stream: int) -> tuple[jax.Array, jax.Array]:
    """Two independent uint32 arrays of `shape` for the swarm's draws, stream `stream` (0..15) of
    `key`: one Philox2x32-10 evaluation per element on CPU (`philox.bits`), `jax.random.bits`
    of the key folded with the stream elsewhere."""
    if _uses("philox"):
        return philox.bits(key, shape, stream)
    data = jax.random.key_data(key) if jnp.issubdtype(key.dtype, jax.dtypes.prng_key) else key
    words = jax.random.bits(jax.random.fold_in(jax.random.wrap_key_data(data.astype(jnp.uint32)), stream),
                            (2,) + tuple(shape), jnp.uint32)
    return words[0], words[1]


def standard_cauchy(u: jax.Array) -> jax.Array:
    """Standard Cauchy by inversion, tan(pi (u - 1/2)), for uniforms u on [0, 1) from
    `philox.to_unit`: polynomial sin and cos on CPU (`philox.standard_cauchy`; XLA's CPU tan is
    a scalar call per element), `jnp.tan` elsewhere. u is moved by half a step of the [0, 1)
    grid onto (0, 1), so the result is finite and symmetric about 0 on both."""
    if _uses("polynomial_tan"):
        return philox.standard_cauchy(u)
    return jnp.tan(np.pi * (u + 2.0**-24 - 0.5))
