"""One seed on XLA's default CPU setup (one device per core, XLA's intra-op pool) against the CLI's
(one device, `PJRT_NPROC=1`; `ahpso_jax/host_devices.py`), whole training runs.

    python experiments/lab/bench_cpu_threads.py        # ~8 minutes on 2 cores

Each config runs in child processes (`bench_ppo.py --time-one`: compile, then the fastest of 2 runs),
the two setups alternated, two rounds each, because the setting is fixed once per process before JAX
starts. Prints a table and saves experiments/results/bench_cpu_threads.{json,md}.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # experiments/: common.py, bench_ppo.py
from common import RESULTS, stamp, write_json, write_md  # noqa: E402

import json
import os
import subprocess

from ahpso_jax import host_devices

BENCH_PPO = Path(__file__).resolve().parents[1] / "bench_ppo.py"  # its --time-one child
CONFIGS = {
    "`preset=purejaxrl_cartpole` (ppo)": ["env=cartpole", "preset=purejaxrl_cartpole"],
    "`env=cartpole` (ahpso_ppo defaults)": ["env=cartpole", "algo=ahpso_ppo"],
    "`env=inverted_pendulum` (ahpso_ppo defaults)": ["env=inverted_pendulum", "algo=ahpso_ppo"],
}
SETUPS = {  # extra environment for the child; the CLI's setup is what split_cpu(1) gives with none
    "XLA's default (2 devices, XLA's pool)": {"XLA_FLAGS": "--xla_force_host_platform_device_count=2"},
    "the CLI's (1 device, PJRT_NPROC=1)": {},
}
ROUNDS = 2


def train_s(overrides: list[str], extra_env: dict) -> float:
    env = {k: v for k, v in os.environ.items() if k not in ("XLA_FLAGS",) + host_devices.THREADS}
    env.update(extra_env)
    out = subprocess.run([sys.executable, str(BENCH_PPO), "--time-one", json.dumps(overrides),
                          "--repeats", "2"], env=env, check=True, capture_output=True, text=True, timeout=1200)
    return json.loads(out.stdout.strip().splitlines()[-1])["train_s"]


def main() -> None:
    s = stamp()  # the code as it is when the run starts
    times = {c: {s: [] for s in SETUPS} for c in CONFIGS}
    for _ in range(ROUNDS):
        for config, overrides in CONFIGS.items():
            for setup, extra_env in SETUPS.items():
                times[config][setup].append(train_s(overrides, extra_env))
                print(config, setup, f"{times[config][setup][-1]:.2f} s", flush=True)
    write_json(RESULTS / "bench_cpu_threads.json", times, s)
    lines = ["# One seed: XLA's default CPU setup against the CLI's (train s, each process's fastest of 2)", "",
             "| config | " + " | ".join(SETUPS) + " |", "|---|" + "---|" * len(SETUPS)]
    for config in CONFIGS:
        lines.append(f"| {config} | " + " | ".join(", ".join(f"{t:.2f}" for t in times[config][s]) for s in SETUPS) + " |")
    md = "\n".join(lines) + "\n"
    write_md(RESULTS / "bench_cpu_threads.md", md, s)


if __name__ == "__main__":
    main()
