"""AHPSO, the adaptive hierarchical particle swarm (paper section 3, eq 6-21).

One `move` per iteration, after `tell` has recorded the fitness of the current
positions (see `state.py` for the protocol):

1. Schedules (eq 8-10): w, c1 fall and c2 rises linearly in t / T, where move t
   (1..T) follows the t-th tell (the start's is the first): the last move uses
   w_min, c1_min, c2_max, and is evaluated like every other (Algorithm 1).
2. Sort by current fitness (ascending, f minimised) into GP (best 20%), CP
   (middle 60%) and BP (worst 20%), each group at least one particle
   (`group_sizes`).
3. GP (eq 15 / eq 6): compare with a uniformly drawn other GP particle; if
   strictly better, v = w v + c2 (x_i - x_peer) (eq 15: keep moving away from
   the worse peer); otherwise the canonical update of eq 6. With a single GP
   particle there is no peer: eq 6.
4. CP (eq 17-19): v_d = w v_d + c1 r1_d (p_d - x_d) + c2 r2_d (m_d - x_d), where
   the crossover particle m takes each dimension from an elite particle's
   position with probability 1/2 and otherwise from a GP particle's (eq 19).
   Elite (EP), the paper's "consistent fitness improvement", made precise: a
   particle whose pbest improved in each of its last `elite_streak` tells. Each
   CP particle draws one EP partner and one GP partner uniformly. If EP is
   empty, m is the GP partner (eq 19 with the GP side only).
5. BP (eq 11-14): v = w v + c2 (x_j - x_i) with j a GP particle drawn with the
   rank weights W_j = exp(-(rank_j - 1) / (2 alpha)) / sqrt(2 pi alpha), rho_j
   = W_j / sum W (alpha = |GP|, rank 1 = best).
6. Bounds: velocities clipped to [-v_max, v_max], then positions confined to
   [x_min, x_max] SPSO-2011's way (on the wall, that velocity component
   -0.5 v; `state.clip_motion`). Eq 6 names the bounds, Table 1 gives none,
   so the defaults are unbounded and the benchmarks and the hybrid set their own.
7. Mutation (eq 20-21): when the stagnation counter (consecutive tells without
   a gbest improvement) reaches K = `stagnation_limit`, every particle's
   *position* gets sigma * Cauchy(0, 1) noise per dimension, each component
   clipped to [-v_max, v_max] like a velocity (`bounded_mutation`, not the
   paper: a jump is a move, so eq 7's limit binds it too; with the default
   unbounded v_max this changes nothing), and the counter restarts. Eq 21 writes the mutation on p_i (pbest), but a pbest that was
   never evaluated would break "pbest is the best seen"; mutated positions are
   evaluated at the next tell like any other move. Particle 0 is not exempt.

r1, r2 are drawn per particle and dimension (eq 17's v_id notation). Eq 13 and
15 have no random factor and get none, unless `eq13_random` / `eq15_random`
(not the paper; off by default) put r2 in them.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
from flax import struct

from ahpso_jax import kernels
from ahpso_jax.kernels import philox
from ahpso_jax.swarm import state as swarm_state
from ahpso_jax.swarm.state import SwarmState


@dataclasses.dataclass(frozen=True)
class AHPSOConfig:
    """Table 1 defaults. Hashable, so it can be a static argument of `jax.jit`.

    Unbounded (the defaults), AHPSO as written flies apart: eq 15 repels the
    better GP particle from its peer, and Table 1's first w, c1, c2 are outside
    PSO's stability region (docs/ahpso.md, "Divergence"). Set `v_max` (and
    `x_min`/`x_max`) for your problem, as the benchmark and the hybrid do.
    """

    num_particles: int = 20
    iterations: int = 20  # T: moves per run, each evaluated; with the start, T + 1 evaluations
    w_max: float = 0.9
    w_min: float = 0.4
    c1_max: float = 2.5
    c1_min: float = 0.5
    c2_min: float = 0.5
    c2_max: float = 2.5
    sigma: float = 0.1  # Cauchy mutation scale (eq 21)
    stagnation_limit: int = 5  # K: not given by the paper
    elite_streak: int = 2  # pbest improved in each of the last k tells -> elite (EP)
    init_scale: float = 0.1  # particles 1.. start at x0 + init_scale * N(0, 1)
    v_max: float = math.inf
    x_min: float = -math.inf
    x_max: float = math.inf
    # Not the paper (both False = eq 13 and 15 as written): a uniform factor r2 per dimension in
    # eq 13 (BP) / eq 15 (GP), as eq 6 and 17 have. See docs/ahpso.md for what each changes.
    eq13_random: bool = False
    eq15_random: bool = False
    # Not the paper: a GP particle whose peer is better moves toward it, v = w v + c2 r2 (x_peer - x)
    # (the text's "high-quality particles learn from superior peers"); otherwise eq 6. As written,
    # eq 15 pushes the better particle away from the worse, which makes an unbounded swarm diverge.
    eq15_toward_better: bool = False
    # Not the paper: the mutation's jump clipped per coordinate to [-v_max, v_max], as a velocity is.
    # As written, eq 21's Cauchy jump has no bound: in the hybrid one coordinate jumped by 26-235 and
    # the adopted actor's saturated unit left PPO unable to hold the solved task (docs/ahpso.md).
    bounded_mutation: bool = True

    def __post_init__(self):
        if self.num_particles < 3:
            raise ValueError(f"num_particles={self.num_particles}: AHPSO needs >= 3 (one per group)")
        if self.iterations < 1:
            raise ValueError(f"iterations={self.iterations} must be >= 1")
        limits = (self.stagnation_limit, self.elite_streak)  # arrays in a vmapped sweep: checked by config.py
        if all(isinstance(k, int) for k in limits) and min(limits) < 1:
            raise ValueError("stagnation_limit and elite_streak must be >= 1")


def group_sizes(num_particles: int) -> tuple[int, int, int]:
    """(|GP|, |CP|, |BP|): 20% / 60% / 20% rounded half up, each at least 1."""
    if num_particles < 3:
        raise ValueError(f"num_particles={num_particles}: need >= 3 for three groups")
    n_outer = max(1, int(math.floor(0.2 * num_particles + 0.5)))  # |GP| = |BP|
    return n_outer, num_particles - 2 * n_outer, n_outer  # |CP| >= 1 for any P >= 3


def schedules(t, cfg: AHPSOConfig):
    """Eq 8-10 at iteration t of T = cfg.iterations."""
    frac = t / cfg.iterations
    w = cfg.w_max - (cfg.w_max - cfg.w_min) * frac
    c1 = cfg.c1_max - (cfg.c1_max - cfg.c1_min) * frac
    c2 = cfg.c2_min + (cfg.c2_max - cfg.c2_min) * frac
    return w, c1, c2


def rank_weights(n_gp: int) -> jax.Array:
    """Eq 11-12: selection probabilities of GP ranks 1..alpha (best first)."""
    rank = jnp.arange(1, n_gp + 1)
    w = jnp.exp(-(rank - 1) / (2.0 * n_gp)) / jnp.sqrt(2.0 * jnp.pi * n_gp)
    return w / w.sum()


@struct.dataclass
class Draws:
    """Every random choice of one AHPSO move, so a move can be checked by hand."""

    r1: jax.Array  # [P, D] uniform
    r2: jax.Array  # [P, D] uniform
    gp_peer: jax.Array  # [P] int: slot (rank - 1) in GP of each GP particle's peer, != its own
    cp_gp: jax.Array  # [P] int: GP slot of each CP particle's GP partner
    cp_ep: jax.Array  # [P] int: particle index of each CP particle's EP partner (when EP is non-empty)
    cross: jax.Array  # [P, D] bool: eq 19's r > 0.5 (take the EP side)
    bp_gp: jax.Array  # [P] int: GP slot each BP particle learns from (eq 11-12 weights)
    cauchy: jax.Array  # [P, D] standard Cauchy when this move mutates (eq 21), else zeros


def _inverse_cdf(probs: jax.Array, u: jax.Array) -> jax.Array:
    """Indices drawn from `probs` [K] (K is small: a swarm's size) for uniforms `u` [...]."""
    cdf = jnp.cumsum(probs)
    index = jnp.searchsorted(cdf, u * cdf[-1], side="right", method="compare_all")
    return jnp.minimum(index, probs.shape[0] - 1).astype(jnp.int32)


def sort_order(fitness: jax.Array) -> tuple[jax.Array, jax.Array]:
    """(order, rank0): order[k] is the particle of rank k + 1 (best first); rank0[i] is particle i's rank - 1."""
    order = jnp.argsort(fitness)
    rank0 = jnp.zeros_like(order).at[order].set(jnp.arange(order.shape[0], dtype=order.dtype))
    return order, rank0


def draw(key, state: SwarmState, cfg: AHPSOConfig) -> Draws:
    """All of a move's randomness (`kernels.random_words`: Philox2x32-10 on CPU, `philox.py`).

    One Philox evaluation per particle and dimension gives r1, r2 and eq 19's
    coin; two per particle give its four choices; the Cauchy noise of eq 21
    takes one more per particle and dimension, only when the mutation fires
    (zeros otherwise). The choices and the Cauchy noise are computed inside
    one `lax.cond`. Its outputs are buffers, so the choices are computed once;
    outside a cond, XLA's CPU fusion would recompute them for every element
    of each gather that uses them.
    """
    P, D = state.positions.shape
    n_gp, _, _ = group_sizes(P)
    w0, w1 = kernels.random_words(key, (P, D), stream=0)

    def choices(mutate: bool):
        c0, c1 = kernels.random_words(key, (P, 2), stream=1)
        u_peer, u_cp_gp, u_cp_ep, u_bp = (philox.to_unit(c[:, j]) for c in (c0, c1) for j in (0, 1))
        _, own_slot = sort_order(state.fitness)  # rank - 1: a GP particle's own slot
        if n_gp > 1:  # uniform over the other n_gp - 1 slots
            offset = 1 + jnp.minimum((u_peer * (n_gp - 1)).astype(jnp.int32), n_gp - 2)
            gp_peer = ((own_slot + offset) % n_gp).astype(jnp.int32)
        else:
            gp_peer = jnp.zeros((P,), jnp.int32)
        elite = (state.improve_streak >= cfg.elite_streak).astype(jnp.float32)
        elite = jnp.where(elite.sum() > 0, elite, 1.0)  # unused when EP is empty; keep the draw defined
        if mutate:
            cauchy = kernels.standard_cauchy(philox.to_unit(kernels.random_words(key, (P, D), stream=2)[0]))
        else:
            cauchy = jnp.zeros((P, D))
        return (gp_peer, jnp.minimum((u_cp_gp * n_gp).astype(jnp.int32), n_gp - 1),
                _inverse_cdf(elite, u_cp_ep), _inverse_cdf(rank_weights(n_gp), u_bp), cauchy)

    mutate = state.stagnation >= cfg.stagnation_limit  # the same test as move_with's
    gp_peer, cp_gp, cp_ep, bp_gp, cauchy = jax.lax.cond(mutate, lambda: choices(True), lambda: choices(False))
    return Draws(r1=philox.to_unit(w0), r2=philox.to_unit(w1), gp_peer=gp_peer, cp_gp=cp_gp, cp_ep=cp_ep,
                 cross=philox.coin(w0), bp_gp=bp_gp, cauchy=cauchy)


def velocities(state: SwarmState, d: Draws, cfg: AHPSOConfig) -> jax.Array:
    """The hierarchical velocity update (eq 6, 13, 15, 17, 19), before clipping.

    Every particle learns from one partner row of the swarm: a GP particle
    from its peer, a CP particle from its GP partner (and, on the coin's EP
    side of eq 19, from its EP partner), a BP particle from its teacher.
    """
    P, _ = state.positions.shape
    n_gp, _, n_bp = group_sizes(P)
    w, c1, c2 = schedules(state.iteration, cfg)
    x, v, p, f = state.positions, state.velocities, state.pbest, state.fitness
    order, rank0 = sort_order(f)  # GP slots: order[0] is the best particle
    in_gp = rank0 < n_gp
    in_bp = rank0 >= P - n_bp
    partner = order[jnp.where(in_gp, d.gp_peer, jnp.where(in_bp, d.bp_gp, d.cp_gp))]
    x_partner = x[partner]

    canonical = w * v + c1 * d.r1 * (p - x) + c2 * d.r2 * (state.gbest[None] - x)  # eq 6
    if cfg.eq15_toward_better:  # not the paper: learn from a better peer, else eq 6
        worse = (f[partner] < f) & (n_gp > 1)
        v_gp = jnp.where(worse[:, None], w * v + c2 * d.r2 * (x_partner - x), canonical)
    else:
        better = (f < f[partner]) & (n_gp > 1)
        r15 = d.r2 if cfg.eq15_random else 1.0  # r2 is unused by a particle that takes eq 15
        v_gp = jnp.where(better[:, None], w * v + c2 * r15 * (x - x_partner), canonical)  # eq 15 or eq 6

    has_ep = (state.improve_streak >= cfg.elite_streak).any()
    m = jnp.where(d.cross & has_ep, x[d.cp_ep], x_partner)  # eq 19: EP side or GP side
    v_cp = w * v + c1 * d.r1 * (p - x) + c2 * d.r2 * (m - x)  # eq 17

    v_bp = w * v + c2 * (d.r2 if cfg.eq13_random else 1.0) * (x_partner - x)  # eq 13 (r2 unused otherwise)

    return jnp.where(in_gp[:, None], v_gp, jnp.where(in_bp[:, None], v_bp, v_cp))


def move_with(state: SwarmState, d: Draws, cfg: AHPSOConfig) -> SwarmState:
    """One AHPSO move with given random draws (eq 6-21); see the module docstring."""
    x, v = swarm_state.clip_motion(state.positions, velocities(state, d, cfg), cfg.v_max, cfg.x_min, cfg.x_max)
    mutate = state.stagnation >= cfg.stagnation_limit
    jump = cfg.sigma * d.cauchy  # eq 21
    if cfg.bounded_mutation:  # under eq 7's speed limit
        jump = jnp.clip(jump, -cfg.v_max, cfg.v_max)
    x = jnp.where(mutate, jnp.clip(x + jump, cfg.x_min, cfg.x_max), x)  # on positions
    return state.replace(positions=x, velocities=v, mutated=mutate,
                         stagnation=jnp.where(mutate, 0, state.stagnation))


def move(key, state: SwarmState, cfg: AHPSOConfig) -> SwarmState:
    return move_with(state, draw(key, state, cfg), cfg)


def init(key, x0, cfg: AHPSOConfig = AHPSOConfig()) -> SwarmState:
    return swarm_state.init(key, x0, cfg.num_particles, cfg.init_scale)


def step(key, state: SwarmState, fitness, cfg: AHPSOConfig = AHPSOConfig()) -> SwarmState:
    """tell(fitness of the current positions), then move."""
    return move(key, swarm_state.tell(state, fitness), cfg)
