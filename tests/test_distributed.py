"""One run over two processes (jax.distributed, coordinator on localhost, gloo collectives on CPU)
equals the same run in one process, through a kill -9 of both and a resume.

Each process has one CPU device, so the global mesh is the same two devices the one-process run
splits its CPU into: every device computes the same shard of seeds with the same program, and the
files match byte for byte (metrics.csv but its clock, params.msgpack)."""

import csv
import os
import socket
import subprocess
import sys
import time

import pytest

from ahpso_jax.train import main

TIMEOUT = 240
RUN = ["algo=ppo", "env=cartpole", "total_timesteps=10240", "ppo.num_envs=16", "ppo.num_steps=32", "num_seeds=8",
       "eval_episodes=2", "progress=false", "checkpoint_every=2"]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("localhost", 0))
        return s.getsockname()[1]


def _launch(args, cwd, process_id, port, devices=1):
    env = dict(os.environ, XLA_FLAGS=f"--xla_force_host_platform_device_count={devices}")
    dist = [f"distributed.coordinator=localhost:{port}", "distributed.num_processes=2",
            f"distributed.process_id={process_id}"]
    return subprocess.Popen([sys.executable, "-m", "ahpso_jax.train", *args, *dist], cwd=cwd, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _both(args, cwd):
    port = _free_port()
    procs = [_launch(args, cwd, i, port) for i in (0, 1)]
    try:
        outs = [p.communicate(timeout=TIMEOUT) for p in procs]
    finally:
        for p in procs:
            p.kill()
    return procs, outs


def _rows(path):
    return [{k: v for k, v in r.items() if k != "wall_time_s"} for r in csv.DictReader(open(path))]


@pytest.mark.slow
def test_two_processes_killed_and_resumed_equal_one_process(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # the one-process run in this process, on its two devices (one per core)
    assert main([*RUN, "run_dir=one"]) == 0

    port = _free_port()
    procs = [_launch([*RUN, "run_dir=two"], tmp_path, i, port) for i in (0, 1)]
    try:
        deadline = time.time() + TIMEOUT
        while not any(p.name.isdigit() for p in (tmp_path / "two" / "checkpoints").glob("*")):
            assert time.time() < deadline, "no checkpoint within the timeout"
            assert all(p.poll() is None for p in procs), [p.communicate() for p in procs]
            time.sleep(0.2)
    finally:
        for p in procs:
            p.kill()  # kill -9, both
            p.communicate()
    assert (tmp_path / "two" / "INCOMPLETE").exists()

    procs, outs = _both(["resume=two"], tmp_path)
    assert [p.returncode for p in procs] == [0, 0], outs
    assert "resuming" in outs[0][1] and "final return" in outs[0][0]
    assert "process 1 of 2: done" in outs[1][1]
    one, two = tmp_path / "one", tmp_path / "two"
    assert not (two / "INCOMPLETE").exists()
    assert _rows(one / "metrics.csv") == _rows(two / "metrics.csv")
    assert (one / "params.msgpack").read_bytes() == (two / "params.msgpack").read_bytes()


@pytest.mark.parametrize("args, message", [
    (["distributed.num_processes=2"], "distributed.num_processes=2 needs distributed.coordinator=HOST:PORT"),
    (["distributed.coordinator=localhost:1", "distributed.num_processes=2", "distributed.process_id=2"],
     "distributed.process_id=2 must be in [0, distributed.num_processes=2)"),
    (["distributed.coordinator=localhost", "distributed.num_processes=2"], "needs distributed.coordinator=HOST:PORT"),
])
def test_bad_distributed_settings_are_refused(args, message, capsys):
    assert main(args) == 2
    assert message in capsys.readouterr().err
