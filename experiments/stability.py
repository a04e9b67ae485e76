"""Does AHPSO-PPO hold a solved task as PPO does? The instability after solving, and its cause.

    cd experiments && python stability.py                       # inverted pendulum, 8 seeds, ~15 min on 2 cores
    python stability.py --env cartpole --seeds 8
    python stability.py --runs ppo,ahpso_ppo,ahpso_ppo:unbounded_mutation   # the cause only, ~10 min
    python stability.py --quick --out DIR                       # tiny budgets, 2 seeds

Trains, on the same seeds (0..N-1, shipped defaults, `deterministic_batching=true`
for the hybrids so a seed reruns alone to the same run):
- `ppo`;
- `ahpso_ppo`: the hybrid's defaults (the swarm in layer units, `swarm.scale=layer`);
- `ahpso_ppo:absolute`: the defaults with the swarm in parameter units (`swarm.scale=absolute`,
  the default the first four rounds found falling; result files stamped before the layer default
  call it `ahpso_ppo`). Every run from here to `stochastic_verified_hold2`, and the three
  `*_steps` runs, moves in parameter units as those rounds did;
- `ahpso_ppo:unbounded_mutation`: eq 21 as the paper writes it, the Cauchy
  jump added after the velocity clamp with no bound of its own
  (`swarm.bounded_mutation=false`);
- `ahpso_ppo:no_critic`: no critic update from the phase;
- `ahpso_ppo:verified`: gbest adopted only if it beats the PPO actor on 10 fresh episodes;
- `ahpso_ppo:stochastic`: fitness from the sampling policy (`swarm.deterministic=false`);
- `ahpso_ppo:episodes4`: fitness from 4 episodes, not 1 (`swarm.episodes=4`): no gbest chosen
  on one lucky start state;
- `ahpso_ppo:critic_episodes16`: the critic's step after each phase on 16 fresh episodes, not 4;
- `ahpso_ppo:stochastic_verified`: the sampling policy's fitness, and gbest adopted only if its
  sampling policy beats the PPO actor's on 10 fresh episodes (no gbest chosen on lucky draws);
- `ahpso_ppo:stochastic_episodes4`: the sampling policy's fitness over 4 episodes;
- `ahpso_ppo:skip_above450`: no phase in a cycle whose PPO training return is at or above 450;
- `ahpso_ppo:hold2`, `ahpso_ppo:hold5`: after a phase adopts an actor other than PPO's, PPO's next
  2 (5: the whole next cycle) iterations move the critic only (`swarm.actor_hold`), so PPO's first
  steps on the adopted actor follow a critic that has learned its values from PPO's own rollouts;
- `ahpso_ppo:stochastic_verified_hold2`: the second round's best rule with that hold;
- `ahpso_ppo:layer`: the swarm's steps in units of each layer's scale (`swarm.scale=layer`): with
  absolute units a step of `v_max` = 0.05 is ~0.2 of the hidden layer's scale and ~0.6 of the
  output layer's (the Gaussian's mean) at PPO iteration ~20, for up to 20 moves a phase;
  `ahpso_ppo:layer_stochastic_verified`: with the second round's best rule;
  `ahpso_ppo:half_steps`, `quarter_steps`, `sixteenth_steps`: absolute units, the start spread and
  velocity clamp 1/2, 1/4 and 1/16 of the default's (0.025, 0.0125, 0.003125): layer units at
  iteration ~20 make the hidden layer's steps ~1/4 of the absolute ones and the mean layer's
  1/8-1/16, so these tell the units from the size.

The rules after `verified` are candidate fixes for the hybrid's falls after solving, each a rule
Algorithm 1 leaves open (`python stability.py --seeds 16 --runs ppo,ahpso_ppo,ahpso_ppo:stochastic,`
`ahpso_ppo:episodes4,ahpso_ppo:critic_episodes16 --out results/stability_candidates`); the second
round follows the first's lead, the sampling policy (`--runs ppo,ahpso_ppo:stochastic_verified,`
`ahpso_ppo:stochastic_episodes4,ahpso_ppo:skip_above450 --out results/stability_candidates2`); the
third gives the critic time with the adopted actor first (`--runs ppo,ahpso_ppo:hold2,ahpso_ppo:hold5,`
`ahpso_ppo:stochastic_verified_hold2 --out results/stability_candidates3`); the fourth moves the
swarm in each layer's units or in smaller steps (`--runs ppo,ahpso_ppo:layer,`
`ahpso_ppo:layer_stochastic_verified,ahpso_ppo:half_steps --out results/stability_candidates4`), and its
control sizes the absolute steps as the layer units do (`--runs ppo,ahpso_ppo:quarter_steps,`
`ahpso_ppo:sixteenth_steps --out results/stability_candidates4_size`).

For each seed it reports, over the PPO iterations after the seed's *own* first solve (its first
training return at the task's maximum; `stats.after_first_solve`): whether it fell below `--below`
(90% of the maximum) again, the share of those iterations below it, the longest run of them in a
row and the lowest return; from the final actor the largest |weight| (PPO's own stay near 1) and
the log-std of its Gaussian; the PPO iteration of its first solve. Across seeds: IQM [95% CI],
and the share of seeds on which the run holds at least as well as PPO's run of the same seed
(paired on the share below; ties count half, so 0.5 is "as PPO"). `--first-seed 16` confirms on
fresh seeds (`results/stability_candidates4_confirm`); `--env cartpole --runs
ppo,ahpso_ppo,ahpso_ppo:layer --out results/stability_cartpole_layer` is the layer units on cartpole.

Writes `experiments/results/stability_<env>.md`, `.csv` (per seed), `_curves.csv.gz` (every
seed's training return per PPO iteration) and `.png` (mean training return per PPO iteration,
95% CI), each stamped with the commit and command (`common.py`).
"""

from __future__ import annotations

import argparse
import csv
import shutil
from pathlib import Path

from ahpso_jax import host_devices
import jax
import numpy as np

from ahpso_jax import config, stats
from ahpso_jax.run import run_dir as run_dir_lib
from ahpso_jax.run.run_dir import forward_fill
from ahpso_jax.train import run
from ahpso_jax.training import make_env
from common import RESULTS, png_metadata, stamp, stamp_lines, write_csv

HYBRID = ["algo=ahpso_ppo", "deterministic_batching=true"]
ABSOLUTE = HYBRID + ["swarm.scale=absolute"]  # parameter units: the first three rounds' and the size control's
RUNS = {
    "ppo": ["algo=ppo"],
    "ahpso_ppo": HYBRID,
    "ahpso_ppo:absolute": ABSOLUTE,
    "ahpso_ppo:unbounded_mutation": ABSOLUTE + ["swarm.bounded_mutation=false"],
    "ahpso_ppo:no_critic": ABSOLUTE + ["swarm.critic_update=false"],
    "ahpso_ppo:verified": ABSOLUTE + ["swarm.accept=verified"],
    "ahpso_ppo:stochastic": ABSOLUTE + ["swarm.deterministic=false"],
    "ahpso_ppo:episodes4": ABSOLUTE + ["swarm.episodes=4"],
    "ahpso_ppo:critic_episodes16": ABSOLUTE + ["swarm.critic_episodes=16"],
    "ahpso_ppo:stochastic_verified": ABSOLUTE + ["swarm.deterministic=false", "swarm.accept=verified"],
    "ahpso_ppo:stochastic_episodes4": ABSOLUTE + ["swarm.deterministic=false", "swarm.episodes=4"],
    "ahpso_ppo:skip_above450": ABSOLUTE + ["swarm.skip_above=450"],
    "ahpso_ppo:hold2": ABSOLUTE + ["swarm.actor_hold=2"],
    "ahpso_ppo:hold5": ABSOLUTE + ["swarm.actor_hold=5"],
    "ahpso_ppo:stochastic_verified_hold2": ABSOLUTE + ["swarm.deterministic=false", "swarm.accept=verified",
                                                     "swarm.actor_hold=2"],
    "ahpso_ppo:layer": HYBRID + ["swarm.scale=layer"],
    "ahpso_ppo:layer_stochastic_verified": HYBRID + ["swarm.scale=layer", "swarm.deterministic=false",
                                                     "swarm.accept=verified"],
    "ahpso_ppo:half_steps": ABSOLUTE + ["swarm.init_scale=0.025", "swarm.v_max=0.025"],
    "ahpso_ppo:quarter_steps": ABSOLUTE + ["swarm.init_scale=0.0125", "swarm.v_max=0.0125"],
    "ahpso_ppo:sixteenth_steps": ABSOLUTE + ["swarm.init_scale=0.003125", "swarm.v_max=0.003125"],
}
QUICK = ["total_timesteps=20480", "max_episode_steps=50", "eval_episodes=2", "swarm.num_particles=4",
         "swarm.iterations=2"]


def train(env: str, overrides: list[str], seeds: int, first_seed: int, extra: list[str], run_dir: Path):
    """(returns [iterations, seeds], final actor params with a leading seed axis) of seeds
    `first_seed` .. `first_seed + seeds - 1`."""
    shutil.rmtree(run_dir, ignore_errors=True)
    cfg = config.load([f"env={env}", f"num_seeds={seeds}", f"seed={first_seed}", "progress=false", "checkpoint_every=0"]
                      + extra + overrides)
    run(cfg, run_dir)
    rows = list(csv.DictReader(open(run_dir / "metrics.csv")))
    returns = np.array([[float(r["return_mean"]) if r["return_mean"] else np.nan for r in rows
                         if r["seed"] == str(first_seed + s)] for s in range(seeds)]).T
    actor = run_dir_lib.load_params(run_dir / run_dir_lib.PARAMS_FILE)["actor"]
    return forward_fill(returns), actor, cfg


def per_seed(returns: np.ndarray, actor, solved: float, below: float) -> dict:
    held = stats.after_first_solve(returns, solved, below)
    weights = {k: v for k, v in actor["params"].items() if k != "log_std"}
    largest = np.max([np.abs(np.asarray(w)).reshape(np.asarray(w).shape[0], -1).max(axis=1)
                      for w in jax.tree.leaves(weights)], axis=0)
    log_std = np.asarray(actor["params"]["log_std"]).reshape(returns.shape[1], -1)[:, 0] \
        if "log_std" in actor["params"] else np.full(returns.shape[1], np.nan)
    first = stats.first_sustained(returns, solved, 1)
    return {"fell": held["fell"], "share_below": held["share_below"], "longest_dip": held["longest_dip"],
            "lowest": held["lowest"], "largest_weight": largest, "log_std": log_std,
            "first_solve": np.where(first >= 0, first + 1, np.nan)}


def main(argv=None):
    host_devices.split_cpu()  # one host device per core, before JAX starts
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--env", default="inverted_pendulum", choices=["inverted_pendulum", "cartpole"])
    ap.add_argument("--seeds", type=int, default=8)
    ap.add_argument("--runs", default=",".join(RUNS), help=f"comma-separated, of: {', '.join(RUNS)} (default all)")
    ap.add_argument("--first-seed", type=int, default=0,
                    help="seeds FIRST .. FIRST + seeds - 1 (a confirmation on fresh seeds)")
    ap.add_argument("--quick", action="store_true", help="tiny budgets and 2 seeds")
    ap.add_argument("--out", type=Path, help="output folder (default experiments/results)")
    args = ap.parse_args(argv)
    runs = [r for r in args.runs.split(",") if r]
    unknown = [r for r in runs if r not in RUNS]
    if unknown or "ppo" not in runs:
        ap.error(f"--runs: {', '.join(unknown) or 'ppo is needed (the paired anchor)'}; valid: {', '.join(RUNS)}")
    seeds = 2 if args.quick else args.seeds
    extra = QUICK if args.quick else []
    out = args.out or RESULTS
    out.mkdir(parents=True, exist_ok=True)
    s = stamp()  # the code as it is when the run starts
    curves, numbers = {}, {}
    for name in runs:
        overrides = RUNS[name]
        returns, actor, cfg = train(args.env, overrides, seeds, args.first_seed, extra,
                                    out / "runs" / name.replace(":", "-"))
        solved = make_env(cfg).max_return  # the task's maximum: these tasks declare one
        below = 0.9 * solved
        curves[name], numbers[name] = returns, per_seed(returns, actor, solved, below)
        print(name, {k: np.round(v, 2).tolist() for k, v in numbers[name].items()}, flush=True)
    shutil.rmtree(out / "runs")
    reps = 200 if args.quick else stats.REPS
    write(out, args.env, seeds, args.first_seed, curves, numbers, solved, below, reps, s)


def write(out: Path, env: str, seeds: int, first_seed: int, curves: dict, numbers: dict, solved: float,
          below: float, reps: int, s: dict) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    stem = out / f"stability_{env}"
    keys = list(next(iter(numbers.values())))
    write_csv(stem.with_suffix(".csv"), ["run", "seed", *keys],
              ([name, first_seed + seed, *(f"{num[k][seed]:.6g}" for k in keys)] for name, num in numbers.items()
               for seed in range(seeds)), s)
    write_csv(out / f"stability_{env}_curves.csv.gz", ["run", "seed", "iteration", "return_mean"],
              ([name, first_seed + seed, i + 1, f"{r:.1f}"] for name, c in curves.items() for seed in range(seeds)
               for i, r in enumerate(c[:, seed])), s)

    def ci(x, digits=2):
        x = np.asarray(x, float)
        x = x[np.isfinite(x)]
        if not len(x):
            return "n/a"
        point, lo, hi = stats.iqm_ci(x, reps=reps)
        return f"{point:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"

    ppo = numbers["ppo"]
    lines = [stamp_lines(s).rstrip(), "",
             f"# {env}: does the return stay up once the task is solved? {seeds} seeds "
             f"({first_seed}-{first_seed + seeds - 1}), shipped "
             f"defaults; IQM [95% CI] across seeds", "",
             f"Per seed, over the PPO iterations after its own first training return of {solved:g} (the task's "
             f"maximum): the seeds that fell below {below:g} again, the share of those iterations below it, the "
             "longest run of them in a row and the lowest return; from the final actor, the largest |weight| "
             "(log-std left out) and the Gaussian's log-std; the PPO iteration of the first solve, the median over "
             "the seeds that solved. Paired against PPO: the share of seeds on which the "
             "run's share below is lower than PPO's on the same seed, ties counting half [95% CI]: 0.5 holds as "
             "PPO does, below 0.5 holds worse. A seed that never solved has no number (the count says how many did).",
             "", "| run | seeds that solved | of them, fell again | share of later iterations below | longest dip "
             "(iterations) | lowest return after solving | largest |weight| | log-std | first solve (iteration) | "
             "paired against PPO |", "|---|---|---|---|---|---|---|---|---|---|"]
    for name, num in numbers.items():
        p = None if name == "ppo" else stats.paired_improvement(-num["share_below"], -ppo["share_below"], reps=reps)
        paired = "" if p is None else f"{p[0]:.2f} [{p[1]:.2f}, {p[2]:.2f}]"
        solved_seeds = np.isfinite(num["fell"])
        lines.append(f"| {name} | {int(solved_seeds.sum())} | {int(np.nansum(num['fell']))} | "
                     f"{ci(num['share_below'])} | {int(np.nanmax(num['longest_dip'])) if solved_seeds.any() else 'n/a'} "
                     f"(most) | {np.nanmin(num['lowest']) if solved_seeds.any() else float('nan'):.0f} (lowest) | "
                     f"{ci(num['largest_weight'], 1)} | {ci(num['log_std'])} | "
                     f"{np.nanmedian(num['first_solve']) if solved_seeds.any() else float('nan'):g} | {paired} |")
    lines += ["", "Per seed, the share of the iterations after its first solve that were below:", "",
              "| run | " + " | ".join(str(first_seed + seed) for seed in range(seeds)) + " |", "|---|" + "---|" * seeds]
    for name, num in numbers.items():
        lines.append(f"| {name} | " + " | ".join(f"{x:.2f}" for x in num["share_below"]) + " |")
    md = "\n".join(lines) + "\n"
    stem.with_suffix(".md").write_text(md)
    fig, ax = plt.subplots(figsize=(8, 4.2), dpi=80)
    for name, returns in curves.items():
        point, lo, hi = stats.interval(returns.T, stats.mean, reps=min(reps, 1000))
        x = np.arange(1, len(point) + 1)
        (line,) = ax.plot(x, point, lw=1.3, label=name)
        ax.fill_between(x, lo, hi, alpha=0.15, color=line.get_color())
    ax.axhline(below, color="k", lw=0.5, ls=":")
    ax.set_xlabel("PPO iteration")
    ax.set_ylabel("training return, mean (95% CI)")
    ax.set_title(f"{env}: {seeds} seeds")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    fig.savefig(stem.with_suffix(".png"), metadata=png_metadata(s))
    plt.close(fig)
    print(md)


if __name__ == "__main__":
    main()
