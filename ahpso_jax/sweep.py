"""Hyperparameter sweeps in one program: `sweep.<key>=[a, b, ...]`.

The grid of swept values (`sweep_grid`: every combination, the first key
varying slowest) is crossed with the seeds into one leading axis of *rows*,
setting-major: row `r` is setting `r // num_seeds` with seed `seed + r %
num_seeds`, and its PRNG key is that seed's, so a row is the run that seed would
make with that setting alone. The rows are what `training.py` vmaps and shards
like seeds; each row's swept values travel with it as arrays, and the algorithms
read them through `view(cfg, values)`, a config whose swept leaves are those
(traced) values. Only keys that change no shape can be swept (each config group's `SWEEPABLE`).

Here also: what a swept run reports per setting (IQM and a 95% bootstrap CI of
the final return across its seeds) and its plot of final return against each
swept value.
"""

from __future__ import annotations

import itertools
from pathlib import Path
from typing import Callable

import numpy as np
from omegaconf import DictConfig, OmegaConf

from ahpso_jax.errors import ConfigError

PLOT_FILE = "sweep.png"


def swept(cfg) -> dict[str, list]:
    """The swept keys and their values, `{"ppo.lr": [1e-4, 3e-4], ...}`, in the order given."""
    out = {}

    def walk(node, prefix):
        for k, v in node.items():
            if isinstance(v, dict):
                walk(v, f"{prefix}{k}.")
            else:
                out[prefix + k] = v

    walk(OmegaConf.to_container(cfg.sweep) if "sweep" in cfg else {}, "")
    return out


def sweep_grid(cfg) -> list[dict]:
    """Every combination of the swept values, the first key varying slowest: `[{"ppo.lr": 1e-4,
    "swarm.sigma": 0.1}, ...]`; `[{}]` (one setting: the config itself) without a sweep."""
    sweep = swept(cfg)
    return [dict(zip(sweep, combo)) for combo in itertools.product(*sweep.values())]


def check(cfg, sweepable: list[str], why_not: Callable[[str], str], validate: Callable) -> None:
    """Each swept key is in `sweepable` (else `why_not(key)` says why); each value is a number
    the key accepts; every point of the grid passes `validate` (relations between keys included)."""
    sweep = swept(cfg)
    for key, values in sweep.items():
        if key not in sweepable:
            raise ConfigError(f"sweep.{key}: {why_not(key)}; sweepable here: {', '.join(sweepable)}")
        integer = type(OmegaConf.select(cfg, key)) is int
        ok = isinstance(values, list) and len(values) >= 1 and all(
            isinstance(v, int) if integer else isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)
        if not ok:
            raise ConfigError(f"sweep.{key}={values!r} must be a non-empty list of {'integers' if integer else 'numbers'},"
                              f" e.g. sweep.{key}=[{'1,2,3' if integer else '0.1,0.2'}]")
        if len(set(values)) != len(values):
            raise ConfigError(f"sweep.{key}={values!r} repeats a value")
    for point in sweep_grid(cfg) if sweep else []:
        single = OmegaConf.merge(cfg, OmegaConf.from_dotlist([f"{k}={v}" for k, v in point.items()]))
        single.sweep = {}
        try:
            validate(single)
        except ConfigError as err:
            raise ConfigError(f"sweep: the grid point {', '.join(f'{k}={v}' for k, v in point.items())} "
                              f"is not valid: {err}") from None


class View:
    """Read-only attribute (and item) access to a config node, with the dotted keys of `values`
    replaced: `view(cfg, {"ppo.lr": x}).ppo.lr is x`. What the algorithms need of a config."""

    def __init__(self, node: DictConfig, values: dict, prefix: str = ""):
        self._node, self._values, self._prefix = node, values, prefix

    def __getattr__(self, name: str):
        if name.startswith("_"):
            raise AttributeError(name)
        key = self._prefix + name
        if key in self._values:
            return self._values[key]
        value = self._node[name]
        return View(value, self._values, key + ".") if isinstance(value, DictConfig) else value

    __getitem__ = __getattr__

    def __iter__(self):
        return iter(self._node)

    def __contains__(self, name) -> bool:
        return name in self._node


def view(cfg, values: dict):
    """`cfg` with the swept keys in `values` (dotted name -> value, e.g. a tracer) in place; a view
    of a view holds both's values (a population member's inside a swept row)."""
    if not values:
        return cfg
    if isinstance(cfg, View):
        return View(cfg._node, {**cfg._values, **values})
    return View(cfg, values)


def num_settings(cfg) -> int:
    return len(sweep_grid(cfg))


def row_values(cfg) -> dict[str, np.ndarray]:
    """Each swept key's value in every row, `[settings * num_seeds]` (setting-major): float32, or
    int32 for integer keys. Empty without a sweep."""
    grid = sweep_grid(cfg)
    if grid == [{}]:
        return {}
    out = {}
    for key in grid[0]:
        column = [point[key] for point in grid]
        dtype = np.int32 if all(isinstance(v, int) for v in column) else np.float32
        out[key] = np.repeat(np.asarray(column, dtype), cfg.num_seeds)
    return out


def row_seeds(cfg) -> list[int]:
    """The seed of every row."""
    return list(range(cfg.seed, cfg.seed + cfg.num_seeds)) * num_settings(cfg)


def summarize(cfg, final_returns: np.ndarray) -> dict:
    """Per setting: its values, each seed's final return (mean over the evaluation episodes), their
    mean, and the IQM with a 95% stratified-bootstrap CI across seeds (`stats.iqm_ci`).
    `final_returns` is `[rows, eval episodes]`."""
    from ahpso_jax import stats

    per_row = np.asarray(final_returns, float).mean(axis=1)
    settings = []
    for i, point in enumerate(sweep_grid(cfg)):
        returns = per_row[i * cfg.num_seeds:(i + 1) * cfg.num_seeds]
        iqm, lo, hi = stats.iqm_ci(returns)
        settings.append({**point, "final_return": [float(r) for r in returns], "final_return_mean": float(returns.mean()),
                         "final_return_iqm": float(iqm), "final_return_iqm_ci95": [float(lo), float(hi)]})
    return {"keys": list(sweep_grid(cfg)[0]), "settings": settings}


def plot(path: Path, cfg, summary: dict) -> None:
    """Final return against each swept value: the IQM and its 95% CI over seeds, with every seed as
    a dot; for several keys, one panel each, the other keys' settings as separate lines."""
    from matplotlib.figure import Figure  # no pyplot: a notebook's own backend is left as it is

    keys, settings = summary["keys"], summary["settings"]
    fig = Figure(figsize=(4.5 * len(keys), 3.6), dpi=100)
    axes = np.atleast_1d(fig.subplots(1, len(keys), squeeze=False)[0])
    for ax, key in zip(axes, keys):
        others = [k for k in keys if k != key]
        groups: dict[tuple, list] = {}
        for s in settings:
            groups.setdefault(tuple(s[k] for k in others), []).append(s)
        for label, group in groups.items():
            x = np.array([s[key] for s in group], float)
            iqm = np.array([s["final_return_iqm"] for s in group])
            ci = np.array([s["final_return_iqm_ci95"] for s in group]).T
            name = ", ".join(f"{k}={v:g}" for k, v in zip(others, label)) or f"IQM of {cfg.num_seeds} seed(s)"
            line = ax.errorbar(x, iqm, yerr=[iqm - ci[0], ci[1] - iqm], marker="o", capsize=3, label=name)
            for s in group:
                ax.scatter([s[key]] * len(s["final_return"]), s["final_return"], s=8, alpha=0.35,
                           color=line[0].get_color())
        values = np.array(sorted({s[key] for s in settings}), float)
        if len(values) > 2 and np.all(values > 0) and values.max() / values.min() >= 10:
            ax.set_xscale("log")
        ax.set_xlabel(key)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="best")
    axes[0].set_ylabel("final return (IQM, 95% CI; dots: seeds)")
    fig.suptitle(f"{cfg.algo} on {cfg.env}: final return per setting")
    fig.tight_layout()
    fig.savefig(path)


__all__ = ["swept", "sweep_grid", "check", "View", "view", "num_settings", "row_values", "row_seeds", "summarize", "plot", "PLOT_FILE"]
