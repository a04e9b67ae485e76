"""The run directory: claimed before compiling, filled while training, marked complete last.

A run claims its directory before it compiles (an unwritable or taken
`run_dir` fails there) and writes `INCOMPLETE` into it, saying what state it
is in (running, interrupted, failed, with the command that resumes it). The
marker is removed only after every file is written, so a directory without it
is a complete run, and a directory with it never looks like one.

- `config.yaml`: the fully resolved config (written first: `resume=` reads it);
- `metrics.csv`: one row per (iteration, seed), appended chunk by chunk;
- `checkpoints/`: orbax checkpoints of the whole training state (checkpoint.py);
- `events.out.tfevents.*`: TensorBoard scalars (`logger=tensorboard`; live_log.py);
- `summary.json`: totals and the final deterministic evaluation;
- `learning_curve.png`: mean return against iteration, band across seeds;
- `params.msgpack`: actor and critic parameters of every seed (leading seed
  axis), Flax's msgpack serialisation (no pickle); read by `load_policy`.
"""

from __future__ import annotations

import csv
import importlib
import json
import os
import socket
import sys
import threading
import time
import warnings
from pathlib import Path

import jax

import numpy as np
from flax import serialization
from omegaconf import OmegaConf

from ahpso_jax import config as config_lib

PARAMS_FILE = "params.msgpack"
MARKER = "INCOMPLETE"
CONFIG_FILE = "config.yaml"


def default_run_dir(cfg) -> Path:
    """`runs/<env>-<algo>-<time>-s<seed>-<4 random hex>`: launches in the same second (a loop over seeds
    with `&`) get different names."""
    return Path("runs") / f"{cfg.env.replace('/', '-')}-{cfg.algo}-{time.strftime('%Y%m%d-%H%M%S')}-s{cfg.seed}-{os.urandom(2).hex()}"


def check_target(run_dir: Path) -> None:
    if run_dir.exists() and (not run_dir.is_dir() or any(run_dir.iterdir())):
        raise config_lib.ConfigError(f"run_dir={str(run_dir)!r} already exists and is not empty; choose another run_dir")


def _running_text() -> str:
    return f"running: pid {os.getpid()} on {socket.gethostname()} since {time.strftime('%Y-%m-%d %H:%M:%S')}\n"


def _try_claim(target: Path) -> bool:
    """Create `target/INCOMPLETE` if `target` is empty or new; False if it holds anything else."""
    target.mkdir(parents=True, exist_ok=True)
    try:
        fd = os.open(target / MARKER, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
    except FileExistsError:
        return False
    with os.fdopen(fd, "w") as f:
        f.write(_running_text())
    if sorted(p.name for p in target.iterdir()) != [MARKER]:  # a finished run was there: not ours
        (target / MARKER).unlink()
        return False
    return True


def claim(run_dir: Path, cfg) -> Path:
    """Make `run_dir` this run's (or `run_dir-2`, `-3`, ... if another run took it since
    `check_target`; one warning line), write `INCOMPLETE` and `config.yaml`, return the path.
    Raises ConfigError, one line, if the directory cannot be written."""
    run_dir = Path(run_dir)
    try:
        for n in range(1, 1000):
            target = run_dir if n == 1 else run_dir.with_name(f"{run_dir.name}-{n}")
            if _try_claim(target):
                break
        else:
            raise config_lib.ConfigError(f"run_dir={str(run_dir)!r}: no free name beside it")
        write_config(target / CONFIG_FILE, cfg)
    except OSError as err:
        raise config_lib.ConfigError(f"run_dir={str(run_dir)!r} cannot be written: {err.strerror or err}") from None
    if target != run_dir:
        print(f"warning: run_dir {str(run_dir)!r} was taken by another run; this run goes to {str(target)!r}",
              file=sys.stderr)
    return target


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def load_config(run_dir: Path):
    return config_lib.from_container(OmegaConf.to_container(OmegaConf.load(Path(run_dir) / CONFIG_FILE)))


def reclaim(run_dir: Path):
    """Take over an incomplete run for `resume=`: returns its config. ConfigError (one line) if
    there is nothing to resume: no such run, a complete run, or one whose process still runs."""
    run_dir = Path(run_dir)
    marker = run_dir / MARKER
    if not (run_dir / CONFIG_FILE).is_file():
        raise config_lib.ConfigError(f"resume={str(run_dir)!r} is not a run directory (no {CONFIG_FILE})")
    if not marker.is_file():
        raise config_lib.ConfigError(f"resume={str(run_dir)!r} is a complete run; there is nothing to resume")
    status = marker.read_text().strip()
    words = status.split()
    if status.startswith("running:") and len(words) > 4 and words[4] == socket.gethostname() and words[2].isdigit() \
            and int(words[2]) != os.getpid() and _pid_alive(int(words[2])):
        raise config_lib.ConfigError(f"resume={str(run_dir)!r} is still running (pid {words[2]}); stop it first")
    try:
        cfg = load_config(run_dir)
    except Exception as err:  # any unreadable config is bad input here
        raise config_lib.ConfigError(f"resume={str(run_dir)!r}: {CONFIG_FILE} is unreadable: "
                                     f"{str(err).splitlines()[0]}") from None
    marker.write_text(_running_text())
    return cfg


def resume_command(run_dir: Path) -> str:
    return f"python -m ahpso_jax.train resume={run_dir}"


def mark(run_dir: Path, status: str) -> None:
    """Say in `INCOMPLETE` why the run stopped (and how to resume it)."""
    (Path(run_dir) / MARKER).write_text(status.rstrip() + "\n")


def mark_complete(run_dir: Path) -> None:
    (Path(run_dir) / MARKER).unlink()


def is_complete(run_dir: Path) -> bool:
    """`run_dir` holds a complete run: its params and summary written, no INCOMPLETE marker."""
    run_dir = Path(run_dir)
    return not (run_dir / MARKER).exists() and (run_dir / PARAMS_FILE).is_file() and (run_dir / "summary.json").is_file()


def require_complete(run_dir: Path) -> None:
    """ValueError (one line) unless `run_dir` holds a complete run."""
    run_dir = Path(run_dir)
    if (run_dir / MARKER).is_file():
        status = (run_dir / MARKER).read_text().strip().splitlines()[0]
        raise ValueError(f"{run_dir} is not a complete run ({status}); resume it with: {resume_command(run_dir)}")
    if not (run_dir / PARAMS_FILE).is_file():
        raise ValueError(f"{run_dir} is not a run directory (no {PARAMS_FILE})")


# env_steps = env_steps_ppo + env_steps_swarm: real steps (the swarm's episodes up to their ends);
# env_steps_swarm_simulated: the swarm's steps as computed (whole chunks of the batch)
SHARED_COLUMNS = ("env_steps", "env_steps_ppo", "env_steps_swarm", "env_steps_swarm_simulated", "wall_time_s")
METRIC_COLUMNS = ("return_mean", "eval_return", "episodes", "policy_loss", "value_loss", "entropy", "approx_kl", "clip_frac")


def _cell(value) -> str:
    if isinstance(value, (float, np.floating)):
        return f"{value:.6g}" if np.isfinite(value) else ""
    return str(int(value))


def write_metrics_csv(path: Path, metrics: dict, seeds: list[int], shared: dict, first: int = 0,
                      last: int | None = None, swept: dict | None = None) -> None:
    """Rows for iterations [first, last) (default: all), one per (iteration, row), appended to
    `path` (written anew with its header when `first` is 0). `metrics[name]` is
    `[iterations, seeds]`; `shared[name]` is `[iterations, seeds]` or `[iterations]` (the same
    for every seed), cumulative. `seeds` is each row's seed; `swept` (a sweep's keys and each row's
    value) adds a column per key after `seed`. Empty cell: no value (no episode ended in that iteration, or a
    swarm column on an iteration that had no swarm phase)."""
    n_iter = len(shared["env_steps"])
    last = n_iter if last is None else last
    shared = {k: np.broadcast_to(np.asarray(v).reshape(len(v), -1), (len(v), len(seeds))) for k, v in shared.items()}
    known = [c for c in METRIC_COLUMNS if c in metrics]  # DDPG has no PPO losses
    extra = sorted(k for k in metrics if k not in METRIC_COLUMNS)
    swept = swept or {}
    columns = ["seed", *swept, "iteration", *SHARED_COLUMNS, *known, *extra]
    with open(path, "w" if first == 0 else "a", newline="") as f:
        w = csv.writer(f)
        if first == 0:
            w.writerow(columns)
        for i in range(first, last):
            for s, seed in enumerate(seeds):
                row = {"seed": seed, **{k: v[s] for k, v in swept.items()}, "iteration": i, **{k: v[i, s] for k, v in shared.items()},
                       **{k: np.asarray(v)[i, s] for k, v in metrics.items()}}
                w.writerow([_cell(row[c]) for c in columns])
        f.flush()


def write_summary(path: Path, summary: dict) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(summary, indent=2) + "\n")
    os.replace(tmp, path)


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


def preload_plotting() -> None:
    """Import matplotlib on a background thread while the run computes, so that
    `plot_learning_curve` at its end does not wait for it: the device's work leaves Python's lock
    free (docs/performance.md, start-up)."""
    threading.Thread(target=importlib.import_module, args=("matplotlib.figure",), daemon=True).start()


def plot_learning_curve(path: Path, returns: np.ndarray, shared: dict, title: str) -> None:
    """Mean training return across seeds (min-max band) against PPO iteration (the paper's axis),
    real env steps (PPO's and the swarm's; the mean over seeds where they differ) and wall-clock.
    `returns` is `[iterations, seeds]`."""
    from matplotlib.figure import Figure  # no pyplot: a notebook's own backend is left as it is

    r = forward_fill(returns)
    with warnings.catch_warnings():  # all-NaN rows before the first finished episode
        warnings.simplefilter("ignore", RuntimeWarning)
        mean, lo, hi = np.nanmean(r, 1), np.nanmin(r, 1), np.nanmax(r, 1)
    steps = np.asarray(shared["env_steps"]).reshape(r.shape[0], -1).mean(axis=1)
    axes_x = [(np.arange(1, r.shape[0] + 1), "PPO iteration"), (steps, "real env steps (PPO + swarm)"),
              (shared["wall_time_s"], "wall-clock (s)")]
    fig = Figure(figsize=(13, 3.6), dpi=100)
    axes = fig.subplots(1, 3, sharey=True)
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


POPULATION_PLOT = "population.png"


def plot_population(path: Path, metrics: dict, search: list[str], size: int, log_keys: set, title: str) -> None:
    """algo=pbt_ppo: each member's searched hyperparameters against PPO iteration (seed 0's
    population; a dot where a member copied another), and each member's fitness at each step.
    `metrics` holds the `m<j>_<key>`, `m<j>_fitness` and `m<j>_parent` columns `[iterations, rows]`."""
    from matplotlib.figure import Figure

    x = np.arange(1, metrics[f"m0_{search[0]}"].shape[0] + 1)
    fig = Figure(figsize=(4.2 * (len(search) + 1), 3.6), dpi=100)
    axes = fig.subplots(1, len(search) + 1, squeeze=False)[0]
    colors = [f"C{j % 10}" for j in range(size)]
    for ax, key in zip(axes, search):
        for j in range(size):
            value, parent = metrics[f"m{j}_{key}"][:, 0], metrics[f"m{j}_parent"][:, 0]
            ax.plot(x, value, color=colors[j], lw=1, label=f"member {j}" if key == search[0] else None)
            copied = np.flatnonzero((parent >= 0) & (parent != j))
            ax.scatter(x[copied], value[np.minimum(copied + 1, len(x) - 1)], s=10, color=colors[j])
        if key in log_keys:
            ax.set_yscale("log")
        ax.set_xlabel("PPO iteration")
        ax.set_title(f"ppo.{key}")
        ax.grid(alpha=0.3)
    ax = axes[-1]
    for j in range(size):
        fitness = metrics[f"m{j}_fitness"][:, 0]
        seen = np.isfinite(fitness)
        ax.plot(x[seen], fitness[seen], color=colors[j], lw=1)
    ax.set_xlabel("PPO iteration")
    ax.set_title("fitness (mean training return of the step)")
    ax.grid(alpha=0.3)
    axes[0].legend(fontsize=6, loc="best")
    fig.suptitle(title + " (dots: a copy of a better member)")
    fig.tight_layout()
    fig.savefig(path)
