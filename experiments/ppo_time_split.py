"""Where PPO's time goes on PureJaxRL's work (`preset=purejaxrl_cartpole`, one seed): the minibatch
updates against everything else (rollout, GAE, bookkeeping), and the update's FLOP rate.

    python experiments/ppo_time_split.py            # ~1 minute on 2 cores

The same config runs with 2, 4 and 8 update epochs, 100 iterations each (51,200 env steps). Each
program is compiled once, then the programs run in turns, 30 times each; the fastest run of each
counts (this machine's runs move by up to ~1.5x, and a short run is less often disturbed). The
slope over epochs is the cost of one epoch; the intercept is the rest of an iteration. The update's
FLOPs are counted from the layer sizes (forward 2mkn per dense layer, backward twice that, less the
input gradient of the first layer, which autodiff does not compute).

Prints a table and saves experiments/results/ppo_time_split.{json,md}.
"""

from __future__ import annotations

import json
import platform
import time
from pathlib import Path

import jax
import numpy as np

from ahpso_jax import config, host_devices, training

RESULTS = Path(__file__).parent / "results"
ITERATIONS = 100
REPEATS = 30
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


def main() -> None:
    host_devices.split_cpu()
    programs = []
    for epochs in EPOCHS:
        cfg = config.load(["env=cartpole", "algo=ppo", "preset=purejaxrl_cartpole", "progress=false",
                           f"ppo.update_epochs={epochs}",
                           f"total_timesteps={ITERATIONS * 512}"])
        trainer = training.make_train(cfg)
        assert trainer.num_iterations == ITERATIONS and trainer.steps_per_iteration == 512
        keys = training.seed_keys(cfg)
        compiled = jax.jit(trainer.train).lower(keys).compile(training.compiler_options())
        jax.block_until_ready(compiled(keys))
        programs.append((epochs, cfg, compiled, keys))
    times = {epochs: [] for epochs in EPOCHS}
    for _ in range(REPEATS):
        for epochs, _, compiled, keys in programs:
            t0 = time.perf_counter()
            jax.block_until_ready(compiled(keys))
            times[epochs].append(time.perf_counter() - t0)
    per_iteration_ms = {e: 1e3 * min(ts) / ITERATIONS for e, ts in times.items()}
    slope, intercept = np.polyfit(list(EPOCHS), [per_iteration_ms[e] for e in EPOCHS], 1)
    cfg4 = next(cfg for e, cfg, _, _ in programs if e == 4)
    flops = update_flops(cfg4, 4, 2)
    update_ms = 4 * slope
    out = {"device": f"{jax.devices()[0].device_kind} ({jax.default_backend()}), {platform.processor() or platform.machine()}",
           "jax": jax.__version__, "iterations": ITERATIONS, "repeats": REPEATS,
           "ms_per_iteration_fastest": per_iteration_ms,
           "ms_per_iteration_median": {e: 1e3 * float(np.median(ts)) / ITERATIONS for e, ts in times.items()},
           "ms_per_epoch": slope, "ms_rest_of_iteration": intercept,
           "update_share_at_4_epochs": update_ms / per_iteration_ms[4],
           "update_mflops_per_iteration": flops / 1e6, "update_gflops_per_s": flops / (update_ms * 1e-3) / 1e9,
           "minibatch_step_us": 1e3 * slope / cfg4.ppo.num_minibatches}
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "ppo_time_split.json").write_text(json.dumps(out, indent=2) + "\n")
    md = "\n".join([
        f"# Where PPO's time goes: PureJaxRL's work, 1 seed ({out['device']}, jax {out['jax']})", "",
        f"{ITERATIONS} iterations of 512 env steps; fastest of {REPEATS} interleaved runs (median in brackets).", "",
        "| update epochs | ms per iteration |", "|---|---|",
        *[f"| {e} | {per_iteration_ms[e]:.2f} ({out['ms_per_iteration_median'][e]:.2f}) |" for e in EPOCHS], "",
        f"- one epoch (4 minibatch steps of 128 samples): {slope:.2f} ms, i.e. {out['minibatch_step_us']:.0f} us "
        "a minibatch step",
        f"- the rest of an iteration (rollout of 4 x 128 steps, values, GAE, shuffles, metrics): {intercept:.2f} ms",
        f"- at PureJaxRL's 4 epochs the updates are {100 * out['update_share_at_4_epochs']:.0f}% of an iteration: "
        f"{out['update_mflops_per_iteration']:.0f} MFLOP at {out['update_gflops_per_s']:.0f} GFLOP/s", ""])
    (RESULTS / "ppo_time_split.md").write_text(md)
    print(md)


if __name__ == "__main__":
    main()
