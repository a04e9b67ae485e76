"""How the trainer scales with the number of seeds, and what a vmapped sweep costs.

    cd experiments && python bench_scaling.py            # the whole table (see results/bench_scaling.md for its time)
    cd experiments && python bench_scaling.py --quick    # 1 and 8 seeds only

For `ppo` and `ahpso_ppo` on `cartpole` and `inverted_pendulum` (each env's
default config and budget, configs/<env>.yaml), with 1, 8, 64 and 256 seeds, on
one device and sharded over all host devices (one per core, as the CLI runs),
one compiled program per run (`training.make_train(cfg).train`, the run as one
call), each in a fresh process (`RUNS` says which counts run where, and the one
budget cut):

- real env steps per second of training (PPO's and the swarm's, all seeds);
- time to threshold: the training seconds (after compile) until the mean
  training return across seeds first reaches 475 (cartpole) / 450
  (inverted_pendulum), from the progress reports;
- peak resident memory of the run's process (`ru_maxrss`).

Then the sweep: a 3 x 3 grid (`sweep.ppo.lr`, `sweep.ppo.ent_coef`) x 8 seeds
against 72 plain seeds, PPO on cartpole, all cores: both one program, timed
the same way.

Saves experiments/results/bench_scaling.{csv,md,png}.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

from ahpso_jax import host_devices
from ahpso_jax.training import compiler_options

import jax
import numpy as np

from ahpso_jax import config, training
from ahpso_jax.host_devices import FLAG
from ahpso_jax.run.run_dir import forward_fill
from common import RESULTS, png_metadata, stamp, write_csv, write_md

THRESHOLDS = {"cartpole": 475, "inverted_pendulum": 450}
SEEDS = (1, 8, 64, 256)
# (env, algo) -> (extra overrides, largest seed count on one device, largest on all cores). AHPSO-PPO
# on the pendulum runs half its default budget (its 8-seed mean reaches 450 at ~27% of it) and
# stops at 64 seeds: 8 seeds took 99 s of training, so 256 would take ~30 min.
RUNS = {
    ("cartpole", "ppo"): ([], 64, 256),
    ("cartpole", "ahpso_ppo"): ([], 64, 256),
    ("inverted_pendulum", "ppo"): ([], 8, 256),
    ("inverted_pendulum", "ahpso_ppo"): (["total_timesteps=150000"], 8, 64),
}
SWEEP = ["sweep.ppo.lr=[3e-4,1e-3,3e-3]", "sweep.ppo.ent_coef=[0.0,0.01,0.03]"]


def timed_run(overrides: list[str], one_device: bool) -> dict:
    """`measure` in a fresh process (its own peak memory; one host device, or one per core)."""
    env = dict(os.environ)
    if one_device:
        env["XLA_FLAGS"] = f"{env.get('XLA_FLAGS', '')} {FLAG}=1".strip()
    out = subprocess.run([sys.executable, __file__, "--measure", json.dumps(overrides)], env=env, check=True,
                         capture_output=True, text=True, timeout=3600)
    return json.loads(out.stdout.strip().splitlines()[-1])


def measure(overrides: list[str]) -> dict:
    """Compile and run one program; seconds, real env steps and the time the threshold was first reached."""
    cfg = config.load(overrides + ["progress=false"])
    reports = {}

    def progress(segment, *_):
        reports[int(segment)] = time.perf_counter()

    trainer = training.make_train(cfg, progress=progress)
    keys = training.seed_keys(cfg)
    t0 = time.perf_counter()
    compiled = jax.jit(trainer.train).lower(keys).compile(compiler_options())
    compile_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    _, metrics, final = jax.block_until_ready(compiled(keys))
    train_s = time.perf_counter() - t0
    metrics = jax.device_get(metrics)
    rows = trainer.num_rows
    swarm = np.asarray(metrics.get("env_steps_swarm_phase", np.zeros((trainer.num_iterations, rows))), np.int64)
    real_steps = trainer.num_iterations * trainer.steps_per_iteration * rows + int(swarm.sum())
    # time to threshold: the first iteration whose mean training return across seeds reaches it,
    # timed at the end of its segment (the progress report)
    mean = np.nanmean(forward_fill(np.asarray(metrics["return_mean"])), axis=1)
    hits = np.flatnonzero(mean >= THRESHOLDS[cfg.env])
    to_threshold = None
    if len(hits):
        segment = int(hits[0]) // (trainer.num_iterations // trainer.num_segments)
        later = [k for k in sorted(reports) if k >= segment]
        to_threshold = reports[later[0]] - t0 if later else train_s
    return {"env": cfg.env, "algo": cfg.algo, "seeds": cfg.num_seeds, "rows": rows,
            "devices": len(keys.sharding.device_set),
            "compile_s": round(compile_s, 2), "train_s": round(train_s, 2),
            "env_steps_per_s": round(real_steps / train_s), "s_to_threshold":
            None if to_threshold is None else round(to_threshold, 2),
            "final_return_mean": round(float(np.asarray(final).mean()), 1),
            "peak_rss_gib": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20, 2)}


def plot(rows: list[dict], path: Path, st: dict) -> None:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(11, 4), dpi=100)
    ax_rate, ax_time = fig.subplots(1, 2)
    for (env, algo, devices) in sorted({(r["env"], r["algo"], r["devices"]) for r in rows if r["rows"] == r["seeds"]}):
        line = sorted((r for r in rows if (r["env"], r["algo"], r["devices"]) == (env, algo, devices)
                       and r["rows"] == r["seeds"]), key=lambda r: r["seeds"])
        label = f"{algo}, {env}, {devices} device(s)"
        style = "-" if devices > 1 else "--"
        x = [r["seeds"] for r in line]
        ax_rate.plot(x, [r["env_steps_per_s"] for r in line], style, marker="o", label=label)
        ax_time.plot(x, [np.nan if r["s_to_threshold"] is None else r["s_to_threshold"] for r in line], style,
                     marker="o", label=label)
    for ax, ylabel in ((ax_rate, "real env steps / s (all seeds)"), (ax_time, "training s to threshold (mean of seeds)")):
        ax.set_xscale("log", base=2)
        ax.set_yscale("log")
        ax.set_xlabel("seeds (one program)")
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3, which="both")
    ax_rate.legend(fontsize=7)
    fig.suptitle("Scaling with seeds on this machine (cartpole 475, inverted_pendulum 450)")
    fig.tight_layout()
    fig.savefig(path, metadata=png_metadata(st))


def main() -> None:
    host_devices.split_cpu()  # one host device per core, before JAX starts
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="1 and 8 seeds only")
    ap.add_argument("--envs", default="cartpole,inverted_pendulum")
    ap.add_argument("--algos", default="ppo,ahpso_ppo")
    ap.add_argument("--measure", help=argparse.SUPPRESS)  # one run, in this process (what timed_run calls)
    args = ap.parse_args()
    if args.measure:
        print(json.dumps(measure(json.loads(args.measure))))
        return
    st = stamp()  # the code as it is when the run starts
    rows = []
    t_all = time.perf_counter()
    for env in args.envs.split(","):
        for algo in args.algos.split(","):
            extra, most_one_device, most_all = RUNS[(env, algo)]
            for n in SEEDS[:2] if args.quick else SEEDS:
                for one_device in (True, False):
                    if (n == 1 and not one_device) or n > (most_one_device if one_device else most_all):
                        continue  # one seed runs on one device either way
                    rows.append(timed_run([f"env={env}", f"algo={algo}", f"num_seeds={n}", *extra], one_device))
                    print(rows[-1], flush=True)
    # the sweep: 3 x 3 settings x 8 seeds against 72 seeds, the same program size
    sweep_rows = [timed_run(["env=cartpole", "algo=ppo", "num_seeds=72"], False),
                  timed_run(["env=cartpole", "algo=ppo", "num_seeds=8", *SWEEP], False)]
    for r in sweep_rows:
        print(r, flush=True)
    total_s = time.perf_counter() - t_all

    all_rows = rows + sweep_rows
    write_csv(RESULTS / "bench_scaling.csv", list(all_rows[0]), (r.values() for r in all_rows), st)
    plot(rows, RESULTS / "bench_scaling.png", st)
    fmt = lambda x: "not reached" if x is None else f"{x:.2f}"  # noqa: E731
    one = {(r["env"], r["algo"]): r for r in rows if r["seeds"] == 1}
    lines = [f"# Scaling with seeds ({len(jax.devices())} host devices; {total_s / 60:.0f} min for the whole script)", "",
             "Each env's default config and budget; one compiled program per run; times are training seconds "
             "after compile. x 1 seed: this run's train time over the same env and algo's one-seed time.", "",
             "| env | algo | seeds | devices | compile s | train s | x 1 seed | real env steps/s | s to threshold |"
             " x 1 seed's | final return (mean) | peak RSS GiB |", "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        base = one[(r["env"], r["algo"])]
        ratio = (f"{r['s_to_threshold'] / base['s_to_threshold']:.1f}" if r["s_to_threshold"] and base["s_to_threshold"]
                 else "")
        lines.append(f"| {r['env']} | {r['algo']} | {r['seeds']} | {r['devices']} | {r['compile_s']:.1f} | "
                     f"{r['train_s']:.2f} | {r['train_s'] / base['train_s']:.1f} | {r['env_steps_per_s']:,} | "
                     f"{fmt(r['s_to_threshold'])} | {ratio} | {r['final_return_mean']:.0f} | {r['peak_rss_gib']} |")
    plain, swept = sweep_rows
    lines += ["", "## A 3 x 3 sweep x 8 seeds against 72 seeds (ppo, cartpole, all cores)", "",
              f"`{' '.join(SWEEP)} num_seeds=8`: one compile, 72 rows.", "",
              "| run | compile s | train s | / 72 seeds |", "|---|---|---|---|",
              f"| 72 seeds | {plain['compile_s']:.1f} | {plain['train_s']:.2f} | 1.00 |",
              f"| 3 x 3 sweep x 8 seeds | {swept['compile_s']:.1f} | {swept['train_s']:.2f} | "
              f"{swept['train_s'] / plain['train_s']:.2f} |"]
    md = "\n".join(lines) + "\n"
    write_md(RESULTS / "bench_scaling.md", md, st)


if __name__ == "__main__":
    main()
