#!/usr/bin/env bash
# Set up (first time only) and run the whole test suite with pytest: bash scripts/test.sh [pytest args]
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
exec .venv/bin/python -m pytest -q "$@"
