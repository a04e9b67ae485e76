"""Population-based PPO (`algo=pbt_ppo`): N PPO learners in one program, every `interval` PPO
iterations ranked, the worst copying the best, and their hyperparameters moved.

Not the paper: the paper's swarm moves one actor's weights; here a swarm (or PBT's rule) moves a
population's *hyperparameters* while the members train, as DeepMind's PBT, MF-PBT and EvoRL's
PBT-CSO-PPO do. What each step does (`population.*`, docs/population.md):

- *The members.* Each is a whole PPO learner (`ppo.PPOState`: params with its observation
  statistics, Adam state, envs, key), vmapped over a leading member axis, trained with its own
  hyperparameters: the searched keys (`population.search`, from PPO's sweepable ones) are traced
  values read through `sweep.view`, as a sweep's rows are, so changing them compiles nothing.
  Member j starts from its own key (`split(row key, N)[j]`).
- *The box.* Each searched key has a box (`population.boxes`, `BOX_SCALES` its scale); a member's
  hyperparameters are held as box coordinates u in [0, 1] (`to_box` / `from_box`: linear, log, or
  log of 1 - x for gamma), and every method keeps them there.
- *A population step* (after each segment of `interval` PPO iterations):
  1. fitness: each member's mean training return over the segment's iterations (an iteration
     where no episode ended does not count; a member none of whose episodes ended keeps its last
     fitness, `step_fitness`);
  2. exploit (`pbt`, `select`, `ahpso`): the `ceil(fraction N)` worst copy a member drawn
     uniformly from the as many best: params (with the statistics) and Adam state, bit for bit;
     each member keeps its own envs and key;
  3. explore: `pbt`: a copier takes its parent's hyperparameters, each multiplied by `perturb`
     or `1 / perturb` (a coin per key; of 1 - x for gamma), clipped to the box; `select`: none
     (each member's draws are fixed: MF-PBT's selection-only control); `random`: neither step
     (random search: N fixed draws); `ahpso`: the members' box coordinates are the particles of
     an AHPSO swarm (section 3, eq 6-21: GP, CP and BP groups, the adaptive coefficients over the
     run's population steps, the Cauchy mutation on stagnation), told the negated fitness and
     moved once, within [0, 1] and `v_max`; a particle's pbest is the best hyperparameters it
     trained with, gbest the population's.
- *What the run saves* (`params_of`): the member with the best fitness at the last step: the one
  a user would pick by its training metric.

Real env steps: every member plays its own rollouts, so one PPO iteration of the population is
`size * ppo.num_envs * ppo.num_steps` steps, and `total_timesteps` is the whole population's.
"""

from __future__ import annotations

import math
from typing import Any

import jax
import jax.numpy as jnp
from flax import struct

from ahpso_jax import sweep as sweep_lib
from ahpso_jax.algos import ppo
from ahpso_jax.swarm import ahpso
from ahpso_jax.swarm import state as swarm_state

# The scale of each searchable key's box: how box coordinates map to the value (`from_box`).
BOX_SCALES = {"lr": "log", "ent_coef": "log", "vf_coef": "log", "max_grad_norm": "log", "clip_eps": "linear",
              "gae_lambda": "linear", "gamma": "log1m"}


def to_box(value, low: float, high: float, scale: str):
    """A value's box coordinate in [0, 1]: linear, log, or log of 1 - x (`gamma`: 0.99 and 0.999
    are as far apart as 0.9 and 0.99)."""
    if scale == "log":
        return (jnp.log(value) - math.log(low)) / (math.log(high) - math.log(low))
    if scale == "log1m":  # low < high in value: 1 - low > 1 - high
        return (jnp.log1p(-value) - math.log1p(-low)) / (math.log1p(-high) - math.log1p(-low))
    return (value - low) / (high - low)


def from_box(u, low: float, high: float, scale: str):
    """The value at box coordinate `u` (the inverse of `to_box`)."""
    if scale == "log":
        return jnp.exp(math.log(low) + u * (math.log(high) - math.log(low)))
    if scale == "log1m":
        return -jnp.expm1(math.log1p(-low) + u * (math.log1p(-high) - math.log1p(-low)))
    return low + u * (high - low)


@struct.dataclass
class PopulationState:
    members: ppo.PPOState  # every leaf with a leading member axis [N]
    u: jax.Array  # [N, D] each member's hyperparameters, as box coordinates (population.search' order)
    fitness: jax.Array  # [N] at the last population step (-inf before the first)
    swarm: Any  # method=ahpso: the swarm over u (`swarm.SwarmState`); else None
    key: jax.Array


def num_copiers(size: int, fraction: float) -> int:
    """How many members copy (and how many they copy from): ceil(fraction * size)."""
    return max(1, math.ceil(fraction * size - 1e-9))


def step_fitness(returns, previous):
    """Each member's fitness at a population step: the mean of its training returns `[N, interval]`
    over the iterations in which episodes ended (NaN where none did). A member none of whose
    episodes ended in the step keeps its `previous` fitness [N] (-inf before the first): on a task
    whose episodes can outlast a step (cartpole's 500 steps against 10 iterations x 32 steps an
    env), a member that balances them all would otherwise rank last."""
    seen = jnp.isfinite(returns)
    mean = jnp.where(seen, returns, 0.0).sum(1) / jnp.maximum(seen.sum(1), 1)
    return jnp.where(seen.any(axis=1), mean, previous)


def swarm_config(p, num_steps: int) -> ahpso.AHPSOConfig:
    """AHPSO on the box (Table 1's coefficients; the schedules over the run's `num_steps`
    population steps)."""
    return ahpso.AHPSOConfig(num_particles=p.size, iterations=max(1, num_steps), v_max=p.v_max, x_min=0.0,
                             x_max=1.0, sigma=p.sigma, init_scale=0.0)


def make_population(env, cfg, num_iterations: int):
    """`(init, segment, params_of)` for one population (the trainer vmaps populations as seeds).
    `segment(state, index) -> (state, metrics [interval])`."""
    p = cfg.population
    keys = list(p.search)
    boxes = [(float(p.boxes[k][0]), float(p.boxes[k][1]), BOX_SCALES[k]) for k in keys]
    n, interval = p.size, p.interval
    n_steps = num_iterations // interval  # population steps in the run
    n_copy = num_copiers(n, p.fraction)
    swarm_cfg = swarm_config(p, n_steps)

    def values(u):  # [D] box coordinates -> {"ppo.lr": value, ...}
        return {f"ppo.{k}": from_box(u[d], *boxes[d]) for d, k in enumerate(keys)}

    def learner(u):  # one member's PPO, with its hyperparameters in place (traced)
        return ppo.make_ppo(env, sweep_lib.view(cfg, values(u)), num_iterations)

    def init(key) -> PopulationState:
        k_members, k_draw, k_swarm, key = jax.random.split(key, 4)
        u = jax.random.uniform(k_draw, (n, len(keys)))
        members = jax.vmap(lambda k, u: learner(u)[0](k))(jax.random.split(k_members, n), u)
        swarm = None
        if p.method == "ahpso":
            swarm = swarm_state.init(k_swarm, u[0], n, 0.0).replace(positions=u, pbest=u)
        return PopulationState(members, u, jnp.full((n,), -jnp.inf), swarm, key)

    def train_member(member, u):
        """`interval` PPO iterations of one member, with its own hyperparameters."""
        _, iteration = learner(u)
        return jax.lax.scan(lambda s, _: iteration(s), member, None, interval)

    def exploit(members, order, key):
        """The `n_copy` worst (by `order`, best first) each copy a uniformly drawn one of the `n_copy`
        best: params and Adam state. Returns (members, parent [N]: the member copied, or the member
        itself)."""
        chosen = order[jax.random.randint(key, (n_copy,), 0, n_copy)]
        parent = jnp.arange(n).at[order[n - n_copy:]].set(chosen)
        take = lambda x: x[parent]  # noqa: E731
        return members.replace(params=jax.tree.map(take, members.params),
                               opt_state=jax.tree.map(take, members.opt_state)), parent

    def perturb(u, parent, key):
        """PBT's explore: a copier's hyperparameters are its parent's, each times `perturb` or
        `1 / perturb` (of 1 - x for gamma), clipped to the box."""
        up = jax.random.bernoulli(key, 0.5, u.shape)
        out = []
        for d, (low, high, scale) in enumerate(boxes):
            x = from_box(u[parent, d], low, high, scale)
            factor = jnp.where(up[:, d], p.perturb, 1.0 / p.perturb)
            x = 1.0 - (1.0 - x) * factor if scale == "log1m" else x * factor
            out.append(jnp.clip(to_box(x, low, high, scale), 0.0, 1.0))
        moved = jnp.stack(out, axis=1)
        return jnp.where((parent != jnp.arange(n))[:, None], moved, u)

    def segment(state: PopulationState, index):
        members, metrics = jax.vmap(train_member)(state.members, state.u)  # metrics [N, interval]
        returns = metrics["return_mean"]
        fitness = step_fitness(returns, state.fitness)
        seen = jnp.isfinite(returns)
        order = jnp.argsort(-fitness, stable=True)  # best first; ties: the lower member index
        key, k_exploit, k_explore = jax.random.split(state.key, 3)
        u, swarm, parent = state.u, state.swarm, jnp.arange(n)
        if p.method != "random":
            members, parent = exploit(members, order, k_exploit)
        if p.method == "pbt":
            u = perturb(u, parent, k_explore)
        elif p.method == "ahpso":
            swarm = ahpso.move(k_explore, swarm_state.tell(swarm, -fitness), swarm_cfg)
            u = swarm.positions
        best = order[0]
        out = {name: value.mean(0) for name, value in metrics.items() if name not in ("return_mean", "episodes")}
        out["return_mean"] = returns[best]  # the member a user would pick, over the segment it was ranked on
        out["return_population"] = jnp.nanmean(jnp.where(seen, returns, jnp.nan), axis=0)
        out["episodes"] = metrics["episodes"][best]  # return_mean's episodes
        out["episodes_population"] = metrics["episodes"].sum(0)
        out["best_member"] = jnp.full((interval,), best, jnp.int32)
        last = jnp.arange(interval) == interval - 1
        hparams = jax.vmap(values)(state.u)  # what each member trained with in this segment
        for j in range(n):
            for k in keys:
                out[f"m{j}_{k}"] = jnp.full((interval,), hparams[f"ppo.{k}"][j])
            out[f"m{j}_fitness"] = jnp.where(last, fitness[j], jnp.nan)
            out[f"m{j}_parent"] = jnp.where(last, parent[j], -1).astype(jnp.int32)
        return PopulationState(members, u, fitness, swarm, key), out

    def params_of(state: PopulationState):
        best = jnp.argmax(state.fitness)  # -inf everywhere before the first step: member 0
        return jax.tree.map(lambda x: x[best], state.members.params)

    return init, segment, params_of
