"""PPO vs AHPSO-PPO side by side (the paper's Fig. 5 and 6, with the swarm's cost shown).

    python experiments/compare_algos.py --env cartpole --seeds 8
    python experiments/compare_algos.py --env inverted_pendulum --seeds 4

Trains both algorithms with the shipped defaults and the same seeds through
`ahpso_jax.train.run` (run directories under experiments/results/runs/), then
plots the mean training return (band: min-max across seeds) against PPO
iteration (the paper's axis), total env steps and wall-clock, and prints a
table of final deterministic returns, env steps and times. Saves
experiments/results/compare_<env>.{png,md}.
"""

from __future__ import annotations

import argparse
import csv
import json
import shutil
from pathlib import Path

import numpy as np

from ahpso_jax import config
from ahpso_jax.run_dir import forward_fill
from ahpso_jax.train import run

RESULTS = Path(__file__).parent / "results"


def load_curves(run_dir: Path):
    rows = list(csv.DictReader(open(run_dir / "metrics.csv")))
    seeds = sorted({r["seed"] for r in rows}, key=int)
    per_seed = [[r for r in rows if r["seed"] == s] for s in seeds]
    ret = np.array([[float(r["return_mean"]) if r["return_mean"] else np.nan for r in rs] for rs in per_seed]).T
    steps = np.array([int(r["env_steps"]) for r in per_seed[0]])
    wall = np.array([float(r["wall_time_s"]) for r in per_seed[0]])
    return forward_fill(ret), steps, wall


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--env", default="cartpole")
    ap.add_argument("--seeds", type=int, default=8)
    args = ap.parse_args()
    runs = RESULTS / "runs"
    results = {}
    for algo in ("ppo", "ahpso_ppo"):
        run_dir = runs / f"{args.env}-{algo}-{args.seeds}seeds"
        shutil.rmtree(run_dir, ignore_errors=True)
        cfg = config.load([f"env={args.env}", f"algo={algo}", f"num_seeds={args.seeds}", "progress=false"])
        summary = run(cfg, run_dir)
        results[algo] = (summary, *load_curves(run_dir))

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(14, 4), dpi=100, sharey=True)
    for algo, (summary, ret, steps, wall) in results.items():
        mean = np.nanmean(ret, 1)
        for ax, x in zip(axes, (np.arange(1, len(mean) + 1), steps, wall)):
            ax.plot(x, mean, label=f"{algo} (mean of {args.seeds})")
            ax.fill_between(x, np.nanmin(ret, 1), np.nanmax(ret, 1), alpha=0.2)
    for ax, label in zip(axes, ("PPO iteration (the paper's axis)", "env steps, PPO + swarm", "wall-clock (s)")):
        ax.set_xlabel(label)
        ax.grid(alpha=0.3)
    axes[1].set_xscale("log")
    axes[0].set_ylabel("training episode return")
    axes[0].legend(loc="lower right")
    fig.suptitle(f"PPO vs AHPSO-PPO on {args.env}, defaults, seeds {args.seeds}")
    fig.tight_layout()
    RESULTS.mkdir(exist_ok=True)
    fig.savefig(RESULTS / f"compare_{args.env}.png")

    lines = [f"# PPO vs AHPSO-PPO on {args.env} ({args.seeds} seeds, shipped defaults)", "",
             "| algo | final return (mean, min) | PPO env steps / seed | swarm env steps / seed | compile s | train s |",
             "|---|---|---|---|---|---|"]
    for algo, (s, *_rest) in results.items():
        fr = np.array(s["final_return"])
        lines.append(f"| {algo} | {fr.mean():.1f}, {fr.min():.1f} | {s['env_steps_ppo_total'] // args.seeds:,} | "
                     f"{s['env_steps_swarm_total'] // args.seeds:,} | {s['compile_time_s']:.1f} | {s['train_time_s']:.1f} |")
    s = results["ahpso_ppo"][0]
    lines += ["", f"Swarm phases: {s.get('swarm_phases')}, mean gain per phase (return units) "
                  f"{s.get('swarm_gain_mean', float('nan')):.1f}, share of phases that improved the PPO actor "
                  f"{s.get('swarm_phases_that_improved', float('nan')):.2f}."]
    md = "\n".join(lines) + "\n"
    (RESULTS / f"compare_{args.env}.md").write_text(md)
    (RESULTS / f"compare_{args.env}.json").write_text(json.dumps({a: r[0] for a, r in results.items()}, indent=2))
    print(md)


if __name__ == "__main__":
    main()
