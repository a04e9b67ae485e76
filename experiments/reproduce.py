"""Does it reproduce? The paper's Fig. 5 (CartPole) and Fig. 6 (inverted pendulum), 16 seeds, with intervals.

    cd experiments && python reproduce.py --figure fig5       # cartpole, ~4 min on 2 AVX-512 cores
    cd experiments && python reproduce.py --figure fig6 --ablations ppo:same_steps   # inverted pendulum, ~13 min
    python reproduce.py --figure fig5 --ablations ""          # the three algorithms only
    python reproduce.py --figure fig5 --quick --out DIR       # tiny budgets: what the tests run

Trains, with the env's shipped defaults on the same seeds (0-15; each run one
program, seeds vmapped and sharded):
- PPO, AHPSO-PPO and DDPG (`MAIN`). AHPSO-PPO is the default hybrid: Table 1,
  theta <- gbest, the critic update on; its runs (and the ablations') set
  `deterministic_batching=true`, so any one seed reruns alone to the same run. PPO and AHPSO-PPO share their network
  and PPO settings exactly; DDPG has its own (2x64 tanh actor as the paper's
  DDPG, 2x64 relu critic, `ddpg.*` defaults), and one DDPG iteration spans the
  env steps of one PPO iteration, so the PPO-iteration axis compares the same
  env steps of each learner's own data;
- the ablations (`ABLATIONS`), each AHPSO-PPO with one thing changed: plain
  PSO for AHPSO (`swarm.method=pso`), no critic update (the paper's literal
  hybrid), verified acceptance; and PPO given AHPSO-PPO's real env steps
  (its mean per seed, rounded up to whole PPO iterations) as its own budget.

Then evaluates the final policies of PPO, AHPSO-PPO and DDPG on perturbed
environments (`PERTURBATIONS`, `envs.make`'s options: pole mass and length
scaled by 0.5-2, Gaussian observation noise, action noise), one knob at a
time, 32 deterministic episodes per seed on the same start states.

Writes `experiments/results/fig5_cartpole/` (or `fig6_inverted_pendulum/`):
- `figure.png`: the paper-style figure, mean training return per PPO
  iteration with a pointwise 95% bootstrap band across seeds, and the same
  against real env steps (the swarm's included) and wall-clock;
  `ablations.png`: the same for AHPSO-PPO, PPO and the ablations;
- `table.md`: per run, as IQM [95% CI] across seeds (rliable): the final
  deterministic return, the mean training return over the run, and the PPO
  iterations, real env steps and seconds until a seed's training return first
  reaches each threshold (seeds that never reach it count one iteration past
  their run's end and the run's last env steps and seconds: lower bounds; the
  table says how many reached it); the probability that a seed of each run
  beats a PPO seed, with its CI; the swarm's phases;
- `robustness.md`, `robustness.png`, `robustness.csv`: return against each
  perturbation's strength, IQM [95% CI], and P(AHPSO-PPO beats PPO) on the
  mean over all perturbed settings;
- `per_seed.csv` (every number the tables are computed from) and
  `curves.csv.gz` (each seed's training and evaluation return, env steps and
  time at every PPO iteration of every run), so every per-seed number
  recomputes from the committed files (`tests/test_claims.py` does).

Every file carries its stamp (`common.py`: commit, command, jax version,
device, date): the first line of the Markdown and CSV files, a key of
timing.json, the PNGs' text chunk.
"""

from __future__ import annotations

import argparse
import csv
import json
import shutil
from pathlib import Path

from ahpso_jax import host_devices
import numpy as np

from ahpso_jax import config, evaluate_run, stats
from ahpso_jax.run import run_dir as run_dir_lib
from ahpso_jax.run.run_dir import forward_fill
from ahpso_jax.train import run
from ahpso_jax.training import make_env
from common import RESULTS, png_metadata, stamp, stamp_lines, write_csv

FIGURES = {"fig5": ("cartpole", (400, 475)), "fig6": ("inverted_pendulum", (400, 450))}
# PPO iterations between deterministic evaluations on fresh episodes (`eval_every`): ~29 a run
EVAL_EVERY = {"fig5": 10, "fig6": 5}
STAY_WINDOWS = (10, 20)  # W: a threshold counts once the training return stays there W iterations
BUDGETS = (50_000, 150_000, 500_000, 1_500_000)  # real env steps, the swarm's included
# The AHPSO-PPO runs pin deterministic_batching=true (a seed's run is then the same at any seed or
# device count: rerun one seed alone to look at it); PPO's and DDPG's keep the vmapped default.
HYBRID = ["algo=ahpso_ppo", "deterministic_batching=true"]
MAIN = {"ppo": ["algo=ppo"], "ahpso_ppo": HYBRID, "ddpg": ["algo=ddpg"]}
SAME_STEPS = "ppo:same_steps"  # PPO with AHPSO-PPO's real env steps per seed as its budget
ABLATIONS = {
    "ahpso_ppo:pso": HYBRID + ["swarm.method=pso"],
    "ahpso_ppo:no_critic": HYBRID + ["swarm.critic_update=false"],
    "ahpso_ppo:verified": HYBRID + ["swarm.accept=verified"],
    SAME_STEPS: ["algo=ppo"],
}
NOMINAL = {"pole_mass_scale": 1.0, "pole_length_scale": 1.0, "obs_noise": 0.0, "action_noise": 0.0}
PERTURBATIONS = {  # action_noise: a probability of a random action on cartpole, std / half the range on the pendulum
    "pole_mass_scale": (0.5, 0.75, 1.0, 1.5, 2.0),
    "pole_length_scale": (0.5, 0.75, 1.0, 1.5, 2.0),
    "obs_noise": (0.0, 0.02, 0.05, 0.1, 0.2),
    "action_noise": (0.0, 0.1, 0.2, 0.3, 0.5),
}
QUICK_PERTURBATIONS = {"pole_length_scale": (1.0, 0.5), "obs_noise": (0.0, 0.1)}
ROBUSTNESS_EPISODES = 32
QUICK = ["total_timesteps=8192", "max_episode_steps=50", "eval_episodes=2", "swarm.num_particles=4",
         "swarm.iterations=2", "ddpg.warmup_steps=512"]


def train(env: str, overrides: list[str], seeds: int, extra: list[str], run_dir: Path,
          reuse: bool = False) -> tuple[dict, dict]:
    """Train one run for all seeds; returns (summary, curves [iterations, seeds]). With `reuse`, a
    complete run already in `run_dir` of the same config is read instead (an interrupted study goes on)."""
    cfg = run_config(env, overrides, seeds, extra)
    if reuse and run_dir_lib.is_complete(run_dir) and run_dir_lib.load_config(run_dir) == cfg:
        return json.loads((run_dir / "summary.json").read_text()), read_curves(run_dir)
    shutil.rmtree(run_dir, ignore_errors=True)
    summary = run(cfg, run_dir)
    return summary, read_curves(run_dir)


def run_config(env: str, overrides: list[str], seeds: int, extra: list[str]):
    """The config `train` runs: `env`'s defaults, seeds 0..seeds-1, no progress bar."""
    return config.load([f"env={env}", f"num_seeds={seeds}", "seed=0", "progress=false"] + extra + overrides)


def read_columns(run_dir: Path, *names: str) -> list[np.ndarray]:
    """Columns of a finished run's metrics.csv, each as an array [iterations, seeds] (NaN where empty)."""
    rows = list(csv.DictReader(open(run_dir / "metrics.csv")))
    ids = sorted({r["seed"] for r in rows}, key=int)
    return [np.array([[float(r[name]) if r[name] != "" else np.nan for r in rows if r["seed"] == s] for s in ids]).T
            for name in names]


def read_curves(run_dir: Path) -> dict:
    """A finished run's metrics.csv as arrays [iterations, seeds]: training and evaluation returns
    (NaN where none), real env steps and wall-clock seconds."""
    returns, steps, wall, evals = read_columns(run_dir, "return_mean", "env_steps", "wall_time_s", "eval_return")
    return {"return": returns, "env_steps": steps, "wall": wall, "eval": evals}


def same_steps_budget(hybrid: dict, cfg_overrides: list[str], env: str) -> str:
    """`total_timesteps=` AHPSO-PPO's mean real env steps per seed, rounded up to whole PPO iterations."""
    cfg = config.load([f"env={env}"] + cfg_overrides)
    per_iteration = cfg.ppo.num_envs * cfg.ppo.num_steps
    steps = int(np.ceil(np.mean(hybrid["env_steps_per_seed"]) / per_iteration)) * per_iteration
    return f"total_timesteps={steps}"


def per_seed_numbers(summary: dict, curves: dict, thresholds, budgets, solved: float) -> dict:
    """The table's per-seed numbers.

    Time to a threshold three ways: the first iteration whose training return reaches it, and the
    first from which it *stays* there for W = 10 and W = 20 iterations (`stats.first_sustained`).
    A seed that never gets there counts one PPO iteration past its run's end and its run's last
    env steps and seconds: lower bounds. At each real-env-step budget: the training return (mean of
    the last 5 iterations within it), the return averaged over every env step spent up to it (area
    under the curve per step), and the deterministic evaluation return (fresh episodes, the last
    evaluation within it); NaN where a run ended before the budget. Holding the task: after the
    seed's first training return of `solved` (the task's maximum), whether it fell below the
    upper threshold again, the share of those iterations below it, the longest run of them and the
    lowest return (`stats.after_first_solve`; NaN for a seed that never solved).
    """
    filled = forward_fill(curves["return"])
    evals = forward_fill(curves["eval"])
    out = {"final_return": np.array(summary["final_return"]), "mean_training_return": np.nanmean(filled, axis=0),
           "mean_eval_return": np.nanmean(curves["eval"], axis=0),
           "env_steps_total": np.array(summary["env_steps_per_seed"], float)}
    n, seeds = filled.shape
    for t in thresholds:
        for window, name in ((1, "first"), *((w, f"stay{w}") for w in STAY_WINDOWS)):
            i = stats.first_sustained(filled, t, window)
            reached = i >= 0
            last = np.where(reached, i, n - 1)
            out[f"reached_{name}_{t}"] = reached.astype(float)
            out[f"iterations_{name}_{t}"] = np.where(reached, i + 1, n + 1).astype(float)  # 1-based
            out[f"env_steps_{name}_{t}"] = curves["env_steps"][last, np.arange(seeds)]
            out[f"s_{name}_{t}"] = curves["wall"][last, np.arange(seeds)]
    for b in budgets:
        out[f"return_at_{b}"] = stats.return_at_budget(filled, curves["env_steps"], b)
        out[f"return_per_step_{b}"] = stats.mean_return_per_step(filled, curves["env_steps"], b)
        out[f"eval_at_{b}"] = stats.return_at_budget(evals, curves["env_steps"], b, window=1)
    held = stats.after_first_solve(filled, solved, thresholds[-1])
    greedy = stats.after_first_solve(stats.evaluations(curves["eval"]), solved, thresholds[-1])
    for k in ("fell", "share_below", "longest_dip", "lowest"):
        out[f"{k}_after_solve"] = held[k]
        out[f"{k}_after_solve_greedy"] = greedy[k]
    return out


def fmt(triple, digits=0) -> str:
    point, lo, hi = (float(x) for x in triple)
    return f"{point:,.{digits}f} [{lo:,.{digits}f}, {hi:,.{digits}f}]"


def write_table(path: Path, env: str, seeds: int, numbers: dict, summaries: dict, thresholds, budgets,
                reps: int, solved: float, s: dict) -> str:
    def ci(x, digits=0):  # IQM [95% CI] over the seeds that have a number
        x = np.asarray(x, float)
        x = x[np.isfinite(x)]
        return "n/a" if len(x) == 0 else fmt(stats.iqm_ci(x, reps=reps), digits) + ("" if len(x) == seeds else
                                                                                    f" ({len(x)} seeds)")

    def paired(a, b):  # share of shared seeds where `a` beats `b` [95% CI]; ties count half
        point, lo, hi, n = stats.paired_improvement(a, b, reps=reps)
        return "n/a" if n == 0 else f"{point:.2f} [{lo:.2f}, {hi:.2f}]" + ("" if n == seeds else f" ({n} seeds)")

    kinds = [("first", "first crossing")] + [(f"stay{w}", f"stays {w} iterations") for w in STAY_WINDOWS]
    lines = [stamp_lines(s).rstrip(), "",
             f"# {env}: PPO, AHPSO-PPO, DDPG and the ablations, {seeds} seeds (0-{seeds - 1}, shared), shipped "
             "defaults; IQM [95% CI] across seeds", "",
             "## Returns", "",
             "| run | final return | mean training return over the run | mean deterministic evaluation return "
             "over the run | real env steps per seed | train s |", "|---|---|---|---|---|---|"]
    for name, num in numbers.items():
        lines.append(f"| {name} | {ci(num['final_return'])} | {ci(num['mean_training_return'])} | "
                     f"{ci(num['mean_eval_return'])} | {np.mean(num['env_steps_total']):,.0f} | "
                     f"{summaries[name]['train_time_s']:.1f} |")
    for t in thresholds:
        lines += ["", f"## To a training return of {t}: seeds that got there, PPO iterations, real env steps, "
                  "seconds (a seed that never did counts its run's end: lower bounds)", "",
                  "| run | " + " | ".join(label for _, label in kinds) + " |", "|---|" + "---|" * len(kinds)]
        for name, num in numbers.items():
            cells = [f"{int(num[f'reached_{k}_{t}'].sum())}/{seeds}, {ci(num[f'iterations_{k}_{t}'])} it, "
                     f"{ci(num[f'env_steps_{k}_{t}'])} steps, {ci(num[f's_{k}_{t}'], 1)} s" for k, _ in kinds]
            lines.append(f"| {name} | " + " | ".join(cells) + " |")
    lines += ["", "## At fixed real-env-step budgets (the swarm's steps count): training return (mean of the last 5 "
              "iterations within the budget) / return averaged over every step spent (area under the curve "
              "per step) / deterministic evaluation return; n/a where no seed's run lasted that long", "",
              "| run | " + " | ".join(f"{b:,}" for b in budgets) + " |", "|---|" + "---|" * len(budgets)]
    for name, num in numbers.items():
        lines.append(f"| {name} | " + " | ".join(
            f"{ci(num[f'return_at_{b}'])} / {ci(num[f'return_per_step_{b}'])} / {ci(num[f'eval_at_{b}'])}"
            for b in budgets) + " |")

    ppo = numbers["ppo"]
    lines += ["", "## Paired against PPO on the same seeds: the share of seeds on which the run does better than "
              "PPO's run of that seed, [95% bootstrap CI over seeds]; ties count half; above 0.5 favours the run", "",
              "| run | final return | " + " | ".join(f"fewer iterations to stay at {t} ({STAY_WINDOWS[-1]})"
                                                    f" | fewer env steps to stay at {t} ({STAY_WINDOWS[-1]})"
                                                    for t in thresholds)
              + " | " + " | ".join(f"training return at {b:,} | area per step to {b:,}" for b in budgets) + " |",
              "|---|---|" + "---|---|" * len(thresholds) + "---|---|" * len(budgets)]
    stay = f"stay{STAY_WINDOWS[-1]}"
    for name, num in numbers.items():
        if name == "ppo":
            continue
        cells = [paired(num["final_return"], ppo["final_return"])]
        for t in thresholds:
            cells += [paired(-num[f"iterations_{stay}_{t}"], -ppo[f"iterations_{stay}_{t}"]),
                      paired(-num[f"env_steps_{stay}_{t}"], -ppo[f"env_steps_{stay}_{t}"])]
        for b in budgets:
            cells += [paired(num[f"return_at_{b}"], ppo[f"return_at_{b}"]),
                      paired(num[f"return_per_step_{b}"], ppo[f"return_per_step_{b}"])]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    if SAME_STEPS in numbers and "ahpso_ppo" in numbers:
        same, hybrid = numbers[SAME_STEPS], numbers["ahpso_ppo"]
        lines += ["", f"AHPSO-PPO against PPO given its env steps ({SAME_STEPS}), paired: "
                  + "; ".join(f"training return at {b:,}: {paired(hybrid[f'return_at_{b}'], same[f'return_at_{b}'])}"
                              for b in budgets) + "."]

    below = thresholds[-1]
    for suffix, policy, unit in (("", "the sampling policy: the PPO iterations after its first training return", "iterations"),
                                 ("_greedy", "the greedy policy: the deterministic evaluations after its first "
                                  "evaluation return", "evaluations")):
        lines += ["", f"## Holding the solved task, {policy} of {solved:g}; per seed, paired against PPO on the "
                  f"share of them below {below} (lower is better)", "",
                  f"| run | seeds that solved | of them, fell below {below} again | share of later {unit} below "
                  f"{below} | longest dip ({unit}, most) | lowest return after solving | paired against PPO |",
                  "|---|---|---|---|---|---|---|"]
        for name, num in numbers.items():
            fell, share = num[f"fell_after_solve{suffix}"], num[f"share_below_after_solve{suffix}"]
            solved_seeds = np.isfinite(fell)
            if not solved_seeds.any():
                lines.append(f"| {name} | 0 | n/a | n/a | n/a | n/a | n/a |")
                continue
            versus = "" if name == "ppo" else paired(-share, -ppo[f"share_below_after_solve{suffix}"])
            lines.append(f"| {name} | {int(solved_seeds.sum())} | {int(np.nansum(fell))} | {ci(share, 3)} | "
                         f"{np.nanmax(num[f'longest_dip_after_solve{suffix}']):.0f} | "
                         f"{np.nanmin(num[f'lowest_after_solve{suffix}']):.0f} | {versus} |")

    lines += ["", "## The swarm's phases (all seeds together): how often gbest beat the PPO actor on its own fitness "
              "episodes, by how much, how often it was adopted, and under `verified` the gain that held on "
              "fresh episodes", "",
              "| run | phases per seed | gbest beat the actor | mean gain per phase | adopted | "
              "mean gain on fresh episodes |", "|---|---|---|---|---|---|"]
    for name, summary in summaries.items():
        if "swarm_phases" in summary:
            verified = summary.get("swarm_verified_gain_mean")
            lines.append(f"| {name} | {summary['swarm_phases']} | {summary['swarm_phases_that_improved']:.0%} | "
                         f"{summary['swarm_gain_mean']:.1f} | {summary['swarm_accepted_fraction']:.0%} | "
                         f"{'' if verified is None else f'{verified:.1f}'} |")
    md = "\n".join(lines) + "\n"
    path.write_text(md)
    return md


def write_csvs(out: Path, numbers: dict, curves: dict, s: dict) -> None:
    keys = list(next(iter(numbers.values())))
    write_csv(out / "per_seed.csv", ["run", "seed", *keys],
              ([name, seed, *(f"{num[k][seed]:.10g}" for k in keys)] for name, num in numbers.items()
               for seed in range(len(num["final_return"]))), s)
    cell = lambda x: "" if np.isnan(x) else f"{x:.1f}"
    write_csv(out / "curves.csv.gz", ["run", "seed", "iteration", "env_steps", "wall_time_s", "return_mean",
                                      "eval_return"],
              ([name, seed, i + 1, int(c["env_steps"][i, seed]), f"{c['wall'][i, seed]:.2f}",
                cell(c["return"][i, seed]), cell(c["eval"][i, seed])]
               for name, c in curves.items() for seed in range(c["return"].shape[1])
               for i in range(c["return"].shape[0])), s)


def plot(path: Path, title: str, curves: dict, thresholds, reps: int, max_iteration: int, s: dict) -> None:
    """Mean training return (95% CI) per PPO iteration, real env step and second, and the
    deterministic evaluation return (IQM, 95% CI) per real env step."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 4, figsize=(19, 4.2), dpi=80)
    for name, c in curves.items():
        filled = forward_fill(c["return"])
        point, lo, hi = stats.interval(filled.T, stats.mean, reps=reps)
        xs = (np.arange(1, len(point) + 1), np.mean(c["env_steps"], axis=1), c["wall"][:, 0])
        for ax, x in zip(axes, xs):
            (line,) = ax.plot(x, point, lw=1.3, label=name)
            ax.fill_between(x, lo, hi, alpha=0.18, color=line.get_color())
        rows = np.flatnonzero(np.isfinite(c["eval"]).all(axis=1))
        if len(rows):
            point, lo, hi = stats.iqm_ci(c["eval"][rows].T, reps=reps)
            x = np.mean(c["env_steps"][rows], axis=1)
            axes[3].plot(x, point, lw=1.3, marker="o", ms=2.5, color=line.get_color(), label=name)
            axes[3].fill_between(x, lo, hi, alpha=0.18, color=line.get_color())
    for ax, label in zip(axes, ("PPO iteration (the paper's epochs)", "real env steps (mean over seeds)",
                                "wall-clock (s)", "real env steps (mean over seeds)")):
        ax.set_xlabel(label)
        ax.grid(alpha=0.3)
        for t in thresholds:
            ax.axhline(t, color="k", lw=0.5, ls=":")
    axes[0].set_xlim(0, max_iteration)
    for ax in axes[1:]:
        ax.set_xscale("log")
    axes[0].set_ylabel("training return, mean (95% CI)")
    axes[3].set_ylabel("deterministic evaluation return, IQM (95% CI)")
    axes[0].legend(loc="lower right", fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, metadata=png_metadata(s))
    plt.close(fig)


def robustness(run_dirs: dict, perturbations: dict, episodes: int) -> dict:
    """{run: {(knob, value): per-seed mean return [seeds]}} of the final deterministic policies,
    each knob varied alone; the nominal env is evaluated once per run."""
    out = {}
    for name, run_dir in run_dirs.items():
        nominal = evaluate_run(run_dir, episodes=episodes, seed=1000).mean(axis=1)
        out[name] = {}
        for knob, values in perturbations.items():
            for v in values:
                out[name][knob, v] = nominal if v == NOMINAL[knob] else evaluate_run(
                    run_dir, episodes=episodes, seed=1000, **{knob: v}).mean(axis=1)
        print(f"robustness: {name} done", flush=True)
    return out


def write_robustness(out: Path, env: str, seeds: int, results: dict, perturbations: dict, episodes: int,
                     reps: int, s: dict) -> str:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    write_csv(out / "robustness.csv", ["run", "perturbation", "value", "seed", "return_mean"],
              ([name, knob, v, seed, f"{r:.2f}"] for name, by_setting in results.items()
               for (knob, v), returns in by_setting.items() for seed, r in enumerate(returns)), s)
    units = {"action_noise": "probability of a random action" if env.startswith("cartpole")
             else "std / half the action range", "obs_noise": "std, observation units"}
    lines = [stamp_lines(s).rstrip(), "", f"# {env}: final policies on perturbed environments, {seeds} seeds x {episodes} episodes, "
             "one knob at a time; return IQM [95% CI] across seeds", ""]
    fig, axes = plt.subplots(1, len(perturbations), figsize=(4.2 * len(perturbations), 3.8), dpi=80, squeeze=False)
    for ax, (knob, values) in zip(axes[0], perturbations.items()):
        lines += [f"| {knob} ({units.get(knob, 'x nominal')}) | " + " | ".join(f"{v:g}" for v in values) + " |",
                  "|---|" + "---|" * len(values)]
        for name, by_setting in results.items():
            cis = [stats.iqm_ci(by_setting[knob, v], reps=reps) for v in values]
            lines.append(f"| {name} | " + " | ".join(fmt(c) for c in cis) + " |")
            point, lo, hi = np.array(cis).T
            (line,) = ax.plot(values, point, marker="o", ms=3, lw=1.3, label=name)
            ax.fill_between(values, lo, hi, alpha=0.18, color=line.get_color())
        lines.append("")
        if knob.endswith("_scale"):
            ax.set_xscale("log", base=2)
            ax.set_xticks(values, [f"{v:g}" for v in values])
            ax.minorticks_off()
        ax.set_xlabel(f"{knob} ({units.get(knob, 'x nominal')})")
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("return, IQM (95% CI)")
    axes[0][0].legend(fontsize=8)
    fig.suptitle(f"{env}: final policies on perturbed environments ({seeds} seeds)")
    fig.tight_layout()
    fig.savefig(out / "robustness.png", metadata=png_metadata(s))
    plt.close(fig)
    perturbed = {name: np.mean([r for (knob, v), r in by.items() if v != NOMINAL[knob]], axis=0)
                 for name, by in results.items()}
    lines += ["Mean return over every perturbed setting, per seed: " + "; ".join(
        f"{name} {fmt(stats.iqm_ci(r, reps=reps))}" for name, r in perturbed.items()) + ".", ""]
    if "ahpso_ppo" in perturbed and "ppo" in perturbed:
        p = stats.probability_of_improvement(perturbed["ahpso_ppo"], perturbed["ppo"], reps=reps)
        lines.append(f"P(an AHPSO-PPO seed beats a PPO seed on it) = {p[0]:.2f} [{p[1]:.2f}, {p[2]:.2f}].")
    md = "\n".join(lines) + "\n"
    (out / "robustness.md").write_text(md)
    return md


def main(argv=None):
    host_devices.split_cpu()  # one host device per core, before JAX starts
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--figure", choices=sorted(FIGURES), required=True)
    ap.add_argument("--seeds", type=int, default=16)
    ap.add_argument("--ablations", default=",".join(ABLATIONS),
                    help=f"comma-separated, of: {', '.join(ABLATIONS)} (default all; '' for none)")
    ap.add_argument("--quick", action="store_true", help="tiny budgets and 2 seeds (the tests)")
    ap.add_argument("--out", type=Path, help="output folder (default experiments/results/<figure>_<env>)")
    ap.add_argument("--reuse", action="store_true",
                    help="read the complete runs an interrupted study left in <out>/runs instead of training them again")
    args = ap.parse_args(argv)
    ablations = [a for a in args.ablations.split(",") if a]
    unknown = [a for a in ablations if a not in ABLATIONS]
    if unknown:
        ap.error(f"unknown ablation(s) {', '.join(unknown)}; valid: {', '.join(ABLATIONS)}")
    s = stamp()  # the code as it is when the run starts
    env, thresholds = FIGURES[args.figure]
    seeds = 2 if args.quick else args.seeds
    out = args.out or RESULTS / f"{args.figure}_{env}"
    out.mkdir(parents=True, exist_ok=True)
    extra = (QUICK if args.quick else []) + [f"eval_every={EVAL_EVERY[args.figure]}"]
    runs = {**MAIN, **{a: ABLATIONS[a] for a in ablations}}
    summaries, curves = {}, {}
    for name, overrides in runs.items():
        if name == SAME_STEPS:
            overrides = overrides + [same_steps_budget(summaries["ahpso_ppo"], extra + overrides, env)]
        summaries[name], curves[name] = train(env, overrides, seeds, extra, out / "runs" / name.replace(":", "-"),
                                              args.reuse)
        print(name, f"final return mean {summaries[name]['final_return_mean']:.1f}, "
              f"train {summaries[name]['train_time_s']:.1f} s", flush=True)
    reps = 200 if args.quick else stats.REPS
    perturbations = QUICK_PERTURBATIONS if args.quick else PERTURBATIONS
    episodes = 4 if args.quick else ROBUSTNESS_EPISODES
    robust = robustness({name: out / "runs" / name for name in MAIN}, perturbations, episodes)
    shutil.rmtree(out / "runs")  # what the tables need is in the CSVs
    solved = make_env(run_config(env, [], 1, extra)).max_return  # the task's maximum
    numbers = {name: per_seed_numbers(summaries[name], curves[name], thresholds, BUDGETS, solved) for name in runs}
    write_csvs(out, numbers, curves, s)
    main_length = curves["ppo"]["return"].shape[0]
    plot(out / "figure.png", f"{env}: PPO, AHPSO-PPO and DDPG, {seeds} seeds",
         {name: curves[name] for name in MAIN}, thresholds, min(reps, 1000), main_length, s)
    if ablations:
        plot(out / "ablations.png", f"{env}: AHPSO-PPO, PPO and the ablations, {seeds} seeds",
             {name: curves[name] for name in runs if name != "ddpg"}, thresholds, min(reps, 1000), main_length, s)
    md = write_table(out / "table.md", env, seeds, numbers, summaries, thresholds, BUDGETS, reps, solved, s)
    md += "\n" + write_robustness(out, env, seeds, robust, perturbations, episodes, reps, s)
    timing = {a: {k: summary[k] for k in ("compile_time_s", "train_time_s", "wall_time_s")}
              for a, summary in summaries.items()}
    (out / "timing.json").write_text(json.dumps({"stamp": s, **timing}, indent=2) + "\n")
    (out / "curves.csv").unlink(missing_ok=True)  # the thinned form of older runs
    print(md)


if __name__ == "__main__":
    main()
