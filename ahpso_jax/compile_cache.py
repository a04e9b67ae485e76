"""JAX's persistent compilation cache for the CLI: a second run of a config loads its compiled
programs from disk instead of compiling them again.

`compile_cache=` (config.py): unset, the per-user directory `default_dir()`; a path; `false`,
off. A cache the process already has (`JAX_COMPILATION_CACHE_DIR`, or `jax.config` set by the
caller, as the tests do) is left as it is. Every program a run compiles can be kept: the chunk
program reports progress between calls, not through a host callback (JAX does not cache a
program with one). What a cached run still pays is the tracing (docs/performance.md, start-up).
"""

from __future__ import annotations

import os
from pathlib import Path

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
