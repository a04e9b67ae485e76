"""AHPSO-PPO (paper section 4, Algorithm 1): PPO whose actor a swarm refines.

One *cycle* is `swarm.interval` PPO iterations (the PPO of `ppo.py`, as it is)
followed by one swarm phase; the trainer scans cycles. A phase:

- particles are the actor's parameters, flattened: particle 0 is the current
  PPO actor exactly, the others are it plus N(0, `swarm.init_scale`^2) noise.
  For a Gaussian actor the state-independent log-std is left out of the
  particle (it does not change a deterministic policy, so the swarm would only
  drift it); it stays PPO's. So are `ppo.normalize_obs`'s observation
  statistics: every particle sees observations normalised as PPO's actor does.
- the optimiser is AHPSO (`swarm.method=ahpso`, section 3) or plain PSO
  (`pso`, Clerc-Kennedy constants by default) under the same interval,
  particles, iterations, init scale and velocity clamp: the ablation. Every
  option of either optimiser is a `swarm.*` key of the same name.
- fitness f = -(mean return of `swarm.episodes` episodes), deterministic
  actions by default (`swarm.deterministic`). Within one swarm iteration every
  particle plays from the same start states (common random numbers). Episodes
  stop being simulated once all of the batch's have ended (`evaluation.py`);
  a phase reports the env steps a real environment would have served
  (`env_steps_swarm_phase`: each episode up to and including its end) and the
  steps computed (`env_steps_swarm_simulated_phase`).
- acceptance (`swarm.accept`): `always` is the paper's theta <- G_best. gbest
  is never worse than particle 0 on the fitness it was chosen on (particle 0's
  first evaluation is a candidate), but that fitness is one draw of start
  states and gbest is the luckiest of many. `verified` plays gbest and the
  PPO actor on `swarm.accept_episodes` fresh start states (the same for both,
  counted as swarm steps) and adopts gbest only if its mean return there is
  strictly higher.
- the phase evaluates the start and every one of its `swarm.iterations` moves,
  the last included (Algorithm 1's order; `swarm.state.run`). It stops once
  gbest scores the task's maximum return, where the env declares one
  (`Env.max_return`): an exact shortcut, since gbest moves only on a strictly
  better fitness, so the phase adopts what the full phase would have. Budgets,
  all off by default (not the paper): `swarm.stop_at_return` and `swarm.patience` cut
  a phase short, `swarm.skip_above` skips the phase of a cycle whose mean
  training return is at or above it, `swarm.skip_once_reached` every phase
  from the cycle where a PPO iteration's training return first reached it.
- the critic learns from the phase (`swarm.critic_update`, section 4: the
  population "update[s] the evaluation network based on empirical data"):
  from `swarm.critic_episodes` fresh episodes of the actor the phase adopts,
  played with its sampling policy (counted as swarm steps). Those are
  unbiased samples of what PPO's critic estimates, V of the policy that acts
  next; gbest's own fitness episodes are not: they are greedy, and they are
  the luckiest of the phase's draws. Targets are the discounted
  returns-to-go, bootstrapped with V(final_obs) on truncation (`ppo.gae` with
  lambda = 1); loss eq 5's squared error over the episodes' steps;
  `ppo.update_epochs` full-batch steps of the critic's own Adam at PPO's
  learning rate of the moment (annealed as PPO's), its state kept across
  phases or reset each phase (`swarm.critic_adam`). PPO's optimiser state
  is not touched.
- reuse (`swarm.reuse`, not the paper): with `ppo_batch` those fresh episodes
  of the adopted actor (played whether or not the critic learns from them)
  join the next PPO iteration's batch. They are on-policy samples of exactly
  the policy that iteration starts from, so PPO's estimator applies unchanged:
  GAE per episode, the clipped surrogate with the iteration's log-probabilities,
  in the same epochs and minibatches (larger ones; Adam's step count and the
  learning-rate schedule are PPO's). Their steps were counted once, as the
  swarm's. With nothing to reuse (the first cycle, a skipped phase) the
  iteration is PPO's own. gbest's own fitness episodes are not reused: even stochastic ones
  (`swarm.deterministic=false`) are the best of the phase's draws, selected on
  their return, so their advantages would be biased upward; the other
  particles' episodes are another policy's (greedy ones have no density for an
  importance ratio). docs/ahpso.md says more.
- leaving PPO's basin (not the paper; off by default): `swarm.start=fresh` starts particles 1..
  as new actors from the network's initialiser (output layer x `swarm.start_gain`; `fresh_start`),
  and `swarm.max_phases` runs phases in the first N cycles only (the cycle's index is the scan's,
  the same for every seed: a real branch under vmap); `swarm.actor_hold=N` lets PPO's next N
  iterations after an adopted actor (one other than PPO's) move the critic only, so the critic
  values the found behaviour before PPO's steps move it; `swarm.stuck_after=K` runs a cycle's
  phase only once PPO's training return has not risen by more than `swarm.stuck_margin` above its
  best in K returns in a row (`stuck_count`; the returns of iterations under `actor_hold` are not
  counted); `swarm.scale=layer` makes `init_scale`, `v_max` and `sigma` fractions of each layer's
  own scale (`layer_units`). docs/ahpso.md and docs/results.md ("The
  swarm escapes the trap") say what they found.
- Adam's moments of PPO's optimiser are kept: gbest sits within a few swarm
  steps of the PPO actor (velocities and the mutation's jumps clipped to
  `swarm.v_max` a step), so the moment estimates still describe the local
  gradient scale; resetting them would restart Adam's bias correction and
  distort the next steps' sizes. A fresh start's gbest is far from PPO's actor; under
  `swarm.actor_hold` the held iterations still step Adam with the gradients at the adopted actor
  (only its weights are kept), so by the hold's end its moments describe the adopted actor.

PPO's random stream is not touched by the swarm (the swarm draws from its own
key), so `swarm.iterations=0` trains exactly as `algo=ppo` (tested bit for
bit).
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Any

import jax
import jax.numpy as jnp
import optax
from flax import struct
from jax.flatten_util import ravel_pytree

from ahpso_jax import kernels, swarm
from ahpso_jax.algos import networks, ppo
from ahpso_jax.envs import Env
from ahpso_jax.algos.evaluation import Episodes, make_evaluate, no_episodes
from ahpso_jax.tracing import cond_rows, trace_once

# per phase, NaN on iterations without one
PHASE_METRICS = ("swarm_start_return", "swarm_best_return", "swarm_gain", "swarm_mutations", "swarm_accepted",
                 "swarm_verified_gain", "swarm_value_loss", "swarm_value_loss_after", "swarm_move")
# per phase, 0 on iterations without one
STEP_METRICS = ("env_steps_swarm_phase", "env_steps_swarm_simulated_phase")
SWARM_KEY_SALT = 0x5A4B  # the swarm's stream: fold_in(seed key, salt); PPO's own split is unchanged


@struct.dataclass
class HybridState:
    ppo: ppo.PPOState
    swarm_key: jax.Array
    critic_opt_state: Any  # the critic's own Adam, for the phase's value steps
    reused: Any = None  # swarm.reuse=ppo_batch: the last phase's episodes of the adopted actor (Episodes)
    hold: Any = None  # swarm.actor_hold > 0: PPO iterations left whose steps leave the actor alone (int32)
    stuck: Any = None  # swarm.stuck_after: (best training return, PPO iterations since it rose) (stuck_count)
    reached: Any = None  # swarm.skip_once_reached: a training return of the run has reached it (bool)


@struct.dataclass
class Phase:
    """What a phase returns: new actor and critic params, the critic's optimiser state, metrics
    (PHASE_METRICS + STEP_METRICS), the swarm's final state and per-iteration history, and the
    fresh episodes of the adopted actor (`Episodes`; None when none are played)."""

    params: Any
    critic_opt_state: Any
    metrics: dict
    swarm: swarm.SwarmState
    history: dict
    episodes: Any = None


def swarm_config(swarm_cfg):
    """The optimiser's config from the `swarm.*` keys of the same names (`config.SwarmConfig` holds
    every field of both optimisers' configs, so none is left out)."""
    cls = swarm.AHPSOConfig if swarm_cfg.method == "ahpso" else swarm.PSOConfig
    names = {f.name for f in dataclasses.fields(cls)} & set(swarm_cfg)
    values = {name: swarm_cfg[name] for name in names}
    values["iterations"] = max(1, values["iterations"])  # 0 switches the phase off; the config needs >= 1
    return cls(**values)


# actor params the swarm leaves alone: the Gaussian's log-std (it does not change a deterministic
# policy, so the swarm would only drift it) and the observation statistics (not weights)
FIXED_PARAMS = ("log_std",) + networks.OBS_NORM_PARAMS


def split_fixed(actor_params) -> tuple[Any, dict]:
    """(what the swarm optimises, what it leaves alone: FIXED_PARAMS present in the actor)."""
    inner = dict(actor_params["params"])
    fixed = {name: inner.pop(name) for name in FIXED_PARAMS if name in inner}
    return {"params": inner}, fixed


def join_fixed(swarmed, fixed: dict):
    return {"params": {**swarmed["params"], **fixed}}


def layer_units(swarmed):
    """Each swarmed weight's layer scale, flattened as `ravel_pytree(swarmed)` (`swarm.scale=layer`,
    not the paper): the root-mean-square of the layer's kernel (its bias shares it; a module with no
    kernel, its own leaves'), rounded to a power of two, so that positions divided by it and
    multiplied back are the same floats exactly (particle 0 stays the PPO actor bit for bit)."""

    def unit(module):
        leaves = [module["kernel"]] if "kernel" in module else jax.tree.leaves(module)
        rms = jnp.sqrt(sum((w.astype(jnp.float32) ** 2).sum() for w in leaves) / sum(w.size for w in leaves))
        power = jnp.exp2(jnp.round(jnp.log2(jnp.maximum(rms, jnp.finfo(jnp.float32).tiny))))
        return jax.tree.map(lambda w: jnp.full(w.shape, power, w.dtype), module)

    return ravel_pytree({"params": {name: unit(m) for name, m in swarmed["params"].items()}})[0]


def output_gain(swarmed, gain: float):
    """Factors, flattened as `ravel_pytree(swarmed)`: `gain` on the output layer's kernel and bias,
    1 elsewhere (`swarm.adopt_gain`, not the paper). A discrete actor's logits are that layer's
    output, so the factor scales them: the greedy action (what a deterministic fitness saw) is the
    same, the sampled policy sharper (gain > 1)."""
    out = networks.dense_layers(swarmed["params"])[-1]
    factors = {name: jax.tree.map(lambda w: jnp.full(w.shape, gain if name == out else 1.0, w.dtype), m)
               for name, m in swarmed["params"].items()}
    return ravel_pytree({"params": factors})[0]


def make_critic_update(critic, ppo_cfg):
    """Returns (optimizer, update): `update(critic_params, opt_state, episodes, lr) -> (params,
    opt_state, loss before, loss after)`: value regression on `Episodes` toward their returns-to-go
    (eq 5's value term), truncation bootstrapped as in PPO's GAE; `ppo.update_epochs` full-batch
    steps of Adam (eps 1e-5, norm clip `ppo.max_grad_norm`) at learning rate `lr`."""
    optimizer = optax.chain(optax.clip_by_global_norm(ppo_cfg.max_grad_norm), optax.scale_by_adam(eps=1e-5))

    def update(params, opt_state, ep: Episodes, lr):
        values = critic.apply(params, ep.obs)  # [steps, episodes]
        _, targets = ppo.episodes_gae(values, critic.apply(params, ep.final_obs), ep, ppo_cfg.gamma, 1.0)
        weight = ep.valid.astype(jnp.float32)
        weight = weight / jnp.maximum(weight.sum(), 1.0)
        value_loss = lambda p: (weight * (critic.apply(p, ep.obs) - targets) ** 2).sum()

        def step(carry, _):
            params, opt_state = carry
            loss, grads = jax.value_and_grad(value_loss)(params)
            updates, opt_state = optimizer.update(grads, opt_state, params)
            return (optax.apply_updates(params, jax.tree.map(lambda u: -lr * u, updates)), opt_state), loss

        (params, opt_state), losses = jax.lax.scan(step, (params, opt_state), None, ppo_cfg.update_epochs)
        return params, opt_state, losses[0], value_loss(params)

    return optimizer, update


def play(evaluate, positions, unravel, fixed, key, num_episodes: int):
    """Every particle's episodes from the same start states (common random numbers):
    (Evaluation [P, ...], real env steps, simulated steps)."""
    params = jax.vmap(lambda x: join_fixed(unravel(x), fixed))(positions)
    ev = jax.vmap(lambda p: evaluate(p, key, num_episodes))(params)
    # the particles' loops run side by side until the last one stops: that is what is computed
    return ev, ev.lengths.sum(), ev.simulated_steps.max() * positions.shape[0]


def stop_rule(max_return: float | None, stop_at_return: float | None, patience: int | None):
    """The phase's stop rule for `swarm.run`, checked before each move (None: the phase runs whole).
    It stops once gbest's return reaches the task's maximum (`Env.max_return`, where the env
    declares one; exact: gbest changes only on a strictly better fitness, so no later move can
    change what the phase adopts), or by the budgets `swarm.stop_at_return` and `swarm.patience`
    (evaluations in a row without a gbest improvement; not exact)."""
    caps = [r for r in (max_return, stop_at_return) if r is not None]
    cap = min(caps) if caps else None
    if cap is None and patience is None:
        return None

    def stop(state: swarm.SwarmState):
        rules = []
        if cap is not None:
            rules.append(-state.gbest_fitness >= cap)
        if patience is not None:
            rules.append(state.since_improved >= patience)
        return functools.reduce(jnp.logical_or, rules)

    return stop


def stuck_count(best, since, returns, margin: float):
    """The stuck detector (`swarm.stuck_after`, not the paper), over one cycle's PPO iterations'
    mean training returns, in order: a return above `best + margin` becomes `best` and sets `since` to
    0; any other finite return adds 1 to `since`; NaN (no episode ended: nothing observed) leaves
    both. Returns (best, since); `best` starts at -inf, so the first finite return sets it. The
    cycle's phase runs where `since >= stuck_after`."""
    def step(carry, r):
        best, since = carry
        rose = r > best + margin
        return (jnp.where(rose, r, best), jnp.where(rose, 0, since + jnp.isfinite(r))), None

    (best, since), _ = jax.lax.scan(step, (best, since), returns)
    return best, since


def search(evaluate_fitness, x0, unravel, fixed, key, swarm_cfg, episodes: int, stop, start=None,
           progress_weight: float = 0.0):
    """Eq 6-21 from x0 (Algorithm 1's "for t <- 1 to T", `swarm.run_population`): the start is
    evaluated, then each move, the last one included, until `stop` holds; a stopped phase is the
    full phase cut short. Fitness f = -(mean return of the particle's `episodes` episodes), with
    `progress_weight` > 0 (`swarm.progress_weight`, not the paper) minus that weight times the mean
    of the episodes' furthest progress (`evaluate_fitness` made with progress=True).
    `start` [P, D]: the particles' start positions (`fresh_start`; None: x0 + noise).
    Returns (final state, history [iterations + 1], row 0 the start, with each evaluation's env
    steps)."""

    def fitness(k_eval, positions):
        ev, real, simulated = play(evaluate_fitness, positions, unravel, fixed, k_eval, episodes)
        f = -ev.returns.mean(axis=1)
        if progress_weight:
            f = f - progress_weight * ev.progress.mean(axis=1)
        return f, {"env_steps": real, "env_steps_simulated": simulated}

    return swarm.run_population(fitness, x0, key, swarm_cfg, stop, start)


def fresh_start(actor, obs_size: int, x0, key, num_particles: int, gain):
    """`swarm.start=fresh` (not the paper): particle 0 is the PPO actor `x0`; particles 1.. are new
    actors drawn by the network's initialiser (`actor.init`), their output layer's weights and bias
    times `gain` (the initialiser's output gain is 0.01, so a fresh actor's actions are nearly
    constant; a larger gain makes them depend on the observation). The swarm's part only
    (`split_fixed`): the PPO actor's log-std and observation statistics are every particle's.
    Returns positions [num_particles, D]."""

    def draw(k):
        swarmed, _ = split_fixed(actor.init(k, jnp.zeros(obs_size)))
        inner = dict(swarmed["params"])
        out = networks.dense_layers(inner)[-1]  # the output layer
        inner[out] = jax.tree.map(lambda w: gain * w, inner[out])
        return ravel_pytree({"params": inner})[0]

    fresh = jax.vmap(draw)(jax.random.split(key, num_particles - 1))
    return jnp.concatenate([x0[None], fresh])


def verify(evaluate_fitness, gbest, x0, unravel, fixed, key, episodes: int):
    """`swarm.accept=verified`: gbest and the PPO actor `x0` on the same `episodes` fresh start
    states; gbest is adopted only if its mean return there is strictly higher. Returns (accepted,
    the adopted position, gbest's gain over x0 there, real env steps, simulated steps)."""
    ev, real, simulated = play(evaluate_fitness, jnp.stack([gbest, x0]), unravel, fixed, key, episodes)
    returns = ev.returns.mean(axis=1)
    accepted = returns[0] > returns[1]
    return accepted, jnp.where(accepted, gbest, x0), returns[0] - returns[1], real, simulated


def make_hybrid(env: Env, cfg, num_iterations: int, chunk_steps: int | None = None):
    """Returns (init, cycle, phase).

    `cycle(state, index=0) -> (state, per-iteration PPO metrics [interval], phase metrics)`, `index`
    the cycle's in the run (the same for every seed, so `swarm.max_phases` is a real branch);
    `phase(params, critic_opt_state, key, critic_lr, active=True) -> Phase`, `params` = {"actor", "critic"}
    (`active` a traced bool: false, the search stops at its start).
    `chunk_steps`: see `evaluation.py` (None: the env's; a benchmark knob: results do not depend on it).
    """
    s = cfg.swarm
    ppo_init, ppo_iteration = ppo.make_ppo(env, cfg, num_iterations)
    learning_rate = ppo.learning_rate(cfg.ppo, num_iterations)
    # each particle has its own weights: many tiny matmuls, summed pairwise (see kernels.pairwise_dot)
    actor = networks.make_actor(env, cfg.network, cfg.ppo.normalize_obs).clone(dot_general=kernels.pairwise_dot)
    verified = s.accept == "verified"
    evaluate_fitness = make_evaluate(env, actor, s.deterministic, chunk_steps=chunk_steps,
                                     progress=s.progress_weight > 0)
    # the critic's data: fresh episodes of the adopted actor's sampling policy, the policy whose V PPO needs
    evaluate_critic = make_evaluate(env, actor, deterministic=False, record=True, chunk_steps=chunk_steps)
    critic_optimizer, update_critic = make_critic_update(networks.make_critic(cfg.network, cfg.ppo.normalize_obs),
                                                             cfg.ppo)
    swarm_cfg = swarm_config(s)
    swarm_on = s.iterations > 0
    reuse = s.reuse == "ppo_batch"
    fresh_episodes = s.critic_update or reuse  # the adopted actor's fresh episodes are played
    # with the behaviour term a fitness reaches return + progress_weight (progress <= 1): the stops shift by it
    stop = stop_rule(*(None if r is None else r + s.progress_weight for r in (env.max_return, s.stop_at_return)),
                     s.patience)
    nothing_to_reuse = no_episodes(env, s.critic_episodes) if reuse else None  # the first cycle's, a skipped phase's

    def init(key) -> HybridState:
        ppo_state = ppo_init(key)
        return HybridState(ppo_state, jax.random.fold_in(key, SWARM_KEY_SALT),
                           critic_optimizer.init(ppo_state.params["critic"]),
                           nothing_to_reuse, jnp.int32(0) if s.actor_hold else None,
                           (jnp.float32(-jnp.inf), jnp.int32(0)) if s.stuck_after else None,
                           jnp.bool_(False) if s.skip_once_reached is not None else None)

    def phase(params, critic_opt_state, key, critic_lr, active=True) -> Phase:
        # `active` false: a row whose phase is computed only to be discarded (a skipping seed vmapped
        # beside one that runs its phase): its search stops at the start, so it keeps no move alive
        stop_or_idle = stop if active is True else (lambda st: ~active | (stop(st) if stop else False))
        # Algorithm 1: "Assigning PPO network parameters to particles" (x0; particle 0 is it exactly)
        swarmed, fixed = split_fixed(params["actor"])
        x0, unravel = ravel_pytree(swarmed)
        k_search, k_verify, k_critic = jax.random.split(key, 3)
        start = None
        if s.start == "fresh":  # the fresh actors' key: a fold of the search's, which stays as it is
            start = fresh_start(actor, env.obs_size, x0, jax.random.fold_in(k_search, 1), s.num_particles,
                                s.start_gain)
        units = layer_units(swarmed)
        if s.scale == "layer":  # the swarm moves in units of each layer's scale: init_scale, v_max, sigma too
            unravel_weights, x0 = unravel, x0 / units
            unravel = lambda z: unravel_weights(units * z)  # noqa: E731
            start = None if start is None else start / units
        # Algorithm 1: "for t <- 1 to T do ... end"
        final, history = search(evaluate_fitness, x0, unravel, fixed, k_search, swarm_cfg, s.episodes, stop_or_idle,
                                start, s.progress_weight)
        start_fitness = history["particle0_fitness"][0]  # particle 0 = the PPO actor, first evaluation
        real, simulated = history["env_steps"].sum(), history["env_steps_simulated"].sum()
        nan = jnp.float32(jnp.nan)
        if verified:
            accepted, x_new, verified_gain, real_v, simulated_v = verify(
                evaluate_fitness, final.gbest, x0, unravel, fixed, k_verify, s.accept_episodes)
            real, simulated = real + real_v, simulated + simulated_v
        else:
            accepted, x_new, verified_gain = jnp.bool_(True), final.gbest, nan
        move = jnp.sqrt(jnp.mean(((x_new - x0) if s.scale == "layer" else (x_new - x0) / units) ** 2))
        if s.adopt_gain != 1:  # a discrete actor's logits x adopt_gain: the greedy policy the fitness saw, sharper
            x_new = jnp.where(jnp.any(x_new != x0), x_new * output_gain(swarmed, s.adopt_gain), x_new)
        new_params = {**params, "actor": join_fixed(unravel(x_new), fixed)}  # Algorithm 1: "theta <- G_best"
        loss_before = loss_after = nan
        episodes = None
        if fresh_episodes:
            ev, real_c, simulated_c = play(evaluate_critic, x_new[None], unravel, fixed, k_critic,
                                           s.critic_episodes)
            real, simulated = real + real_c, simulated + simulated_c
            episodes = jax.tree.map(lambda e: e[0], ev.episodes)
        if s.critic_update:  # section 4: the population "update[s] the evaluation network"
            if s.critic_adam == "reset":
                critic_opt_state = critic_optimizer.init(params["critic"])
            critic, critic_opt_state, loss_before, loss_after = update_critic(
                params["critic"], critic_opt_state, episodes, critic_lr)
            new_params["critic"] = critic
        metrics = {
            "swarm_start_return": -start_fitness,
            "swarm_best_return": -final.gbest_fitness,
            "swarm_gain": start_fitness - final.gbest_fitness,
            "swarm_mutations": history["mutated"].sum(),
            "swarm_accepted": accepted.astype(jnp.float32),
            "swarm_verified_gain": verified_gain,
            "swarm_value_loss": loss_before,
            "swarm_value_loss_after": loss_after,
            # how far the adopted actor is from PPO's, root-mean-square, in units of each layer's scale
            "swarm_move": move,
            "env_steps_swarm_phase": real,
            "env_steps_swarm_simulated_phase": simulated,
        }
        return Phase(new_params, critic_opt_state, metrics, final, history, episodes)

    def cycle(state: HybridState, index=0):
        # Algorithm 1: "for iteration = 1, 2, ...": rollouts, advantages, the surrogate, theta_old <- theta
        hold = state.hold
        if s.actor_hold:  # `hold` iterations left after an adopted actor: they move the critic only
            def held_iteration(carry, _):
                ppo_state, hold = carry
                ppo_state, metrics = ppo_iteration(ppo_state, None, hold <= 0)
                return (ppo_state, jnp.maximum(hold - 1, 0)), (metrics, hold > 0)

            (ppo_state, hold), (ppo_metrics, held) = jax.lax.scan(held_iteration, (state.ppo, hold), None, s.interval)
        elif reuse:  # the cycle's first iteration trains on the last phase's episodes too (if it played any)
            run_ppo = lambda ppo_state, n: jax.lax.scan(lambda st, _: ppo_iteration(st), ppo_state, None, n)  # noqa: E731
            played = state.reused.length.sum() > 0
            ppo_state, first = jax.lax.cond(played, ppo_iteration, lambda st, _: ppo_iteration(st),
                                            state.ppo, state.reused)
            ppo_state, rest = run_ppo(ppo_state, s.interval - 1)
            ppo_metrics = jax.tree.map(lambda a, b: jnp.concatenate([a[None], b]), first, rest)
        else:
            ppo_state, ppo_metrics = jax.lax.scan(lambda st, _: ppo_iteration(st), state.ppo, None, s.interval)
        swarm_key, k_phase = jax.random.split(state.swarm_key)
        critic_opt_state, reused, stuck, reached = state.critic_opt_state, state.reused, state.stuck, state.reached
        if s.skip_once_reached is not None:  # held iterations count: the adopted actor's return reached it
            reached = reached | (ppo_metrics["return_mean"] >= s.skip_once_reached).any()  # NaN: not reached
        if s.stuck_after:  # a held iteration's return is not PPO's progress: not counted (as NaN)
            returns = ppo_metrics["return_mean"]
            stuck = stuck_count(*stuck, jnp.where(held, jnp.nan, returns) if s.actor_hold else returns,
                                s.stuck_margin)
        if swarm_on:  # Algorithm 1: "if Meet the conditions for AHPSO intervention": every interval-th iteration
            # the critic's steps at PPO's learning rate of the moment (annealed as PPO's)
            critic_lr = learning_rate(ppo.update_count(ppo_state.opt_state))

            def run_phase(params, critic_opt_state, active=True):
                result = phase(params, critic_opt_state, k_phase, critic_lr, active)
                return result.params, result.critic_opt_state, result.metrics, result.episodes if reuse else None

            params = ppo_state.params
            if s.skip_above is None and s.max_phases is None and s.stuck_after is None and reached is None:
                params, critic_opt_state, phase_metrics, reused = run_phase(params, critic_opt_state)
            else:  # no phase while PPO's own training return is at or above the bar (NaN: none ended: a phase),
                # after the first max_phases cycles, while PPO is not stuck, or once the return has reached the bar
                run_phase, (_, _, shapes, _) = trace_once(run_phase, params, critic_opt_state, jnp.bool_(True))
                none = {k: jnp.full((), jnp.nan if jnp.issubdtype(v.dtype, jnp.floating) else 0, v.dtype)
                        for k, v in shapes.items()}
                skip = jnp.bool_(False)
                if s.skip_above is not None:
                    skip = jnp.nanmean(ppo_metrics["return_mean"]) >= s.skip_above
                if s.max_phases is not None:
                    skip = skip | (jnp.asarray(index) >= s.max_phases)
                if reached is not None:
                    skip = skip | reached
                if s.stuck_after:
                    skip = skip | (stuck[1] < s.stuck_after)
                    stuck = (stuck[0], jnp.where(skip, stuck[1], 0))  # a phase that runs starts the count again
                # each row its own branch; the phase computed only where some row of the batch runs it
                params, critic_opt_state, phase_metrics, reused = cond_rows(
                    skip, lambda p, c: (p, c, none, nothing_to_reuse), lambda p, c: run_phase(p, c, ~skip),
                    params, critic_opt_state)
            ppo_state = ppo_state.replace(params=params)
            if s.actor_hold:  # an actor other than PPO's was adopted (a skipped phase's metrics are NaN)
                moved = (phase_metrics["swarm_accepted"] == 1) & (phase_metrics["swarm_gain"] > 0)
                hold = jnp.where(moved, jnp.int32(s.actor_hold), hold)
        else:
            phase_metrics = {k: jnp.float32(jnp.nan) for k in PHASE_METRICS}
            phase_metrics.update({k: jnp.int32(0) for k in STEP_METRICS})
        return HybridState(ppo_state, swarm_key, critic_opt_state, reused, hold, stuck, reached), ppo_metrics, phase_metrics

    return init, cycle, phase
