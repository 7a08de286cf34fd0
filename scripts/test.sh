#!/usr/bin/env bash
# Set up .venv/ (if needed) and run the test suite.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$root/scripts/setup.sh"
cd "$root"
# both cores (pytest-xdist; SMA_TEST_WORKERS=0 runs in this process); the Ray tests share one
# worker (xdist_group "ray"): each starts a local Ray of 2 CPUs
# Python's bytecode cache is written even where PYTHONDONTWRITEBYTECODE is set (into .venv/ and the
# tree's git-ignored __pycache__/): without it every test process — the xdist workers, the
# subprocess and Ray-worker tests — compiles torch, Ray and SB3 from source again (collecting the
# suite took 32 s per process that way, 12 s with the cache)
unset PYTHONDONTWRITEBYTECODE
exec .venv/bin/python -m pytest -n "${SMA_TEST_WORKERS:-auto}" --dist loadgroup "$@"
