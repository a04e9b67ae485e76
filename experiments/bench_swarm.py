"""AHPSO vs plain PSO on shifted test functions, equal evaluation budgets, with and without bounds.

    python experiments/bench_swarm.py [--iterations 1000] [--seeds 30] [--dims 10,30,100]
    python experiments/bench_swarm.py --problems rastrigin,ackley --dims 30 --seeds 200 --out bench_swarm_d30_200seeds

Fair by construction: each seed moves the optimum to its own uniform point in
[-2, 2]^D (no method can start at or be drawn to the origin), and every
particle, particle 0 included, starts uniformly over the whole domain. 20
particles and the same iterations (so the same fitness evaluations) for all.
Two settings: `bounded` (positions confined to the domain SPSO-2011's way,
`swarm.state.clip_motion`, and v_max = 20% of its width) and `unbounded`
(neither). Optimisers: AHPSO as the paper writes it (Table 1), AHPSO with the
two changes that are not the paper (`eq15_toward_better`, `eq13_random`), and
plain PSO with Clerc's constants. Prints and saves
experiments/results/<out>.{csv,md}, plus the timing of one 1,000-iteration
swarm at D = 500 on Rastrigin. Rastrigin and Ackley compute cos(2 pi x) with
`trig.cos_2pi`: XLA's CPU cos is a scalar call per element and would be most
of the time measured (the D = 500 timing is also given with `jnp.cos`).
"""

from __future__ import annotations

import argparse
import time

import jax
import jax.numpy as jnp
import numpy as np

from ahpso_jax import swarm
from ahpso_jax.swarm import AHPSOConfig, PSOConfig, ahpso, pso
from ahpso_jax.swarm.state import run
from ahpso_jax.kernels.trig import cos_2pi  # XLA's CPU cos is a scalar call: see trig.py
from common import RESULTS, stamp, write_csv, write_md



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
OPTIMUM = {"rosenbrock": 1.0}  # where each unshifted function has its minimum (0 elsewhere); f* = 0 for all
SHIFT = 2.0  # each seed's optimum: uniform in [-SHIFT, SHIFT]^D


def configs(bound: float, iterations: int, bounded: bool):
    box = dict(x_min=-bound, x_max=bound, v_max=0.2 * 2 * bound) if bounded else {}
    common = dict(num_particles=20, iterations=iterations, **box)
    return {"ahpso": AHPSOConfig(**common), "ahpso_fixed": AHPSOConfig(**common, eq15_toward_better=True,
                                                                     eq13_random=True),
            "pso": PSOConfig(**common)}


def solve(name, dim, cfg, seeds):
    """Final best fitness of `seeds` vmapped swarms on shifted `name`, and seconds per 1,000 iterations."""
    fn, bound = PROBLEMS[name]
    algo = ahpso if isinstance(cfg, AHPSOConfig) else pso

    def one(key):
        k_shift, k_start, k_init, k_run = jax.random.split(key, 4)
        shift = jax.random.uniform(k_shift, (dim,), minval=-SHIFT, maxval=SHIFT)
        fitness = jax.vmap(lambda x: fn(x - shift + OPTIMUM.get(name, 0.0)))
        start = jax.random.uniform(k_start, (cfg.num_particles, dim), minval=-bound, maxval=bound)
        state = algo.init(k_init, jnp.zeros(dim), cfg).replace(positions=start, pbest=start)  # the whole box
        final, _ = run(lambda _, x: fitness(x), lambda _: state, lambda k, st: algo.move(k, st, cfg), k_run,
                       cfg.iterations)
        return final.gbest_fitness

    compiled = jax.jit(jax.vmap(one)).lower(jax.random.split(jax.random.PRNGKey(0), seeds)).compile()
    keys = jax.random.split(jax.random.PRNGKey(1), seeds)
    jax.block_until_ready(compiled(keys))
    t0 = time.perf_counter()
    best = np.asarray(jax.block_until_ready(compiled(keys)))
    return best, (time.perf_counter() - t0) * 1000.0 / cfg.iterations


def rastrigin_jnp_cos(x):
    """Rastrigin with XLA's cos (a scalar library call per element on CPU), for the timing beside it."""
    return 10.0 * x.size + jnp.sum(x**2 - 10.0 * jnp.cos(2 * jnp.pi * x))


def single_swarm_time(fitness, dim=500, iterations=1000):
    """One swarm of 20 particles, 1,000 iterations, at D = 500 from x = 2, bounded: seconds after compile (best of 5)."""
    out = {}
    for name, cfg in configs(5.12, iterations, bounded=True).items():
        if name == "ahpso_fixed":
            continue
        fn = jax.jit(lambda k: swarm.minimize(fitness, jnp.full((dim,), 2.0), k, cfg)[1]).lower(
            jax.random.PRNGKey(0)).compile()
        jax.block_until_ready(fn(jax.random.PRNGKey(0)))
        times = []
        for r in range(5):
            t0 = time.perf_counter()
            jax.block_until_ready(fn(jax.random.PRNGKey(r)))
            times.append(time.perf_counter() - t0)
        out[name] = min(times)
    return out


LABELS = {"ahpso": "AHPSO (paper)", "ahpso_fixed": "AHPSO, eq15_toward_better + eq13_random", "pso": "PSO"}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--iterations", type=int, default=1000)
    ap.add_argument("--seeds", type=int, default=30)
    ap.add_argument("--problems", default=",".join(PROBLEMS), help="comma-separated subset of " + ", ".join(PROBLEMS))
    ap.add_argument("--dims", default="10,30,100", help="comma-separated dimensions")
    ap.add_argument("--out", default="bench_swarm", help="results/<out>.{csv,md}")
    args = ap.parse_args()
    st = stamp()  # the code as it is when the run starts
    bad = [name for name in args.problems.split(",") if name not in PROBLEMS]
    if bad:
        ap.error(f"--problems: unknown {', '.join(bad)}; choose from {', '.join(PROBLEMS)}")
    problems = args.problems.split(",")
    dims = [int(d) for d in args.dims.split(",")]
    rows = []
    for bounded in (True, False):
        for dim in dims:
            for name in problems:
                for algo, cfg in configs(PROBLEMS[name][1], args.iterations, bounded).items():
                    best, ms = solve(name, dim, cfg, args.seeds)
                    q1, med, q3 = np.percentile(best, [25, 50, 75])
                    rows.append({"bounds": "bounded" if bounded else "unbounded", "problem": name, "dim": dim,
                                 "algo": algo, "median": med, "q1": q1, "q3": q3, "s_per_1000_iterations": ms,
                                 "seeds": args.seeds, "iterations": args.iterations})
                    print(f"{rows[-1]['bounds']:9s} {name:10s} D={dim:4d} {algo:11s} median {med:12.4g}  "
                          f"IQR [{q1:.4g}, {q3:.4g}]  {ms:.3f} s / 1000 it", flush=True)
    single = single_swarm_time(rastrigin)
    single_jnp_cos = single_swarm_time(rastrigin_jnp_cos)
    write_csv(RESULTS / f"{args.out}.csv", list(rows[0]), (r.values() for r in rows), st)
    fmt = lambda r: f"{r['median']:.4g} [{r['q1']:.3g}, {r['q3']:.3g}]"
    cells = {}  # (bounds, problem, dim) -> {algo: row}
    for r in rows:
        cells.setdefault((r["bounds"], r["problem"], r["dim"]), {})[r["algo"]] = r
    lowest = {cell: min(by_algo, key=lambda a: by_algo[a]["median"]) for cell, by_algo in cells.items()}
    lines = [f"# AHPSO vs PSO on shifted functions: 20 particles, {args.iterations} iterations each "
             f"({args.iterations * 20:,} evaluations), {args.seeds} seeds, whole-box start, device "
             f"{jax.devices()[0].platform}", "",
             "Final best f (f* = 0), median [IQR] across seeds; `lowest` = the lowest median.", ""]
    for bounds in ("bounded", "unbounded"):
        lines += [f"## {bounds}" + (" (SPSO-2011 confinement, v_max = 20% of the width)" if bounds == "bounded"
                                    else " (no position or velocity bounds)"), "",
                  "| problem | D | " + " | ".join(LABELS.values()) + " | lowest |", "|---|---|---|---|---|---|"]
        for dim in dims:
            for name in problems:
                cell = (bounds, name, dim)
                lines.append(f"| {name} | {dim} | " + " | ".join(fmt(cells[cell][a]) for a in LABELS)
                             + f" | {LABELS[lowest[cell]]} |")
        lines.append("")
    wins = {a: sum(1 for winner in lowest.values() if winner == a) for a in LABELS}
    lines += [f"Lowest median, out of {len(cells)}: " + ", ".join(f"{LABELS[a]} {n}" for a, n in wins.items()) + ".", "",
              f"One swarm, 20 particles, 1,000 iterations, Rastrigin D = 500 from x = 2, bounded, after compile "
              f"(best of 5): AHPSO {single['ahpso'] * 1000:.1f} ms, PSO {single['pso'] * 1000:.1f} ms; with `jnp.cos` "
              f"in the fitness instead of `cos_2pi`: AHPSO {single_jnp_cos['ahpso'] * 1000:.1f} ms, "
              f"PSO {single_jnp_cos['pso'] * 1000:.1f} ms."]
    md = "\n".join(lines) + "\n"
    write_md(RESULTS / f"{args.out}.md", md, st)


if __name__ == "__main__":
    main()
