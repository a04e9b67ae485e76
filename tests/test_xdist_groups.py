"""The suite's worker groups reach pytest-xdist's scheduler.

Tests that share a compiled program or a run (`xdist_group`: the checkpoint tests' uninterrupted
runs, test_hybrid's PPO run and tiny cycle) must run on one worker; scripts/test.sh runs the suite
with `--dist loadgroup` for that. The scheduler sees a test's group only as a suffix of its id, which
pytest 9.2 drops without a word (pytest-xdist issue 1386): the groups split and each worker builds
the shared programs again. pyproject.toml pins pytest below it; this test says so if that breaks.
"""

import pytest


@pytest.mark.xdist_group("suite_check")
def test_a_grouped_test_carries_its_group_to_the_scheduler(request):
    if not getattr(request.config.option, "loadgroup", False):  # set on xdist's workers
        pytest.skip("not run on xdist workers with --dist loadgroup (scripts/test.sh's setting)")
    assert request.node.nodeid.endswith("@suite_check"), request.node.nodeid
