"""Long runs: kill -9 and resume equals an uninterrupted run; Ctrl-C; corrupt, mismatched and
non-finite cases; live metrics and TensorBoard files while a run trains.

Every run is a real `python -m ahpso_jax.train` subprocess under a timeout.
"""

import csv
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from conftest import cli_env, run_cli

pytestmark = pytest.mark.xdist_group("checkpoints")  # one worker: the tests share the uninterrupted runs
TIMEOUT = 300
# two seeds (sharded over the two host devices), a checkpoint every few segments, many chunks
RUNS = {
    # the hybrid's runs normalise observations: PPO's running statistics are resumed exactly too
    "ahpso_ppo": ["algo=ahpso_ppo", "env=cartpole", "total_timesteps=40960", "checkpoint_every=2",
                  "swarm.iterations=5", "ppo.normalize_obs=true"],
    "ddpg": ["algo=ddpg", "env=cartpole", "total_timesteps=40960", "checkpoint_every=10"],
    "pbt_ppo": ["algo=pbt_ppo", "env=cartpole", "total_timesteps=40960", "checkpoint_every=2", "population.size=4",
                "population.interval=2"],
}
COMMON = ["num_seeds=2", "eval_episodes=2", "progress=false"]


def args_of(algo):
    return RUNS[algo] + COMMON


def launch(args, cwd):
    return subprocess.Popen([sys.executable, "-m", "ahpso_jax.train", *args], cwd=cwd, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=cli_env())


def checkpoints(run: Path) -> list[int]:
    folder = run / "checkpoints"
    return sorted(int(p.name) for p in folder.iterdir() if p.name.isdigit()) if folder.is_dir() else []


def wait_for_checkpoints(proc, run: Path, count: int):
    """Poll until `run` has `count` finished checkpoints (their digests written); fails if the process ends first."""
    deadline = time.monotonic() + TIMEOUT
    while time.monotonic() < deadline:
        done = [s for s in checkpoints(run) if (run / "checkpoints" / str(s) / "sha256.json").exists()]
        if len(done) >= count:
            return done
        if proc.poll() is not None:
            out, err = proc.communicate()
            pytest.fail(f"the run ended (exit {proc.returncode}) before {count} checkpoint(s): {err[-2000:]}")
        time.sleep(0.005)
    proc.kill()
    pytest.fail("no checkpoint within the timeout")


def without_wall_clock(path: Path) -> list[dict]:
    rows = list(csv.DictReader(open(path)))
    for row in rows:
        del row["wall_time_s"]
    return rows


def assert_same_result(run: Path, reference: Path):
    """metrics.csv (but its wall-clock column), summary.json's returns and params.msgpack are identical."""
    assert not (run / "INCOMPLETE").exists() and (run / "summary.json").exists()
    assert without_wall_clock(run / "metrics.csv") == without_wall_clock(reference / "metrics.csv")
    got, want = (json.loads((d / "summary.json").read_text()) for d in (run, reference))
    for key in ("final_return", "env_steps_per_seed", "iterations"):
        assert got[key] == want[key], key
    assert (run / "params.msgpack").read_bytes() == (reference / "params.msgpack").read_bytes()


@pytest.fixture(scope="module")
def work(tmp_path_factory):
    return tmp_path_factory.mktemp("checkpoints")


_reference = {}


@pytest.fixture(scope="module")
def reference(work):
    """The uninterrupted run of each algo, once a module: `start(algo)` launches it, `get(algo)` waits
    for it and returns its directory; a complete run drops its checkpoints."""

    def start(algo):
        if algo not in _reference:
            _reference[algo] = launch(args_of(algo) + [f"run_dir=ref-{algo}"], cwd=work)

    def get(algo):
        start(algo)
        proc = _reference[algo]
        if proc.returncode is None:
            _, err = proc.communicate(timeout=TIMEOUT)
            assert proc.returncode == 0, err
        assert not (work / f"ref-{algo}" / "checkpoints").exists()
        return work / f"ref-{algo}"

    get.start = start
    return get


# PPO's state is each of these carries' core (the hybrid's, with its observation statistics; the
# population's members): PPO alone is killed and resumed over two processes in test_distributed.py
@pytest.mark.parametrize("algo", ["ahpso_ppo", "ddpg", "pbt_ppo"])
@pytest.mark.slow
def test_kill_9_and_resume_equals_uninterrupted(work, reference, algo):
    run = work / f"killed-{algo}"
    reference(algo)  # first, alone: the killed run and its resume then find its programs in the compilation cache
    proc = launch(args_of(algo) + [f"run_dir={run.name}", "logger=tensorboard"], cwd=work)
    wait_for_checkpoints(proc, run, 1)
    proc.send_signal(signal.SIGKILL)
    proc.communicate(timeout=TIMEOUT)
    assert proc.returncode == -signal.SIGKILL
    # what was there while it trained: the marker, metrics so far, TensorBoard scalars
    assert (run / "INCOMPLETE").read_text().startswith("running: pid")
    assert not (run / "summary.json").exists()
    rows = list(csv.DictReader(open(run / "metrics.csv")))
    assert len(rows) >= 2 and rows[0]["iteration"] == "0"
    from ahpso_jax.run.live_log import read_scalars

    live = read_scalars(run)
    assert live["train/return"] and live["env_steps/per_s"]
    with pytest.raises(ValueError, match="is not a complete run .*resume="):
        import ahpso_jax

        ahpso_jax.load_policy(run)
    unfinished = run / "checkpoints" / "99999.orbax-checkpoint-tmp"  # as a kill mid-write leaves it
    (unfinished / "state").mkdir(parents=True, exist_ok=True)

    result = run_cli([f"resume={run.name}", "progress=false"], cwd=work, timeout=TIMEOUT)
    assert result.returncode == 0, result.stderr
    assert "resuming" in result.stderr
    assert "resume: removed 99999.orbax-checkpoint-tmp" in result.stderr and not unfinished.exists()
    assert "absl" not in result.stderr, result.stderr  # orbax's own lines read as errors
    assert "compile_cache" not in result.stderr, result.stderr  # its stored programs load
    assert_same_result(run, reference(algo))
    steps = [s for s, _ in read_scalars(run)["train/return"]]
    assert steps == sorted(set(steps))  # the purge hides what was logged after the checkpoint


@pytest.mark.slow
def test_ctrl_c_stops_after_a_chunk_and_a_corrupt_checkpoint_falls_back(work, reference):
    run = work / "interrupted"
    reference.start("ahpso_ppo")  # the kill -9 test's uninterrupted run: made once
    proc = launch(args_of("ahpso_ppo") + [f"run_dir={run.name}"], cwd=work)
    wait_for_checkpoints(proc, run, 2)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=TIMEOUT)
    assert proc.returncode == 130, err
    assert f"python -m ahpso_jax.train resume={run.name}" in err and "Traceback" not in err
    marker = (run / "INCOMPLETE").read_text()
    assert marker.startswith("interrupted: Ctrl-C after segment") and "resume=" in marker
    saved = checkpoints(run)
    assert len(saved) == 2  # keep_checkpoints=2

    # a mismatched config: every checkpoint is refused, in one line, exit 2, and none is lost
    other = work / "other-config"
    shutil.copytree(run, other)
    config = (other / "config.yaml").read_text()
    (other / "config.yaml").write_text(config.replace("seed: 0", "seed: 7"))
    result = run_cli([f"resume={other.name}"], cwd=work, timeout=TIMEOUT)
    assert result.returncode == 2, result.stderr
    assert result.stderr.strip().splitlines()[-1].startswith("error: no usable checkpoint in")
    assert "written by another config" in result.stderr
    assert sorted(int(p.name) for p in (other / "checkpoints.rejected").iterdir()) == saved

    # a truncated file in the newest checkpoint: named, moved aside, the previous one is used
    newest = run / "checkpoints" / str(saved[-1])
    victim = max((f for f in newest.rglob("*") if f.is_file() and f.name != "sha256.json"),
                 key=lambda f: f.stat().st_size)
    victim.write_bytes(victim.read_bytes()[:10])
    result = run_cli([f"resume={run.name}", "progress=false"], cwd=work, timeout=TIMEOUT)
    assert result.returncode == 0, result.stderr
    warning = [line for line in result.stderr.splitlines() if line.startswith("warning: checkpoint")]
    assert len(warning) == 1 and str(victim.relative_to(work)) in warning[0] and "truncated" in warning[0]
    assert f"resuming {run.name} at segment {saved[0]} of" in result.stderr
    assert (run / "checkpoints.rejected" / str(saved[-1])).is_dir()
    assert_same_result(run, reference("ahpso_ppo"))


@pytest.mark.slow
def test_nan_stops_the_run_naming_the_iteration(work):
    result = run_cli(["algo=ppo", "env=cartpole", "total_timesteps=20480", "checkpoint_every=5", "ppo.lr=1e30",
                      "ppo.anneal_lr=false", "run_dir=nan", *COMMON], cwd=work, timeout=TIMEOUT)
    assert result.returncode == 1
    last = result.stderr.strip().splitlines()[-1]
    assert last.startswith("error: non-finite policy_loss at iteration 0"), result.stderr
    assert (work / "nan" / "INCOMPLETE").read_text().startswith("failed: NonFinite")
    assert not (work / "nan" / "summary.json").exists()


@pytest.mark.slow
def test_divergence_without_a_nan_is_warned_once(work, capsys):
    """ppo.lr=1e6 never produces a NaN: its value loss sits near 1e14 while the returns are ~10."""
    from ahpso_jax.train import main

    assert main(["algo=ppo", "env=cartpole", "total_timesteps=20480", "checkpoint_every=5", "ppo.lr=1e6",
                 f"run_dir={work / 'diverged'}", *COMMON]) == 0
    warnings = [line for line in capsys.readouterr().err.splitlines() if line.startswith("warning:")]
    assert len(warnings) == 1 and warnings[0].startswith("warning: value_loss=") and "at iteration 0" in warnings[0]
    assert "diverging" in warnings[0]


def test_unwritable_run_dir_fails_before_compiling(tmp_path):
    (tmp_path / "file").write_text("not a folder")
    t0 = time.perf_counter()
    result = run_cli(["algo=ppo", "run_dir=file/run"], cwd=tmp_path, timeout=TIMEOUT)
    assert result.returncode == 2
    assert result.stderr.strip() == "error: run_dir='file/run' cannot be written: Not a directory"
    assert time.perf_counter() - t0 < 30


@pytest.mark.parametrize("args, message", [
    (["resume=nowhere"], "error: resume='nowhere' is not a run directory (no config.yaml)"),
    (["resume=done"], "error: resume='done' is a complete run; there is nothing to resume"),
    (["resume=done", "seed=3"], "error: resume= continues a run with its saved config; seed cannot be changed "
                                "(only progress, logger, distributed, compile_cache, checkpoint_every can)"),
])
def test_bad_resume_is_one_line(tmp_path, args, message):
    (tmp_path / "done").mkdir()
    (tmp_path / "done" / "config.yaml").write_text("env: cartpole\n")
    result = run_cli(args, cwd=tmp_path, timeout=TIMEOUT)
    assert result.returncode == 2 and result.stderr.strip() == message


def test_a_claimed_run_dir_sends_the_next_run_beside_it(tmp_path, capsys):
    from ahpso_jax import config
    from ahpso_jax.run import run_dir

    cfg = config.load(["algo=ppo"])
    first = run_dir.claim(tmp_path / "same", cfg)
    second = run_dir.claim(tmp_path / "same", cfg)
    assert (first.name, second.name) == ("same", "same-2")
    assert "warning: run_dir" in capsys.readouterr().err
    for d in (first, second):
        assert (d / "INCOMPLETE").read_text().startswith(f"running: pid {os.getpid()}")
        assert (d / "config.yaml").exists()


def test_a_zero_size_leaf_is_checkpointed_and_restored(tmp_path):
    """A Brax state has arrays of size 0 (no contacts), which orbax refuses to write."""
    from ahpso_jax.run.checkpoint import Checkpoints

    leaves = [np.arange(3, dtype=np.float32), np.zeros((0, 4), np.float32), np.ones((2,), np.int32)]
    history = {"metrics": {"return_mean": np.ones((2, 1))}, "segment_times": np.zeros(2)}
    saved = Checkpoints(tmp_path / "checkpoints", keep=2, fingerprint="f")
    saved.save(1, leaves, history)
    saved.close()
    restored = Checkpoints(tmp_path / "checkpoints", keep=2, fingerprint="f")
    step, got, _ = restored.restore_latest(leaves)
    restored.close()
    assert step == 1 and [x.shape for x in got] == [(3,), (0, 4), (2,)]
    for want, have in zip(leaves, got, strict=True):
        np.testing.assert_array_equal(want, have)
        assert want.dtype == have.dtype
