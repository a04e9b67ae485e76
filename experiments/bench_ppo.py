"""PPO benchmark: raw env throughput, PPO throughput, compile time, time to solve.

    python experiments/bench_ppo.py            # everything (~4 minutes on 2 cores)
    python experiments/bench_ppo.py --quick    # skip the shell (CLI) timings
    python experiments/bench_ppo.py --purejaxrl SNAPSHOT/purejaxrl --purejaxrl-python VENV/bin/python
                                               # PureJaxRL's own code timed in the same run (the anchor)

"PureJaxRL's config" rows run `preset=purejaxrl_cartpole`: PureJaxRL's network (2 x 64 tanh actor
and critic), loss (clipped value loss with its 1/2) and budget; the one difference is that our
GAE bootstraps on truncation. "ours, 1 x 64" rows are the same budget with our default network
and loss (eq 5's unclipped value loss), labelled as ours.

Prints a table and saves experiments/results/bench_ppo.{json,md}. All numbers
in one run, side by side, on whatever machine runs it (`device` says which).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import jax
import numpy as np

from ahpso_jax import config, envs, host_devices, training
from ahpso_jax import sweep as sweep_lib
from ahpso_jax.run.run_dir import forward_fill
from ahpso_jax.training import compiler_options

from common import RESULTS, stamp, write_json, write_md  # noqa: E402
PUREJAXRL_CARTPOLE = ["preset=purejaxrl_cartpole"]
REPEATS = 3  # ours and PureJaxRL's same-work rows: the fastest of 3 runs of the compiled program, each
OURS_ON_PUREJAXRL_BUDGET = PUREJAXRL_CARTPOLE + ["network.actor_hidden=[64]", "network.critic_hidden=[64]",
                                                "ppo.clip_value=false"]


def raw_env_throughput(name: str, num_envs: int, steps: int = 2000, chunk: int = 100) -> float:
    """Env steps/s of the vmapped env alone under a uniformly random policy.

    Stepped the way the trainer steps it (`ppo.rollout`): each chunk of `chunk`
    steps draws its random actions and reset states in one batch, then a
    `lax.scan` runs `step_with_reset`. A draw inside the scan body would time
    the CPU's rolled threefry loop rather than the physics.
    """
    env = envs.make(name)

    def run(key):
        k_init, k_run = jax.random.split(key)
        state = jax.vmap(env.reset)(jax.random.split(k_init, num_envs))

        def one_chunk(state, key):
            k_act, k_reset = jax.random.split(key)
            if env.discrete:
                actions = jax.random.randint(k_act, (chunk, num_envs), 0, env.num_actions)
            else:
                actions = jax.random.uniform(k_act, (chunk, num_envs, env.action_size), minval=env.action_low,
                                             maxval=env.action_high)
            resets = jax.vmap(jax.vmap(env.reset))(jax.random.split(k_reset, (chunk, num_envs)))

            def body(state, xs):
                action, reset = xs
                state, out = jax.vmap(env.step_with_reset)(state, action, reset)
                return state, out.final_obs.sum()  # depends on the physics, so XLA cannot drop it

            state, sums = jax.lax.scan(body, state, (actions, resets))
            return state, sums.sum()

        return jax.lax.scan(one_chunk, state, jax.random.split(k_run, steps // chunk))[1].sum()

    compiled = jax.jit(run).lower(jax.random.PRNGKey(0)).compile(compiler_options())
    jax.block_until_ready(compiled(jax.random.PRNGKey(0)))
    t0 = time.perf_counter()
    jax.block_until_ready(compiled(jax.random.PRNGKey(1)))
    return num_envs * (steps // chunk) * chunk / (time.perf_counter() - t0)


def time_training(overrides: list[str], repeats: int = 1) -> dict:
    """Compile and run one training program (the fastest of `repeats` runs: this machine's timings
    move by up to ~1.5x); time-to-threshold from its metrics.

    Each program runs in a child process whose CPU is set up as the CLI sets it for the same rows
    (`host_devices.split_cpu(rows)`: one device per core for sharded seeds, one device and one
    worker thread for a single seed), since that is set once per process, before JAX starts.
    """
    out = subprocess.run([sys.executable, __file__, "--time-one", json.dumps(overrides), "--repeats", str(repeats)],
                         check=True, capture_output=True, text=True, timeout=1800)
    result = json.loads(out.stdout.strip().splitlines()[-1])
    result["return_mean"] = np.asarray(result["return_mean"], float)
    result["report_times"] = {int(k): v for k, v in result["report_times"].items()}
    return result


def _time_here(overrides: list[str], repeats: int) -> dict:
    """`time_training`'s child: set up the CPU for the config's rows, then compile and time it."""
    cfg = config.load(["algo=ppo"] + overrides + ["progress=false"])
    host_devices.split_cpu(len(sweep_lib.row_seeds(cfg)))
    times = {}

    def progress(i, *_):
        times[int(i)] = time.perf_counter()

    trainer = training.make_train(cfg, progress=progress)
    keys = training.seed_keys(cfg)
    t0 = time.perf_counter()
    compiled = jax.jit(trainer.train).lower(keys).compile(compiler_options())
    compile_s = time.perf_counter() - t0
    best = None
    for _ in range(repeats):
        times.clear()
        t0 = time.perf_counter()
        _, metrics, final = jax.block_until_ready(compiled(keys))
        train_s = time.perf_counter() - t0
        if best is None or train_s < best[0]:
            best = (train_s, t0, dict(times))
    train_s, t0, times = best
    steps = trainer.num_iterations * trainer.steps_per_iteration
    return {"config": overrides, "compile_s": compile_s, "train_s": train_s,
            "env_steps_per_s": steps * cfg.num_seeds / train_s, "env_steps_per_seed": steps,
            "final_return": np.asarray(final).mean(axis=1).tolist(),
            "return_mean": np.asarray(metrics["return_mean"]).tolist(), "report_times": times, "start": t0,
            "steps_per_iteration": trainer.steps_per_iteration, "devices": len(jax.devices()),
            "cpu_threads": os.environ.get("PJRT_NPROC", "XLA's default")}


def first_pass(result: dict, threshold: float):
    """(env steps, seconds after start) when the mean training return across seeds first reached threshold."""
    filled = forward_fill(result["return_mean"])  # iterations with no finished episode keep the last value
    mean = np.nanmean(filled, axis=1) if np.isfinite(filled).any() else filled[:, 0]
    hits = np.flatnonzero(mean >= threshold)
    if len(hits) == 0:
        return None, None
    i = int(hits[0])
    seen = sorted(result["report_times"])
    later = [k for k in seen if k >= i]
    t = result["report_times"][later[0]] - result["start"] if later else result["train_s"]
    return (i + 1) * result["steps_per_iteration"], t


def shell_time(args: list[str]) -> tuple[float, dict]:
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "ahpso_jax.train", *args, f"run_dir={tmp}/run", "progress=false"],
                       check=True, capture_output=True)
        wall = time.perf_counter() - t0
        return wall, json.loads((Path(tmp) / "run" / "summary.json").read_text())


def run_anchor(python: str, script: str, args: list[str], threads: int | None = None, xla_flags: str = "") -> dict:
    """An anchor script of this folder (`purejaxrl_anchor.py`, `rejax_anchor.py`) under `python` (its
    own venv if given), the CPU as the user left it; returns the JSON line it prints last.

    `threads`: XLA:CPU's intra-op pool size (`PJRT_NPROC`); None leaves XLA's default, as a user runs it.
    `xla_flags`: added to the user's XLA_FLAGS (bench_peers.py --ops: per-thunk trace events).
    """
    env = {k: v for k, v in os.environ.items() if k not in host_devices.THREADS}
    if threads is not None:
        env["PJRT_NPROC"] = str(threads)
    if xla_flags:
        env["XLA_FLAGS"] = f"{os.environ.get('XLA_FLAGS', '')} {xla_flags}".strip()
    out = subprocess.run([python, str(Path(__file__).parent / script), *args, "--repeats", str(REPEATS)], check=True,
                         capture_output=True, env=env, text=True, timeout=900)
    return json.loads(out.stdout.strip().splitlines()[-1])


def purejaxrl_anchor(folder: str, python: str, seeds: int, threads: int | None = None, num_envs: int = 4) -> dict:
    """PureJaxRL's own ppo.py, unchanged, timed by `purejaxrl_anchor.py` in a subprocess."""
    return run_anchor(python, "purejaxrl_anchor.py", [folder, "--seeds", str(seeds), "--num-envs", str(num_envs)],
                      threads)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--purejaxrl", help="the purejaxrl/ folder of a PureJaxRL snapshot: time its ppo.py too")
    ap.add_argument("--purejaxrl-python", default=sys.executable, help="interpreter with distrax, gymnax, brax")
    ap.add_argument("--time-one", help=argparse.SUPPRESS)  # time_training's child: a JSON list of overrides
    ap.add_argument("--repeats", type=int, default=1, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.time_one:
        print(json.dumps(_time_here(json.loads(args.time_one), args.repeats), default=float))
        return
    st = stamp()  # the code as it is when the run starts
    out = {"device": f"{jax.devices()[0].device_kind} ({jax.default_backend()}), {platform.processor() or platform.machine()}",
           "jax": jax.__version__}

    out["raw_env_steps_per_s"] = {
        "cartpole@4": raw_env_throughput("cartpole", 4, 20000),
        "cartpole@256": raw_env_throughput("cartpole", 256),
        "cartpole_mjx@256": raw_env_throughput("cartpole_mjx", 256),
        "inverted_pendulum@256": raw_env_throughput("inverted_pendulum", 256),
    }
    pj = time_training(["env=cartpole"] + PUREJAXRL_CARTPOLE, repeats=REPEATS)
    out["purejaxrl_config_cartpole"] = {k: pj[k] for k in ("compile_s", "train_s", "env_steps_per_s", "final_return")}
    out["purejaxrl_config_cartpole"]["ratio_to_raw_env@4"] = pj["env_steps_per_s"] / out["raw_env_steps_per_s"]["cartpole@4"]
    pj8 = time_training(["env=cartpole", "num_seeds=8"] + PUREJAXRL_CARTPOLE, repeats=REPEATS)
    out["purejaxrl_config_cartpole_8_seeds"] = {k: pj8[k] for k in ("compile_s", "train_s", "env_steps_per_s")}
    out["purejaxrl_config_cartpole_8_seeds"]["train_s_ratio_to_1_seed"] = pj8["train_s"] / pj["train_s"]
    ours = time_training(["env=cartpole"] + OURS_ON_PUREJAXRL_BUDGET, repeats=REPEATS)
    out["ours_1x64_on_purejaxrl_budget"] = {k: ours[k] for k in ("compile_s", "train_s", "env_steps_per_s",
                                                                 "final_return")}
    if args.purejaxrl:
        out["purejaxrl_itself"] = {f"{n}_seeds": purejaxrl_anchor(args.purejaxrl, args.purejaxrl_python, n)
                                   for n in (1, 8)}
        # the same one-thread pool our CLI gives a single seed (host_devices.py): the same-setting anchor
        out["purejaxrl_itself"]["1_seeds_one_thread"] = purejaxrl_anchor(args.purejaxrl, args.purejaxrl_python, 1,
                                                                         threads=1)

    solve = {}
    for label, overrides, threshold in [
        ("cartpole, our defaults (1x64), 1 seed", ["env=cartpole"], 475),
        ("cartpole, our defaults (1x64), 8 seeds", ["env=cartpole", "num_seeds=8"], 475),
        ("cartpole, PureJaxRL config, 1 seed", ["env=cartpole"] + PUREJAXRL_CARTPOLE, 475),
        ("cartpole_mjx, our defaults, 1 seed", ["env=cartpole_mjx"], 475),
        ("inverted_pendulum, our defaults, 1 seed", ["env=inverted_pendulum"], 450),
        ("inverted_pendulum, our defaults, 8 seeds", ["env=inverted_pendulum", "num_seeds=8"], 450),
    ]:
        res = pj if label.startswith("cartpole, PureJaxRL") else time_training(overrides)
        steps, seconds = first_pass(res, threshold)
        solve[label] = {"threshold": threshold, "env_steps_to_threshold": steps, "train_s_to_threshold": seconds,
                        "compile_s": res["compile_s"], "train_s": res["train_s"],
                        "final_return": res["final_return"]}
    out["time_to_threshold"] = solve

    if not args.quick:
        out["shell"] = {}
        for env in ("cartpole", "inverted_pendulum"):
            wall, summary = shell_time([f"env={env}", "algo=ppo"])
            out["shell"][env] = {"wall_s": wall, "final_return": summary["final_return"],
                                 "compile_s": summary["compile_time_s"], "train_s": summary["train_time_s"]}

    write_json(RESULTS / "bench_ppo.json", out, st)
    write_md(RESULTS / "bench_ppo.md", render(out), st)


def render(out: dict) -> str:
    f = lambda x: "n/a" if x is None else (f"{x:,.0f}" if abs(x) >= 100 else f"{x:.2f}")
    lines = [f"# PPO benchmark ({out['device']}, jax {out['jax']})", "", "| raw env (random policy) | env steps/s |",
             "|---|---|"]
    lines += [f"| {k} envs | {f(v)} |" for k, v in out["raw_env_steps_per_s"].items()]
    pj, pj8 = out["purejaxrl_config_cartpole"], out["purejaxrl_config_cartpole_8_seeds"]
    ours = out["ours_1x64_on_purejaxrl_budget"]
    lines += ["", "| PureJaxRL's CartPole PPO (4x128, 4x4, 5e5 steps), `preset=purejaxrl_cartpole`: "
              "2x64 tanh actor and critic, clipped value loss | value |", "|---|---|",
              f"| compile (s) | {f(pj['compile_s'])} |", f"| train, 1 seed (s) | {f(pj['train_s'])} |",
              f"| PPO env steps/s, 1 seed | {f(pj['env_steps_per_s'])} |",
              f"| ratio to raw env at 4 envs | {pj['ratio_to_raw_env@4']:.2f} |",
              f"| train, 8 seeds (s) | {f(pj8['train_s'])} |",
              f"| 8 seeds / 1 seed | {pj8['train_s_ratio_to_1_seed']:.2f} |",
              f"| ours (1x64 actor and critic, unclipped value loss), same budget: compile / train, 1 seed (s) | "
              f"{f(ours['compile_s'])} / {f(ours['train_s'])} |"]
    if "purejaxrl_itself" in out:
        a1, a8 = out["purejaxrl_itself"]["1_seeds"], out["purejaxrl_itself"]["8_seeds"]
        lines += [f"| PureJaxRL's own ppo.py, same run: compile / train, 1 seed (s) | {f(a1['compile_s'])} / "
                  f"{f(a1['train_s'])} |",
                  f"| PureJaxRL's own ppo.py: train, 8 seeds vmapped (s) | {f(a8['train_s'])} |",
                  f"| our train throughput / PureJaxRL's, 1 seed | {a1['train_s'] / pj['train_s']:.2f}x |"]
        if "1_seeds_one_thread" in out["purejaxrl_itself"]:
            a1t = out["purejaxrl_itself"]["1_seeds_one_thread"]
            lines += [f"| PureJaxRL's own ppo.py with `PJRT_NPROC=1` (the pool ours runs one seed on): train, 1 seed (s) "
                      f"| {f(a1t['train_s'])} |",
                      f"| our train throughput / PureJaxRL's, both on one thread, 1 seed | "
                      f"{a1t['train_s'] / pj['train_s']:.2f}x |"]
    lines += ["", f"Train times in this table: the fastest of {REPEATS} runs of the compiled program, for ours and "
              "PureJaxRL's alike (this machine's runs move by up to ~1.5x). Ours run as the CLI runs them "
              "(`host_devices.py`): one seed on one device with a one-thread XLA pool, 8 seeds sharded over one "
              "device per core. PureJaxRL's rows run its code as a user does (XLA's default pool; 8 seeds vmapped "
              "on one device), and once more with `PJRT_NPROC=1` for the same-setting ratio.",
              "", "| run | threshold | env steps to it | train s to it | compile s | train s | final return |",
              "|---|---|---|---|---|---|---|"]
    for label, r in out["time_to_threshold"].items():
        fr = ", ".join(f"{x:.0f}" for x in r["final_return"])
        lines.append(f"| {label} | {r['threshold']} | {f(r['env_steps_to_threshold'])} | "
                     f"{f(r['train_s_to_threshold'])} | {f(r['compile_s'])} | {f(r['train_s'])} | {fr} |")
    if "shell" in out:
        lines += ["", "| `python -m ahpso_jax.train algo=ppo env=...` from the shell | wall s (imports, compile, files) | final return |",
                  "|---|---|---|"]
        for env, r in out["shell"].items():
            lines.append(f"| {env} | {r['wall_s']:.1f} | {r['final_return'][0]:.0f} |")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    main()
