#!/usr/bin/env bash
# Set up .venv/ (if needed) and run the test suite.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$root/scripts/setup.sh"
cd "$root"
# both cores (pytest-xdist; SMA_TEST_WORKERS=0 runs in this process); the Ray tests share one
# worker (xdist_group "ray"): each starts a local Ray of 2 CPUs
exec .venv/bin/python -m pytest -n "${SMA_TEST_WORKERS:-auto}" --dist loadgroup "$@"
