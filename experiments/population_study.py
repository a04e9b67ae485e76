"""Population-based PPO: does a swarm over the members' hyperparameters pick a better learner than
random search, PBT's rule or PPO's defaults, at equal real env steps?

    cd experiments && python population_study.py                  # 8 seeds, the tasks in TASKS
    python population_study.py --seeds 16 --tasks cartpole --out population_study_confirm
    python population_study.py --quick --out DIR                   # tiny budgets, 2 seeds: a smoke run
    python population_study.py --budget-fraction 0.25 --interval 5 --out DIR   # each learner B/4

Per task, every run at the task's shipped PPO settings (`ahpso_jax/configs/`), B = the task's
`total_timesteps` (PPO's own budget) times `--budget-fraction` (1: PPO's budget; smaller, where
PPO's budget saturates the task's maximum and every method ties), N = `MEMBERS` learners:
- `pbt_ppo` with `population.method` = `ahpso`, `pbt`, `select` and `random` (random search), N
  members, `total_timesteps` = N x B (each member B), `population.interval` = `--interval`, the
  searched keys and boxes at their defaults (docs/population.md); `--seeds` populations, each
  population seed starting every method from the same members and the same N hyperparameter draws;
- `ppo`: PPO's defaults as N seeds of B each (`algo=ppo`, `--seeds` x N seeds in one program):
  seed block s (seeds s N .. s N + N - 1) is population seed s's pair.

The user's outcome: the learner a user would pick by its training metric, evaluated on
`EVAL_EPISODES` fresh deterministic episodes. For a population it is the run's saved member
(`summary.json`'s `final_return`: the best fitness, the mean training return over the last
population step's iterations); for PPO's block the seed with the best mean training return over
its last `--interval` iterations, and that seed's `final_return`. Per task and method, over the
population seeds: the IQM [95% bootstrap CI] of that outcome, the paired P(method > random search)
and P(method > PPO's picked seed) [95% CI] (`stats.paired_improvement`), and the real env steps.

Writes experiments/results/<out>/: `table.md`, `per_seed.csv` (every number the table is computed
from), `trajectories.csv.gz` (every member's hyperparameters, fitness and parent at every
population step, every method and seed) and `hyperparameters_<task>.png` (seed 0's populations).
"""

from __future__ import annotations

import argparse
import csv
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from ahpso_jax import stats
from ahpso_jax.algos.population import BOX_SCALES
from common import RESULTS, png_metadata, read_csv, stamp, stamp_lines, write_csv

# the swarm study's tasks but Pendulum-v1: its 1M steps a learner make ~58 min a study here (8 x 8
# learners, 5 runs, ~11 s per million real env steps); `--tasks gymnax/Pendulum-v1` runs it
TASKS = ("cartpole", "gymnax/Acrobot-v1", "inverted_pendulum", "gymnax/MountainCarContinuous-v0")
METHODS = ("ahpso", "pbt", "select", "random")
MEMBERS, INTERVAL, EVAL_EPISODES = 8, 10, 32  # INTERVAL: `--interval`'s default
QUICK = ["total_timesteps=4000", "max_episode_steps=50", "ppo.num_envs=4", "ppo.num_steps=50",
         "ppo.num_minibatches=2"]


def run(args: list[str], folder: Path) -> tuple[dict, list[dict]]:
    """One CLI run in `folder`: (summary.json, metrics.csv rows)."""
    out = subprocess.run([sys.executable, "-m", "ahpso_jax.train", *args, f"run_dir={folder}", "progress=false",
                          "checkpoint_every=0", f"eval_episodes={EVAL_EPISODES}"], capture_output=True, text=True,
                         timeout=3600)
    if out.returncode:
        raise SystemExit(f"{' '.join(args)} failed: {out.stderr[-3000:]}")
    print(out.stdout.strip().splitlines()[-1], file=sys.stderr)
    return json.loads((folder / "summary.json").read_text()), list(csv.DictReader(open(folder / "metrics.csv")))


def budget(task: str, quick: bool, fraction: float) -> int:
    """B: the task's PPO budget times `fraction` (the trainer rounds it down to whole iterations)."""
    from ahpso_jax import config

    return int(config.load([f"env={task}"] + (QUICK if quick else [])).total_timesteps * fraction)


def ppo_picked(rows: list[dict], summary: dict, seeds: int, interval: int) -> tuple[np.ndarray, np.ndarray]:
    """PPO's N x `seeds` runs: per seed block, (the picked seed's final return, its index in the block)."""
    n = seeds * MEMBERS
    returns = {}
    for r in rows:
        returns.setdefault(int(r["seed"]), []).append(float(r["return_mean"]) if r["return_mean"] else np.nan)
    late = np.array([np.nanmean(np.array(returns[s])[-interval:]) for s in range(n)])
    late = np.where(np.isfinite(late), late, -np.inf).reshape(seeds, MEMBERS)
    pick = np.argmax(late, axis=1)
    final = np.asarray(summary["final_return"]).reshape(seeds, MEMBERS)
    return final[np.arange(seeds), pick], pick


def trajectories(rows: list[dict], task: str, method: str, search: list[str]) -> list[list]:
    """One row per member, population seed and step: its values, fitness and parent."""
    out = []
    for r in rows:
        if r["m0_parent"] == "-1":  # not a step's last iteration
            continue
        for j in range(MEMBERS):
            out.append([task, method, int(r["seed"]), int(r["iteration"]), j, *(r[f"m{j}_{k}"] for k in search),
                        r[f"m{j}_fitness"], r[f"m{j}_parent"]])
    return out


def plot(path: Path, task: str, by_method: dict, search: list[str], s: dict) -> None:
    """Seed 0's population per method (rows) and searched key (columns): every member's value over
    the run."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(3.6 * len(search), 2.6 * len(by_method)), dpi=100)
    axes = fig.subplots(len(by_method), len(search), squeeze=False)
    for row, (method, rows) in enumerate(by_method.items()):
        seed0 = [r for r in rows if r["seed"] == "0"]
        x = np.array([int(r["iteration"]) for r in seed0])
        for col, key in enumerate(search):
            ax = axes[row, col]
            for j in range(MEMBERS):
                ax.plot(x, [float(r[f"m{j}_{key}"]) for r in seed0], lw=0.8)
            if BOX_SCALES[key] == "log":
                ax.set_yscale("log")
            ax.set_title(f"{method}: ppo.{key}", fontsize=8)
            ax.tick_params(labelsize=7)
    fig.suptitle(f"{task}: each member's hyperparameters, population seed 0")
    fig.tight_layout()
    fig.savefig(path, metadata=png_metadata(s))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=8)
    parser.add_argument("--tasks", default=",".join(TASKS))
    parser.add_argument("--methods", default=",".join(METHODS))
    parser.add_argument("--out", default="population_study")
    parser.add_argument("--budget-fraction", type=float, default=1.0,
                        help="each learner's budget B, as a share of the task's PPO budget")
    parser.add_argument("--interval", type=int, default=INTERVAL, help="population.interval, PPO iterations")
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--table-only", action="store_true", help="rewrite table.md from <out>/per_seed.csv")
    args = parser.parse_args()
    if not 0 < args.budget_fraction <= 1 or args.interval < 1:
        parser.error(f"--budget-fraction={args.budget_fraction} must be in (0, 1] and --interval={args.interval} >= 1")
    s = stamp()
    out = RESULTS / args.out
    if args.table_only:
        return write_table(out, s)
    out.mkdir(parents=True, exist_ok=True)
    search = ["lr", "ent_coef", "clip_eps"]  # population.search's default
    methods = args.methods.split(",")
    per_seed, traj = [], []
    for task in args.tasks.split(","):
        b = budget(task, args.quick, args.budget_fraction)
        extra = QUICK if args.quick else []
        outcome, steps, by_method = {}, {}, {}
        with tempfile.TemporaryDirectory() as tmp:
            for method in methods:
                summary, rows = run([f"env={task}", "algo=pbt_ppo", f"population.size={MEMBERS}",
                                     f"population.interval={args.interval}", f"population.method={method}",
                                     f"num_seeds={args.seeds}", *extra, f"total_timesteps={MEMBERS * b}"],
                                    Path(tmp) / method)
                outcome[method] = np.asarray(summary["final_return"], float)
                steps[method] = summary["env_steps_per_seed"][0]
                by_method[method] = rows
                traj += trajectories(rows, task, method, search)
            summary, rows = run([f"env={task}", "algo=ppo", f"num_seeds={args.seeds * MEMBERS}", *extra,
                                 f"total_timesteps={b}"], Path(tmp) / "ppo")
            outcome["ppo"], pick = ppo_picked(rows, summary, args.seeds, args.interval)
            steps["ppo"] = sum(summary["env_steps_per_seed"][:MEMBERS])
        plot(out / f"hyperparameters_{task.replace('/', '_')}.png", task, by_method, search, s)
        for name, values in outcome.items():
            for seed, v in enumerate(values):
                per_seed.append([task, name, seed, f"{v:.4f}", steps[name]]
                                + ([int(pick[seed])] if name == "ppo" else [""]))
        # after every task, so a study cut short keeps the tasks it finished
        write_csv(out / "per_seed.csv", ["task", "method", "seed", "outcome", "env_steps", "ppo_pick"], per_seed, s)
        write_csv(out / "trajectories.csv.gz", ["task", "method", "seed", "iteration", "member", *search, "fitness",
                                                "parent"], traj, s)
        write_table(out, s)


def write_table(out: Path, s: dict) -> None:
    """table.md from `out`'s per_seed.csv (`--table-only` rewrites it from the committed file)."""
    run_stamp, rows = read_csv(out / "per_seed.csv")
    outcome: dict = {}
    for r in rows:
        outcome.setdefault(r["task"], {}).setdefault(r["method"], []).append((float(r["outcome"]), int(r["env_steps"])))
    lines, combined = [], ["| task | method | outcome IQM [95% CI] | P(> random search) | P(> PBT's rule) | "
                           "P(> PPO's picked seed) |", "|---|---|---|---|---|---|"]
    for task, by_method in outcome.items():
        scores = {m: np.array([v for v, _ in pairs]) for m, pairs in by_method.items()}
        steps = {m: pairs[0][1] for m, pairs in by_method.items()}
        population = max(v for m, v in steps.items() if m != "ppo")
        lines += [f"### {task} ({MEMBERS} learners; real env steps: {population:,} a population, {steps['ppo']:,} "
                  f"PPO's {MEMBERS} seeds)", "",
                  "| method | outcome IQM [95% CI] | P(> random search) | P(> PBT's rule) | P(> PPO's picked seed) |",
                  "|---|---|---|---|---|"]
        for name, x in scores.items():
            cells = []
            for other in ("random", "pbt", "ppo"):
                cells.append("" if other == name or other not in scores else "{:.2f} [{:.2f}, {:.2f}]".format(
                    *stats.paired_improvement(x, scores[other])[:3]))
            iqm, lo, hi = stats.iqm_ci(x)
            label = "ppo (N seeds, the best by training return)" if name == "ppo" else f"pbt_ppo {name}"
            row = f"{label} | {iqm:.1f} [{lo:.1f}, {hi:.1f}] | " + " | ".join(cells) + " |"
            lines.append("| " + row)
            combined.append(f"| {task} | " + row)
        lines.append("")
    lines += ["### All tasks in one table", ""] + combined
    seeds = len(next(iter(next(iter(outcome.values())).values())))
    text = (f"# Population-based PPO: the picked learner at equal real env steps ({seeds} population seeds)\n\n"
            f"`cd experiments && {run_stamp['command']}` (commit {run_stamp['commit'][:12]}, {run_stamp['date']}). "
            f"The outcome: the learner a user would pick by its training metric, on {EVAL_EPISODES} fresh "
            "deterministic episodes (the docstring says how each is picked). P: paired over population seeds, the "
            "share where the method's outcome is higher (ties half), with a 95% bootstrap CI "
            "(`stats.paired_improvement`).\n\n" + "\n".join(lines))
    (out / "table.md").write_text(stamp_lines(s) + text)
    print(text)


if __name__ == "__main__":
    main()
