"""What a run leaves behind, written all at once or not at all.

Files go to a hidden staging folder beside the run directory, which is renamed
into place only after every file is written. A run that fails leaves
`<run_dir>.failed/` (with `error.txt`) instead, never a directory that looks
complete.

- `config.yaml`: the fully resolved config;
- `metrics.csv`: one row per (seed, iteration);
- `summary.json`: totals and the final deterministic evaluation;
- `learning_curve.png`: mean return against iteration, band across seeds;
- `params.msgpack`: actor and critic parameters of every seed (leading seed
  axis), Flax's msgpack serialisation (no pickle); read by `load_policy`.
"""

from __future__ import annotations

import contextlib
import csv
import json
import os
import shutil
import sys
import time
import warnings
from pathlib import Path

import jax

import numpy as np
from flax import serialization
from omegaconf import OmegaConf

from ahpso_jax import config as config_lib

PARAMS_FILE = "params.msgpack"


def default_run_dir(cfg) -> Path:
    """`runs/<env>-<algo>-<time>-s<seed>-<4 random hex>`: launches in the same second (a loop over seeds
    with `&`) get different names."""
    return Path("runs") / f"{cfg.env}-{cfg.algo}-{time.strftime('%Y%m%d-%H%M%S')}-s{cfg.seed}-{os.urandom(2).hex()}"


def check_target(run_dir: Path) -> None:
    if run_dir.exists() and (not run_dir.is_dir() or any(run_dir.iterdir())):
        raise config_lib.ConfigError(f"run_dir={str(run_dir)!r} already exists and is not empty; choose another run_dir")


class Staging:
    """The staging folder (`path`) and, once complete, where the run landed (`final`)."""

    def __init__(self, path: Path):
        self.path = path
        self.final: Path | None = None


def _move_into_place(stage: Path, run_dir: Path) -> Path:
    """Rename `stage` to `run_dir`, or to `run_dir-2`, `-3`, ... if another run took the name meanwhile.

    `rename` onto an empty directory replaces it and onto a non-empty one fails, atomically,
    so two runs finishing together cannot both land in one directory.
    """
    for n in range(1, 1000):
        target = run_dir if n == 1 else run_dir.with_name(f"{run_dir.name}-{n}")
        try:
            os.rename(stage, target)
            return target
        except OSError:
            if not target.exists():
                raise
    raise OSError(f"no free name next to {run_dir}")


@contextlib.contextmanager
def staged(run_dir: Path):
    """Yield a `Staging`; on success its folder becomes `run_dir` (see `_move_into_place`), on error
    `<run_dir>.failed`."""
    run_dir = Path(run_dir)
    run_dir.parent.mkdir(parents=True, exist_ok=True)
    stage = run_dir.parent / f".{run_dir.name}.incomplete-{os.getpid()}"
    shutil.rmtree(stage, ignore_errors=True)
    stage.mkdir()
    staging = Staging(stage)
    try:
        yield staging
    except BaseException as err:
        (stage / "error.txt").write_text(f"{type(err).__name__}: {err}\n")
        failed = run_dir.parent / f"{run_dir.name}.failed"
        shutil.rmtree(failed, ignore_errors=True)
        stage.rename(failed)
        raise
    staging.final = _move_into_place(stage, run_dir)
    if staging.final != run_dir:
        print(f"warning: run_dir {str(run_dir)!r} was taken by another run while this one trained; "
              f"this run's results are in {str(staging.final)!r}", file=sys.stderr)


# env_steps = env_steps_ppo + env_steps_swarm: real steps (the swarm's episodes up to their ends);
# env_steps_swarm_simulated: the swarm's steps as computed (whole chunks of the batch)
SHARED_COLUMNS = ("env_steps", "env_steps_ppo", "env_steps_swarm", "env_steps_swarm_simulated", "wall_time_s")
METRIC_COLUMNS = ("return_mean", "episodes", "policy_loss", "value_loss", "entropy", "approx_kl", "clip_frac")


def _cell(value) -> str:
    if isinstance(value, (float, np.floating)):
        return f"{value:.6g}" if np.isfinite(value) else ""
    return str(int(value))


def write_metrics_csv(path: Path, metrics: dict, seeds: list[int], shared: dict) -> None:
    """One row per (seed, iteration). `metrics[name]` is `[iterations, seeds]`; `shared[name]`
    is `[iterations, seeds]` or `[iterations]` (the same for every seed), cumulative. Empty cell:
    no value (no episode ended in that iteration, or a swarm column on an iteration that had no
    swarm phase)."""
    shared = {k: np.broadcast_to(np.asarray(v).reshape(len(v), -1), (len(v), len(seeds))) for k, v in shared.items()}
    known = [c for c in METRIC_COLUMNS if c in metrics]  # DDPG has no PPO losses
    extra = sorted(k for k in metrics if k not in METRIC_COLUMNS)
    columns = ["seed", "iteration", *SHARED_COLUMNS, *known, *extra]
    n_iter = len(shared["env_steps"])
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(columns)
        for s, seed in enumerate(seeds):
            for i in range(n_iter):
                row = {"seed": seed, "iteration": i, **{k: v[i, s] for k, v in shared.items()},
                       **{k: np.asarray(v)[i, s] for k, v in metrics.items()}}
                w.writerow([_cell(row[c]) for c in columns])


def write_summary(path: Path, summary: dict) -> None:
    path.write_text(json.dumps(summary, indent=2) + "\n")


def write_config(path: Path, cfg) -> None:
    path.write_text(OmegaConf.to_yaml(cfg))


def save_params(path: Path, params) -> None:
    state = serialization.to_state_dict(jax.tree.map(np.asarray, params))
    path.write_bytes(serialization.msgpack_serialize(state))


def load_params(path: Path):
    return serialization.msgpack_restore(Path(path).read_bytes())


def forward_fill(x: np.ndarray) -> np.ndarray:
    """Fill NaNs (iterations with no finished episode) with the last value, per column."""
    x = np.array(x, dtype=float)
    for j in range(x.shape[1]):
        last = np.nan
        for i in range(x.shape[0]):
            if np.isnan(x[i, j]):
                x[i, j] = last
            else:
                last = x[i, j]
    return x


def plot_learning_curve(path: Path, returns: np.ndarray, shared: dict, title: str) -> None:
    """Mean training return across seeds (min-max band) against PPO iteration (the paper's axis),
    real env steps (PPO's and the swarm's; the mean over seeds where they differ) and wall-clock.
    `returns` is `[iterations, seeds]`."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    r = forward_fill(returns)
    with warnings.catch_warnings():  # all-NaN rows before the first finished episode
        warnings.simplefilter("ignore", RuntimeWarning)
        mean, lo, hi = np.nanmean(r, 1), np.nanmin(r, 1), np.nanmax(r, 1)
    steps = np.asarray(shared["env_steps"]).reshape(r.shape[0], -1).mean(axis=1)
    axes_x = [(np.arange(1, r.shape[0] + 1), "PPO iteration"), (steps, "real env steps (PPO + swarm)"),
              (shared["wall_time_s"], "wall-clock (s)")]
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.6), dpi=100, sharey=True)
    for ax, (x, label) in zip(axes, axes_x):
        ax.plot(x, mean, lw=1.5, label=f"mean of {r.shape[1]} seed(s)")
        if r.shape[1] > 1:
            ax.fill_between(x, lo, hi, alpha=0.25, label="min-max across seeds")
        ax.set_xlabel(label)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("training episode return")
    axes[0].legend(loc="lower right")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
