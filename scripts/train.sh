#!/usr/bin/env bash
# Set up (first time only) and train: bash scripts/train.sh env=inverted_pendulum [key=value ...]
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
exec .venv/bin/python -m ahpso_jax.train "$@"
