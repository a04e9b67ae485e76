"""Checkpoints of the whole training state with orbax, and their checks on resume.

A checkpoint, `<run_dir>/checkpoints/<segments done>/`, holds the learner
state of every seed (actor, critic, optimiser state, env states, PPO's and the
swarm's RNG keys, counters: the chunk carry, as its flattened leaves), the
`History` so far (metrics and segment times), and a small JSON record: how
many segments are done, a fingerprint of the config, and the shapes and
dtypes of the leaves. Orbax writes each into a temporary folder and renames it
when complete, so a kill mid-write leaves no checkpoint that looks whole; then
`sha256.json` records a digest of each of its files. Saves run in orbax's
background thread, overlapping the next chunk. The newest `keep` are kept.

On resume the newest checkpoint that reads back and matches the run (same
config fingerprint, same leaves) is used. One that does not is reported in one
line naming its folder and moved to `<run_dir>/checkpoints.rejected/` (kept
for inspection, never overwritten), and the previous one is tried.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import shutil
import sys
from pathlib import Path

import jax
import numpy as np
import orbax.checkpoint as ocp
from omegaconf import OmegaConf

# keys that cannot change a run's numbers: `resume=` accepts them, the fingerprint ignores them
RESUMABLE_KEYS = ("progress", "logger", "distributed", "compile_cache", "checkpoint_every")
MANIFEST = "sha256.json"  # our digests of the files orbax wrote, checked before orbax reads them


class _QuietOrbax(logging.Filter):
    """Drops orbax's own info and warning lines ("Attempted to create temporary directory ...
    Removing existing directory since it is not finalized", "Metadata file does not exist"): on a
    resume they read as errors, and what they describe is reported here in our own lines."""

    def filter(self, record: logging.LogRecord) -> bool:
        return record.levelno >= logging.ERROR or "orbax" not in record.pathname


class CheckpointError(ValueError):
    """No usable checkpoint where some exist (one line for the user)."""


def fingerprint(cfg) -> str:
    data = OmegaConf.to_container(cfg, resolve=True)
    for key in RESUMABLE_KEYS + ("run_dir",):
        data.pop(key, None)
    return hashlib.sha256(OmegaConf.to_yaml(OmegaConf.create(data)).encode()).hexdigest()[:16]


def _digests(folder: Path) -> dict:
    """sha256 of every file orbax wrote into a checkpoint folder."""
    return {str(f.relative_to(folder)): hashlib.sha256(f.read_bytes()).hexdigest()
            for f in sorted(folder.rglob("*")) if f.is_file() and f.name != MANIFEST}


def _verify(folder: Path) -> None:
    """Compare a checkpoint's files with the digests written after it was saved (a truncated or
    altered file fails here, before orbax reads it: orbax's readers print tracebacks from their
    threads on such files). A checkpoint whose digests were not written yet (a kill in the
    short window between orbax's rename and them) is left to orbax's own checks."""
    if not (folder / MANIFEST).is_file():
        return
    expected = json.loads((folder / MANIFEST).read_text())
    actual = _digests(folder)
    for name in sorted(set(expected) | set(actual)):
        if expected.get(name) != actual.get(name):
            raise ValueError(f"{folder / name} is {'missing' if name not in actual else 'altered or truncated'}")


def _layout(leaves) -> list:
    return [[list(np.shape(x)), str(np.asarray(x).dtype)] for x in leaves]


class Checkpoints:
    """Save and restore `(carry leaves, history state)` under `directory`."""

    def __init__(self, directory: Path, keep: int, fingerprint: str):
        self.directory = Path(directory)
        self.fingerprint = fingerprint
        self._saving = None  # the step being written in the background
        self._quiet = _QuietOrbax()
        logging.getLogger("absl").addFilter(self._quiet)
        self._remove_unfinished()
        # async: `save` returns once orbax has the arrays (docs/performance.md, checkpoints; sooner than the
        # whole write of a pendulum run's state); the write overlaps the next chunk
        # in a multi-process run only process 0 saves (the carry is gathered onto it): orbax must
        # not wait for the others at its barriers
        solo = ocp.options.MultiprocessingOptions(primary_host=0, active_processes={0}) \
            if jax.process_count() > 1 else ocp.options.MultiprocessingOptions()
        self._manager = ocp.CheckpointManager(
            self.directory.absolute(),
            options=ocp.CheckpointManagerOptions(max_to_keep=keep, create=True, enable_async_checkpointing=True,
                                                 multiprocessing_options=solo))

    def _remove_unfinished(self) -> None:
        """A kill while orbax wrote a checkpoint leaves its temporary folder: remove it, in one line."""
        for folder in sorted(self.directory.glob("*.orbax-checkpoint-tmp*")):
            shutil.rmtree(folder, ignore_errors=True)
            print(f"resume: removed {folder.name}, a checkpoint the run did not finish writing", file=sys.stderr)

    def save(self, segments_done: int, leaves: list, history_state: dict) -> None:
        meta = {"segments_done": segments_done, "fingerprint": self.fingerprint, "leaves": _layout(leaves)}
        # orbax refuses arrays of size 0 (a Brax state has some): one element stands in, and the
        # layout in `meta` gives the real shape back on restore
        state = {"carry": {f"{i:04d}": x if np.size(x) else np.zeros((1,), np.asarray(x).dtype)
                           for i, x in enumerate(leaves)}, "history": history_state}
        self.settle()
        self._saving = segments_done
        self._manager.save(segments_done, args=ocp.args.Composite(
            state=ocp.args.StandardSave(state), meta=ocp.args.JsonSave(meta)))

    def settle(self) -> None:
        """Wait for the save in flight, then write its digests. train.py calls this just after
        starting the next chunk, so the wait overlaps the chunk's compute."""
        self._manager.wait_until_finished()
        if self._saving is not None:
            folder = self.directory / str(self._saving)
            (folder / (MANIFEST + ".tmp")).write_text(json.dumps(_digests(folder), indent=0))
            os.replace(folder / (MANIFEST + ".tmp"), folder / MANIFEST)
            self._saving = None

    def restore_latest(self, template_leaves: list):
        """`(segments_done, leaves, history_state)` of the newest usable checkpoint, or None if
        there is none at all. Raises CheckpointError if there are some and none is usable."""
        layout = _layout(template_leaves)
        rejected, found = [], None
        for step in sorted(self._manager.all_steps(), reverse=True):
            path = self.directory / str(step)
            try:
                _verify(path)
                meta = self._manager.restore(step, args=ocp.args.Composite(meta=ocp.args.JsonRestore())).meta
                if meta.get("fingerprint") != self.fingerprint:
                    raise ValueError("it was written by another config")
                if meta.get("leaves") != layout or meta.get("segments_done") != step:
                    raise ValueError("its arrays do not match this run's")
                state = self._manager.restore(step, args=ocp.args.Composite(state=ocp.args.StandardRestore())).state
                leaves = [np.asarray(state["carry"][f"{i:04d}"]) if np.prod(shape) else np.zeros(shape, dtype)
                          for i, (shape, dtype) in enumerate(layout)]
                if _layout(leaves) != layout:
                    raise ValueError("its arrays do not match its record")
                found = step, leaves, state["history"]
                break
            except Exception as err:  # any failure to read a checkpoint means "not usable"
                reason = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
                aside = self._reject(path)
                print(f"warning: checkpoint {path} is not usable ({reason[:200]}); moved to {aside}",
                      file=sys.stderr)
                rejected.append(str(path))
        self._manager.reload()  # forget the rejected ones
        if found is None and rejected:
            raise CheckpointError(f"no usable checkpoint in {self.directory} (rejected: {', '.join(rejected)}); "
                                  f"start a new run")
        return found

    def _reject(self, path: Path) -> Path:
        folder = self.directory.parent / "checkpoints.rejected"
        folder.mkdir(exist_ok=True)
        aside = folder / path.name
        n = 1
        while aside.exists():
            n += 1
            aside = folder / f"{path.name}-{n}"
        shutil.move(str(path), str(aside))
        return aside

    def close(self) -> None:
        """Finish the last save, then release orbax's threads."""
        self.settle()
        self._manager.close()
        logging.getLogger("absl").removeFilter(self._quiet)
