"""The swarm's state and the parts AHPSO and plain PSO share: init, tell, run.

A swarm works on flat vectors (`jax.flatten_util.ravel_pytree` of any pytree);
`minimize` converts back. Positions, velocities and personal bests are arrays
`[num_particles, D]`; everything is a pure function of explicit state, so a
whole swarm jits and many swarms vmap (one per seed).

Protocol (evosax-style, one evaluation per iteration):

    state = init(key, x0, cfg)                          # particle 0 is x0 exactly
    state = tell(state, fitness(state.positions))       # the start is evaluated (Algorithm 1 sorts by it)
    for t in 1..T:
        state = move(key, state, cfg)                   # the optimiser's update, schedules at t / T
        state = tell(state, fitness(state.positions))   # pbest, gbest, stagnation

`run` is that loop, in one `lax.scan`, with an optional stop rule.

Algorithm 1's order: every one of the T moves is evaluated, the last (w_min,
c1_min, c2_max) included, so `iterations` = T swarm iterations cost
`(T + 1) * num_particles` fitness evaluations. Fitness is minimised; NaN
counts as +inf.
"""

from __future__ import annotations

import math
from typing import Callable

import jax
import jax.numpy as jnp
from flax import struct

from ahpso_jax.tracing import cond_rows


@struct.dataclass
class SwarmState:
    positions: jax.Array  # [P, D]
    velocities: jax.Array  # [P, D]
    fitness: jax.Array  # [P] fitness of `positions` (after tell); +inf before the first
    pbest: jax.Array  # [P, D]
    pbest_fitness: jax.Array  # [P]
    gbest: jax.Array  # [D]
    gbest_fitness: jax.Array  # []
    improve_streak: jax.Array  # [P] int: consecutive tells in which the particle's pbest improved
    stagnation: jax.Array  # [] int: consecutive tells without a gbest improvement (the mutation resets it)
    since_improved: jax.Array  # [] int: consecutive tells without a gbest improvement (nothing resets it)
    iteration: jax.Array  # [] int: tells so far
    mutated: jax.Array  # [] bool: whether the last move applied the Cauchy mutation


def init(key, x0: jax.Array, num_particles: int, init_scale: float) -> SwarmState:
    """Particle 0 is `x0` exactly; the others are `x0 + init_scale * N(0, 1)`. Velocities start at 0."""
    x0 = jnp.asarray(x0, jnp.float32)
    noise = init_scale * jax.random.normal(key, (num_particles, x0.shape[0]))
    positions = x0[None] + noise.at[0].set(0.0)
    inf = jnp.full((num_particles,), jnp.inf)
    return SwarmState(
        positions=positions,
        velocities=jnp.zeros_like(positions),
        fitness=inf,
        pbest=positions,
        pbest_fitness=inf,
        gbest=x0,
        gbest_fitness=jnp.asarray(jnp.inf),
        improve_streak=jnp.zeros((num_particles,), jnp.int32),
        stagnation=jnp.zeros((), jnp.int32),
        since_improved=jnp.zeros((), jnp.int32),
        iteration=jnp.zeros((), jnp.int32),
        mutated=jnp.zeros((), bool),
    )


def tell(state: SwarmState, fitness: jax.Array) -> SwarmState:
    """Record the fitness of the current positions: pbest, gbest and the counters (Algorithm 1).

    A pbest is replaced only on strict improvement, so pbest fitness never gets
    worse and gbest is always the best pbest.
    """
    fitness = jnp.where(jnp.isnan(fitness), jnp.inf, fitness)
    improved = fitness < state.pbest_fitness
    pbest = jnp.where(improved[:, None], state.positions, state.pbest)
    pbest_fitness = jnp.where(improved, fitness, state.pbest_fitness)
    best = jnp.argmin(pbest_fitness)
    g_improved = pbest_fitness[best] < state.gbest_fitness
    return state.replace(
        fitness=fitness,
        pbest=pbest,
        pbest_fitness=pbest_fitness,
        gbest=jnp.where(g_improved, pbest[best], state.gbest),
        gbest_fitness=jnp.where(g_improved, pbest_fitness[best], state.gbest_fitness),
        improve_streak=jnp.where(improved, state.improve_streak + 1, 0),
        stagnation=jnp.where(g_improved, 0, state.stagnation + 1),
        since_improved=jnp.where(g_improved, 0, state.since_improved + 1),
        iteration=state.iteration + 1,
    )


def clip_motion(positions, velocities, v_max: float, x_min: float, x_max: float):
    """Eq 7 within eq 6's bounds: velocity clamp to [-v_max, v_max], then SPSO-2011's confinement.

    A coordinate that would leave [x_min, x_max] is put on the wall and its
    velocity component becomes -0.5 v (Clerc's SPSO 2011). A plain position
    clamp that keeps v would leave the particle pushing against the wall with
    its full velocity, so most of a swarm piles up on the walls (plain PSO's
    median on the 30-D sphere was 1e4: a coordinate stuck at +-100). With
    unbounded positions (the defaults, the hybrid) this is eq 7 exactly.
    """
    velocities = jnp.clip(velocities, -v_max, v_max)
    moved = positions + velocities
    if x_min == -math.inf and x_max == math.inf:  # static (config floats): no walls, nothing to confine
        return moved, velocities
    outside = (moved < x_min) | (moved > x_max)
    return jnp.clip(moved, x_min, x_max), jnp.where(outside, -0.5 * velocities, velocities)


HISTORY = ("gbest_fitness", "mean_fitness", "stagnation", "particle0_fitness", "mutated")  # run's own rows


def run(evaluate: Callable, init: Callable, move: Callable, key, iterations: int, stop: Callable | None = None):
    """Algorithm 1's loop in one `lax.scan`: evaluate the start, then `iterations` rounds of
    move -> evaluate -> tell, so every move is evaluated, the last one included. The one swarm
    loop: `run_population`, `minimize` and the hybrid's phase all call it.

    - `init(key) -> state`; `move(key, state) -> state`.
    - `evaluate(key, positions [P, D])` returns the fitness [P], or (fitness, info): `info`, a dict
      of arrays, is recorded in the history beside the swarm's own rows (the hybrid's env steps).
    - `stop(state) -> bool`, checked before each move: once it holds, the remaining iterations
      are skipped (no move, no evaluation; their rows repeat the state and their info is zeros),
      so a stopped run is the full run cut short. None: every iteration runs. Under the
      trainer's vmapped rows an iteration is computed while any row has not stopped
      (`tracing.cond_rows`).
    - Keys: `key -> (k_first, k_rest)`, `k_first -> (k_init, k_start)`; the start is evaluated
      with `k_start`, move t and its evaluation with row t of `split(k_rest, (iterations, 2))`.

    Returns the final state (after the last tell) and a per-evaluation history of
    `iterations + 1` rows, row 0 the start; `mutated[k]` says whether the positions of
    evaluation k came from a move that applied the mutation.
    """
    k_first, k_rest = jax.random.split(key)
    k_init, k_start = jax.random.split(k_first)

    def row(state, mutated):  # the HISTORY rows
        return {
            "gbest_fitness": state.gbest_fitness,
            "mean_fitness": jnp.mean(jnp.where(jnp.isfinite(state.fitness), state.fitness, jnp.nan)),
            "stagnation": state.stagnation,
            "particle0_fitness": state.fitness[0],  # at row 0: the starting point x0 itself
            "mutated": mutated,
        }

    def told(state, key, mutated):
        out = evaluate(key, state.positions)
        fitness, info = out if isinstance(out, tuple) else (out, {})
        state = tell(state, fitness)
        return state, {**row(state, mutated), **info}

    state, first = told(init(k_init), k_start, jnp.zeros((), bool))
    skipped_info = {k: jnp.zeros_like(v) for k, v in first.items() if k not in HISTORY}

    def body(state, keys):
        k_move, k_eval = keys

        def step(state):
            moved = move(k_move, state)
            return told(moved, k_eval, moved.mutated)

        if stop is None:
            return step(state)
        skipped = {**row(state, jnp.zeros((), bool)), **skipped_info}
        # vmapped in the trainer: a move that no row still makes is not computed
        return cond_rows(stop(state), lambda st: (st, skipped), step, state)

    state, rest = jax.lax.scan(body, state, jax.random.split(k_rest, (iterations, 2)))  # one batched split
    return state, jax.tree.map(lambda a, b: jnp.concatenate([a[None], b]), first, rest)
