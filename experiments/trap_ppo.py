"""Is the trap a trap for PPO at its best published setting? PPO on the tasks with a trap, each at
the published settings this trainer can run, 16 seeds.

    cd experiments && python trap_ppo.py                 # every setting, 16 seeds, ~20 min on 2 cores
    python trap_ppo.py --settings mcc_gymnax_blines --seeds 4
    python trap_ppo.py --quick --out DIR                 # tiny budgets, 2 seeds: a smoke run

A swarm that escapes a trap only pays where PPO's best setting does not escape it, so this is
measured first. Each setting is its source's values, as far as this trainer's keys reach; what
it cannot set is named in `SETTINGS` and in the table:

- `mcc_rejax`: gymnax MountainCarContinuous-v0 with its shipped config, Rejax's PPO setting
  (`ahpso_jax/configs/gymnax/MountainCarContinuous-v0.yaml` names the source and the differences);
- `mcc_gymnax_blines`: gymnax-blines' `agents/MountainCarContinuous-v0/ppo.yaml` (commit c765177):
  32 envs x 16 steps, 4 epochs of 4 minibatches, lr 5e-4 constant, gamma 0.99, GAE 0.95, clip
  0.2, entropy 0.01, value 0.5, global-norm clip 1.0, 2 x 64 relu towers, 1M steps;
- `deepsea<N>_gymnax_blines` (N = 8, 10, 12): gymnax DeepSea-bsuite of size N
  (`env_kwargs.size=N`) at gymnax-blines' `agents/DeepSea-bsuite/ppo.yaml` (commit 552c42e): 8 envs
  x 32 steps, 4 epochs of 4 minibatches, lr 5e-4 constant, entropy 0.01, gamma 0.99, global-norm
  clip 0.5, 2 x 64 relu towers; 1M steps (theirs: 150k at size 8). Solved: the training return
  holds 0.9 (the treasure, worth 0.99 after its right moves' cost, on more than 90% of episodes);
- `mc_sb3_zoo`: gymnax MountainCar-v0 (discrete) at RL Zoo's `hyperparams/ppo.yml` MountainCar-v0
  (DLR-RM/rl-baselines3-zoo, commit 00128b5): 16 envs x 16 steps, 4 epochs of minibatches of 64,
  gamma 0.99, GAE 0.98, no entropy bonus, observation normalisation, 1M steps, and SB3's PPO
  defaults for the rest (lr 3e-4 constant, clip 0.2, value 0.5, clip norm 0.5, 2 x 64 tanh towers).

RL Zoo's tuned MountainCarContinuous-v0 PPO is not run: its exploration is gSDE (state-dependent,
temporally correlated noise), which this trainer does not have, so a copy without it would be a
handicapped baseline, not RL Zoo's.

Per setting, over the seeds: how many *solve* (the training return holds the task's threshold
for 5 PPO iterations in a row: `stats.first_sustained`), the final deterministic evaluation
return and the best training return any iteration reached (IQM [95% bootstrap CI]), the real
env steps and the train seconds.

Writes experiments/results/<out>/: `table.md`, `per_seed.csv` (with the PPO iteration of each
seed's best training return) and `curves.csv.gz` (per seed, every iteration with a finished
episode or an evaluation), stamped (`common.py`).
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

from ahpso_jax import host_devices, stats
from ahpso_jax.run.run_dir import forward_fill
from common import RESULTS, stamp, stamp_lines, write_csv, write_md
from reproduce import fmt, train

# gym's reward_threshold; DeepSea: 0.9, the treasure (return 0.99, its right moves paid) on more than 90% of episodes
THRESHOLD = {"gymnax/MountainCarContinuous-v0": 90.0, "gymnax/MountainCar-v0": -110.0, "gymnax/DeepSea-bsuite": 0.9}
HOLD = 5  # PPO iterations in a row at or above the threshold: the task is solved
# name: (task, overrides, source, what this trainer cannot set)
SETTINGS = {
    "mcc_rejax": ("gymnax/MountainCarContinuous-v0", [], "Rejax (the shipped config)",
                  "see ahpso_jax/configs/gymnax/MountainCarContinuous-v0.yaml"),
    "mcc_gymnax_blines": (
        "gymnax/MountainCarContinuous-v0",
        ["total_timesteps=1000000", "ppo.num_envs=32", "ppo.num_steps=16", "ppo.update_epochs=4",
         "ppo.num_minibatches=4", "ppo.lr=5e-4", "ppo.anneal_lr=false", "ppo.max_grad_norm=1.0", "ppo.gamma=0.99",
         "ppo.gae_lambda=0.95", "ppo.clip_eps=0.2", "ppo.ent_coef=0.01", "ppo.vf_coef=0.5", "ppo.clip_value=true"],
        "gymnax-blines agents/MountainCarContinuous-v0/ppo.yaml",
        "no lr warm-up (theirs: 5% of the run); a learned log-std, not a state-dependent softplus scale; "
        "a tanh-squashed mean, not a linear one with the sample clipped; orthogonal init, not uniform(0.05) "
        "biases"),
    "mc_sb3_zoo": (
        "gymnax/MountainCar-v0",
        ["total_timesteps=1000000", "ppo.num_envs=16", "ppo.num_steps=16", "ppo.update_epochs=4",
         "ppo.num_minibatches=4", "ppo.lr=3e-4", "ppo.anneal_lr=false", "ppo.max_grad_norm=0.5", "ppo.gamma=0.99",
         "ppo.gae_lambda=0.98", "ppo.clip_eps=0.2", "ppo.ent_coef=0.0", "ppo.vf_coef=0.5", "ppo.clip_value=false",
         "ppo.normalize_obs=true",
         "network.actor_hidden=[64,64]", "network.critic_hidden=[64,64]", "network.activation=tanh"],
        "RL Zoo hyperparams/ppo.yml MountainCar-v0, SB3 PPO defaults",
        "no reward normalisation (VecNormalize's norm_reward)"),
}
# gymnax-blines agents/DeepSea-bsuite/ppo.yaml (commit 552c42e): 8 envs x 32 steps, 4 epochs of 4 minibatches,
# lr 5e-4 constant, gamma 0.99, GAE 0.95, clip 0.2, entropy 0.01, value 0.5, global-norm clip 0.5, 2 x 64 relu
# towers, 150k steps at gymnax's size 8 (which PPO here solves); run at larger sizes for 1M steps
DEEPSEA_BLINES = ["total_timesteps=1000000", "ppo.num_envs=8", "ppo.num_steps=32", "ppo.update_epochs=4",
                  "ppo.num_minibatches=4", "ppo.lr=5e-4", "ppo.anneal_lr=false", "ppo.max_grad_norm=0.5",
                  "ppo.gamma=0.99", "ppo.gae_lambda=0.95", "ppo.clip_eps=0.2", "ppo.ent_coef=0.01", "ppo.vf_coef=0.5",
                  "ppo.clip_value=true", "network.actor_hidden=[64,64]", "network.critic_hidden=[64,64]",
                  "network.activation=relu"]
for size in (8, 10, 12):
    SETTINGS[f"deepsea{size}_gymnax_blines"] = (
        "gymnax/DeepSea-bsuite", DEEPSEA_BLINES + [f"env_kwargs.size={size}"],
        f"gymnax-blines agents/DeepSea-bsuite/ppo.yaml, size {size}, 1M steps (theirs: size 8, 150k)",
        "no lr warm-up (theirs: 5% of the run); orthogonal init, not uniform(0.05) biases")
EVAL_EVERY = 50  # PPO iterations
QUICK = ["total_timesteps=4096", "ppo.num_envs=4", "ppo.num_steps=64", "ppo.num_minibatches=2", "eval_episodes=2", "eval_every=4",
         "max_episode_steps=50"]


def numbers(task: str, summary: dict, curves: dict) -> dict:
    """Per seed: solved (0/1), the PPO iteration it first held the threshold from (NaN if never),
    the final evaluation return, the best training return, real env steps and train seconds."""
    filled = forward_fill(curves["return"])
    first = stats.first_sustained(filled, THRESHOLD[task], HOLD)
    best = np.nanmax(curves["return"], axis=0)
    return {"solved": (first >= 0).astype(float), "iteration_solved": np.where(first >= 0, first + 1, np.nan),
            "final_eval_return": np.array(summary["final_return"], float),
            "best_training_return": best,
            "iteration_of_best": np.nanargmax(np.nan_to_num(curves["return"], nan=-np.inf), axis=0) + 1.0,
            "env_steps": np.array(summary["env_steps_per_seed"], float),
            "train_s": np.full(filled.shape[1], summary["train_time_s"])}


def rows_of_curves(name: str, curves: dict, first_seed: int = 0) -> list[list]:
    """`curves.csv.gz` rows (name, seed, iteration, env_steps, return_mean, eval_return) of the
    iterations with a finished episode or an evaluation (most have neither: an episode lasts up
    to 999 steps); seeds numbered from `first_seed`."""
    return [[name, first_seed + seed, i + 1, f"{curves['env_steps'][i, seed]:.0f}"]
            + ["" if np.isnan(v) else f"{v:.6g}" for v in (curves["return"][i, seed], curves["eval"][i, seed])]
            for i, seed in zip(*np.nonzero(np.isfinite(curves["return"]) | np.isfinite(curves["eval"])))]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--settings", default=",".join(SETTINGS), help=f"comma-separated, of {', '.join(SETTINGS)}")
    parser.add_argument("--seeds", type=int, default=16)
    parser.add_argument("--quick", action="store_true", help="tiny budgets, 2 seeds (a smoke run)")
    parser.add_argument("--out", default="trap_ppo", help="folder under experiments/results/ (or a path)")
    args = parser.parse_args()
    names = args.settings.split(",")
    unknown = [n for n in names if n not in SETTINGS]
    if unknown:
        parser.error(f"--settings: unknown {', '.join(unknown)}; valid: {', '.join(SETTINGS)}")
    seeds = 2 if args.quick else args.seeds
    host_devices.split_cpu(seeds)
    out = RESULTS / args.out
    s = stamp()
    per_seed, rows, curve_rows = {}, [], []
    with tempfile.TemporaryDirectory() as work:
        for name in names:
            task, overrides, _, _ = SETTINGS[name]
            print(f"{name}: PPO on {task}", flush=True)
            summary, curves = train(task, ["algo=ppo"] + overrides + (QUICK if args.quick else []), seeds,
                                    [f"eval_every={EVAL_EVERY}"], Path(work) / name)
            per_seed[name] = numbers(task, summary, curves)
            rows += [[name, task, seed] + [f"{per_seed[name][k][seed]:.6g}" for k in per_seed[name]]
                     for seed in range(seeds)]
            curve_rows += rows_of_curves(name, curves)
    header = ["setting", "task", "seed"] + list(next(iter(per_seed.values())))
    write_csv(out / "per_seed.csv", header, rows, s)
    write_csv(out / "curves.csv.gz", ["setting", "seed", "iteration", "env_steps", "return_mean", "eval_return"],
              sorted(curve_rows, key=lambda r: (names.index(r[0]), r[1], r[2])), s)

    lines = [f"# PPO at its published settings on the tasks with a trap, {seeds} seeds (0-{seeds - 1}); IQM [95% CI]",
             "", f"Solved: the training return holds the task's threshold for {HOLD} PPO iterations in a row "
             "(MountainCarContinuous-v0 90, MountainCar-v0 -110: gym's reward thresholds; DeepSea-bsuite 0.9: the treasure "
             "on more than 90% of episodes).", "",
             "| setting | task | source | solved | final evaluation return | best training return | "
             "real env steps a seed | train s (all seeds) | not set here |", "|---|---|---|---|---|---|---|---|---|"]
    for name, num in per_seed.items():
        task, _, source, differences = SETTINGS[name]
        lines.append(f"| {name} | {task} | {source} | {int(num['solved'].sum())}/{seeds} | "
                     f"{fmt(stats.iqm_ci(num['final_eval_return']), 1)} | "
                     f"{fmt(stats.iqm_ci(num['best_training_return']), 1)} | {num['env_steps'][0]:,.0f} | "
                     f"{num['train_s'][0]:.0f} | {differences} |")
    write_md(out / "table.md", "\n".join(lines) + "\n", s)
    print(stamp_lines(s))


if __name__ == "__main__":
    main()
