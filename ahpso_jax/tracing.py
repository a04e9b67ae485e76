"""Helpers for code traced inside the trainer's program: trace a function once when its output
shapes are needed first (`trace_once`), and ask whether any of the batch's rows needs a branch
(`any_row`).

A loop that writes a function's outputs into a buffer, or a `lax.cond` whose other branch must
return outputs of the same shapes, needs those shapes before the function is called:
`jax.eval_shape(f, ...)` and then `f(...)` traces `f` twice. The trainer's segment is the largest
Python trace of a run (the hybrid plays the MJX step in four episode loops), so tracing it twice
doubled the start-up a cached run still pays (docs/performance.md, "Start-up").
"""

from __future__ import annotations

from typing import Any, Callable

import jax
import jax.numpy as jnp
from jax.extend.core import jaxpr_as_fun

ROWS = "rows"  # the axis name of the trainer's vmapped rows on a device (training.seed_batching)


def trace_once(f: Callable, *args) -> tuple[Callable, Any]:
    """(`call`, the shapes of `f(*args)`), from one trace of `f` at `args`' shapes.

    `call(*xs)` is `f(*xs)` for arguments of those shapes and dtypes: it evaluates the recorded
    program (the same operations, so the same compiled code and numbers) without running `f`'s
    Python again.
    """
    closed, shapes = jax.make_jaxpr(f, return_shape=True)(*args)
    out_tree = jax.tree.structure(shapes)

    def call(*xs):
        return jax.tree.unflatten(out_tree, jaxpr_as_fun(closed)(*jax.tree.leaves(xs)))

    return call, shapes


def any_row(flag):
    """Whether `flag` holds on any of the trainer's vmapped rows on this device (axis `ROWS`), the
    same for every row; `flag` itself where no such axis is bound (one row a device,
    `deterministic_batching`, a caller's own `jax.vmap`).

    A `lax.cond` whose predicate differs between vmapped rows runs both branches for every row and
    selects; on `any_row(pred)` it runs one branch for the whole batch, so a costly branch that no
    row takes is not computed at all. A row's numbers are the same either way.
    """
    try:
        return jax.lax.psum(jnp.asarray(flag).astype(jnp.int32), ROWS) > 0
    except NameError:  # no ROWS axis in this trace
        return flag


def cond_rows(pred, true_fun: Callable, false_fun: Callable, *operands):
    """`lax.cond(pred, true_fun, false_fun, *operands)`, each row its own branch, with `false_fun`
    (the costly one: a phase, a swarm move) computed only where some row of the trainer's batch
    takes it (`any_row`); the same numbers as the plain cond."""
    return jax.lax.cond(any_row(~pred), lambda *xs: jax.lax.cond(pred, true_fun, false_fun, *xs), true_fun, *operands)
