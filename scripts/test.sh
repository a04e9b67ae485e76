#!/usr/bin/env bash
# Set up (first time only) and run the whole test suite with pytest: bash scripts/test.sh [pytest args]
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
# two workers (tests marked with one xdist_group stay on one worker): most tests wait on
# single-threaded XLA compiles, so the 2-core machine runs two of them at once
exec .venv/bin/python -m pytest -q -n 2 --dist loadgroup "$@"
