import json
import os
import sys
from pathlib import Path

import pytest

# Many tests compile the same programs again (a killed run and its resume, solo runs beside batches):
# JAX's persistent compilation cache, shared by the session's processes (subprocesses inherit the
# variables), compiles each once: the CLI's chunk program has no host callback, so JAX keeps it
# too (a program jitted with `train`'s progress callback is not kept). Set here, it is also the
# cache the CLI uses (compile_cache.enable leaves a set one alone).
if "JAX_COMPILATION_CACHE_DIR" not in os.environ:
    import atexit
    import shutil
    import tempfile

    os.environ["JAX_COMPILATION_CACHE_DIR"] = tempfile.mkdtemp(prefix="ahpso-jax-xla-cache-")
    os.environ["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"] = "0.5"
    # the process that made it (pytest's controller; its workers inherit the variable) removes it
    atexit.register(shutil.rmtree, os.environ["JAX_COMPILATION_CACHE_DIR"], ignore_errors=True)

from ahpso_jax import host_devices  # noqa: E402

# the CPU settings as the user left them: the CLI subprocesses get these back, so that each sets
# up its own CPU for its seed rows (host_devices.split_cpu(rows)), as it does for a user
_USER_CPU_ENV = {k: os.environ.get(k) for k in ("XLA_FLAGS",) + host_devices.THREADS}
host_devices.split_cpu()  # in-process runs shard their seeds over one device per core
# every in-process program compiles at the CLI's LLVM level (training.compiler_options; XLA's
# default, 2, computes other bits and compiles slower): the tests check the programs users run
OPT_LEVEL_FLAG = "--xla_backend_optimization_level=1"
os.environ["XLA_FLAGS"] = f"{os.environ['XLA_FLAGS']} {OPT_LEVEL_FLAG}"

ROOT = Path(__file__).resolve().parents[1]


def cli_env() -> dict:
    """The environment for a CLI subprocess: this one's, with the CPU settings as the user left them."""
    env = {k: v for k, v in os.environ.items() if k not in _USER_CPU_ENV}
    env.update({k: v for k, v in _USER_CPU_ENV.items() if v is not None})
    return env


def run_cli(args, cwd, timeout=600):
    """Run `python -m ahpso_jax.train` in a subprocess; returns CompletedProcess."""
    import subprocess

    return subprocess.run([sys.executable, "-m", "ahpso_jax.train", *args], cwd=cwd, env=cli_env(),
                          capture_output=True, text=True, timeout=timeout)


@pytest.fixture
def cli(tmp_path):
    return lambda *args: run_cli(list(args), cwd=tmp_path)


@pytest.fixture
def trained(tmp_path, monkeypatch):
    """Train through the CLI's entry point into `tmp_path / "run"`; returns its summary.json (fails on
    a non-zero exit status). In this process (`train.main`, whose return value is the command's exit
    status): a subprocess would add only its imports, ~4 s a run. The devices are this process's, one
    per core; a CLI process makes the same for seed counts the core count divides."""
    from ahpso_jax import train

    monkeypatch.chdir(tmp_path)

    def run(*args):
        assert train.main([*args, "run_dir=run", "progress=false"]) == 0
        return json.loads((tmp_path / "run" / "summary.json").read_text())

    return run
