"""Does it reproduce? The paper's Fig. 5 (CartPole) and Fig. 6 (inverted pendulum), 16 seeds, with intervals.

    cd experiments && python reproduce.py --figure fig5       # cartpole, ~3 min on 2 cores
    cd experiments && python reproduce.py --figure fig6       # inverted pendulum, ~12 min
    python reproduce.py --figure fig5 --quick --out DIR       # tiny budgets: what the tests run

Trains PPO, AHPSO-PPO and DDPG with the env's shipped defaults on the same
seeds (0-15; each algorithm one program, seeds vmapped and sharded). AHPSO-PPO
is the default hybrid: Table 1, theta <- gbest, the critic update on. PPO and
AHPSO-PPO share their network and PPO settings exactly; DDPG has its own
(2x64 tanh actor as the paper's DDPG, 2x64 relu critic, `ddpg.*` defaults),
and one DDPG iteration spans the env steps of one PPO iteration, so the
PPO-iteration axis compares the same env steps of each learner's own data.

Writes `experiments/results/fig5_cartpole/` (or `fig6_inverted_pendulum/`):
- `figure.png`: the paper-style figure, mean training return per PPO
  iteration with a pointwise 95% bootstrap band across seeds, and the same
  against real env steps (the swarm's included) and wall-clock;
- `table.md`: per algorithm, as IQM [95% CI] across seeds (rliable): the
  final deterministic return, the mean training return over the run, and the
  PPO iterations, real env steps and seconds until a seed's training return
  first reaches each threshold (seeds that never reach it count as the run's
  end: a lower bound, and the table says how many reached it); then the
  probability that an AHPSO-PPO seed beats a PPO seed, with its CI;
- `per_seed.csv` (every number the table is computed from) and `curves.csv`
  (each seed's training return, env steps and time per PPO iteration).
"""

from __future__ import annotations

import argparse
import csv
import json
import shutil
from pathlib import Path

from ahpso_jax import host_devices

host_devices.split_cpu()

import numpy as np  # noqa: E402

from ahpso_jax import config, stats  # noqa: E402
from ahpso_jax.run_dir import forward_fill  # noqa: E402
from ahpso_jax.train import run  # noqa: E402

RESULTS = Path(__file__).parent / "results"
FIGURES = {"fig5": ("cartpole", (400, 475)), "fig6": ("inverted_pendulum", (400, 450))}
ALGOS = ("ppo", "ahpso_ppo", "ddpg")
QUICK = ["total_timesteps=8192", "max_episode_steps=50", "eval_episodes=2", "swarm.num_particles=4",
         "swarm.iterations=2", "ddpg.warmup_steps=512"]


def train(env: str, algo: str, seeds: int, extra: list[str], run_dir: Path) -> tuple[dict, dict]:
    """Train one algorithm for all seeds; returns (summary, curves [iterations, seeds])."""
    shutil.rmtree(run_dir, ignore_errors=True)
    cfg = config.load([f"env={env}", f"algo={algo}", f"num_seeds={seeds}", "seed=0", "progress=false"] + extra)
    summary = run(cfg, run_dir)
    rows = list(csv.DictReader(open(run_dir / "metrics.csv")))
    ids = sorted({r["seed"] for r in rows}, key=int)

    def column(name):
        return np.array([[float(r[name]) if r[name] != "" else np.nan for r in rows if r["seed"] == s] for s in ids]).T

    return summary, {"return": column("return_mean"), "env_steps": column("env_steps"),
                     "wall": column("wall_time_s")}


def first_reach(filled: np.ndarray, threshold: float) -> np.ndarray:
    """Per seed, the index of the first iteration at or above `threshold`; -1 if never."""
    hit = filled >= threshold
    return np.where(hit.any(axis=0), hit.argmax(axis=0), -1)


def per_seed_numbers(summary: dict, curves: dict, thresholds, never: int) -> dict:
    """The table's per-seed numbers. A seed that never reaches a threshold counts `never` PPO
    iterations (the same for every algorithm: one past the longest run) and its run's last env
    steps and seconds: lower bounds."""
    filled = forward_fill(curves["return"])
    out = {"final_return": np.array(summary["final_return"]), "mean_training_return": np.nanmean(filled, axis=0)}
    n, seeds = filled.shape
    for t in thresholds:
        i = first_reach(filled, t)
        reached = i >= 0
        last = np.where(reached, i, n - 1)
        out[f"reached_{t}"] = reached.astype(float)
        out[f"iterations_to_{t}"] = np.where(reached, i + 1, never).astype(float)  # 1-based
        out[f"env_steps_to_{t}"] = curves["env_steps"][last, np.arange(seeds)]
        out[f"s_to_{t}"] = curves["wall"][last, np.arange(seeds)]
    return out


def fmt(triple, digits=0) -> str:
    point, lo, hi = (float(x) for x in triple)
    return f"{point:,.{digits}f} [{lo:,.{digits}f}, {hi:,.{digits}f}]"


def write_table(path: Path, env: str, seeds: int, numbers: dict, thresholds, reps: int) -> str:
    lines = [f"# {env}: PPO, AHPSO-PPO and DDPG, {seeds} seeds, shipped defaults; IQM [95% CI] across seeds", "",
             "| algo | final return | mean training return over the run | " + " | ".join(
                 f"to {t}: seeds reached, PPO iterations, real env steps, s" for t in thresholds) + " |",
             "|---|---|---|" + "---|" * len(thresholds)]
    for algo, num in numbers.items():
        ci = lambda x: stats.iqm_ci(x, reps=reps)
        cells = [fmt(ci(num["final_return"])), fmt(ci(num["mean_training_return"]))]
        for t in thresholds:
            cells.append(f"{int(num[f'reached_{t}'].sum())}/{seeds}, {fmt(ci(num[f'iterations_to_{t}']))}, "
                         f"{fmt(ci(num[f'env_steps_to_{t}']))}, {fmt(ci(num[f's_to_{t}']), 1)}")
        lines.append(f"| {algo} | " + " | ".join(cells) + " |")
    lines += ["", "Probability that an AHPSO-PPO seed beats a PPO seed (ties count half), [95% CI]:", ""]
    for key, label in (("final_return", "final return"), ("mean_training_return", "mean training return over the run")):
        p = stats.probability_of_improvement(numbers["ahpso_ppo"][key], numbers["ppo"][key], reps=reps)
        lines.append(f"- {label}: {p[0]:.2f} [{p[1]:.2f}, {p[2]:.2f}]")
    for t in thresholds:  # fewer iterations is better: P(AHPSO-PPO needs fewer)
        p = stats.probability_of_improvement(-numbers["ahpso_ppo"][f"iterations_to_{t}"],
                                             -numbers["ppo"][f"iterations_to_{t}"], reps=reps)
        lines.append(f"- fewer PPO iterations to {t}: {p[0]:.2f} [{p[1]:.2f}, {p[2]:.2f}]")
    md = "\n".join(lines) + "\n"
    path.write_text(md)
    return md


def write_csvs(out: Path, numbers: dict, curves: dict) -> None:
    with open(out / "per_seed.csv", "w", newline="") as f:
        w = csv.writer(f)
        keys = list(next(iter(numbers.values())))
        w.writerow(["algo", "seed", *keys])
        for algo, num in numbers.items():
            for s in range(len(num["final_return"])):
                w.writerow([algo, s, *(f"{num[k][s]:.6g}" for k in keys)])
    with open(out / "curves.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["algo", "seed", "iteration", "env_steps", "wall_time_s", "return_mean"])
        for algo, c in curves.items():
            for s in range(c["return"].shape[1]):
                for i in range(c["return"].shape[0]):
                    r = c["return"][i, s]
                    w.writerow([algo, s, i + 1, int(c["env_steps"][i, s]), f"{c['wall'][i, s]:.3f}",
                                "" if np.isnan(r) else f"{r:.2f}"])


def plot(path: Path, env: str, seeds: int, curves: dict, thresholds, reps: int) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(15, 4.2), dpi=90)
    for algo, c in curves.items():
        filled = forward_fill(c["return"])
        point, lo, hi = stats.interval(filled.T, stats.mean, reps=reps)
        xs = (np.arange(1, len(point) + 1), np.mean(c["env_steps"], axis=1), c["wall"][:, 0])
        for ax, x in zip(axes, xs):
            (line,) = ax.plot(x, point, lw=1.4, label=algo)
            ax.fill_between(x, lo, hi, alpha=0.2, color=line.get_color())
    for ax, label in zip(axes, ("PPO iteration (the paper's epochs)", "real env steps (mean over seeds)",
                                "wall-clock (s)")):
        ax.set_xlabel(label)
        ax.grid(alpha=0.3)
        for t in thresholds:
            ax.axhline(t, color="k", lw=0.5, ls=":")
    axes[1].set_xscale("log")
    axes[0].set_ylabel("training return, mean (95% CI)")
    axes[0].legend(loc="lower right")
    fig.suptitle(f"{env}: PPO, AHPSO-PPO and DDPG, {seeds} seeds")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--figure", choices=sorted(FIGURES), required=True)
    ap.add_argument("--seeds", type=int, default=16)
    ap.add_argument("--quick", action="store_true", help="tiny budgets and 2 seeds (the tests)")
    ap.add_argument("--out", type=Path, help="output folder (default experiments/results/<figure>_<env>)")
    args = ap.parse_args(argv)
    env, thresholds = FIGURES[args.figure]
    seeds = 2 if args.quick else args.seeds
    out = args.out or RESULTS / f"{args.figure}_{env}"
    out.mkdir(parents=True, exist_ok=True)
    extra = QUICK if args.quick else []
    summaries, curves = {}, {}
    for algo in ALGOS:
        summaries[algo], curves[algo] = train(env, algo, seeds, extra, out / "runs" / algo)
        print(algo, f"final return mean {summaries[algo]['final_return_mean']:.1f}, "
              f"train {summaries[algo]['train_time_s']:.1f} s", flush=True)
    shutil.rmtree(out / "runs")  # what the table needs is in the CSVs
    never = max(c["return"].shape[0] for c in curves.values()) + 1
    numbers = {algo: per_seed_numbers(summaries[algo], curves[algo], thresholds, never) for algo in ALGOS}
    write_csvs(out, numbers, curves)
    reps = 200 if args.quick else stats.REPS
    plot(out / "figure.png", env, seeds, curves, thresholds, min(reps, 1000))
    md = write_table(out / "table.md", env, seeds, numbers, thresholds, reps)
    (out / "timing.json").write_text(json.dumps(
        {a: {k: s[k] for k in ("compile_time_s", "train_time_s", "wall_time_s")} for a, s in summaries.items()},
        indent=2) + "\n")
    print(md)


if __name__ == "__main__":
    main()
