"""Configuration: a typed schema, per-env defaults in YAML, `key=value` overrides.

Resolution order: the schema's defaults < `configs/<env>.yaml` <
`configs/presets/<preset>.yaml` (if `preset=` is given) < command-line
overrides. A preset is a named, published setting (e.g. `purejaxrl_cartpole`,
PureJaxRL's CartPole PPO) for same-work comparisons. OmegaConf checks keys and types; `validate` checks values. Every
problem is raised as `ConfigError` with one line that names the key and what
is valid, which the CLI prints before exiting with status 2.
"""

from __future__ import annotations

import dataclasses
import math
import typing
from dataclasses import dataclass, field
from importlib import resources
from typing import Any, ClassVar, Dict, List, Optional

from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from ahpso_jax import sweep as sweep_lib
from ahpso_jax.algos import registry
from ahpso_jax.algos.networks import ACTIVATIONS
from ahpso_jax.algos.population import BOX_SCALES, num_copiers
from ahpso_jax import envs
from ahpso_jax.errors import ConfigError
from ahpso_jax.swarm.ahpso import AHPSOConfig
from ahpso_jax.swarm.pso import PSOConfig

METHODS = ("ahpso", "pso")  # swarm.method
ACCEPT_RULES = ("always", "verified")  # swarm.accept
CRITIC_ADAM = ("persist", "reset")  # swarm.critic_adam
REUSE = ("none", "ppo_batch")  # swarm.reuse
STARTS = ("actor", "fresh")  # swarm.start
SCALES = ("absolute", "layer")  # swarm.scale
POPULATION_METHODS = ("ahpso", "pbt", "select", "random")  # population.method
LOGGERS = ("none", "tensorboard")



def _require(ok: bool, message: str) -> None:
    if not ok:
        raise ConfigError(message)


# Each group below names its SWEEPABLE keys (`sweep.<group>.<key>=[a, b, ...]`): numeric keys
# that change no array shape and no loop length, so their values can be a leading (vmapped)
# axis of one program; a run may sweep those of the groups its algorithm reads
# (`registry.Algorithm.groups`). Each group's `check` is its value checks.


@dataclass
class PPOConfig:
    num_envs: int = 4
    num_steps: int = 128
    update_epochs: int = 4
    num_minibatches: int = 4
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip_eps: float = 0.2  # epsilon of eq 4 (the paper's 0.2)
    ent_coef: float = 0.01  # c2 of eq 5
    vf_coef: float = 0.5  # c1 of eq 5
    max_grad_norm: float = 0.5
    lr: float = 2.5e-4
    anneal_lr: bool = True
    clip_value: bool = False  # true: PureJaxRL's clipped value loss, with its 1/2 (ppo.value_loss)
    # running mean/std of the observations, held with the networks' params (networks.normalized)
    normalize_obs: bool = False
    # each statistics update rescales the networks' first layer so that their outputs stay what they
    # were (networks.update_obs_norm): a policy the swarm found keeps acting as found (not the paper)
    normalize_obs_preserve: bool = False

    SWEEPABLE: ClassVar[tuple] = ("lr", "gamma", "gae_lambda", "clip_eps", "ent_coef", "vf_coef", "max_grad_norm")

    @staticmethod
    def check(p) -> None:
        for key in ("num_envs", "num_steps", "update_epochs", "num_minibatches"):
            _require(p[key] >= 1, f"ppo.{key}={p[key]} must be >= 1")
        batch = p.num_envs * p.num_steps
        _require(batch % p.num_minibatches == 0,
                 f"ppo.num_minibatches={p.num_minibatches} must divide ppo.num_envs * ppo.num_steps = {batch}")
        _require(p.lr > 0, f"ppo.lr={p.lr} must be > 0")
        _require(p.normalize_obs or not p.normalize_obs_preserve,
                 "ppo.normalize_obs_preserve=true needs ppo.normalize_obs=true")
        _require(0 < p.gamma <= 1, f"ppo.gamma={p.gamma} must be in (0, 1]")
        _require(0 <= p.gae_lambda <= 1, f"ppo.gae_lambda={p.gae_lambda} must be in [0, 1]")
        _require(p.clip_eps > 0, f"ppo.clip_eps={p.clip_eps} must be > 0")
        _require(p.max_grad_norm > 0, f"ppo.max_grad_norm={p.max_grad_norm} must be > 0")
        for key in ("ent_coef", "vf_coef"):
            _require(p[key] >= 0, f"ppo.{key}={p[key]} must be >= 0")


@dataclass
class NetworkConfig:
    actor_hidden: List[int] = field(default_factory=lambda: [64])  # the paper: one hidden layer
    critic_hidden: List[int] = field(default_factory=lambda: [64])
    init_log_std: float = 0.0  # continuous actions only, in log env units
    activation: str = "tanh"  # the hidden layers' (actor and critic): tanh | relu | swish

    SWEEPABLE: ClassVar[tuple] = ()

    @staticmethod
    def check(n) -> None:
        for key in ("actor_hidden", "critic_hidden"):
            _require(all(w >= 1 for w in n[key]), f"network.{key}={list(n[key])} must be positive widths")
        _require(n.activation in ACTIVATIONS,
                 f"network.activation={n.activation!r} is not an activation; valid: {', '.join(ACTIVATIONS)}")


def _optimiser_options(*configs) -> list:
    """Every field of the swarm optimisers' configs, once, with its type and default: the `swarm.*`
    keys that `hybrid.swarm_config` hands on by name."""
    options = {}
    for cls in configs:
        types = typing.get_type_hints(cls)
        for f in dataclasses.fields(cls):
            options.setdefault(f.name, (f.name, types[f.name], field(default=f.default)))
    return list(options.values())


# AHPSO's options (Table 1, eq 6-21, and the documented departures: eq13_random, eq15_random,
# eq15_toward_better, bounded_mutation) and plain PSO's constants (w, c1, c2; swarm.method=pso),
# derived from the optimisers' own configs, so each is a key with the optimiser's default
_OptimiserOptions = dataclasses.make_dataclass("_OptimiserOptions", _optimiser_options(AHPSOConfig, PSOConfig))


@dataclass
class SwarmConfig(_OptimiserOptions):
    """AHPSO-PPO's swarm phase: the optimiser's options (derived above; the hybrid's own defaults
    below), then the phase's; `iterations=0` switches the swarm off."""

    interval: int = 5  # PPO iterations between swarm phases
    init_scale: float = 0.05  # particles 1..: actor params + N(0, init_scale^2), in swarm.scale's units
    v_max: float = 0.05  # per-step velocity clamp, in swarm.scale's units
    episodes: int = 1  # M: episodes per fitness evaluation
    deterministic: bool = True  # fitness from the greedy / mean action
    method: str = "ahpso"  # ahpso (section 3) | pso (plain PSO with w, c1, c2: the ablation)
    critic_update: bool = True  # section 4: the critic learns from the phase (docs/ahpso.md)
    critic_episodes: int = 4  # fresh episodes of the adopted actor's sampling policy, the critic's data
    critic_adam: str = "persist"  # the critic's Adam state across phases: persist | reset (each phase)
    accept: str = "always"  # always: theta <- gbest (Algorithm 1) | verified: only if better on fresh episodes
    accept_episodes: int = 10  # verified: episodes for gbest and for the PPO actor, the same start states
    reuse: str = "none"  # ppo_batch: the critic_episodes join the next PPO iteration's batch (docs/ahpso.md)
    # where particles 1.. start (not the paper): actor: the PPO actor + N(0, init_scale^2) (Algorithm 1);
    # fresh: new actors drawn by the network's initialiser, the output layer's weights x start_gain
    start: str = "actor"
    start_gain: float = 1.0  # fresh: 1 is the initialiser's own output gain (0.01, PPO's convention)
    # the units of init_scale, v_max and sigma: layer (not the paper): each layer's scale (hybrid.layer_units:
    # its kernel's RMS), so a step is the same share of every layer; absolute (the paper's): parameter units,
    # one number for every weight. docs/results.md ("Holding a solved task") measures why layer is the default
    scale: str = "layer"
    max_phases: Optional[int] = None  # phases run in the first max_phases cycles only (null: every cycle)
    # after a phase adopts an actor other than PPO's, PPO's next actor_hold iterations move its critic only
    # (not the paper): the critic learns the adopted actor's values before PPO's steps move it
    actor_hold: int = 0
    # a phase only while PPO is stuck (not the paper; null: off): the cycle's phase runs once PPO's mean
    # training return has not risen more than stuck_margin above its best in stuck_after returns in a
    # row (iterations that ended episodes; hybrid.stuck_count); a phase that runs starts the count again
    stuck_after: Optional[int] = None
    stuck_margin: float = 0.0
    # the fitness's behaviour term (not the paper; 0: off): f = -(mean return + progress_weight x the mean of
    # each episode's furthest progress along the task's known axis, in [0, 1]: envs' Env.progress, e.g.
    # MountainCar's position, DeepSea's column); swarm.stop_at_return and the exact stop then compare
    # return + progress_weight
    progress_weight: float = 0.0
    # a discrete actor adopted from the swarm (not PPO's own) has its logits multiplied by adopt_gain (not the
    # paper; 1: off): its greedy actions, which the deterministic fitness scored, stay; its sampled policy,
    # which PPO plays, is sharper (a fresh actor's logits are nearly equal: it samples almost uniformly)
    adopt_gain: float = 1.0
    # budgets (null: Algorithm 1, every phase whole but for the exact stop at the task's maximum return,
    # hybrid.search). A phase stops once gbest's fitness return reaches stop_at_return or after `patience`
    # evaluations in a row without a gbest improvement; no phase runs in a cycle whose mean training
    # return is at or above skip_above.
    stop_at_return: Optional[float] = None
    patience: Optional[int] = None
    skip_above: Optional[float] = None
    # no phase once any PPO iteration's mean training return of the run has reached skip_once_reached (not the
    # paper; null: off): a task solved once is left to PPO, however its sampled return moves afterwards
    skip_once_reached: Optional[float] = None

    SWEEPABLE: ClassVar[tuple] = ("w_max", "w_min", "c1_max", "c1_min", "c2_min", "c2_max", "sigma", "init_scale",
                                  "v_max", "stagnation_limit", "elite_streak")

    @staticmethod
    def check(s) -> None:
        _require(s.num_particles >= 3, f"swarm.num_particles={s.num_particles} must be >= 3 (AHPSO has three groups)")
        _require(s.interval >= 1, f"swarm.interval={s.interval} must be >= 1")
        _require(s.iterations >= 0, f"swarm.iterations={s.iterations} must be >= 0 (0 switches the swarm off)")
        _require(s.episodes >= 1, f"swarm.episodes={s.episodes} must be >= 1")
        _require(s.method in METHODS, f"swarm.method={s.method!r} is not a swarm; valid: {', '.join(METHODS)}")
        _require(s.accept in ACCEPT_RULES,
                 f"swarm.accept={s.accept!r} is not a rule; valid: {', '.join(ACCEPT_RULES)}")
        _require(s.accept_episodes >= 1, f"swarm.accept_episodes={s.accept_episodes} must be >= 1")
        _require(s.critic_episodes >= 1, f"swarm.critic_episodes={s.critic_episodes} must be >= 1")
        _require(s.patience is None or s.patience >= 1,
                 f"swarm.patience={s.patience} must be >= 1 (or null: the phase runs all its iterations)")
        _require(s.critic_adam in CRITIC_ADAM,
                 f"swarm.critic_adam={s.critic_adam!r} is not a choice; valid: {', '.join(CRITIC_ADAM)}")
        _require(s.reuse in REUSE, f"swarm.reuse={s.reuse!r} is not a choice; valid: {', '.join(REUSE)}")
        _require(s.start in STARTS, f"swarm.start={s.start!r} is not a choice; valid: {', '.join(STARTS)}")
        _require(s.start_gain > 0, f"swarm.start_gain={s.start_gain} must be > 0")
        _require(s.scale in SCALES, f"swarm.scale={s.scale!r} is not a choice; valid: {', '.join(SCALES)}")
        _require(s.scale == "absolute" or (math.isinf(s.x_min) and math.isinf(s.x_max)),
                 f"swarm.scale={s.scale} needs unbounded positions (swarm.x_min, swarm.x_max are parameter units); "
                 "bound them with swarm.scale=absolute")
        _require(s.max_phases is None or s.max_phases >= 1,
                 f"swarm.max_phases={s.max_phases} must be >= 1 (or null: a phase every cycle)")
        _require(s.stuck_after is None or s.stuck_after >= 1,
                 f"swarm.stuck_after={s.stuck_after} must be >= 1 (or null: phases whether or not PPO is stuck)")
        _require(s.stuck_margin >= 0, f"swarm.stuck_margin={s.stuck_margin} must be >= 0")
        _require(s.progress_weight >= 0, f"swarm.progress_weight={s.progress_weight} must be >= 0 (0: off)")
        _require(s.adopt_gain > 0, f"swarm.adopt_gain={s.adopt_gain} must be > 0 (1: off)")
        _require(s.stuck_margin == 0 or s.stuck_after is not None,
                 f"swarm.stuck_margin={s.stuck_margin} needs swarm.stuck_after (the detector it tunes is off)")
        _require(s.actor_hold >= 0, f"swarm.actor_hold={s.actor_hold} must be >= 0 (0: PPO's steps move the actor "
                                    "from the first iteration after a phase)")
        _require(s.actor_hold == 0 or s.reuse == "none",
                 f"swarm.actor_hold={s.actor_hold} needs swarm.reuse=none (the reused batch would move the actor)")
        _require(s.reuse == "none" or s.iterations > 0,
                 f"swarm.reuse={s.reuse} needs the swarm on (swarm.iterations=0 plays no phase to reuse)")
        for key in ("stagnation_limit", "elite_streak"):
            _require(s[key] >= 1, f"swarm.{key}={s[key]} must be >= 1")
        for key in ("init_scale", "v_max", "sigma"):
            _require(s[key] >= 0, f"swarm.{key}={s[key]} must be >= 0")
        _require(s.x_min < s.x_max, f"swarm.x_min={s.x_min} must be < swarm.x_max={s.x_max}")
        # Table 1's schedules run from the first value to the second (eq 8-10)
        for low, high in (("w_min", "w_max"), ("c1_min", "c1_max"), ("c2_min", "c2_max")):
            _require(s[low] <= s[high], f"swarm.{low}={s[low]} must be <= swarm.{high}={s[high]}")

    @staticmethod
    def sweepable(s) -> tuple:
        """Plain PSO has fixed constants (Clerc-Kennedy): only the keys it reads."""
        if s.method == "pso":
            return tuple(k for k in SwarmConfig.SWEEPABLE if k in {f.name for f in dataclasses.fields(PSOConfig)})
        return SwarmConfig.SWEEPABLE


@dataclass
class DDPGConfig:
    """The DDPG baseline; an iteration spans the same env steps as a PPO iteration."""

    # 16 envs x 4 updates per vector step: one update per 4 transitions, a batch of 64 and a
    # fast target (tau 0.02, lr 3e-3): updates are DDPG's whole cost on CPU (docs/results.md).
    num_envs: int = 16
    updates_per_step: int = 4  # gradient updates per vector step of num_envs envs
    batch_size: int = 64
    buffer_size: int = 100_000
    warmup_steps: int = 2_000  # uniform random actions, no updates, before this many env steps
    noise: float = 0.1  # Gaussian exploration std, in [-1, 1] action units
    random_action_prob: float = 0.0  # epsilon: a uniform random action instead (configs/cartpole.yaml sets it)
    gamma: float = 0.99
    tau: float = 0.02  # Polyak factor of the target networks
    actor_lr: float = 3.0e-3
    critic_lr: float = 3.0e-3
    actor_hidden: List[int] = field(default_factory=lambda: [64, 64])  # tanh (paper, section 5.2)
    critic_hidden: List[int] = field(default_factory=lambda: [64, 64])  # relu; [256, 256] learns no faster here at 4x the cost

    SWEEPABLE: ClassVar[tuple] = ("noise", "random_action_prob", "gamma", "tau", "actor_lr", "critic_lr",
                                  "warmup_steps")

    @staticmethod
    def check(d) -> None:
        for key in ("num_envs", "updates_per_step", "batch_size", "buffer_size"):
            _require(d[key] >= 1, f"ddpg.{key}={d[key]} must be >= 1")
        _require(0 < d.tau <= 1, f"ddpg.tau={d.tau} must be in (0, 1]")
        _require(0 < d.gamma <= 1, f"ddpg.gamma={d.gamma} must be in (0, 1]")
        _require(d.noise >= 0, f"ddpg.noise={d.noise} must be >= 0")
        _require(0 <= d.random_action_prob <= 1, f"ddpg.random_action_prob={d.random_action_prob} must be in [0, 1]")
        for key in ("actor_lr", "critic_lr"):
            _require(d[key] > 0, f"ddpg.{key}={d[key]} must be > 0")
        _require(d.warmup_steps >= 0, f"ddpg.warmup_steps={d.warmup_steps} must be >= 0")
        for key in ("actor_hidden", "critic_hidden"):
            _require(all(w >= 1 for w in d[key]), f"ddpg.{key}={list(d[key])} must be positive widths")
            _require(len(d[key]) >= 1, f"ddpg.{key}=[] must have at least one hidden layer")
        # relations between keys: values that are fine alone but not together
        _require(d.batch_size <= d.buffer_size, f"ddpg.batch_size={d.batch_size} must be <= ddpg.buffer_size="
                 f"{d.buffer_size} (a batch is drawn from the buffer)")
        _require(d.buffer_size >= d.num_envs,
                 f"ddpg.buffer_size={d.buffer_size} must be >= ddpg.num_envs={d.num_envs} (one vector step's writes)")


def _default_boxes() -> dict:
    """Each searchable PPO key's box (its scale: `population.BOX_SCALES`): wide around the usual
    settings (CleanRL's and PureJaxRL's defaults lie inside each)."""
    return {"lr": [1e-5, 3e-3], "ent_coef": [1e-4, 0.1], "vf_coef": [0.1, 2.0], "max_grad_norm": [0.1, 10.0],
            "clip_eps": [0.05, 0.5], "gae_lambda": [0.8, 1.0], "gamma": [0.9, 0.999]}


@dataclass
class PopulationConfig:
    """algo=pbt_ppo: a population of PPO learners whose hyperparameters move while they train
    (algos/population.py, docs/population.md)."""

    size: int = 8  # members, each a whole PPO learner; total_timesteps counts all of their steps
    interval: int = 10  # PPO iterations between population steps
    method: str = "ahpso"  # ahpso (a swarm moves them) | pbt (truncation + perturb) | select (copy only) | random
    search: List[str] = field(default_factory=lambda: ["lr", "ent_coef", "clip_eps"])  # the searched PPO keys
    boxes: Dict[str, List[float]] = field(default_factory=_default_boxes)  # [low, high] per key
    fraction: float = 0.25  # the worst ceil(fraction * size) copy one of the as many best
    perturb: float = 1.25  # pbt: each value times perturb or 1 / perturb
    v_max: float = 0.2  # ahpso: the velocity clamp, in box units (a box is [0, 1] wide)
    sigma: float = 0.1  # ahpso: the Cauchy mutation's scale (eq 21), in box units

    SWEEPABLE: ClassVar[tuple] = ()

    @staticmethod
    def check(p) -> None:
        _require(p.method in POPULATION_METHODS,
                 f"population.method={p.method!r} is not a method; valid: {', '.join(POPULATION_METHODS)}")
        _require(p.interval >= 1, f"population.interval={p.interval} must be >= 1")
        least = 3 if p.method == "ahpso" else 2
        _require(p.size >= least, f"population.size={p.size} must be >= {least}"
                 + (" (AHPSO has three groups: GP, CP, BP)" if p.method == "ahpso" else " (one to copy, one to be copied)"))
        _require(len(p.search) >= 1, "population.search=[] must name at least one key; valid: " + ", ".join(BOX_SCALES))
        _require(len(set(p.search)) == len(p.search), f"population.search={list(p.search)} repeats a key")
        for key in p.search:
            _require(key in BOX_SCALES, f"population.search: {key!r} cannot be searched; valid: "
                     + ", ".join(BOX_SCALES))
        for key, box in p.boxes.items():
            _require(key in BOX_SCALES, f"population.boxes.{key}: not a searchable key; valid: "
                     + ", ".join(BOX_SCALES))
            _require(len(box) == 2 and box[0] < box[1],
                     f"population.boxes.{key}={list(box)} must be [low, high] with low < high")
            log = BOX_SCALES[key] == "log"
            _require(box[0] > 0 if log else box[0] >= 0,
                     f"population.boxes.{key}={list(box)} must be {'> 0' if log else '>= 0'} (a {BOX_SCALES[key]} box)")
            _require(key not in ("gamma", "gae_lambda") or box[1] <= (1 - 1e-9 if key == "gamma" else 1),
                     f"population.boxes.{key}={list(box)} must lie in {'(0, 1)' if key == 'gamma' else '[0, 1]'}")
        _require(0 < p.fraction <= 0.5, f"population.fraction={p.fraction} must be in (0, 0.5] (the worst copy "
                 "the best: the two groups must not overlap)")
        n_copy = num_copiers(p.size, p.fraction)
        _require(p.method == "random" or 2 * n_copy <= p.size,
                 f"population.fraction={p.fraction}: ceil(fraction * size) = {n_copy} copiers and as many parents "
                 f"do not fit in population.size={p.size}")
        _require(p.perturb > 1, f"population.perturb={p.perturb} must be > 1")
        _require(p.v_max > 0, f"population.v_max={p.v_max} must be > 0")
        _require(p.sigma >= 0, f"population.sigma={p.sigma} must be >= 0")


@dataclass
class DistributedConfig:
    """One run over several processes or hosts (run/distributed.py); the defaults: one process."""

    coordinator: Optional[str] = None  # host:port of process 0, the same for all; auto: Slurm / Open MPI
    num_processes: int = 1
    process_id: int = 0

    SWEEPABLE: ClassVar[tuple] = ()

    @staticmethod
    def check(dist) -> None:
        if dist.coordinator == "auto":
            return
        _require(dist.num_processes >= 1, f"distributed.num_processes={dist.num_processes} must be >= 1")
        _require(0 <= dist.process_id < dist.num_processes,
                 f"distributed.process_id={dist.process_id} must be in [0, distributed.num_processes="
                 f"{dist.num_processes})")
        _require(dist.num_processes == 1 or (dist.coordinator is not None and ":" in dist.coordinator),
                 f"distributed.num_processes={dist.num_processes} needs distributed.coordinator=HOST:PORT "
                 f"(process 0's address, the same for every process; or auto under Slurm / Open MPI)")


@dataclass
class Config:
    preset: Optional[str] = None  # configs/presets/<preset>.yaml, applied over the env's defaults
    env: str = "cartpole"
    env_backend: str = "mjx"  # env=brax/<name>: Brax's physics pipeline (mjx | generalized | positional | spring)
    # env=gymnax/<id>: keyword arguments of gymnax.make(id, ...), e.g. env_kwargs.size=20 (DeepSea-bsuite)
    env_kwargs: Dict[str, Any] = field(default_factory=dict)
    algo: str = "ahpso_ppo"
    seed: int = 0
    num_seeds: int = 1
    # each seed's numbers independent of the seeds beside it and the device count (seeds run one
    # after another on a device); off: seeds vmapped; its cost: docs/architecture.md, "A seed is a seed"
    deterministic_batching: bool = False
    total_timesteps: int = 500_000  # env steps of the learner's own rollouts, per seed
    max_episode_steps: Optional[int] = None  # None: the env's default (500)
    eval_episodes: int = 10  # deterministic episodes for summary.json's final_return (and eval_every's)
    # PPO iterations between deterministic evaluations on fresh episodes during training (metrics.csv
    # eval_return; not training data, not counted as env steps); 0: none. ahpso_ppo: whole cycles
    eval_every: int = 0
    run_dir: Optional[str] = None  # None: runs/<env>-<algo>-<time>-s<seed>-<4 hex>
    # segments (PPO iterations, AHPSO-PPO cycles) per checkpoint; None: one after each minute of
    # training (train.CHECKPOINT_SECONDS; a shorter run writes none); 0: none. The numbers do not
    # depend on it (training.chunk_local)
    checkpoint_every: Optional[int] = None
    # JAX's persistent compilation cache (compile_cache.py): None: the per-user directory
    # (~/.cache/ahpso_jax/xla); a path; false: off. A second run of a config loads its programs
    compile_cache: Optional[str] = None
    keep_checkpoints: int = 2  # the newest this many are kept in <run_dir>/checkpoints/
    logger: str = "none"  # none | tensorboard: event files in the run directory, written at each chunk
    progress: bool = True
    ppo: PPOConfig = field(default_factory=PPOConfig)
    network: NetworkConfig = field(default_factory=NetworkConfig)
    swarm: SwarmConfig = field(default_factory=SwarmConfig)
    ddpg: DDPGConfig = field(default_factory=DDPGConfig)
    population: PopulationConfig = field(default_factory=PopulationConfig)
    distributed: DistributedConfig = field(default_factory=DistributedConfig)
    # sweep.<key>=[a, b, ...]: a grid over SWEEPABLE keys, crossed with the seeds, in one program
    # (sweep.py); e.g. 'sweep.ppo.lr=[1e-4,3e-4,1e-3]'
    sweep: Dict[str, Any] = field(default_factory=dict)


def _env_defaults(env: str) -> DictConfig:
    """configs/<env>.yaml; `gymnax/<id>` and `brax/<name>` read configs/gymnax/<id>.yaml and so on."""
    *folders, name = env.split("/")
    path = resources.files("ahpso_jax").joinpath("configs", *folders, f"{name}.yaml")
    return OmegaConf.create(path.read_text()) if path.is_file() else OmegaConf.create({})


def presets() -> list[str]:
    folder = resources.files("ahpso_jax").joinpath("configs", "presets")
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".yaml"))


def _preset(name: str | None) -> DictConfig:
    if name is None:
        return OmegaConf.create({})
    if name not in presets():
        raise ConfigError(f"preset={name!r} is not a preset; valid: {', '.join(presets())}")
    return OmegaConf.create(resources.files("ahpso_jax").joinpath("configs", "presets", f"{name}.yaml").read_text())


def describe() -> str:
    """The keys and their defaults, one per line, for `--help`."""
    flat = OmegaConf.to_container(OmegaConf.structured(Config))
    lines = []

    def walk(d, prefix):
        for k, v in d.items():
            if isinstance(v, dict):
                walk(v, f"{prefix}{k}.")
            else:
                lines.append(f"  {prefix}{k}={v}")

    walk(flat, "")
    return "\n".join(lines) + "\n\nPresets (preset=NAME): " + ", ".join(presets())


def _check_keys(keys: list[str]) -> None:
    """Unknown keys fail with the valid keys at that level."""
    schema = OmegaConf.to_container(OmegaConf.structured(Config))
    for dotted in keys:
        if dotted in ("sweep", "sweep."):
            raise ConfigError("sweep takes one key at a time: sweep.<key>=[a,b,...], e.g. 'sweep.ppo.lr=[1e-4,3e-4]'")
        if dotted.startswith("sweep."):
            _check_keys([dotted[len("sweep."):]])  # the swept key must exist; validate() says if it can be swept
            continue
        if dotted == "env_kwargs" or dotted.startswith("env_kwargs."):
            if dotted.count(".") != 1:
                raise ConfigError(f"bad key {dotted!r}: the env's keyword arguments are env_kwargs.<name>=<value>, "
                                  "e.g. env_kwargs.size=20")
            continue  # the env's own keyword arguments: gymnax.make checks them (envs.make)
        node, path = schema, []
        for part in dotted.split("."):
            if not isinstance(node, dict) or part not in node:
                where = ".".join(path)
                valid = ", ".join(sorted(node)) if isinstance(node, dict) else "(none)"
                raise ConfigError(f"unknown key {dotted!r}" + (f" under {where!r}" if where else "")
                                  + f"; valid: {valid}")
            node, path = node[part], path + [part]
        if isinstance(node, dict):
            raise ConfigError(f"key {dotted!r} is a group; set one of its keys: "
                              + ", ".join(f"{dotted}.{k}" for k in sorted(node)))


def _one_line(err: OmegaConfBaseException) -> str:
    msg = str(err).splitlines()[0].strip()
    key = getattr(err, "full_key", None)
    return f"{key}: {msg}" if key and key not in msg else msg


def load(overrides: list[str] | None = None) -> DictConfig:
    """Build the resolved config from `key=value` strings."""
    overrides = list(overrides or [])
    for item in overrides:
        if "=" not in item or item.startswith("="):
            raise ConfigError(f"bad argument {item!r}: overrides are key=value, e.g. env=inverted_pendulum")
    _check_keys([item.split("=", 1)[0].lstrip("+~") for item in overrides])
    schema = OmegaConf.structured(Config)
    try:
        cli = OmegaConf.from_dotlist(overrides)
        merged_cli = OmegaConf.merge(schema, cli)  # checks keys and types before env lookup
        preset = _preset(merged_cli.preset)
        env = OmegaConf.merge(schema, preset, cli).env
        envs.check_name(env, OmegaConf.merge(schema, preset, cli).env_backend)
        defaults = _env_defaults(env)
        if OmegaConf.merge(schema, preset, cli).algo == "ddpg" and "ppo" in defaults:
            # a task file's PPO settings: DDPG has no observation normalisation to take from them
            # (asked for on the command line, it is still refused)
            defaults.ppo.pop("normalize_obs", None)
        cfg = OmegaConf.merge(schema, defaults, preset, cli)
    except OmegaConfBaseException as err:
        raise ConfigError(_one_line(err)) from None
    validate(cfg)
    OmegaConf.set_readonly(cfg, True)
    return cfg


GROUPS = ("ppo", "network", "swarm", "ddpg", "population", "distributed")  # Config's fields that are groups


def _group_class(name: str):
    return {f.name: f.default_factory for f in dataclasses.fields(Config) if f.name in GROUPS}[name]


def _check_run(cfg) -> None:
    """The top-level keys."""
    envs.check_name(cfg.env, cfg.env_backend)
    if cfg.env_kwargs:  # the env's own keywords: building it names a bad one
        envs.make(cfg.env, backend=cfg.env_backend, env_kwargs=OmegaConf.to_container(cfg.env_kwargs))
    registry.get(cfg.algo)
    _require(cfg.num_seeds >= 1, f"num_seeds={cfg.num_seeds} must be >= 1")
    _require(cfg.seed >= 0, f"seed={cfg.seed} must be >= 0")
    _require(cfg.eval_episodes >= 1, f"eval_episodes={cfg.eval_episodes} must be >= 1")
    _require(cfg.eval_every >= 0, f"eval_every={cfg.eval_every} must be >= 0 (0: no evaluations during training)")
    _require(cfg.checkpoint_every is None or cfg.checkpoint_every >= 0,
             f"checkpoint_every={cfg.checkpoint_every} must be >= 0 (0: no checkpoints; null: one a minute)")
    _require(cfg.keep_checkpoints >= 1, f"keep_checkpoints={cfg.keep_checkpoints} must be >= 1")
    _require(cfg.logger in LOGGERS, f"logger={cfg.logger!r} is not a logger; valid: {', '.join(LOGGERS)}")
    _require(cfg.max_episode_steps is None or cfg.max_episode_steps >= 1,
             f"max_episode_steps={cfg.max_episode_steps} must be >= 1 (or null for the env's default)")
    batch = cfg.ppo.num_envs * cfg.ppo.num_steps
    _require(cfg.total_timesteps >= batch, f"total_timesteps={cfg.total_timesteps} must be >= ppo.num_envs * "
             f"ppo.num_steps = {batch} (one PPO iteration)")


def sweepable_keys(cfg) -> list[str]:
    """The keys this run may sweep: the SWEEPABLE keys of the groups its algorithm reads."""
    keys = []
    for group in registry.get(cfg.algo).groups:
        cls = _group_class(group)
        names = cls.sweepable(cfg[group]) if hasattr(cls, "sweepable") else cls.SWEEPABLE
        keys += [f"{group}.{name}" for name in names]
    return keys


def _why_not_sweepable(cfg, key: str) -> str:
    group, name = key.split(".", 1) if "." in key else ("", key)
    if group in GROUPS and name in _group_class(group).SWEEPABLE:
        return (f"{key} is not read by algo={cfg.algo}"
                + (f" with swarm.method={cfg.swarm.method}" if group == "swarm" and group in
                   registry.get(cfg.algo).groups else ""))
    value = OmegaConf.select(cfg, key)
    if type(value) is int or OmegaConf.is_list(value):
        return f"{key} changes array shapes or loop lengths, so it cannot be a vmapped axis of one program"
    return f"{key} is not a numeric hyperparameter"


def validate(cfg) -> None:
    """Value checks that types alone cannot express: the run's keys, each group's (its `check`),
    the algorithm's relations between groups, and the sweep (every grid point valid)."""
    _check_run(cfg)
    for group in GROUPS:
        _group_class(group).check(cfg[group])
    registry.get(cfg.algo).check(cfg)
    sweep_lib.check(cfg, sweepable_keys(cfg), lambda key: _why_not_sweepable(cfg, key), validate)


def from_container(data: dict) -> DictConfig:
    """Rebuild a saved config (e.g. from a run directory), checked against the schema."""
    cfg = OmegaConf.merge(OmegaConf.structured(Config), data)
    validate(cfg)
    return cfg


__all__ = ["sweepable_keys", "Config", "ConfigError", "PPOConfig", "NetworkConfig", "SwarmConfig", "DDPGConfig", "PopulationConfig", "load", "validate",
           "from_container"]
