"""The whole run as one jitted program: `make_train(cfg) -> train(keys)`.

`train` takes one PRNG key per seed (a leading seed axis, sharded over the
devices by `seed_keys`) and returns the final learner state, the stacked
per-iteration metrics `[iterations, seeds]` and the final deterministic
evaluation `[seeds, eval_episodes]`. The CLI runs the same thing in calls of a
few segments each (`init`, `run_chunk`, `finish`: one compiled chunk program,
called again and again) so that it can report progress and checkpoint between
them. Each device runs its share of the seeds
(`shard_map`); inside, one loop runs the segments, and each segment runs
for all of the device's seeds *inside* the scan body, so `train`'s progress callback
fires once per segment for all seeds, not once per seed. The seeds of a device
are vmapped, or, with `deterministic_batching`, run one after another
(`map_seeds`), which makes every seed's numbers independent of the seeds
beside it. Users who want `jax.vmap(train)` over their own batch axis can vmap
`make_train(cfg).train_one`.

A sweep (`sweep.<key>=[...]`, sweep.py) makes the leading axis *rows*: every
setting of the grid crossed with the seeds, setting-major. Each row's swept
values ride in the carry and the algorithm is built, inside the trace, from a
config view holding them, so the whole grid is one compiled program.

Nothing here touches files or the clock; the only host round-trip is the
optional `progress` callback of `train` (`jax.debug.callback`, unordered). The
chunk program has none: the CLI reports between calls.
"""

from __future__ import annotations

from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from omegaconf import DictConfig, OmegaConf

from ahpso_jax import envs
from ahpso_jax import sweep as sweep_lib
from ahpso_jax.algos import networks, registry
from ahpso_jax.algos.evaluation import make_evaluate
from ahpso_jax.tracing import ROWS, trace_once


PROGRESS_REPORTS = 256  # at most, a run; a run sharded over devices: SHARDED_PROGRESS_REPORTS
SHARDED_PROGRESS_REPORTS = 32  # each report sums across the devices: a synchronisation of them all
# A report is a host callback between the device's work (its cost: docs/performance.md, progress
# reports): a short run reports once per STEPS_PER_REPORT env steps a row, and at least
# MIN_PROGRESS_REPORTS times.
STEPS_PER_REPORT = 16384
EVAL_KEY = 0xE7A1  # `eval_every`'s start states: fold_in(PRNGKey(EVAL_KEY), PPO iteration), shared by all rows
MIN_PROGRESS_REPORTS = 16
CALLS_AT_LEAST = 16  # the CLI runs a run in at least this many calls of the chunk program (train.py)


class Carry(NamedTuple):
    """What one chunk hands the next, each with a leading row (seed) axis: the learner state, each
    row's swarm env steps so far (a float display count for the progress bar), and each row's
    swept values (`{"ppo.lr": [rows]}`; empty without a sweep)."""

    state: object
    swarm_steps: jax.Array
    values: dict


class Trainer(NamedTuple):
    train: Callable  # keys [S] -> (state, metrics [I, S], final_returns [S, E]): the whole run
    train_one: Callable  # key -> (state, metrics [I], final_returns [E]), with cfg's own values (no sweep)
    # the same run in calls of up to `segments_per_chunk` segments, for progress and checkpoints (train.py):
    init: Callable  # keys [S] -> Carry
    run_chunk: Callable  # (Carry, first segment, count <= segments_per_chunk: int32 scalars)
    #                      -> (Carry, metrics [segments_per_chunk * per_segment, S], zeros past count)
    finish: Callable  # (Carry, keys [S]) -> final_returns [S, E]
    env: envs.Env
    actor: networks.Actor
    num_iterations: int
    steps_per_iteration: int
    num_segments: int  # outer-scan steps: iterations (ppo) or cycles (ahpso_ppo)
    segments_per_chunk: int
    num_rows: int  # S: num_seeds times the sweep's settings (1 without a sweep)
    params_of: Callable  # state -> {"actor": ..., "critic": ...}
    traces: list  # one entry appended each time `train` or `run_chunk` is traced (compile-once check)


class Plan(NamedTuple):
    """A run's sizes, from its config alone (no env is built, nothing is compiled): what
    `make_train` builds its program to."""

    num_iterations: int  # PPO iterations, rounded down to whole segments
    steps_per_iteration: int  # env steps of one PPO rollout, per seed row
    iterations_per_segment: int  # 1 (ppo, ddpg) or swarm.interval (ahpso_ppo: a segment is a cycle)
    num_segments: int  # the outer scan's steps
    eval_segments: int  # segments between evaluations during training (eval_every); 0: none
    segments_per_chunk: int  # the most segments one call of the chunk program runs
    num_rows: int  # seeds x sweep settings


def plan(cfg) -> Plan:
    """The sizes of `cfg`'s run (`Plan`)."""
    n_iterations, steps = sizes(cfg)
    per_segment = registry.get(cfg.algo).iterations_per_segment(cfg)
    n_segments = n_iterations // per_segment
    return Plan(n_iterations, steps, per_segment, n_segments, cfg.eval_every // per_segment,
                segments_per_chunk(n_segments), cfg.num_seeds * sweep_lib.num_settings(cfg))


def sizes(cfg) -> tuple[int, int]:
    """(PPO iterations, env steps per PPO iteration per seed) of a run.

    The iterations are rounded down to whole segments (AHPSO-PPO's cycles of
    `swarm.interval`; the learning-rate schedule uses the same count). A population's iteration
    is every member's rollout (`registry.Algorithm.steps_per_iteration`).
    """
    algo = registry.get(cfg.algo)
    steps = algo.steps_per_iteration(cfg)
    n = cfg.total_timesteps // steps
    return n - n % algo.iterations_per_segment(cfg), steps


def make_policy_actor(env, cfg):
    """The actor module whose params the run saves (the algorithm's: `registry.Algorithm.make_actor`)."""
    return registry.get(cfg.algo).make_actor(env, cfg)


def make_env(cfg, **env_options) -> envs.Env:
    """The run's environment (`env_options`: `envs.make`'s perturbations, for evaluation)."""
    return envs.make(cfg.env, max_episode_steps=cfg.max_episode_steps, backend=cfg.env_backend,
                     env_kwargs=env_kwargs(cfg), **env_options)


def env_kwargs(cfg) -> dict:
    """The run's `env_kwargs` as a plain dict (a config saved before the key existed: none)."""
    kwargs = cfg.get("env_kwargs") or {}
    return dict(OmegaConf.to_container(kwargs) if isinstance(kwargs, DictConfig) else kwargs)


def map_seeds(f: Callable, xs):
    """`jax.lax.map(f, xs)` over the leading (seed) axis, compiled the same way for any count.

    A loop whose trip count XLA knows to be one is removed and its body compiled into its
    surroundings, and slicing an axis of size one is a free reshape where a longer axis needs a
    real slice; either changes XLA's fusions and with them the float code. So the loop's count
    is hidden behind an optimization barrier and an axis of one is padded to two (one seed's
    state copied once more a segment; the pad is never computed on).
    """
    n = jax.tree.leaves(xs)[0].shape[0]
    if n == 1:
        xs = jax.tree.map(lambda x: jnp.concatenate([x, x]), xs)
    f, shapes = trace_once(f, jax.tree.map(lambda x: x[0], xs))
    out = jax.tree.map(lambda s: jnp.zeros((max(n, 2),) + s.shape, s.dtype), shapes)

    def body(i, out):
        y = f(jax.tree.map(lambda x: jax.lax.dynamic_index_in_dim(x, i, keepdims=False), xs))
        return jax.tree.map(lambda o, v: jax.lax.dynamic_update_index_in_dim(o, v, i, 0), out, y)

    out = jax.lax.fori_loop(0, jax.lax.optimization_barrier(jnp.int32(n)), body, out)
    return jax.tree.map(lambda o: o[:n], out)


def segments_per_chunk(num_segments: int) -> int:
    """The most segments one call of the chunk program runs (the length of its metrics buffer):
    a CALLS_AT_LEAST-th of the run, rounded up. The host picks each call's count up to it
    (train.py: by time, and to stop at a checkpoint)."""
    return max(1, -(-num_segments // CALLS_AT_LEAST))


def progress_every(num_segments: int, env_steps_per_row: int, sharded: bool) -> int:
    """Segments between progress reports: one report per STEPS_PER_REPORT env steps a row, within
    [MIN_PROGRESS_REPORTS, PROGRESS_REPORTS] reports a run (SHARDED_PROGRESS_REPORTS at most when
    the rows are sharded over devices)."""
    most = SHARDED_PROGRESS_REPORTS if sharded else PROGRESS_REPORTS
    reports = min(most, max(MIN_PROGRESS_REPORTS, env_steps_per_row // STEPS_PER_REPORT))
    return max(1, num_segments // reports)


def seed_batching(deterministic: bool, num_local: int) -> Callable:
    """`over_seeds(f, xs)`: `f` applied to each row of `xs` (leading axis), the results stacked.

    vmapped (fast), or with `deterministic_batching` one row after another (`map_seeds`: a
    row's numbers are then its own, whatever runs beside it). One row: no batch axis at all
    (XLA's CPU code for size-1 batched matmuls is slower than unbatched).
    """
    if deterministic:
        return map_seeds
    if num_local == 1:
        return lambda f, xs: jax.tree.map(lambda y: y[None], f(jax.tree.map(lambda x: x[0], xs)))
    return lambda f, xs: jax.vmap(f, axis_name=ROWS)(xs)  # named: `tracing.any_row`


class DeviceWiring(NamedTuple):
    """How the per-device functions become whole-run ones: on one device as they are; on a mesh
    each under `shard_map` over its rows, the progress sums added across devices and sent by
    device 0 alone."""

    wrap: Callable  # (f, in_specs, out_specs) -> f on every device's rows
    report_sums: Callable  # sums on this device -> sums of the run
    is_reporter: Callable  # () -> bool: this device sends the progress report
    first_row: Callable  # rows per device -> index of this device's first row


def device_wiring(mesh) -> DeviceWiring:
    if mesh is None:
        return DeviceWiring(lambda f, in_specs, out_specs: f, lambda x: x, lambda: True, lambda n: 0)
    return DeviceWiring(
        lambda f, in_specs, out_specs: jax.shard_map(f, mesh=mesh, in_specs=in_specs, out_specs=out_specs,
                                                     check_vma=False),
        lambda x: jax.lax.psum(x, "seed"),
        lambda: jax.lax.axis_index("seed") == 0,
        lambda n: jax.lax.axis_index("seed") * n)


def make_train(cfg, progress: Callable | None = None, env=None) -> Trainer:
    """Build the pure training functions for `cfg`, on `env` if given (an `envs.Env`, a gymnax
    `Environment` or `(Environment, params)`: `envs.as_env`) instead of `cfg.env`'s.

    `progress(segment, return_mean, env_steps)` is called from the host after
    every `progress_every(...)`-th segment (a PPO iteration, or an AHPSO-PPO
    cycle) and the last, if given: `return_mean` is the mean over seeds (NaN
    while no episode has ended), `env_steps` the real env steps so far (PPO's
    and the swarm's) of all seeds together.

    `train` is the run as one program. `init`, `run_chunk` and `finish` are the
    same run cut into calls: `run_chunk(carry, first, count)` runs segments
    `first .. first + count - 1`, any count up to `segments_per_chunk`, and has
    no host callback (so JAX's persistent cache can keep it). One compiled
    chunk program serves every call, and the numbers are the same bit for bit
    however a run is cut (`chunk_local`), so a run resumed from a checkpoint,
    or cut at other places, ends where the uninterrupted one does.
    """
    env = make_env(cfg) if env is None else envs.as_env(env)
    algo = registry.get(cfg.algo)
    actor = algo.make_actor(env, cfg)
    n_iterations, steps_per_iteration, per_segment, n_segments, eval_segments, chunk_segments, num_rows = plan(cfg)
    own = algo.make(env, cfg, n_iterations)
    params_of = own.params_of
    sweep_values = sweep_lib.row_values(cfg)  # {key: [rows]}; {} without a sweep

    def algorithm(values) -> registry.Segments:
        """The algorithm with one row's swept values in place of cfg's (cfg's own without a sweep)."""
        return algo.make(env, sweep_lib.view(cfg, values), n_iterations) if values else own

    evaluate = make_evaluate(env, actor, deterministic=True)
    mesh = seed_mesh(num_rows)
    wiring = device_wiring(mesh)
    num_local = num_rows if mesh is None else num_rows // mesh.size  # rows (seeds) per device
    report_every = progress_every(n_segments, n_iterations * steps_per_iteration, mesh is not None)
    over_seeds = seed_batching(cfg.deterministic_batching, num_local)
    traces = []

    def finish(state, key):
        return evaluate(params_of(state)["actor"], key, cfg.eval_episodes).returns

    def flatten(metrics):  # [segments, per_segment, ...] -> [segments * per_segment, ...]
        return jax.tree.map(lambda x: x.reshape((-1,) + x.shape[2:]), metrics)

    # Each *_local function runs on one device's rows [num_local].
    def split_keys(keys):  # elementwise threefry: batch-size independent
        split = jax.vmap(jax.random.split)(keys)
        return split[:, 0], split[:, 1]

    def init_local(keys):
        rows = jnp.arange(keys.shape[0]) + wiring.first_row(keys.shape[0])
        values = {k: jnp.asarray(v)[rows] for k, v in sweep_values.items()}
        state = over_seeds(lambda a: algorithm(a[1]).init(a[0]), (split_keys(keys)[0], values))
        return Carry(state, jnp.zeros(keys.shape[0], jnp.float32), values)

    def due(i, every):
        """Segment `i` is every `every`-th or the run's last."""
        return ((i + 1) % every == 0) | (i == n_segments - 1)

    def report(i, metrics, swarm_steps):
        """Send the progress callback from segment `i` if it is due (every `report_every`-th and the last)."""
        returns = metrics["return_mean"][-1]
        finite = jnp.isfinite(returns)
        sums = jnp.stack([jnp.where(finite, returns, 0.0).sum(), finite.sum().astype(jnp.float32),
                          swarm_steps.sum()])

        def send(sums):
            # the sums cross devices only on the segments that report: each crossing is a
            # synchronisation of the devices (docs/performance.md, sharded progress)
            sums = wiring.report_sums(sums)
            steps = (i + 1).astype(jnp.float32) * (per_segment * steps_per_iteration * num_rows) + sums[2]
            jax.lax.cond(wiring.is_reporter(), lambda: jax.debug.callback(
                progress, i, sums[0] / sums[1], steps, ordered=False), lambda: None)

        # `i` is the scan index, not batched over rows and the same on every device: the cond
        # runs one branch, and every device takes it, as the collective in `send` needs
        jax.lax.cond(due(i, report_every), send, lambda sums: None, sums)

    def chunk_local(carry, first, count, length, reports: bool):
        """Segments `first` .. `first + count - 1` (`count` <= `length`, a traced value), and their
        metrics [length * per_segment, local rows], zeros past `count`.

        The segments run in a loop whose trip count XLA cannot see (`count` behind an
        optimization barrier, as in `map_seeds`), writing into a buffer of `length` rows: the
        compiled segment, and with it every float, is then the same whatever the chunk's length
        or count. A seed's numbers do not depend on how a run is cut into calls (the checkpoint
        cadence, a resume, the whole run as one program).
        """
        values = carry.values

        def segment(state, i):
            state, metrics = over_seeds(lambda a: algorithm(a[1]).segment(a[0], i), (state, values))  # [rows, per_segment]
            metrics = jax.tree.map(lambda x: jnp.moveaxis(x, 0, 1), metrics)  # [per_segment, rows]
            if eval_segments:  # the deterministic return on fresh episodes, on every row's same start states
                metrics["eval_return"] = evaluate_during(state, i)
            return state, metrics

        segment, (_, shapes) = trace_once(segment, carry.state, first)
        buffer = jax.tree.map(lambda x: jnp.zeros((length,) + x.shape, x.dtype), shapes)

        def body(j, loop):
            (state, swarm_steps, _), out = loop
            i = first + j
            state, metrics = segment(state, i)
            if "env_steps_swarm_phase" in metrics:  # float: a display count
                swarm_steps = swarm_steps + metrics["env_steps_swarm_phase"].sum(0).astype(jnp.float32)
            if reports:
                report(i, metrics, swarm_steps)
            out = jax.tree.map(lambda o, x: jax.lax.dynamic_update_index_in_dim(o, x, j, 0), out, metrics)
            return Carry(state, swarm_steps, values), out

        carry, out = jax.lax.fori_loop(0, jax.lax.optimization_barrier(count), body, (carry, buffer))
        return carry, flatten(out)  # [length * per_segment, local rows]

    def evaluate_during(state, i):
        """`eval_return` [per_segment, local rows]: NaN but on the last iteration of every
        `eval_segments`-th segment, where each row's actor plays `eval_episodes` deterministic
        episodes from start states drawn from the index of that PPO iteration alone: the same for
        every row, algorithm and run, so evaluations pair across seeds, runs and algorithms (PPO's
        iteration 9 and AHPSO-PPO's, in its second cycle, play the same episodes)."""
        rows = jax.tree.leaves(state)[0].shape[0]
        key = jax.random.fold_in(jax.random.PRNGKey(EVAL_KEY), (i + 1) * per_segment - 1)

        def play(state):
            return over_seeds(lambda st: evaluate(params_of(st)["actor"], key, cfg.eval_episodes).returns.mean(),
                              state)

        returns = jax.lax.cond(due(i, eval_segments), play, lambda _: jnp.full((rows,), jnp.nan), state)
        last = jnp.arange(per_segment)[:, None] == per_segment - 1
        return jnp.where(last, returns[None], jnp.nan)

    def finish_local(carry, keys):
        return over_seeds(lambda a: finish(*a), (carry.state, split_keys(keys)[1]))

    def train_local(keys):
        carry, metrics = chunk_local(init_local(keys), jnp.int32(0), jnp.int32(n_segments), n_segments,
                                     reports=progress is not None)
        return carry.state, metrics, finish_local(carry, keys)

    rows, per_iteration, scalar = (jax.sharding.PartitionSpec("seed"), jax.sharding.PartitionSpec(None, "seed"),
                                   jax.sharding.PartitionSpec())
    init_rows = wiring.wrap(init_local, rows, rows)
    chunk_rows = wiring.wrap(lambda carry, first, count: chunk_local(carry, first, count, chunk_segments, False),
                             (rows, scalar, scalar), (rows, per_iteration))
    finish_rows = wiring.wrap(finish_local, (rows, rows), rows)
    train_rows = wiring.wrap(train_local, rows, (rows, per_iteration, rows))

    def check(keys):
        if keys.shape[0] != num_rows:
            raise ValueError(f"got {keys.shape[0]} keys; this trainer was built for {num_rows} rows "
                             f"(num_seeds={cfg.num_seeds} x {num_rows // cfg.num_seeds} sweep setting(s)): "
                             "make them with seed_keys(cfg)")

    def train(keys):
        traces.append(keys.shape)  # runs at trace time only
        check(keys)
        return train_rows(keys)  # state [S, ...], metrics [I, S], final [S, E]

    def init_carry(keys):
        check(keys)
        return init_rows(keys)

    def run_chunk(carry, first, count):
        traces.append("chunk")
        return chunk_rows(carry, jnp.asarray(first, jnp.int32), jnp.asarray(count, jnp.int32))

    def train_one(key):
        k_init, k_eval = jax.random.split(key)
        state, metrics = jax.lax.scan(lambda s, i: own.segment(s, i), own.init(k_init),
                                      jnp.arange(n_segments, dtype=jnp.int32))
        return state, flatten(metrics), finish(state, k_eval)

    return Trainer(train, train_one, init_carry, run_chunk, finish_rows, env, actor, n_iterations,
                   steps_per_iteration, n_segments, chunk_segments, num_rows, params_of, traces)


def compiler_options() -> dict:
    """XLA options for our one program.

    On CPU, LLVM optimisation level 1 instead of the default 2: a shorter compile at the
    same run time (docs/performance.md).
    """
    return {"xla_backend_optimization_level": 1} if jax.default_backend() == "cpu" else {}


def seed_keys(cfg) -> jax.Array:
    """One key per row: seeds `cfg.seed, cfg.seed + 1, ...`, repeated for each sweep setting (a
    row's key is its seed's), sharded by `shard_seeds`."""
    keys = jax.vmap(jax.random.PRNGKey)(jnp.asarray(sweep_lib.row_seeds(cfg)))
    return shard_seeds(keys)


def seed_mesh(num_seeds: int):
    """The mesh the seed axis is sharded over: as many devices as divide `num_seeds` evenly;
    None when that is one device."""
    devices = jax.devices()
    n = max(d for d in range(1, len(devices) + 1) if num_seeds % d == 0)
    return None if n == 1 else jax.sharding.Mesh(np.array(devices[:n]), ("seed",))


def shard_seeds(keys):
    """Spread the seed axis (the leading one of `keys`, an array or a pytree of them) over as
    many devices as divide it evenly.

    `jax.jit(train)` follows the keys' sharding: one compiled program, each
    device running its share of the seeds (on CPU, one host device per core:
    see `host_devices.py`). With one device, or a seed count no device count
    divides, the keys are returned as they are.
    """
    mesh = seed_mesh(jax.tree.leaves(keys)[0].shape[0])
    if mesh is None:
        return keys
    return jax.device_put(keys, jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec("seed")))
