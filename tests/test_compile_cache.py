"""compile_cache.compiled: a stored program loads whole in a new process and computes what the
compiled one does; an entry that does not match or does not load is reported and compiled again."""

import csv
import json
import os
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ahpso_jax import compile_cache

OPTIONS = {}


def f(x, key):
    """A QR (LAPACK's kernels: what a stored init program calls) and a random draw."""
    q, r = jnp.linalg.qr(x)
    return q @ r + jax.random.normal(key, x.shape)


ARGS = (jnp.arange(9.0).reshape(3, 3) + jnp.eye(3), jax.random.PRNGKey(3))


@pytest.fixture(autouse=True)
def nothing_written_to_jaxs_cache():
    """These tests count what `compiled` stores, and it stores no program that JAX's persistent
    cache supplied. The suite's cache is shared by its processes, and `f` compiles in ~0.5 s, about
    the suite's threshold for writing a program there: on a slow day a test here wrote it and
    another, on the other worker, got it back and stored nothing. No program compiled in this
    process is written there now (only these tests compile `f`, so none can come back)."""
    before = jax.config.jax_persistent_cache_min_compile_time_secs
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 1e9)
    yield
    jax.config.update("jax_persistent_cache_min_compile_time_secs", before)


def compiled(folder, args=ARGS, identity="cfg"):
    return compile_cache.compiled("f", f, args, identity=identity, options=OPTIONS, folder=folder)


def test_a_stored_program_is_loaded_in_a_new_process_and_computes_the_same(tmp_path):
    want = np.asarray(compiled(tmp_path)(*ARGS))
    assert len(list(tmp_path.glob("f-*.bin"))) == 1
    script = (f"import sys; sys.path.insert(0, {str(__file__.rsplit('/', 1)[0])!r})\n"
              "import numpy as np, test_compile_cache as t\n"
              "from pathlib import Path\n"
              "calls = []\n"
              "t.f = lambda *a: calls.append(1)  # loaded, f is never traced\n"
              f"out = t.compiled(Path({str(tmp_path)!r}))(*t.ARGS)\n"
              "assert not calls\n"
              "np.save(sys.argv[1], np.asarray(out))\n")
    result = subprocess.run([sys.executable, "-c", script, str(tmp_path / "out.npy")], capture_output=True,
                            text=True, timeout=120)
    assert result.returncode == 0, result.stderr[-2000:]
    assert "compile_cache" not in result.stderr
    np.testing.assert_array_equal(np.load(tmp_path / "out.npy"), want)


def test_other_arguments_or_another_config_are_another_entry(tmp_path):
    compiled(tmp_path)
    compiled(tmp_path, (jnp.ones((4, 4)), ARGS[1]))
    compiled(tmp_path, identity="another cfg")
    assert len(list(tmp_path.glob("f-*.bin"))) == 3


def test_a_corrupt_or_foreign_entry_is_reported_in_one_line_and_compiled_again(tmp_path, capsys):
    want = np.asarray(compiled(tmp_path)(*ARGS))
    (path,) = tmp_path.glob("f-*.bin")
    good = path.read_bytes()
    path.write_bytes(good[:-100])  # truncated
    np.testing.assert_array_equal(compiled(tmp_path)(*ARGS), want)
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "checksum does not match" in err and "compiling f again" in err
    assert path.read_bytes() == good  # stored over, whole
    other = tmp_path / "other"
    compiled(other, identity="another cfg")
    (foreign,) = other.glob("f-*.bin")
    path.write_bytes(foreign.read_bytes())  # a valid entry of another program under this key's name
    np.testing.assert_array_equal(compiled(tmp_path)(*ARGS), want)
    assert "stored for another program" in capsys.readouterr().err


def test_no_folder_no_store(tmp_path):
    np.testing.assert_array_equal(compiled(None)(*ARGS), compiled(tmp_path)(*ARGS))
    assert compile_cache.programs_dir() == (None if not jax.config.jax_compilation_cache_dir
                                            else compile_cache.Path(jax.config.jax_compilation_cache_dir) / "programs")


def test_a_program_from_jaxs_persistent_cache_is_not_stored(tmp_path):
    """Serialised again, an executable JAX loaded from its own cache lacks its kernels (a new
    process that loads it fails with "Function ... not found"): such a program is used, not stored."""
    script = (f"import sys; sys.path.insert(0, {str(__file__.rsplit('/', 1)[0])!r})\n"
              "import jax, numpy as np, test_compile_cache as t\n"
              "from pathlib import Path\n"
              f"jax.config.update('jax_compilation_cache_dir', {str(tmp_path / 'xla')!r})\n"
              "jax.config.update('jax_persistent_cache_min_compile_time_secs', 0)\n"
              "jax.config.update('jax_persistent_cache_min_entry_size_bytes', 0)\n"
              "folder = Path(sys.argv[1]) if len(sys.argv) > 1 else None\n"
              "print(np.asarray(t.compiled(folder)(*t.ARGS)).tolist())\n")
    env = {k: v for k, v in os.environ.items() if not k.startswith("JAX_")}
    outs = []
    for args in ([], [str(tmp_path / "programs")]):  # compiled into JAX's cache; then loaded from it
        result = subprocess.run([sys.executable, "-c", script, *args], capture_output=True, text=True, timeout=120,
                                env=env)
        assert result.returncode == 0, result.stderr[-2000:]
        outs.append(result.stdout)
    assert outs[0] == outs[1] and list((tmp_path / "xla").iterdir())  # JAX's cache holds it
    assert not (tmp_path / "programs").exists()


@pytest.mark.slow
def test_a_second_run_of_a_config_loads_its_programs_and_gives_the_same_metrics(tmp_path):
    """The CLI end to end, in a cache of its own: the first run compiles and stores its three
    programs, the second loads them (in well under the first's compile time) and writes the same
    metrics.csv but for the wall times. PPO's programs, a third of the hybrid's compile: the
    hybrid's stored programs are loaded by test_checkpoints.py's kill -9 resume."""
    from conftest import cli_env

    env = {k: v for k, v in cli_env().items() if not k.startswith("JAX_")}
    args = ["algo=ppo", "env=cartpole", "total_timesteps=5120", "eval_episodes=2", "progress=false",
            f"compile_cache={tmp_path / 'cache'}"]
    runs = []
    for name in ("first", "second"):
        result = subprocess.run([sys.executable, "-m", "ahpso_jax.train", *args, f"run_dir={name}"], cwd=tmp_path,
                                env=env, capture_output=True, text=True, timeout=300)
        assert result.returncode == 0, result.stderr[-2000:]
        assert "compile_cache" not in result.stderr
        runs.append((json.loads((tmp_path / name / "summary.json").read_text()),
                     list(csv.DictReader(open(tmp_path / name / "metrics.csv")))))
    assert sorted(p.name.split("-")[0] for p in (tmp_path / "cache" / "programs").iterdir()) == ["chunk", "finish", "init"]
    (first, first_rows), (second, second_rows) = runs
    assert second["compile_time_s"] < first["compile_time_s"] / 3
    assert second["final_return"] == first["final_return"]
    for a, b in zip(first_rows, second_rows, strict=True):
        assert {k: v for k, v in a.items() if k != "wall_time_s"} == {k: v for k, v in b.items() if k != "wall_time_s"}
