"""DDPG's exploration on CartPole, tuned on seeds apart from the evaluation seeds.

    python experiments/lab/tune_ddpg_cartpole.py

Seeds 100-107 (the benchmarks evaluate seeds 0-7), PPO's cartpole budget
(150k env steps), `ddpg.*` defaults otherwise. For each setting: the final
deterministic return (mean and min over the 4 seeds), and the share of the
buffer's actions (the last 100k transitions) with |a| > 0.9, where Gaussian
noise of 0.1 can no longer flip the sign that picks CartPole's action.
Rule, fixed before the run: the highest mean final return wins. Saves
experiments/results/tune_ddpg_cartpole.md; `configs/cartpole.yaml` takes the
chosen setting.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # experiments/: common.py, bench_ppo.py
from common import RESULTS, stamp, write_md  # noqa: E402

import time

from ahpso_jax import host_devices

host_devices.split_cpu()

import jax  # noqa: E402
import numpy as np  # noqa: E402

from ahpso_jax import config, training  # noqa: E402
from ahpso_jax.train import compiler_options  # noqa: E402

PENDULUM = ["ddpg.actor_lr=3e-3", "ddpg.critic_lr=3e-3", "ddpg.tau=0.02"]  # the schema's defaults
SETTINGS = {  # each overrides configs/cartpole.yaml's ddpg keys back to the pendulum's, then changes one thing
    "noise 0.1 (the pendulum's settings)": PENDULUM + ["ddpg.noise=0.1", "ddpg.random_action_prob=0"],
    "noise 0.3": PENDULUM + ["ddpg.noise=0.3", "ddpg.random_action_prob=0"],
    "noise 0.6": PENDULUM + ["ddpg.noise=0.6", "ddpg.random_action_prob=0"],
    "noise 0.1, epsilon 0.1": PENDULUM + ["ddpg.noise=0.1", "ddpg.random_action_prob=0.1"],
    "noise 0.1, epsilon 0.2": PENDULUM + ["ddpg.noise=0.1", "ddpg.random_action_prob=0.2"],
    "noise 0.1, lr 1e-3": ["ddpg.actor_lr=1e-3", "ddpg.critic_lr=1e-3", "ddpg.tau=0.02", "ddpg.noise=0.1",
                           "ddpg.random_action_prob=0"],
    "noise 0.1, epsilon 0.1, lr 1e-3, tau 0.005": ["ddpg.actor_lr=1e-3", "ddpg.critic_lr=1e-3", "ddpg.tau=0.005",
                                                   "ddpg.noise=0.1", "ddpg.random_action_prob=0.1"],
    "CleanRL's lr 3e-4, tau 0.005, epsilon 0.1": ["ddpg.actor_lr=3e-4", "ddpg.critic_lr=3e-4", "ddpg.tau=0.005",
                                                  "ddpg.noise=0.1", "ddpg.random_action_prob=0.1"],
}
SEEDS = 8  # seeds 100..107


def main():
    s = stamp()  # the code as it is when the run starts
    lines = [f"# DDPG on cartpole: exploration settings, seeds 100-{99 + SEEDS}, 150k env steps each", "",
             f"| setting | final return, mean (min) of {SEEDS} | stored actions with abs(a) > 0.9 | train s ({SEEDS} seeds) |",
             "|---|---|---|---|"]
    means = {}
    for name, overrides in SETTINGS.items():
        cfg = config.load(["env=cartpole", "algo=ddpg", "seed=100", f"num_seeds={SEEDS}", "total_timesteps=150000",
                           "progress=false"] + overrides)
        trainer = training.make_train(cfg)
        keys = training.seed_keys(cfg)
        compiled = jax.jit(trainer.train).lower(keys).compile(compiler_options())
        t0 = time.perf_counter()
        state, _, final = jax.block_until_ready(compiled(keys))
        seconds = time.perf_counter() - t0
        returns = np.asarray(final).mean(axis=1)
        saturated = float((np.abs(np.asarray(state.buffer.action)) > 0.9).mean())
        means[name] = returns.mean()
        lines.append(f"| {name} | {returns.mean():.0f} ({returns.min():.0f}) | {saturated:.0%} | {seconds:.1f} |")
        print(lines[-1], flush=True)
    lines += ["", f"Rule: the highest mean final return over the tuning seeds. Chosen: {max(means, key=means.get)}."]
    md = "\n".join(lines) + "\n"
    write_md(RESULTS / "tune_ddpg_cartpole.md", md, s)


if __name__ == "__main__":
    main()
