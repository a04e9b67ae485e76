"""`python -m ahpso_jax.train key=value ...`: config -> compiled chunks -> run directory.

`python -m ahpso_jax.train resume=RUN_DIR [progress=false] [logger=...]`
continues an incomplete run (killed, interrupted, failed) from its newest
usable checkpoint, with the config saved in RUN_DIR; the result is the one an
uninterrupted run would have written.

Exit status 0 on success, 2 on bad input (one line on stderr naming the key
and what is valid), 1 if training itself fails (a NaN, an error), 130 when
stopped by Ctrl-C (the run directory is marked incomplete; the resume command
is printed).
"""

from __future__ import annotations

import contextlib
import functools
import shutil
import signal
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from omegaconf import OmegaConf

from ahpso_jax import compile_cache, host_devices
from ahpso_jax.algos import population, registry
from ahpso_jax.run import checkpoint as checkpoint_lib
from ahpso_jax.run import distributed
from ahpso_jax import config as config_lib
from ahpso_jax import sweep as sweep_lib
from ahpso_jax.run import run_dir as run_dir_lib
from ahpso_jax.run import sinks
from ahpso_jax.run.history import History
from ahpso_jax.run.progress import Progress
from ahpso_jax.training import compiler_options, make_train, seed_keys

# metrics whose NaN or inf stops a run (DDPG's losses are NaN by design during its warm-up;
# its parameters are checked instead)
CHECKED_METRICS = ("policy_loss", "value_loss", "return_mean")
# a value loss this many times the squared return scale is a run diverging without a NaN (e.g.
# ppo.lr=1e6: value loss ~1e14 at returns ~10); a learning run's stays within a few times it
DIVERGENCE_METRICS, DIVERGENCE_FACTOR = ("value_loss", "critic_loss"), 1e4
# The run is cut into calls of the chunk program between which the host reports progress: each
# call runs about SECONDS_PER_CALL of training (the count adapts to the measured pace; the numbers
# do not depend on it: training.chunk_local). Checkpoints by default every CHECKPOINT_SECONDS.
SECONDS_PER_CALL = 1.0
CHECKPOINT_SECONDS = 60.0


class Calls:
    """How many segments the next call runs, and whether a checkpoint follows it.

    `checkpoint_every`: N segments (each call stops at the next multiple of N), 0 (never), or None:
    after the first call that ends CHECKPOINT_SECONDS or more after the last checkpoint (a run
    shorter than that writes none). Every process of a multi-process run takes process 0's
    decisions (`decide` broadcasts them), so that all of them make the same calls.
    """

    def __init__(self, max_count: int, num_segments: int, checkpoint_every: int | None, now: float):
        self.max_count, self.num_segments, self.every = max_count, num_segments, checkpoint_every
        self.seconds_per_segment = None  # unknown before the first call: it runs one segment
        self.last_checkpoint = now

    def count(self, done: int) -> int:
        n = 1 if self.seconds_per_segment is None else int(SECONDS_PER_CALL / max(self.seconds_per_segment, 1e-9))
        n = min(max(n, 1), self.max_count, self.num_segments - done)
        if self.every:
            n = min(n, self.every - done % self.every)
        return int(distributed.broadcast(np.int32(n)))

    def took(self, count: int, seconds: float) -> None:
        self.seconds_per_segment = seconds / count

    def checkpoint_now(self, done: int, now: float) -> bool:
        if done >= self.num_segments or self.every == 0:
            due = False
        elif self.every:
            due = done % self.every == 0
        else:
            due = now - self.last_checkpoint >= CHECKPOINT_SECONDS
        due = bool(distributed.broadcast(np.int32(due)))
        if due:
            self.last_checkpoint = now
        return due


class Interrupted(Exception):
    """Ctrl-C: the run stopped after a chunk; its directory is marked incomplete."""


class NonFinite(RuntimeError):
    """A NaN or inf in the params, losses or returns."""


@contextlib.contextmanager
def _stop_requests():
    """While training: the first Ctrl-C asks to stop after the current chunk (a one-element list
    becomes truthy), the second stops at once."""
    requested = []

    def handler(signum, frame):
        if requested:
            raise KeyboardInterrupt
        requested.append(signum)
        print("\nstopping after this chunk (Ctrl-C again to stop now, without saving it)", file=sys.stderr)

    try:
        previous = signal.signal(signal.SIGINT, handler)
    except ValueError:  # not the main thread (e.g. a notebook's worker): no handler
        yield requested
        return
    try:
        yield requested
    finally:
        signal.signal(signal.SIGINT, previous)


def run(cfg, run_dir: Path | None = None, resume: bool = False) -> dict:
    """Train as `cfg` says into `run_dir` (claimed here, or, with `resume`, an incomplete run of
    `cfg` continued from its newest usable checkpoint); return the summary dict.

    Raises `config.ConfigError` before compiling if the run directory cannot be used,
    `Interrupted` after Ctrl-C, `NonFinite` on a NaN or inf (the last good checkpoint stays).
    """
    t_start = time.perf_counter()
    distributed.initialize(cfg.distributed)  # several processes: every one runs this, process 0 writes
    if not distributed.is_main():
        return _train(cfg, Path(run_dir) if resume else None, resume, t_start)
    if resume:
        run_dir = Path(run_dir)
    else:
        run_dir = Path(run_dir or cfg.run_dir or run_dir_lib.default_run_dir(cfg))
        run_dir_lib.check_target(run_dir)
        run_dir = run_dir_lib.claim(run_dir, cfg)
    try:
        summary = _train(cfg, run_dir, resume, t_start)
    except Interrupted as err:
        run_dir_lib.mark(run_dir, f"interrupted: {err}\nresume: {run_dir_lib.resume_command(run_dir)}")
        err.run_dir = run_dir
        raise
    except BaseException as err:
        (run_dir / "error.txt").write_text(f"{type(err).__name__}: {err}\n")
        run_dir_lib.mark(run_dir, f"failed: {type(err).__name__}: {str(err).splitlines()[0] if str(err) else ''}\n"
                                  f"resume: {run_dir_lib.resume_command(run_dir)}")
        raise
    run_dir_lib.mark_complete(run_dir)
    summary["run_dir"] = str(run_dir)
    return summary


def _train(cfg, run_dir: Path | None, resume: bool, t_start: float) -> dict:
    """The run. In a multi-process run every process runs this; only process 0 (`main`) writes
    files: the others get `run_dir` None (or, resuming, the run to read nothing from: process 0
    reads the checkpoint and broadcasts it)."""
    main = distributed.is_main()
    progress = Progress(enabled=cfg.progress and main)
    trainer = make_train(cfg)  # its chunk program reports nothing: progress is reported between calls
    if distributed.multi_process() and trainer.num_rows % len(jax.devices()):
        raise config_lib.ConfigError(
            f"num_seeds={cfg.num_seeds} gives {trainer.num_rows} rows, which must be a multiple of the "
            f"{len(jax.devices())} devices of the {jax.process_count()} processes (each process computes a shard)")
    keys = seed_keys(cfg)
    seeds = sweep_lib.row_seeds(cfg)  # one per row: the seeds, once per sweep setting
    swept = {k: v.tolist() for k, v in sweep_lib.row_values(cfg).items()}  # metrics.csv columns
    n_segments = trainer.num_segments

    t0 = time.perf_counter()
    # each program compiled, or loaded whole where a run of the same config stored it (compile_cache.py)
    compile = functools.partial(compile_cache.compiled, identity=checkpoint_lib.fingerprint(cfg),
                                options=compiler_options(), folder=compile_cache.programs_dir())
    carry = compile("init", trainer.init, (keys,))(keys)
    # the carry is donated: each call's state is written over the last one's
    i32 = jnp.int32(0)
    run_chunk = compile("chunk", trainer.run_chunk, (carry, i32, i32), donate_argnums=(0,))
    finish = compile("finish", trainer.finish, (carry, keys))
    # what the run saves, as one small program: a population picks its best member (op by op, each
    # chunk's pick took ~0.1 s)
    params_of = jax.jit(trainer.params_of)
    compile_time = time.perf_counter() - t0

    history = History(trainer.num_iterations, n_segments, trainer.num_rows, trainer.steps_per_iteration)
    # checkpoint_every=0, or as many segments as the run: nothing to resume from
    checkpointing = cfg.checkpoint_every is None or 0 < cfg.checkpoint_every < n_segments
    checkpoints = None
    if checkpointing and main:
        checkpoints = checkpoint_lib.Checkpoints(run_dir / "checkpoints", cfg.keep_checkpoints,
                                                 checkpoint_lib.fingerprint(cfg))
    leaves, treedef = jax.tree.flatten(carry)
    if resume and checkpointing:
        layout = [np.zeros(x.shape, x.dtype) for x in leaves]
        restored = checkpoints.restore_latest(layout) if main else None
        # process 0 tells the others what it found: a segment count (-1: nothing) and the carry
        found = int(distributed.broadcast(np.int32(-1 if restored is None else restored[0])))
        if found >= 0:
            segments_done, saved, history_state = restored if main else (found, layout, None)
            saved = distributed.broadcast(saved)
            carry = jax.tree.unflatten(treedef, [jax.device_put(x, leaf.sharding) for x, leaf in zip(saved, leaves)])
            if main:
                history.load(history_state, segments_done)
                print(f"resuming {run_dir} at segment {segments_done} of {n_segments}", file=sys.stderr)
            else:  # the others keep no metrics of the chunks before: only the count matters to them
                history.segments_done = segments_done
    if history.iterations_done and main:  # the checkpoint's rows, and none after it (the first chunk writes anew)
        metrics, shared = history.columns()
        run_dir_lib.write_metrics_csv(run_dir / "metrics.csv", metrics, seeds, shared, swept=swept)
    progress.begin(n_segments, unit=registry.get(cfg.algo).unit, done=history.segments_done,
                   elapsed=history.elapsed())
    # what a user watches and reads while the run goes (process 0's files)
    watched = [sinks.ProgressSink(progress)]
    if main:
        watched.append(sinks.CsvSink(run_dir / "metrics.csv", seeds, swept))
        if cfg.logger == "tensorboard":
            watched.append(sinks.TensorBoardSink(run_dir, history.iterations_done))
    if main:
        run_dir_lib.preload_plotting()  # the imports of this process are done: the run's loop imports nothing
    t_resumed, elapsed_before = time.perf_counter(), history.elapsed()
    calls = Calls(trainer.segments_per_chunk, n_segments, cfg.checkpoint_every if checkpointing else 0, t_resumed)
    diverged = False  # warned once a run
    try:
        with _stop_requests() as stop:
            while history.segments_done < n_segments:
                t_chunk = time.perf_counter()
                count = calls.count(history.segments_done)
                carry, chunk_metrics = run_chunk(carry, jnp.int32(history.segments_done), jnp.int32(count))
                if checkpoints is not None:
                    checkpoints.settle()  # the last checkpoint, finished while this call computes
                chunk_metrics = distributed.gather(chunk_metrics)  # waits for the call
                now = time.perf_counter()
                calls.took(count, now - t_chunk)
                history.segment_times[history.segments_done + count - 1] = elapsed_before + now - t_resumed
                first, last = history.add(chunk_metrics, count)
                chunk = sinks.Chunk(*history.columns(), first, last, history.segments_done, now - t_chunk)
                for sink in watched:
                    sink.write(chunk)
                _check_finite(history, first, last, distributed.gather(params_of(carry.state)), run_dir)
                if not diverged and main:
                    diverged = _warn_divergence(history, first, last)
                if calls.checkpoint_now(history.segments_done, time.perf_counter()):
                    state = [np.array(x) for x in jax.tree.leaves(distributed.gather(carry))]
                    if main:
                        checkpoints.save(history.segments_done, state, history.state())
                # process 0's Ctrl-C stops every process after the same call
                if distributed.broadcast(np.int32(len(stop))) and history.segments_done < n_segments:
                    raise Interrupted(f"Ctrl-C after segment {history.segments_done} of {n_segments}")
        final_returns = np.asarray(distributed.gather(finish(carry, keys)))
    finally:
        for sink in watched:
            sink.close()
        if checkpoints is not None:
            checkpoints.close()
    train_time = elapsed_before + time.perf_counter() - t_resumed

    params = distributed.gather(params_of(carry.state))  # every process takes part in a gather
    if not main:
        return {"process_id": jax.process_index(), "final_return": [float(r) for r in final_returns.mean(axis=1)]}
    metrics, shared = history.columns()
    summary = _summary(cfg, trainer, history, metrics, shared, final_returns, compile_time, train_time)
    run_dir_lib.plot_learning_curve(run_dir / "learning_curve.png", metrics["return_mean"], shared,
                                    title=f"{cfg.algo} on {cfg.env}")
    if summary.get("sweep"):
        sweep_lib.plot(run_dir / sweep_lib.PLOT_FILE, cfg, summary["sweep"])
    if cfg.algo == "pbt_ppo":
        search = list(cfg.population.search)
        run_dir_lib.plot_population(run_dir / run_dir_lib.POPULATION_PLOT, metrics, search, cfg.population.size,
                                    {k for k in search if population.BOX_SCALES[k] == "log"},
                                    title=f"pbt_ppo ({cfg.population.method}) on {cfg.env}")
    run_dir_lib.save_params(run_dir / run_dir_lib.PARAMS_FILE, params)
    summary["wall_time_s"] = round(time.perf_counter() - t_start, 3)
    run_dir_lib.write_summary(run_dir / "summary.json", summary)
    if checkpoints is not None:  # a complete run's result is its files; its checkpoints (DDPG: its buffers) go
        shutil.rmtree(run_dir / "checkpoints", ignore_errors=True)
    return summary


def _check_finite(history: History, first: int, last: int, params, run_dir: Path) -> None:
    """Stop on the first NaN or inf in this chunk's losses or returns, or in the params after it."""
    bad = history.first_non_finite(first, last, CHECKED_METRICS)
    if bad is not None:
        name, i, s = bad
        raise NonFinite(f"non-finite {name} at iteration {i} (seed index {s}){_last_good(run_dir)}")
    if not all(bool(np.isfinite(np.asarray(x)).all()) for x in jax.tree.leaves(params)):
        raise NonFinite(f"non-finite parameters after iterations {first}-{last - 1}{_last_good(run_dir)}")


def _warn_divergence(history: History, first: int, last: int) -> bool:
    """One warning line, the first time a loss grows DIVERGENCE_FACTOR-fold; True if it warned."""
    found = history.first_divergence(first, last, DIVERGENCE_METRICS, DIVERGENCE_FACTOR)
    if found is None:
        return False
    name, i, s, value, scale = found
    print(f"warning: {name}={value:.3g} at iteration {i} (seed index {s}), {value / scale:.1g}x the squared "
          f"return scale ({scale ** 0.5:.3g}): the run is diverging (a smaller learning rate?)", file=sys.stderr)
    return True


def _last_good(run_dir: Path | None) -> str:
    if run_dir is None:  # not process 0
        return ""
    folder = run_dir / "checkpoints"
    saved = sorted(int(p.name) for p in folder.iterdir() if p.name.isdigit()) if folder.is_dir() else []
    return f"; the last good checkpoint is {folder / str(saved[-1])}" if saved else "; no checkpoint had been written"


def _summary(cfg, trainer, history, metrics, shared, final_returns, compile_time, train_time) -> dict:
    total_ppo, total_swarm = int(shared["env_steps_ppo"][-1].sum()), int(shared["env_steps_swarm"][-1].sum())
    total_simulated = total_ppo + int(shared["env_steps_swarm_simulated"][-1].sum())
    summary = {
        "env": cfg.env,
        "algo": cfg.algo,
        "num_seeds": cfg.num_seeds,
        "seeds": list(range(cfg.seed, cfg.seed + cfg.num_seeds)),
        # one per row: per seed, or for a sweep per (setting, seed), setting-major (see "sweep")
        "final_return": [float(r) for r in final_returns.mean(axis=1)],
        "final_return_mean": float(final_returns.mean()),
        "eval_episodes": cfg.eval_episodes,
        "iterations": trainer.num_iterations,
        # real env steps (what an environment would have served), all seeds together
        "env_steps_total": total_ppo + total_swarm,
        "env_steps_ppo_total": total_ppo,
        "env_steps_swarm_total": total_swarm,
        "env_steps_per_seed": [int(x) for x in shared["env_steps"][-1]],
        # what was computed: the swarm's episodes run in whole chunks (evaluation.py)
        "env_steps_simulated_total": total_simulated,
        "compile_time_s": round(compile_time, 3),
        "train_time_s": round(train_time, 3),
        "env_steps_per_s": round((total_ppo + total_swarm) / train_time, 1),  # real ones
        "env_steps_simulated_per_s": round(total_simulated / train_time, 1),
        "wall_time_s": None,
        "traces": len(trainer.traces),
        "segments_per_chunk": trainer.segments_per_chunk,
        "jax_version": jax.__version__,
        "device": str(jax.devices()[0].platform),
        "devices": len(jax.devices()),  # the seed axis is sharded over those that divide the rows
        "processes": jax.process_count(),
    }
    if sweep_lib.swept(cfg):
        summary["sweep"] = sweep_lib.summarize(cfg, final_returns)
    if "swarm_gain" in metrics and total_swarm:
        on_phase = np.isfinite(metrics["swarm_gain"])  # [iterations, seeds]: the phases that ran
        gains = metrics["swarm_gain"][on_phase]
        summary["swarm_phases"] = int(round(on_phase.sum(axis=0).mean()))  # per seed (swarm.skip_above skips some)
        summary["swarm_phases_per_seed"] = on_phase.sum(axis=0).tolist()
        summary["swarm_gain_mean"] = float(gains.mean())  # in return units, per phase, across seeds
        summary["swarm_phases_that_improved"] = float((gains > 0).mean())
        summary["swarm_accepted_fraction"] = float(metrics["swarm_accepted"][on_phase].mean())
        verified = metrics["swarm_verified_gain"][on_phase]
        if np.isfinite(verified).all():  # swarm.accept=verified: how much of the phases' gain survived
            summary["swarm_verified_gain_mean"] = float(verified.mean())
    return summary


def _parse(argv: list[str]):
    """(cfg, run_dir, resume) from the command line; ConfigError (one line) on bad input."""
    resume = [a.split("=", 1)[1] for a in argv if a.startswith("resume=")]
    if not resume:  # run() resolves, checks and claims the run directory, before compiling
        return config_lib.load(argv), None, False
    if len(resume) > 1 or not resume[0]:
        raise config_lib.ConfigError("resume= takes one run directory, e.g. resume=runs/my-run")
    others = [a for a in argv if not a.startswith("resume=")]
    overrides = config_lib.load(others)  # unknown keys and bad values fail as for a new run
    changing = [a.split("=", 1)[0] for a in others
                if a.split("=", 1)[0].split(".")[0] not in checkpoint_lib.RESUMABLE_KEYS]
    if changing:
        raise config_lib.ConfigError(
            f"resume= continues a run with its saved config; {', '.join(changing)} cannot be changed "
            f"(only {', '.join(checkpoint_lib.RESUMABLE_KEYS)} can)")
    run_dir = Path(resume[0])
    if overrides.distributed.process_id != 0:  # process 0 takes the run over; the others read its config
        saved = run_dir_lib.load_config(run_dir)
    else:
        saved = run_dir_lib.reclaim(run_dir)
    cfg = OmegaConf.merge(saved, OmegaConf.from_dotlist(others))
    OmegaConf.set_readonly(cfg, True)
    return cfg, run_dir, True


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if any(a in ("-h", "--help") for a in argv):
        print(__doc__.strip() + "\n\nKeys (defaults):\n" + config_lib.describe()
              + f"\n\nCompiled programs are kept in {compile_cache.default_dir()} (compile_cache=PATH, or false)")
        return 0
    try:
        cfg, run_dir, resume = _parse(argv)
        # JAX has not started yet (nothing above touches a device): the devices and threads for these rows
        one_process = cfg.distributed.coordinator is None and cfg.distributed.num_processes == 1
        host_devices.split_cpu(len(sweep_lib.row_seeds(cfg)) if one_process else None)
        compile_cache.enable(cfg.compile_cache)
        summary = run(cfg, run_dir, resume=resume)
    except config_lib.ConfigError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    except checkpoint_lib.CheckpointError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    except Interrupted as err:
        print(f"interrupted: {err}; {err.run_dir} is marked incomplete. Resume with:\n"
              f"  {run_dir_lib.resume_command(err.run_dir)}", file=sys.stderr)
        return 130
    except NonFinite as err:
        print(f"error: {err}", file=sys.stderr)
        return 1
    if "process_id" in summary:  # not process 0, which writes the run directory and prints the result
        print(f"process {summary['process_id']} of {cfg.distributed.num_processes}: done", file=sys.stderr)
        return 0
    if "sweep" in summary:  # one line per setting
        for setting in summary["sweep"]["settings"]:
            lo, hi = setting["final_return_iqm_ci95"]
            print(", ".join(f"{k}={setting[k]:g}" for k in summary["sweep"]["keys"]) +
                  f": final return IQM {setting['final_return_iqm']:.1f} [{lo:.1f}, {hi:.1f}] over {cfg.num_seeds} seed(s)")
        returns = f"{len(summary['sweep']['settings'])} settings x {cfg.num_seeds} seed(s)"
    else:
        returns = ", ".join(f"{r:.1f}" for r in summary["final_return"])
    print(f"{cfg.algo} on {cfg.env}: final return {returns} | {summary['env_steps_total']:,} env steps | "
          f"compile {summary['compile_time_s']:.1f} s, train {summary['train_time_s']:.1f} s | {summary['run_dir']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
