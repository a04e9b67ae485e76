"""Particle swarms as pure JAX functions: AHPSO (paper section 3) and plain PSO.

    best, best_fitness, history = minimize(fitness_fn, x0, key, AHPSOConfig())

`x0` is any pytree; `fitness_fn(pytree) -> scalar` is minimised. For a
fitness that needs randomness or evaluates the whole swarm at once (the
hybrid's episodes), use `run_population` with `evaluate(key, positions)`.
Lower level: `ahpso.init/step/move`, `pso.init/step/move`, `tell`.
"""

from __future__ import annotations

from typing import Callable

import jax
from jax.flatten_util import ravel_pytree

from ahpso_jax.swarm import ahpso, pso
from ahpso_jax.swarm.ahpso import AHPSOConfig
from ahpso_jax.swarm.pso import PSOConfig
from ahpso_jax.swarm.state import SwarmState, run, tell

_ALGORITHMS = {AHPSOConfig: ahpso, PSOConfig: pso}


def algorithm(cfg):
    """The module (`ahpso` or `pso`) whose `init`/`move` run the swarm `cfg` configures."""
    try:
        return _ALGORITHMS[type(cfg)]
    except KeyError:
        raise TypeError(f"config must be AHPSOConfig or PSOConfig, got {type(cfg).__name__}") from None


def run_population(evaluate: Callable, x0: jax.Array, key, cfg, stop: Callable | None = None,
                   start: jax.Array | None = None):
    """Run the swarm `cfg` configures from flat `x0` [D] (`state.run`, with its stop rule);
    `evaluate(key, positions [P, D]) -> fitness [P]` or (fitness, info). `start` [P, D]: the
    particles' start positions instead of `x0 + init_scale * N(0, 1)` (row 0 should be `x0`, which
    stays gbest's start and particle 0's first evaluation).

    Returns (final SwarmState, history dict of [iterations + 1] arrays, row 0 the start).
    """
    algo = algorithm(cfg)

    def init(k):
        state = algo.init(k, x0, cfg)
        return state if start is None else state.replace(positions=start, pbest=start)

    return run(evaluate, init, lambda k, s: algo.move(k, s, cfg), key, cfg.iterations, stop)


def minimize(fitness_fn: Callable, x0, key, cfg=AHPSOConfig()):
    """Minimise `fitness_fn` over pytrees shaped like `x0`, in one `lax.scan`.

    Returns (best pytree, best fitness, history). Jit with
    `jax.jit(minimize, static_argnums=(0, 3))`; vmap over `key` (and `x0`) for
    many independent swarms.
    """
    flat0, unravel = ravel_pytree(x0)
    evaluate = lambda _, positions: jax.vmap(lambda x: fitness_fn(unravel(x)))(positions)
    final, history = run_population(evaluate, flat0, key, cfg)
    return unravel(final.gbest), final.gbest_fitness, history


__all__ = ["AHPSOConfig", "PSOConfig", "SwarmState", "ahpso", "pso", "minimize", "run_population", "tell", "run", "algorithm"]
