#!/usr/bin/env bash
# Create or refresh .venv with tawm and all its extras; idempotent (skips pip when nothing changed).
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
  "$PY" -m venv .venv
fi
stamp=.venv/.tawm-install-stamp
want=$(sha256sum pyproject.toml | cut -d' ' -f1)
if [ "$(cat "$stamp" 2>/dev/null)" != "$want" ]; then
  .venv/bin/python -m pip install -q --upgrade pip
  # torch==2.13.0 is pinned in pyproject.toml: pip takes the CPU wheel from this machine's disk.
  # d3rlpy, sb3 and video: the offline-RL clients' tests (tests/tawm_data/test_clients.py) run in CI.
  .venv/bin/python -m pip install -q -e '.[dev,minari,dask,d3rlpy,sb3,video]'
  echo "$want" > "$stamp"
fi
