"""The swarm's generator (Philox2x32-10) and the polynomial sin/cos it and the benchmarks use."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ahpso_jax.kernels import philox, trig

# Random123's known-answer vectors for philox2x32_10: key, counter, output.
KAT = [
    (0x00000000, (0x00000000, 0x00000000), (0xFF1DAE59, 0x6CD10DF2)),
    (0xFFFFFFFF, (0xFFFFFFFF, 0xFFFFFFFF), (0x2C3F628B, 0xAB4FD7AD)),
    (0x13198A2E, (0x243F6A88, 0x85A308D3), (0xDD7CE038, 0xF62A4C12)),
]


@pytest.mark.parametrize("key, counter, expected", KAT)
def test_philox2x32_matches_random123_known_answers(key, counter, expected):
    out = philox.philox2x32(np.uint32(key), np.uint32(counter[0]), np.uint32(counter[1]))
    assert tuple(int(w) for w in out) == expected


def test_words_are_uniform_and_independent():
    w0, w1 = philox.bits(jax.random.PRNGKey(0), (1000, 1000), stream=0)
    u0, u1, c = np.asarray(philox.to_unit(w0)), np.asarray(philox.to_unit(w1)), np.asarray(philox.coin(w0))
    assert u0.min() >= 0.0 and u0.max() < 1.0
    for u in (u0, u1):
        assert abs(u.mean() - 0.5) < 2e-3 and abs(u.var() - 1 / 12) < 1e-3
    assert abs(c.mean() - 0.5) < 2e-3
    assert abs(np.corrcoef(u0.ravel(), u1.ravel())[0, 1]) < 5e-3
    assert abs(np.corrcoef(u0.ravel(), c.ravel())[0, 1]) < 5e-3  # the coin bit is not the uniform's


def test_streams_and_keys_give_different_numbers_and_a_key_gives_the_same():
    key = jax.random.PRNGKey(3)
    a = np.asarray(philox.bits(key, (50,), stream=0)[0])
    assert (a == np.asarray(philox.bits(key, (50,), stream=0)[0])).all()
    assert (a != np.asarray(philox.bits(key, (50,), stream=1)[0])).mean() > 0.95
    assert (a != np.asarray(philox.bits(jax.random.PRNGKey(4), (50,), stream=0)[0])).mean() > 0.95
    # keys that differ only in the second word (the counter's high word) differ too
    k = jax.random.key_data(key)
    assert (a != np.asarray(philox.bits(k.at[1].add(1), (50,), stream=0)[0])).mean() > 0.95


def test_bad_keys_and_streams_are_refused():
    with pytest.raises(ValueError, match="2 uint32 words"):
        philox.bits(jax.random.key(0, impl="rbg"), (3,), stream=0)
    with pytest.raises(ValueError, match="stream"):
        philox.bits(jax.random.PRNGKey(0), (3,), stream=16)


def test_standard_cauchy_is_tan_of_the_shifted_uniform_and_finite():
    u = (np.arange(2**23) / 2**23).astype(np.float32)  # every value to_unit can give
    c = np.asarray(philox.standard_cauchy(jnp.asarray(u)), np.float64)
    ref = np.tan(np.pi * (u.astype(np.float64) + 2.0**-24 - 0.5))
    assert np.isfinite(c).all()
    assert np.max(np.abs(c - ref) / np.abs(ref)) < 1e-6
    np.testing.assert_array_equal(c, -c[::-1])  # symmetric about 0
    q1, med, q3 = np.percentile(c, [25, 50, 75])
    assert abs(med) < 1e-6 and abs(q1 + 1) < 1e-5 and abs(q3 - 1) < 1e-5  # Cauchy(0, 1) quartiles


def test_polynomial_cos_2pi_is_as_accurate_as_float32_allows():
    x = np.linspace(-600, 600, 2_000_001).astype(np.float32)
    ref = np.cos(2 * np.pi * x.astype(np.float64))
    assert np.max(np.abs(np.asarray(trig.cos_2pi(jnp.asarray(x)), np.float64) - ref)) < 1e-6
    t = np.linspace(-0.5, 0.5, 100_001).astype(np.float32)
    assert np.max(np.abs(np.asarray(trig.sin_pi(jnp.asarray(t)), np.float64) - np.sin(np.pi * t.astype(np.float64)))) < 1e-6


def test_mulhi_is_lax_mulhi_and_lowers_sharded_under_shardy():
    """Our uint64 product gives lax.mulhi's bits, and unlike lax.mulhi it lowers when the
    batch is sharded over devices with Shardy, JAX's default partitioner, left on."""
    from ahpso_jax.training import shard_seeds

    x = jnp.concatenate([jnp.array([0, 1, 0x7FFFFFFF, 0x80000000, 0xFFFFFFFF], jnp.uint32),
                         jax.random.bits(jax.random.PRNGKey(0), (9995,), jnp.uint32)])
    np.testing.assert_array_equal(philox.mulhi(x), jax.lax.mulhi(philox._M, x))
    assert philox.mulhi(x).dtype == jnp.uint32 and not jax.config.jax_enable_x64
    sharded = shard_seeds(x.reshape(2, -1))
    assert len(sharded.sharding.device_set) == min(2, len(jax.devices()))
    np.testing.assert_array_equal(jax.jit(jax.vmap(philox.mulhi))(sharded).ravel(), jax.lax.mulhi(philox._M, x))
    assert jax.config.jax_use_shardy_partitioner
