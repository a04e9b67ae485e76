"""The progress watchdog: a run that stops reporting says so on stderr."""

import io
import time

import pytest

from ahpso_jax.run.progress import Progress


def test_watchdog_warns_when_reports_stop():
    out = io.StringIO()
    progress = Progress(enabled=False, stall_after_s=0.2, stream=out)
    progress.begin(10)
    progress(0, 1.0)
    time.sleep(0.7)
    progress.end()
    lines = [line for line in out.getvalue().splitlines() if line.startswith("warning: no training progress")]
    assert lines, out.getvalue()
    assert "segment 1 of 10" in lines[0]
    assert len(lines) <= 2  # the silence has to double before it warns again


def test_watchdog_quiet_while_reports_come():
    out = io.StringIO()
    progress = Progress(enabled=False, stall_after_s=0.3, stream=out)
    progress.begin(20)
    for i in range(20):
        progress(i, 1.0)
        time.sleep(0.02)
    progress.end()
    assert out.getvalue() == ""
    assert not progress._watchdog.is_alive()  # end() stops the thread


@pytest.mark.slow
def test_a_run_reports_once_per_steps_per_report_within_the_bounds(monkeypatch):
    """A report costs a host callback (~0.5 ms here), so a short run makes fewer: one per
    STEPS_PER_REPORT env steps a row, at least MIN_PROGRESS_REPORTS, and always the last segment."""
    import jax

    from ahpso_jax import config, training

    cfg = config.load(["algo=ppo", "env=cartpole", "ppo.num_envs=4", "ppo.num_steps=8", "total_timesteps=3200",
                       "eval_episodes=1", "max_episode_steps=50", "progress=false"])  # 100 iterations of 32 steps

    def reported(steps_per_report):
        monkeypatch.setattr(training, "STEPS_PER_REPORT", steps_per_report)
        calls = []
        trainer = training.make_train(cfg, progress=lambda i, *_: calls.append(int(i)))
        jax.block_until_ready(jax.jit(trainer.train)(training.seed_keys(cfg)))
        return sorted(calls)

    # the count's arithmetic, no program needed: below the floor, 16 reports (every 6th of 100
    # segments); above the ceiling, 256 (every segment of 100); in between, one per STEPS_PER_REPORT
    assert training.MIN_PROGRESS_REPORTS == 16 and training.PROGRESS_REPORTS == 256
    assert training.progress_every(100, 3200, sharded=False) == 100 // 16 == 6  # 3200 // 16384 = 0 reports
    assert training.progress_every(100, 10**9, sharded=False) == 1
    assert training.progress_every(100, 10**9, sharded=True) == 100 // training.SHARDED_PROGRESS_REPORTS
    # and the program sends them on those segments, and on the last
    assert reported(64) == list(range(1, 100, 2))  # 3200 / 64 = 50 reports: every 2nd segment
