"""Plain (global-best) PSO, eq 6-7 with constant w, c1, c2: the baseline.

Defaults are Clerc and Kennedy's constriction-equivalent constants (w =
0.7298, c1 = c2 = 1.49618), the usual "standard PSO" setting. Same state,
protocol and bounds as AHPSO (`state.py`); no groups, no mutation.
"""

from __future__ import annotations

import dataclasses
import math

from ahpso_jax import kernels
from ahpso_jax.kernels import philox
from ahpso_jax.swarm import state as swarm_state
from ahpso_jax.swarm.state import SwarmState


@dataclasses.dataclass(frozen=True)
class PSOConfig:
    num_particles: int = 20
    iterations: int = 20
    w: float = 0.7298
    c1: float = 1.49618
    c2: float = 1.49618
    init_scale: float = 0.1
    v_max: float = math.inf
    x_min: float = -math.inf
    x_max: float = math.inf

    def __post_init__(self):
        if self.num_particles < 1 or self.iterations < 1:
            raise ValueError("num_particles and iterations must be >= 1")


def move(key, state: SwarmState, cfg: PSOConfig) -> SwarmState:
    """Eq 6 (r1, r2 per particle and dimension), then eq 7 within the bounds."""
    x, v = state.positions, state.velocities
    r1, r2 = (philox.to_unit(w) for w in kernels.random_words(key, x.shape, stream=0))  # one Philox evaluation per element
    v = cfg.w * v + cfg.c1 * r1 * (state.pbest - x) + cfg.c2 * r2 * (state.gbest[None] - x)
    x, v = swarm_state.clip_motion(x, v, cfg.v_max, cfg.x_min, cfg.x_max)
    return state.replace(positions=x, velocities=v)


def init(key, x0, cfg: PSOConfig = PSOConfig()) -> SwarmState:
    return swarm_state.init(key, x0, cfg.num_particles, cfg.init_scale)


def step(key, state: SwarmState, fitness, cfg: PSOConfig = PSOConfig()) -> SwarmState:
    return move(key, swarm_state.tell(state, fitness), cfg)
