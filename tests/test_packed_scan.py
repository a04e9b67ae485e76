"""`packed_scan.scan` is `lax.scan`: the same carry and outputs, every dtype exact."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ahpso_jax.kernels import packed_scan


def _step(carry, x):
    # mixed dtypes and shapes, as an env state has: floats, int counters, uint32 keys, flags
    pos, count, key, flag = carry["pos"], carry["count"], carry["key"], carry["flag"]
    key = key * jnp.uint32(1664525) + jnp.uint32(1013904223)  # values past 2^24, exact only as uint32
    pos = pos + x * jnp.cos(pos)
    count = count + jnp.where(flag, 2, 1)
    flag = ~flag
    return {"pos": pos, "count": count, "key": key, "flag": flag}, (pos.sum(), key[0], count)


def test_packed_scan_equals_lax_scan_bit_for_bit():
    init = {"pos": jnp.linspace(0.0, 1.0, 12).reshape(4, 3), "count": jnp.zeros((4,), jnp.int32),
            "key": jnp.array([0xFFFFFFF0, 7, 123456789, 0x80000001], jnp.uint32),
            "flag": jnp.array([True, False, True, False])}
    xs = jax.random.normal(jax.random.PRNGKey(0), (50, 4, 3))
    want = jax.jit(lambda i, x: jax.lax.scan(_step, i, x))(init, xs)
    got = jax.jit(lambda i, x: packed_scan.scan(_step, i, x))(init, xs)
    assert jax.tree.structure(got) == jax.tree.structure(want)
    for w, g in zip(jax.tree.leaves(want), jax.tree.leaves(got)):
        assert g.dtype == w.dtype and g.shape == w.shape
        np.testing.assert_array_equal(np.asarray(g), np.asarray(w))
    assert int(got[0]["key"][0]) > 2**24  # the uint32 group was not cast through float32
    vmapped = jax.vmap(lambda p: packed_scan.scan(_step, dict(init, pos=p), xs))(jnp.stack([init["pos"]] * 2))
    np.testing.assert_array_equal(np.asarray(vmapped[0]["pos"][1]), np.asarray(want[0]["pos"]))


def test_packed_scan_names_a_changed_carry_structure():
    with pytest.raises(TypeError, match="structure"):
        packed_scan.scan(lambda c, x: ({"a": c["a"], "b": c["a"]}, x), {"a": jnp.zeros(2)}, jnp.zeros(3))
