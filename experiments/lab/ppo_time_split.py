"""Where PPO's time goes on PureJaxRL's work (`preset=purejaxrl_cartpole`, 1 and 8 seeds): the
minibatch updates against everything else (rollout, GAE, bookkeeping), and the update's FLOP rate.

    python experiments/lab/ppo_time_split.py            # ~2 minutes on 2 cores

The same config runs with 2, 4 and 8 update epochs, 100 iterations each (51,200 env steps a seed).
Each program is compiled once, then the programs of a seed count run in turns, 30 times each (10 at
8 seeds); the fastest run of each counts (this machine's runs move by up to ~1.5x, and a short run
is less often disturbed). The slope over epochs is the cost of one epoch; the intercept is the rest
of an iteration. The update's FLOPs are counted from the layer sizes (forward 2mkn per dense layer,
backward twice that, less the input gradient of the first layer, which autodiff does not compute).
Each seed count runs in its own child process, with the CPU set up as the CLI sets it for that many
seeds (`host_devices.split_cpu(rows)`): 1 seed on one device with a one-thread XLA pool, 8 seeds
sharded over one device per core.

Prints a table and saves experiments/results/ppo_time_split.{json,md}.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # experiments/: common.py, bench_ppo.py
from common import RESULTS, stamp, write_json, write_md  # noqa: E402

import json
import platform
import subprocess
import time

import jax
import numpy as np

from ahpso_jax import config, host_devices, training

ITERATIONS = 100
REPEATS = {1: 30, 8: 10}
EPOCHS = (2, 4, 8)


def update_flops(cfg, obs_size: int, out_size: int) -> float:
    """FLOPs of one iteration's minibatch updates (actor and critic, forward and backward)."""
    p = cfg.ppo
    rows = p.num_envs * p.num_steps // p.num_minibatches

    def tower(hidden, out):
        sizes = [obs_size, *hidden, out]
        layers = list(zip(sizes[:-1], sizes[1:]))
        forward = sum(2 * rows * k * n for k, n in layers)
        weight_grads = forward
        input_grads = sum(2 * rows * k * n for k, n in layers[1:])
        return forward + weight_grads + input_grads

    per_step = tower(cfg.network.actor_hidden, out_size) + tower(cfg.network.critic_hidden, 1)
    return per_step * p.num_minibatches * p.update_epochs


def split(num_seeds: int) -> dict:
    """Per-iteration times of the three epoch counts at `num_seeds`, and the fit."""
    programs = []
    for epochs in EPOCHS:
        cfg = config.load(["env=cartpole", "algo=ppo", "preset=purejaxrl_cartpole", "progress=false",
                           f"num_seeds={num_seeds}", f"ppo.update_epochs={epochs}",
                           f"total_timesteps={ITERATIONS * 512}"])
        trainer = training.make_train(cfg)
        assert trainer.num_iterations == ITERATIONS and trainer.steps_per_iteration == 512
        keys = training.seed_keys(cfg)
        compiled = jax.jit(trainer.train).lower(keys).compile(training.compiler_options())
        jax.block_until_ready(compiled(keys))
        programs.append((epochs, cfg, compiled, keys, trainer.env))
    times = {epochs: [] for epochs in EPOCHS}
    for _ in range(REPEATS[num_seeds]):
        for epochs, _, compiled, keys, _ in programs:
            t0 = time.perf_counter()
            jax.block_until_ready(compiled(keys))
            times[epochs].append(time.perf_counter() - t0)
    fastest = {e: 1e3 * min(ts) / ITERATIONS for e, ts in times.items()}
    slope, intercept = np.polyfit(list(EPOCHS), [fastest[e] for e in EPOCHS], 1)
    cfg4, env = next((cfg, env) for e, cfg, _, _, env in programs if e == 4)
    flops = num_seeds * update_flops(cfg4, env.obs_size, env.num_actions)
    return {"seeds": num_seeds, "repeats": REPEATS[num_seeds], "ms_per_iteration_fastest": fastest,
            "ms_per_iteration_median": {e: 1e3 * float(np.median(ts)) / ITERATIONS for e, ts in times.items()},
            "ms_per_epoch": slope, "ms_rest_of_iteration": intercept,
            "update_share_at_4_epochs": 4 * slope / fastest[4],
            "update_mflops_per_iteration": flops / 1e6, "update_gflops_per_s": flops / (4 * slope * 1e-3) / 1e9,
            "minibatch_step_us": 1e3 * slope / cfg4.ppo.num_minibatches}


def split_in_child(num_seeds: int) -> dict:
    """`split(num_seeds)` in a child process set up as the CLI would be for `num_seeds` rows."""
    out = subprocess.run([sys.executable, __file__, "--split", str(num_seeds)], check=True, capture_output=True,
                         text=True, timeout=1800)
    result = json.loads(out.stdout.strip().splitlines()[-1])
    for k in ("ms_per_iteration_fastest", "ms_per_iteration_median"):  # JSON made the epoch counts strings
        result[k] = {int(e): v for e, v in result[k].items()}
    return result


def main() -> None:
    s = stamp()  # the code as it is when the run starts
    if len(sys.argv) == 3 and sys.argv[1] == "--split":  # the child: set up the CPU, then measure
        host_devices.split_cpu(int(sys.argv[2]))
        print(json.dumps(split(int(sys.argv[2])), default=float))
        return
    out = {"device": f"{jax.devices()[0].device_kind} ({jax.default_backend()}), {platform.processor() or platform.machine()}",
           "jax": jax.__version__, "iterations": ITERATIONS, "splits": [split_in_child(n) for n in sorted(REPEATS)]}
    one, eight = out["splits"]
    write_json(RESULTS / "ppo_time_split.json", out, s)
    lines = [f"# Where PPO's time goes: PureJaxRL's work ({out['device']}, jax {out['jax']})", "",
             f"{ITERATIONS} iterations of 512 env steps a seed; the fastest of the interleaved runs (median in "
             "brackets); 1 seed on one device with a one-thread XLA pool, 8 seeds sharded over one device per core, "
             "as the CLI runs them.", "",
             "| update epochs | ms per iteration, 1 seed | ms per iteration, 8 seeds | 8 seeds / 1 seed |",
             "|---|---|---|---|"]
    for e in EPOCHS:
        a, b = one["ms_per_iteration_fastest"][e], eight["ms_per_iteration_fastest"][e]
        lines.append(f"| {e} | {a:.2f} ({one['ms_per_iteration_median'][e]:.2f}) | "
                     f"{b:.2f} ({eight['ms_per_iteration_median'][e]:.2f}) | {b / a:.2f}x |")
    lines.append("")
    for r in out["splits"]:
        lines += [f"- {r['seeds']} seed(s): one epoch (4 minibatch steps of 128 samples a seed) {r['ms_per_epoch']:.2f} ms; "
                  f"the rest of an iteration (rollout of 4 x 128 steps, values, GAE, shuffles, metrics) "
                  f"{r['ms_rest_of_iteration']:.2f} ms; at 4 epochs the updates are "
                  f"{100 * r['update_share_at_4_epochs']:.0f}% of an iteration, "
                  f"{r['update_mflops_per_iteration']:.0f} MFLOP at {r['update_gflops_per_s']:.0f} GFLOP/s"]
    lines += [f"- 8 seeds / 1 seed: updates {eight['ms_per_epoch'] / one['ms_per_epoch']:.2f}x, the rest "
              f"{eight['ms_rest_of_iteration'] / one['ms_rest_of_iteration']:.2f}x", ""]
    md = "\n".join(lines)
    write_md(RESULTS / "ppo_time_split.md", md, s)


if __name__ == "__main__":
    main()
