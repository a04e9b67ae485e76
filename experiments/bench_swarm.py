"""AHPSO vs plain PSO on the classic test functions, equal evaluation budgets.

    python experiments/bench_swarm.py [--iterations 1000] [--seeds 30]
    python experiments/bench_swarm.py --problems rastrigin,ackley --dims 30 --seeds 200 --out bench_swarm_d30_200seeds

20 particles, the same number of iterations (so the same fitness evaluations)
for both, `--seeds` independent swarms vmapped, at D = 30 and at the size of
the default CartPole actor. Each seed starts from its own uniform point in the
domain (particle 0 there, the rest at init_scale = 10% of the domain width
around it); bounds = the domain, v_max = 20% of its width. Prints and saves
experiments/results/bench_swarm.{csv,md}, plus the timing of one 1,000-iteration
swarm at D = 500 on Rastrigin. Rastrigin and Ackley compute cos(2 pi x) with
`trig.cos_2pi`: XLA's CPU cos is a scalar call per element and would be most
of the time measured (the D = 500 timing is also given with `jnp.cos`).
"""

from __future__ import annotations

import argparse
import csv
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from ahpso_jax import swarm
from ahpso_jax.swarm import AHPSOConfig, PSOConfig
from ahpso_jax.swarm.trig import cos_2pi  # XLA's CPU cos is a scalar call: see trig.py

RESULTS = Path(__file__).parent / "results"


def sphere(x):
    return jnp.sum(x**2)


def rosenbrock(x):
    return jnp.sum(100.0 * (x[1:] - x[:-1] ** 2) ** 2 + (1.0 - x[:-1]) ** 2)


def rastrigin(x):
    return 10.0 * x.size + jnp.sum(x**2 - 10.0 * cos_2pi(x))


def ackley(x):
    n = x.size
    return (-20.0 * jnp.exp(-0.2 * jnp.sqrt(jnp.sum(x**2) / n)) - jnp.exp(jnp.sum(cos_2pi(x)) / n)
            + 20.0 + jnp.e)


def griewank(x):
    i = jnp.arange(1, x.size + 1)
    return 1.0 + jnp.sum(x**2) / 4000.0 - jnp.prod(jnp.cos(x / jnp.sqrt(i)))


PROBLEMS = {"sphere": (sphere, 100.0), "rosenbrock": (rosenbrock, 30.0), "rastrigin": (rastrigin, 5.12),
            "ackley": (ackley, 32.0), "griewank": (griewank, 600.0)}


def cartpole_actor_dim() -> int:
    from ahpso_jax import config, networks, training

    cfg = config.load(["env=cartpole"])
    actor = networks.make_actor(training.make_env(cfg), cfg.network)
    params = actor.init(jax.random.PRNGKey(0), jnp.zeros(4))
    return int(sum(x.size for x in jax.tree.leaves(params)))


def configs(bound: float, iterations: int):
    common = dict(num_particles=20, iterations=iterations, init_scale=0.1 * 2 * bound, v_max=0.2 * 2 * bound,
                  x_min=-bound, x_max=bound)
    return {"ahpso": AHPSOConfig(**common), "pso": PSOConfig(**common)}


def solve(fn, bound, dim, cfg, seeds):
    """Final best fitness of `seeds` vmapped swarms, and seconds per 1,000 iterations (after compile)."""

    def one(key):
        k0, k1 = jax.random.split(key)
        x0 = jax.random.uniform(k0, (dim,), minval=-bound, maxval=bound)
        return swarm.minimize(fn, x0, k1, cfg)[1]

    run = jax.jit(jax.vmap(one)).lower(jax.random.split(jax.random.PRNGKey(0), seeds)).compile()
    keys = jax.random.split(jax.random.PRNGKey(1), seeds)
    jax.block_until_ready(run(keys))
    t0 = time.perf_counter()
    best = np.asarray(jax.block_until_ready(run(keys)))
    return best, (time.perf_counter() - t0) * 1000.0 / cfg.iterations


def rastrigin_jnp_cos(x):
    """Rastrigin with XLA's cos (a scalar library call per element on CPU), for the timing beside it."""
    return 10.0 * x.size + jnp.sum(x**2 - 10.0 * jnp.cos(2 * jnp.pi * x))


def single_swarm_time(fitness, dim=500, iterations=1000):
    """One swarm of 20 particles, 1,000 iterations, at D = 500 from x = 2: seconds after compile (best of 5)."""
    out = {}
    for name, cfg in configs(5.12, iterations).items():
        run = jax.jit(lambda k: swarm.minimize(fitness, jnp.full((dim,), 2.0), k, cfg)[1]).lower(
            jax.random.PRNGKey(0)).compile()
        jax.block_until_ready(run(jax.random.PRNGKey(0)))
        times = []
        for r in range(5):
            t0 = time.perf_counter()
            jax.block_until_ready(run(jax.random.PRNGKey(r)))
            times.append(time.perf_counter() - t0)
        out[name] = min(times)
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--iterations", type=int, default=1000)
    ap.add_argument("--seeds", type=int, default=30)
    ap.add_argument("--problems", default=",".join(PROBLEMS), help="comma-separated subset of " + ", ".join(PROBLEMS))
    ap.add_argument("--dims", default="30,actor", help="comma-separated dimensions; 'actor' = the default CartPole actor's")
    ap.add_argument("--out", default="bench_swarm", help="results/<out>.{csv,md}")
    args = ap.parse_args()
    bad = [name for name in args.problems.split(",") if name not in PROBLEMS]
    if bad:
        ap.error(f"--problems: unknown {', '.join(bad)}; choose from {', '.join(PROBLEMS)}")
    problems = {name: PROBLEMS[name] for name in args.problems.split(",")}
    dims = [cartpole_actor_dim() if d == "actor" else int(d) for d in args.dims.split(",")]
    rows = []
    for dim in dims:
        for name, (fn, bound) in problems.items():
            for algo, cfg in configs(bound, args.iterations).items():
                best, ms = solve(fn, bound, dim, cfg, args.seeds)
                q1, med, q3 = np.percentile(best, [25, 50, 75])
                rows.append({"problem": name, "dim": dim, "algo": algo, "median": med, "q1": q1, "q3": q3,
                             "s_per_1000_iterations": ms, "seeds": args.seeds, "iterations": args.iterations})
                print(f"{name:10s} D={dim:4d} {algo:6s} median {med:12.4g}  IQR [{q1:.4g}, {q3:.4g}]  "
                      f"{ms:.3f} s / 1000 it ({args.seeds} swarms)", flush=True)
    single = single_swarm_time(rastrigin)
    single_jnp_cos = single_swarm_time(rastrigin_jnp_cos)
    RESULTS.mkdir(exist_ok=True)
    with open(RESULTS / f"{args.out}.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    lines = [f"# AHPSO vs PSO: 20 particles, {args.iterations} iterations each ({args.iterations * 20:,} evaluations), "
             f"{args.seeds} seeds, device {jax.devices()[0].platform}", "",
             "| problem | D | AHPSO median [IQR] | PSO median [IQR] | lower median | s / 1000 it, AHPSO / PSO (all seeds) |",
             "|---|---|---|---|---|---|"]
    for dim in dims:
        for name in problems:
            a, p = [r for r in rows if r["problem"] == name and r["dim"] == dim]
            fmt = lambda r: f"{r['median']:.4g} [{r['q1']:.3g}, {r['q3']:.3g}]"
            winner = "AHPSO" if a["median"] < p["median"] else ("PSO" if p["median"] < a["median"] else "tie")
            lines.append(f"| {name} | {dim} | {fmt(a)} | {fmt(p)} | {winner} | "
                         f"{a['s_per_1000_iterations']:.3f} / {p['s_per_1000_iterations']:.3f} |")
    lines += ["", f"One swarm, 20 particles, 1,000 iterations, Rastrigin D = 500 from x = 2, after compile (best of 5): "
                  f"AHPSO {single['ahpso'] * 1000:.1f} ms, PSO {single['pso'] * 1000:.1f} ms; with `jnp.cos` in the "
                  f"fitness instead of `cos_2pi`: AHPSO {single_jnp_cos['ahpso'] * 1000:.1f} ms, "
                  f"PSO {single_jnp_cos['pso'] * 1000:.1f} ms."]
    md = "\n".join(lines) + "\n"
    (RESULTS / f"{args.out}.md").write_text(md)
    print(md)


if __name__ == "__main__":
    main()
