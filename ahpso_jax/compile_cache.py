"""Compiled programs kept on disk for the CLI: a second run of a config loads them instead of
tracing and compiling them again.

`compile_cache=` (config.py): unset, the per-user directory `default_dir()`; a path; `false`,
off. A cache the process already has (`JAX_COMPILATION_CACHE_DIR`, or `jax.config` set by the
caller, as the tests do) is left as it is. Two stores share the folder:

- JAX's persistent compilation cache (`enable`): any program whose lowered form matches one
  compiled before skips XLA's compile, but is still traced and lowered;
- the run's own executables (`compiled`, in `programs/`): each of the CLI's programs stored
  whole (`jax.experimental.serialize_executable`), keyed by what the program is made from (the
  config, the code, the library versions, the devices, the arguments' shapes and shardings), so
  a second run of the same config neither traces nor compiles. An entry that does not load or
  does not match is reported in one line and compiled again, never used.
"""

from __future__ import annotations

import functools
import hashlib
import importlib.metadata
import io
import os
import pickle
import sys
from pathlib import Path
from typing import Callable, Sequence

PROGRAMS = "programs"  # the executables' subfolder of the cache folder
# what a program is built from besides our code and the config: a new version of any is a new key
LIBRARIES = ("jax", "jaxlib", "flax", "optax", "brax", "mujoco", "mujoco-mjx", "gymnax", "chex", "numpy")

OFF = ("false", "off", "no", "0")


def default_dir() -> Path:
    """`$XDG_CACHE_HOME/ahpso_jax/xla`, or `~/.cache/ahpso_jax/xla`."""
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "ahpso_jax" / "xla"


def enable(setting: str | None) -> Path | None:
    """Turn the cache on as `setting` says (before anything is compiled); the directory in use, or None."""
    import jax

    current = jax.config.jax_compilation_cache_dir
    if current:  # the caller's own (an environment variable or jax.config): theirs to keep
        return Path(current)
    if setting is not None and str(setting).lower() in OFF:
        return None
    folder = default_dir() if setting is None else Path(setting).expanduser()
    folder.mkdir(parents=True, exist_ok=True)
    jax.config.update("jax_compilation_cache_dir", str(folder))
    # every program of a run, small ones included: loading beats compiling from ~0.1 s on
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.1)
    return folder


def programs_dir() -> Path | None:
    """Where `compiled` keeps executables: `programs/` in the cache folder in use (None: the cache is off)."""
    import jax

    folder = jax.config.jax_compilation_cache_dir
    return Path(folder) / PROGRAMS if folder else None


@functools.cache
def code_version() -> str:
    """sha256 of the package's source and config files: any edit is a new version."""
    root = Path(__file__).resolve().parent
    digest = hashlib.sha256()
    for f in sorted(p for p in root.rglob("*") if p.suffix in (".py", ".yaml") and p.is_file()):
        digest.update(str(f.relative_to(root)).encode() + b"\0" + f.read_bytes() + b"\0")
    return digest.hexdigest()


def _machine() -> str:
    """The devices a program is compiled for: platform, its version, the devices, the processes,
    the XLA flags and, on CPU, the instruction set (an AVX-512 program must not run on AVX2)."""
    import jax

    devices = jax.devices()
    parts = [jax.default_backend(), devices[0].client.platform_version, str([d.device_kind for d in devices]),
             str(jax.process_count()), os.environ.get("XLA_FLAGS", "")]
    if jax.default_backend() == "cpu":
        try:
            flags = next(line for line in open("/proc/cpuinfo") if line.startswith("flags"))
        except (OSError, StopIteration):
            import platform

            flags = platform.processor()
        parts.append(flags)
    return "\n".join(parts)


def _versions() -> str:
    out = []
    for name in LIBRARIES:
        try:
            out.append(f"{name}=={importlib.metadata.version(name)}")
        except importlib.metadata.PackageNotFoundError:
            out.append(f"{name} absent")
    return ",".join(out)


def program_key(name: str, identity: str, args: Sequence, options: dict, donate_argnums: tuple) -> str:
    """What a program is made from, hashed: `name` and `identity` (the caller's: the config's
    fingerprint), our code, the libraries, the machine, the compiler options and the arguments'
    tree, shapes, dtypes and shardings."""
    import jax

    leaves, tree = jax.tree.flatten(tuple(args))
    avals = [(tuple(x.shape), str(x.dtype), str(getattr(x, "sharding", None))) for x in leaves]
    text = "\n".join([name, identity, code_version(), _versions(), _machine(), repr(sorted(options.items())),
                      repr(donate_argnums), str(tree), repr(avals)])
    return hashlib.sha256(text.encode()).hexdigest()


def compiled(name: str, fn: Callable, args: Sequence, *, identity: str, options: dict, folder: Path | None,
             donate_argnums: tuple = ()):
    """`jax.jit(fn, donate_argnums=...).lower(*args).compile(options)`, or the same executable
    loaded from `folder` where a run before stored it under the same `program_key` (then `fn` is
    not traced). A stored entry that fails its checksum, was stored for another program or does
    not load is reported in one line on stderr and compiled again (and stored over). `folder` None, or
    several processes, or a program JAX's persistent cache supplied: compiled, not stored."""
    import jax
    from jax.experimental import serialize_executable

    def compile_it():
        return jax.jit(fn, donate_argnums=donate_argnums).lower(*args).compile(options)

    if folder is None or jax.process_count() > 1:
        return compile_it()
    key = program_key(name, identity, args, options, donate_argnums)
    path = folder / f"{name}-{key[:32]}.bin"
    if path.is_file():
        try:
            return _load(path, key)
        except Exception as err:  # noqa: BLE001  (any failure: the entry is not used)
            print(f"compile_cache: {path} is unusable ({type(err).__name__}: {err}); compiling {name} again",
                  file=sys.stderr)
    hits = _jax_cache_hits()
    program = compile_it()
    if _jax_cache_hits() != hits:  # loaded from JAX's persistent cache: serialised again, such an
        return program  # executable lacks its kernels ("Function ... not found" when loaded); not stored
    try:
        blob, in_tree, out_tree = serialize_executable.serialize(program)
    except (ValueError, NotImplementedError) as err:
        print(f"compile_cache: {name} cannot be stored ({err}); the next run compiles it again", file=sys.stderr)
        return program
    payload = pickle.dumps((key, blob, in_tree, out_tree, _device_ids(program)))
    folder.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(f".tmp{os.getpid()}")
    tmp.write_bytes(hashlib.sha256(payload).hexdigest().encode() + b"\n" + payload)
    os.replace(tmp, path)  # whole or not at all: a reader never sees half an entry
    return program


_HITS = [0]


@functools.cache
def _count_jax_cache_hits() -> None:
    import jax

    def count(event: str, **_):
        if event == "/jax/compilation_cache/cache_hits":
            _HITS[0] += 1

    jax.monitoring.register_event_listener(count)


def _jax_cache_hits() -> int:
    """Programs this process has loaded from JAX's persistent cache so far."""
    _count_jax_cache_hits()
    return _HITS[0]


@functools.cache
def _register_lapack() -> None:
    """Load LAPACK's kernels into jaxlib, as lowering a program that calls them does: a stored
    program calls them (the orthogonal initialiser's QR) without being lowered in this process,
    and would call a null pointer. Lowering a tiny QR is the public way to get there."""
    import jax
    import jax.numpy as jnp

    jax.jit(jnp.linalg.qr).lower(jnp.zeros((2, 2), jnp.float32))


def _load(path: Path, key: str):
    import jax
    from jax.experimental import serialize_executable

    _register_lapack()

    data = path.read_bytes()
    digest, _, payload = data.partition(b"\n")
    if hashlib.sha256(payload).hexdigest().encode() != digest:
        raise ValueError("its checksum does not match")
    stored_key, blob, in_tree, out_tree, device_ids = pickle.load(io.BytesIO(payload))
    if stored_key != key:  # the key holds the arguments' tree and shapes: another program's entry
        raise ValueError("it was stored for another program")
    by_id = {d.id: d for d in jax.devices()}
    return serialize_executable.deserialize_and_load(blob, in_tree, out_tree,
                                                     execution_devices=[by_id[i] for i in device_ids])


def _device_ids(program) -> list[int]:
    """The devices a compiled program runs on, in its order (a program on one device of several,
    or on a mesh of them): its first argument's sharding's."""
    import jax

    sharding = jax.tree.leaves(program.input_shardings)[0]
    mesh = getattr(sharding, "mesh", None)
    devices = list(mesh.devices.flat) if mesh is not None else sorted(sharding.device_set, key=lambda d: d.id)
    return [d.id for d in devices]
