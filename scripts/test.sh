#!/usr/bin/env bash
# Set up (first time only) and run the test suite with pytest:
#   bash scripts/test.sh [pytest args]           # the whole suite (CI runs this)
#   bash scripts/test.sh --fast [pytest args]    # the fast tier: every test not marked slow, a few minutes
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
tier=()
if [ "${1:-}" = "--fast" ]; then
  shift
  tier=(-m "not slow")
fi
# two workers (tests marked with one xdist_group stay on one worker): most tests wait on
# single-threaded XLA compiles, so the 2-core machine runs two of them at once
exec .venv/bin/python -m pytest -q -n 2 --dist loadgroup "${tier[@]}" "$@"
