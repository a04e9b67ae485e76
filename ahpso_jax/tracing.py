"""Trace a function once, then call it, inside a program that needs its output shapes first.

A loop that writes a function's outputs into a buffer, or a `lax.cond` whose other branch must
return outputs of the same shapes, needs those shapes before the function is called:
`jax.eval_shape(f, ...)` and then `f(...)` traces `f` twice. The trainer's segment is the largest
Python trace of a run (the hybrid plays the MJX step in four episode loops), so tracing it twice
doubled the start-up a cached run still pays (docs/performance.md, "Start-up").
"""

from __future__ import annotations

from typing import Any, Callable

import jax
from jax.extend.core import jaxpr_as_fun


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
