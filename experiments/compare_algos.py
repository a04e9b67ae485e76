"""PPO and the hybrid's variants side by side, same seeds: what each part of AHPSO-PPO buys.

    cd experiments && python compare_algos.py --env cartpole --seeds 8            # ~4 min on 2 cores
    cd experiments && python compare_algos.py --env inverted_pendulum --seeds 8   # ~10 min
    python compare_algos.py --env cartpole --variants ppo,critic                  # a subset

Every variant trains with the env's shipped defaults and the same seeds,
through `ahpso_jax.train.run` (run directories under
experiments/results/runs/). Variants (`VARIANTS`):

- `ppo`: PPO alone;
- `hybrid`: the hybrid as it was before the critic update and verified
  acceptance (AHPSO, theta <- gbest, the critic untouched);
- `critic`: + the critic learns from gbest's episodes (`swarm.critic_update`);
- `verified`: + gbest adopted only if better on fresh episodes (`swarm.accept`);
- `both`: critic update and verified acceptance (not the default: `critic` is);
- `pso`: `hybrid` with plain PSO instead of AHPSO (`swarm.method=pso`).

Reported, across seeds, as IQM with a 95% bootstrap CI (rliable,
`ahpso_jax/stats.py`): the final deterministic return; the mean training
return over the whole run (the area under the curve per iteration: sample
efficiency on the paper's axis); the first PPO iteration at which the IQM
training return reaches the threshold; real env steps and seconds to that
point. Plots the IQM training return (pointwise CI band) against PPO
iteration, real env steps (mean over seeds) and wall-clock, and the phases'
gains. Saves experiments/results/compare_<env>.{png,md,json}.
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
HYBRID = ["algo=ahpso_ppo"]
VARIANTS = {
    "ppo": ["algo=ppo"],
    "hybrid": HYBRID + ["swarm.critic_update=false", "swarm.accept=always"],
    "critic": HYBRID + ["swarm.critic_update=true", "swarm.accept=always"],
    "verified": HYBRID + ["swarm.critic_update=false", "swarm.accept=verified"],
    "both": HYBRID + ["swarm.critic_update=true", "swarm.accept=verified"],
    "pso": HYBRID + ["swarm.critic_update=false", "swarm.accept=always", "swarm.method=pso"],
}
THRESHOLD = {"cartpole": 475.0, "cartpole_mjx": 475.0, "inverted_pendulum": 450.0}


def column(rows, seeds, name, cast=float):
    """[iterations, seeds] of metrics.csv column `name` (NaN for empty cells)."""
    per_seed = [[r for r in rows if r["seed"] == s] for s in seeds]
    return np.array([[cast(r[name]) if r[name] != "" else np.nan for r in rs] for rs in per_seed]).T


def load(run_dir: Path) -> dict:
    rows = list(csv.DictReader(open(run_dir / "metrics.csv")))
    seeds = sorted({r["seed"] for r in rows}, key=int)
    out = {"return": forward_fill(column(rows, seeds, "return_mean")),
           "env_steps": column(rows, seeds, "env_steps"),
           "wall": column(rows, seeds, "wall_time_s")[:, 0]}
    if "swarm_gain" in rows[0]:
        out["gain"] = column(rows, seeds, "swarm_gain")
        out["verified_gain"] = column(rows, seeds, "swarm_verified_gain")
        out["accepted"] = column(rows, seeds, "swarm_accepted")
    return out


def first_reach(curve: np.ndarray, threshold: float):
    hit = np.flatnonzero(curve >= threshold)
    return int(hit[0]) if len(hit) else None


def summarise(summary: dict, curves: dict, threshold: float) -> dict:
    """The numbers of one variant, across seeds."""
    final = np.array(summary["final_return"])
    auc = np.nanmean(curves["return"], axis=0)  # per seed: mean training return over the run
    iqm_curve = stats.iqm(curves["return"].T)
    reach = first_reach(iqm_curve, threshold)
    out = {"final": stats.iqm_ci(final), "final_mean": float(final.mean()), "final_min": float(final.min()),
           "auc": stats.iqm_ci(auc), "reach_iteration": None if reach is None else reach + 1,
           "reach_env_steps": None if reach is None else float(np.mean(curves["env_steps"][reach])),
           "reach_s": None if reach is None else float(curves["wall"][reach]),
           "env_steps_per_seed": float(np.mean(summary["env_steps_per_seed"])),
           "env_steps_swarm_per_seed": summary["env_steps_swarm_total"] / summary["num_seeds"],
           "env_steps_swarm_simulated_per_seed": (summary["env_steps_simulated_total"]
                                                  - summary["env_steps_ppo_total"]) / summary["num_seeds"],
           "train_s": summary["train_time_s"], "compile_s": summary["compile_time_s"]}
    if "gain" in curves and np.isfinite(curves["verified_gain"][np.isfinite(curves["gain"])]).all():
        gain, verified = curves["gain"], curves["verified_gain"]
        improving = np.isfinite(gain) & (gain > 0)  # phases whose gbest beat the PPO actor on its fitness
        out["improving_adopted"] = float(curves["accepted"][improving].mean())
        out["gain_surviving"] = float(verified[improving].sum() / gain[improving].sum())
    for key in ("swarm_phases", "swarm_gain_mean", "swarm_phases_that_improved", "swarm_accepted_fraction",
                "swarm_verified_gain_mean"):
        if key in summary:
            out[key] = summary[key]
    return out


def plot(path: Path, env: str, seeds: int, curves: dict) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 4, figsize=(19, 4.2), dpi=100)
    for name, c in curves.items():
        point, lo, hi = stats.iqm_ci(c["return"].T, reps=1000)
        xs = (np.arange(1, len(point) + 1), np.mean(c["env_steps"], axis=1), c["wall"])
        for ax, x in zip(axes[:3], xs):
            (line,) = ax.plot(x, point, lw=1.4, label=name)
            ax.fill_between(x, lo, hi, alpha=0.15, color=line.get_color())
        if "gain" in c:
            phase = np.isfinite(c["gain"][:, 0])
            it = np.flatnonzero(phase) + 1
            axes[3].plot(it, stats.iqm(c["gain"][phase].T), lw=1.2, color=line.get_color(), label=f"{name}: gain")
            if np.isfinite(c["verified_gain"][phase]).all():
                axes[3].plot(it, stats.iqm(c["verified_gain"][phase].T), lw=1.0, ls=":", color=line.get_color(),
                             label=f"{name}: gain on fresh episodes")
    labels = ("PPO iteration (the paper's axis)", "real env steps, PPO + swarm (mean over seeds)", "wall-clock (s)")
    for ax, label in zip(axes[:3], labels):
        ax.set_xlabel(label)
        ax.set_ylabel("training return, IQM (95% CI)")
        ax.grid(alpha=0.3)
    axes[1].set_xscale("log")
    axes[0].legend(loc="lower right", fontsize=8)
    axes[3].set_xlabel("PPO iteration")
    axes[3].set_ylabel("phase gain in return, IQM over seeds")
    axes[3].axhline(0, color="k", lw=0.6)
    axes[3].grid(alpha=0.3)
    axes[3].legend(fontsize=7)
    fig.suptitle(f"PPO and AHPSO-PPO variants on {env}, shipped defaults, {seeds} seeds (IQM, rliable)")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def fmt_ci(triple, digits=0) -> str:
    point, lo, hi = (float(x) for x in triple)
    return f"{point:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"


def table(env: str, seeds: int, results: dict, threshold: float) -> str:
    lines = [f"# PPO and AHPSO-PPO variants on {env} ({seeds} seeds, shipped defaults, IQM [95% CI])", "",
             f"| variant | final return | mean training return over the run | first iteration at {threshold:.0f} "
             "| real env steps to it | s to it | real env steps / seed (swarm's) | swarm simulated / seed | train s |",
             "|---|---|---|---|---|---|---|---|---|"]
    for name, r in results.items():
        reach = "not reached" if r["reach_iteration"] is None else str(r["reach_iteration"])
        steps = "" if r["reach_env_steps"] is None else f"{r['reach_env_steps']:,.0f}"
        secs = "" if r["reach_s"] is None else f"{r['reach_s']:.1f}"
        lines.append(f"| {name} | {fmt_ci(r['final'])} | {fmt_ci(r['auc'])} | {reach} | {steps} | {secs} | "
                     f"{r['env_steps_per_seed']:,.0f} ({r['env_steps_swarm_per_seed']:,.0f}) | "
                     f"{r['env_steps_swarm_simulated_per_seed']:,.0f} | {r['train_s']:.1f} |")
    lines += ["", "| variant | phases | phases whose gbest beat the PPO actor on its fitness | mean gain per phase "
              "| gbest adopted | mean gain on fresh episodes (verified) | improving phases adopted (verified) "
              "| share of their gain that survived on fresh episodes |", "|---|---|---|---|---|---|---|---|"]
    for name, r in results.items():
        if "swarm_phases" not in r:
            continue
        pct = lambda key: f"{r[key]:.0%}" if key in r else ""
        verified = f"{r['swarm_verified_gain_mean']:.1f}" if "swarm_verified_gain_mean" in r else ""
        lines.append(f"| {name} | {r['swarm_phases']} | {r['swarm_phases_that_improved']:.0%} | "
                     f"{r['swarm_gain_mean']:.1f} | {r['swarm_accepted_fraction']:.0%} | {verified} | "
                     f"{pct('improving_adopted')} | {pct('gain_surviving')} |")
    return "\n".join(lines) + "\n"


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--env", default="cartpole")
    ap.add_argument("--seeds", type=int, default=8)
    ap.add_argument("--variants", default=",".join(VARIANTS), help=f"comma-separated, of: {', '.join(VARIANTS)}")
    args = ap.parse_args()
    names = args.variants.split(",")
    unknown = [n for n in names if n not in VARIANTS]
    if unknown:
        ap.error(f"unknown variant(s) {', '.join(unknown)}; valid: {', '.join(VARIANTS)}")
    threshold = THRESHOLD[args.env]
    runs = RESULTS / "runs"
    summaries, curves = {}, {}
    for name in names:
        run_dir = runs / f"{args.env}-{name}-{args.seeds}seeds"
        shutil.rmtree(run_dir, ignore_errors=True)
        cfg = config.load([f"env={args.env}", f"num_seeds={args.seeds}", "progress=false"] + VARIANTS[name])
        summaries[name] = run(cfg, run_dir)
        curves[name] = load(run_dir)
        print(name, {k: summaries[name][k] for k in ("final_return_mean", "train_time_s", "env_steps_total")},
              flush=True)
    results = {name: summarise(summaries[name], curves[name], threshold) for name in names}
    RESULTS.mkdir(exist_ok=True)
    plot(RESULTS / f"compare_{args.env}.png", args.env, args.seeds, curves)
    md = table(args.env, args.seeds, results, threshold)
    (RESULTS / f"compare_{args.env}.md").write_text(md)
    as_json = {name: {k: (list(map(float, v)) if isinstance(v, tuple) else v) for k, v in r.items()}
               for name, r in results.items()}
    (RESULTS / f"compare_{args.env}.json").write_text(json.dumps(as_json, indent=2) + "\n")
    print(md)


if __name__ == "__main__":
    main()
