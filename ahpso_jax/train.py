"""`python -m ahpso_jax.train key=value ...`: config -> one compiled program -> run directory.

Exit status 0 on success, 2 on bad input (one line on stderr naming the key
and what is valid), 1 if training itself fails.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from ahpso_jax import host_devices

host_devices.split_cpu()  # before JAX creates its CPU backend: one device per core for sharded seeds

import jax  # noqa: E402
import numpy as np

from ahpso_jax import config as config_lib
from ahpso_jax import run_dir as run_dir_lib
from ahpso_jax.progress import Progress
from ahpso_jax.training import compiler_options, make_train, seed_keys


def run(cfg, run_dir: Path | None = None) -> dict:
    """Train as `cfg` says, write the run directory, return the summary dict."""
    run_dir = Path(run_dir or cfg.run_dir or run_dir_lib.default_run_dir(cfg))
    run_dir_lib.check_target(run_dir)
    t_start = time.perf_counter()

    progress = Progress(enabled=cfg.progress)
    trainer = make_train(cfg, progress=progress)
    keys = seed_keys(cfg)

    t0 = time.perf_counter()
    compiled = jax.jit(trainer.train).lower(keys).compile(compiler_options())
    compile_time = time.perf_counter() - t0

    progress.begin(trainer.num_segments, unit="cycle" if cfg.algo == "ahpso_ppo" else "it")
    t0 = time.perf_counter()
    try:
        state, metrics, final_returns = jax.block_until_ready(compiled(keys))
    finally:
        progress.end()  # stops the watchdog thread too
    train_time = time.perf_counter() - t0

    metrics = jax.tree.map(np.asarray, metrics)
    final_returns = np.asarray(final_returns)
    seeds = list(range(cfg.seed, cfg.seed + cfg.num_seeds))
    n = trainer.num_iterations
    steps_ppo = np.broadcast_to((np.arange(n)[:, None] + 1) * trainer.steps_per_iteration, (n, cfg.num_seeds))
    no_swarm = np.zeros((n, cfg.num_seeds), np.int64)
    # the swarm's steps differ by seed: episodes end when they end
    steps_swarm = np.cumsum(metrics.pop("env_steps_swarm_phase", no_swarm), axis=0, dtype=np.int64)
    simulated_swarm = np.cumsum(metrics.pop("env_steps_swarm_simulated_phase", no_swarm), axis=0, dtype=np.int64)
    per_segment = n // trainer.num_segments
    segment_times = progress.wall_times()
    wall = np.interp((np.arange(n) + 1) / per_segment - 1, np.arange(-1, trainer.num_segments),
                     np.concatenate([[0.0], segment_times]))  # linear within a segment
    shared = {"env_steps": steps_ppo + steps_swarm, "env_steps_ppo": steps_ppo, "env_steps_swarm": steps_swarm,
              "env_steps_swarm_simulated": simulated_swarm, "wall_time_s": wall}
    total_ppo, total_swarm = int(steps_ppo[-1].sum()), int(steps_swarm[-1].sum())
    total_simulated = total_ppo + int(simulated_swarm[-1].sum())
    summary = {
        "env": cfg.env,
        "algo": cfg.algo,
        "num_seeds": cfg.num_seeds,
        "seeds": seeds,
        "final_return": [float(r) for r in final_returns.mean(axis=1)],
        "final_return_mean": float(final_returns.mean()),
        "eval_episodes": cfg.eval_episodes,
        "iterations": n,
        # real env steps (what an environment would have served), all seeds together
        "env_steps_total": total_ppo + total_swarm,
        "env_steps_ppo_total": total_ppo,
        "env_steps_swarm_total": total_swarm,
        "env_steps_per_seed": [int(x) for x in (steps_ppo + steps_swarm)[-1]],
        # what was computed: the swarm's episodes run in whole chunks (evaluation.py)
        "env_steps_simulated_total": total_simulated,
        "compile_time_s": round(compile_time, 3),
        "train_time_s": round(train_time, 3),
        "env_steps_per_s": round((total_ppo + total_swarm) / train_time, 1),  # real ones
        "env_steps_simulated_per_s": round(total_simulated / train_time, 1),
        "wall_time_s": None,
        "traces": len(trainer.traces),
        "jax_version": jax.__version__,
        "device": str(jax.devices()[0].platform),
    }
    if "swarm_gain" in metrics and total_swarm:
        gains = metrics["swarm_gain"][np.isfinite(metrics["swarm_gain"][:, 0])]
        summary["swarm_phases"] = int(gains.shape[0])
        summary["swarm_gain_mean"] = float(gains.mean())  # in return units, per phase, across seeds
        summary["swarm_phases_that_improved"] = float((gains > 0).mean())
        on_phase = np.isfinite(metrics["swarm_gain"])
        summary["swarm_accepted_fraction"] = float(metrics["swarm_accepted"][on_phase].mean())
        verified = metrics["swarm_verified_gain"][on_phase]
        if np.isfinite(verified).all():  # swarm.accept=verified: how much of the phases' gain survived
            summary["swarm_verified_gain_mean"] = float(verified.mean())
    with run_dir_lib.staged(run_dir) as staging:
        stage = staging.path
        run_dir_lib.write_config(stage / "config.yaml", cfg)
        run_dir_lib.write_metrics_csv(stage / "metrics.csv", metrics, seeds, shared)
        run_dir_lib.plot_learning_curve(stage / "learning_curve.png", metrics["return_mean"], shared,
                                        title=f"{cfg.algo} on {cfg.env}")
        run_dir_lib.save_params(stage / run_dir_lib.PARAMS_FILE, trainer.params_of(state))
        summary["wall_time_s"] = round(time.perf_counter() - t_start, 3)
        run_dir_lib.write_summary(stage / "summary.json", summary)
    summary["run_dir"] = str(staging.final)
    return summary


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if any(a in ("-h", "--help") for a in argv):
        print(__doc__.strip() + "\n\nKeys (defaults):\n" + config_lib.describe())
        return 0
    try:
        cfg = config_lib.load(argv)
        run_dir = Path(cfg.run_dir) if cfg.run_dir else run_dir_lib.default_run_dir(cfg)
        run_dir_lib.check_target(run_dir)
    except config_lib.ConfigError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    summary = run(cfg, run_dir)
    returns = ", ".join(f"{r:.1f}" for r in summary["final_return"])
    print(f"{cfg.algo} on {cfg.env}: final return {returns} | {summary['env_steps_total']:,} env steps | "
          f"compile {summary['compile_time_s']:.1f} s, train {summary['train_time_s']:.1f} s | {summary['run_dir']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
