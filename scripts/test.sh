#!/usr/bin/env bash
# Set up .venv if needed, then run the default test suite (benchmarks and slow tests excluded), one
# pytest-xdist worker per core; a test file stays on one worker (--dist loadfile) so its
# module-scoped fixtures run once. Extra arguments go to pytest (-n 0: in this process).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
exec .venv/bin/python -m pytest -q -n auto --dist loadfile "$@"
