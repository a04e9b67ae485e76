"""The progress watchdog: a run that stops reporting says so on stderr."""

import io
import time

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
