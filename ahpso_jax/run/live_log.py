"""TensorBoard scalars of a run, written at the end of each chunk (`logger=tensorboard`).

`tensorboard --logdir runs/` shows every run directory as a run. Each PPO
iteration is one step; a value is the mean over seeds (NaN-free: iterations
in which no episode ended, or without a swarm phase, are skipped). A resumed
run purges the steps after its checkpoint, so TensorBoard shows one curve.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np

# metrics.csv column -> TensorBoard tag
TAGS = {
    "return_mean": "train/return", "policy_loss": "loss/policy", "value_loss": "loss/value",
    "entropy": "train/entropy", "approx_kl": "train/approx_kl", "clip_frac": "train/clip_frac",
    "critic_loss": "loss/critic", "actor_loss": "loss/actor", "q_mean": "train/q_mean",
    "swarm_gain": "swarm/gain", "swarm_start_return": "swarm/start_return", "swarm_best_return": "swarm/best_return",
    "swarm_mutations": "swarm/mutations", "swarm_accepted": "swarm/accepted",
    "swarm_verified_gain": "swarm/verified_gain", "swarm_move": "swarm/move",
}


class TensorBoardLog:
    """Event files written synchronously at each chunk (tensorboardX's record writer and
    protobufs; its `SummaryWriter` writes from a thread and may hold events back past a kill)."""

    def __init__(self, run_dir: Path, first_iteration: int):
        from tensorboardX.event_file_writer import EventsWriter
        from tensorboardX.proto import event_pb2, summary_pb2

        self._event, self._summary = event_pb2, summary_pb2
        self._writer = EventsWriter(str(Path(run_dir) / "events"), filename_suffix=f".{os.getpid()}")
        if first_iteration:  # TensorBoard hides steps >= this one written before (by the killed run)
            self._writer.write_event(event_pb2.Event(wall_time=time.time(), step=first_iteration,
                                                     session_log=event_pb2.SessionLog(status=event_pb2.SessionLog.START)))
        self._writer.flush()

    def _scalars(self, step: int, values: dict) -> None:
        summary = self._summary.Summary(value=[self._summary.Summary.Value(tag=t, simple_value=v)
                                               for t, v in values.items()])
        self._writer.write_event(self._event.Event(wall_time=time.time(), step=step, summary=summary))

    def write(self, metrics: dict, shared: dict, first: int, last: int, steps_per_s: float) -> None:
        """Iterations [first, last) of `metrics` / `shared` ([iterations, seeds] arrays), then flush."""
        for i in range(first, last):
            values = {"env_steps/total_per_seed": float(np.mean(shared["env_steps"][i]))}
            for name, tag in TAGS.items():
                if name in metrics:
                    row = np.asarray(metrics[name][i], np.float64)
                    if np.isfinite(row).any():
                        values[tag] = float(np.nanmean(row))
            if i == last - 1:
                values["env_steps/per_s"] = steps_per_s
            self._scalars(i, values)
        self._writer.flush()

    def close(self) -> None:
        self._writer.close()


def read_scalars(run_dir: Path) -> dict[str, list[tuple[int, float]]]:
    """Every scalar in a run directory's event files: `{tag: [(step, value), ...]}` in file order,
    honouring the purges a resumed run wrote (for tests and notebooks; TensorBoard needs none of it).

    An event file is a sequence of records: an 8-byte little-endian length, a 4-byte CRC,
    the `Event` protobuf, a 4-byte CRC."""
    import struct

    from tensorboardX.proto import event_pb2

    out: dict[str, list[tuple[int, float]]] = {}
    for path in sorted(Path(run_dir).glob("events.out.tfevents.*"), key=lambda p: p.stat().st_mtime):
        data = path.read_bytes()
        at = 0
        while at + 12 <= len(data):
            (length,) = struct.unpack("<Q", data[at:at + 8])
            if at + 12 + length + 4 > len(data):  # a record still being written
                break
            event = event_pb2.Event.FromString(data[at + 12:at + 12 + length])
            at += 12 + length + 4
            if event.HasField("session_log") and event.session_log.status == event_pb2.SessionLog.START:
                out = {tag: [(s, v) for s, v in points if s < event.step] for tag, points in out.items()}
            for value in event.summary.value:
                out.setdefault(value.tag, []).append((event.step, value.simple_value))
    return out
