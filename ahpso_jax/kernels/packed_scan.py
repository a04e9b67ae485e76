"""`lax.scan` whose carry crosses iterations as one flat array per dtype.

XLA:CPU gives every buffer a while loop carries its own copy and, in the loop
body, its own small fused kernels. An environment's state is a pytree of many
small arrays (gymnax's CartPole: 8 leaves of 4 envs; an MJX `Data` several
dozen), so a rollout step paid a fixed cost per leaf that its arithmetic did
not need. Packed into one array per dtype, the leaves are one buffer each, and
XLA fuses the unpacking slices into their consumers: the same values bit for
bit, a faster rollout (docs/performance.md, the packed carry). The swarm's and
the final evaluation's episodes use it too.

Packing concatenates the whole carry every iteration: it is for small carries
(an env state), never one that holds a large array such as a replay buffer.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np


def scan(f, init, xs, length=None):
    """`jax.lax.scan(f, init, xs, length)`, with the carry packed between iterations.

    Leaves are grouped by dtype (never cast, so integer keys and counters stay
    exact), raveled and concatenated; `f` sees and returns the carry as the
    pytree it is. The body must return a carry of the same structure, shapes
    and dtypes, as `lax.scan` requires.
    """
    leaves, treedef = jax.tree.flatten(init)
    shapes = [np.shape(leaf) for leaf in leaves]
    groups: dict = {}
    for i, leaf in enumerate(leaves):
        groups.setdefault(jnp.result_type(leaf), []).append(i)

    def pack(tree):
        tree_leaves, tree_def = jax.tree.flatten(tree)
        if tree_def != treedef:
            raise TypeError(f"scan body returned a carry of structure {tree_def}, not {treedef}")
        return tuple(jnp.concatenate([jnp.ravel(tree_leaves[i]).astype(dtype) for i in idx])
                     for dtype, idx in groups.items())

    def unpack(packed):
        out = [None] * len(leaves)
        for array, idx in zip(packed, groups.values()):
            offset = 0
            for i in idx:
                size = int(np.prod(shapes[i], dtype=int))
                out[i] = array[offset:offset + size].reshape(shapes[i])
                offset += size
        return jax.tree.unflatten(treedef, out)

    def body(packed, x):
        carry, y = f(unpack(packed), x)
        return pack(carry), y

    packed, ys = jax.lax.scan(body, pack(init), xs, length)
    return unpack(packed), ys
