"""Does a default-configured swarm search, or fly apart? (docs/ahpso.md, "Divergence")

    python experiments/lab/swarm_divergence.py [--seeds 5] [--iterations 1000]

30-D Rastrigin from x0 = 3 (every coordinate: a local minimum, f = 270), no
bounds, `init_scale` 1: the optimisers' own defaults otherwise. For AHPSO as
written, AHPSO with the options that are not the paper (`eq15_random`,
`eq13_random`, `eq15_toward_better`), and plain PSO (also at Table 1's first
w, c1, c2), it tracks the median distance of the particles
from x0 and the median |v| per iteration, and the best fitness found. Prints a
table and saves experiments/results/swarm_divergence.{md,png}.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # experiments/: common.py, bench_ppo.py
from common import RESULTS, png_metadata, stamp, write_md  # noqa: E402

import argparse

import jax
import jax.numpy as jnp
import numpy as np

from ahpso_jax.swarm import AHPSOConfig, PSOConfig, ahpso, pso
from ahpso_jax.swarm.state import tell
from ahpso_jax.kernels.trig import cos_2pi

DIM, START = 30, 3.0


def rastrigin(x):
    return 10.0 * x.size + jnp.sum(x**2 - 10.0 * cos_2pi(x))


def variants(iterations: int) -> dict:
    common = dict(iterations=iterations, init_scale=1.0)
    return {
        "AHPSO (paper)": AHPSOConfig(**common),
        "AHPSO, eq15_random": AHPSOConfig(**common, eq15_random=True),
        "AHPSO, eq13_random": AHPSOConfig(**common, eq13_random=True),
        "AHPSO, both random": AHPSOConfig(**common, eq13_random=True, eq15_random=True),
        "AHPSO, eq15_toward_better": AHPSOConfig(**common, eq15_toward_better=True),
        "AHPSO, eq15_toward_better + eq13_random": AHPSOConfig(**common, eq15_toward_better=True, eq13_random=True),
        "AHPSO, same + w_max 0.7": AHPSOConfig(**common, eq15_toward_better=True, eq13_random=True, w_max=0.7),
        "PSO (Clerc)": PSOConfig(**common),
        "PSO, Table 1's first w, c (0.9, 2.5, 0.5)": PSOConfig(**common, w=0.9, c1=2.5, c2=0.5),
    }


def track(cfg, seeds: int):
    """Per iteration [T, seeds]: median particle distance from x0, median |v|, best fitness so far."""
    algo = ahpso if isinstance(cfg, AHPSOConfig) else pso
    x0 = jnp.full((DIM,), START)

    def one(key):
        k0, k1 = jax.random.split(key)

        def body(state, k):
            state = tell(state, jax.vmap(rastrigin)(state.positions))
            stats = (jnp.median(jnp.linalg.norm(state.positions - x0, axis=1)), jnp.median(jnp.abs(state.velocities)),
                     state.gbest_fitness)
            return algo.move(k, state, cfg), stats

        return jax.lax.scan(body, algo.init(k0, x0, cfg), jax.random.split(k1, cfg.iterations))[1]

    out = jax.jit(jax.vmap(one))(jax.random.split(jax.random.PRNGKey(0), seeds))
    return [np.asarray(a).T for a in out]


def main():
    s = stamp()  # the code as it is when the run starts
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--iterations", type=int, default=1000)
    args = ap.parse_args()
    f0 = float(rastrigin(jnp.full((DIM,), START)))
    rows, curves = [], {}
    for name, cfg in variants(args.iterations).items():
        dist, speed, best = track(cfg, args.seeds)
        curves[name] = (dist, speed)
        improved = int((best[-1] < f0 - 1e-3).sum())
        grow = np.flatnonzero(np.median(dist, axis=1) > 1000 * np.median(dist[0]))
        rows.append(f"| {name} | {np.median(dist[0]):.3g} | {np.median(dist[-1]):.3g} | {np.median(speed[-1]):.3g} | "
                    f"{'iteration ' + str(grow[0] + 1) if len(grow) else 'never'} | {improved} of {args.seeds} | "
                    f"{np.median(best[-1]):.4g} [{best[-1].min():.4g}, {best[-1].max():.4g}] |")
    md = "\n".join([
        f"# Divergence check: 30-D Rastrigin from x0 = {START:g} (f = {f0:.0f}), no bounds, init_scale 1, "
        f"{args.iterations} iterations, {args.seeds} seeds", "",
        "| optimiser | median distance from x0, first | last | median abs(v), last | distance > 1000x the first at | "
        "seeds that improve on x0 | best fitness, median [min, max] |", "|---|---|---|---|---|---|---|", *rows]) + "\n"
    write_md(RESULTS / "swarm_divergence.md", md, s)
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for name, (dist, speed) in curves.items():
        axes[0].semilogy(np.median(dist, axis=1), label=name)
        axes[1].semilogy(np.median(speed, axis=1), label=name)
    axes[0].set(xlabel="iteration", ylabel="median distance of particles from x0")
    axes[1].set(xlabel="iteration", ylabel="median |v| (per coordinate)")
    axes[0].legend(fontsize=8)
    fig.suptitle("30-D Rastrigin from x0 = 3, no bounds (median over seeds)")
    fig.tight_layout()
    fig.savefig(RESULTS / "swarm_divergence.png", dpi=80, metadata=png_metadata(s))


if __name__ == "__main__":
    main()
