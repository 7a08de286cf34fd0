#!/usr/bin/env bash
# Create or reuse the virtualenv at .venv/ in the repo root and install the project
# (editable, with dev extras) into it, every package through constraints.txt. Idempotent: a
# second run installs nothing new.
#
# The installer is uv's pip interface (uv is pip-installed into .venv first; it downloads and
# unpacks in parallel: the whole [dev] set in ~30 s against several minutes with pip), told
# pip's own configuration — find-links and extra index URLs from pip.conf / PIP_* — and pip's
# rule of taking the best version across all indexes. SMA_INSTALLER=pip uses pip itself, as
# does a machine where uv cannot be installed.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
py="${PYTHON:-python3}"
if [ ! -x .venv/bin/python ]; then
  "$py" -m venv .venv
fi
stamp=.venv/.sma-grip-installed
if [ ! -f "$stamp" ] || [ pyproject.toml -nt "$stamp" ] || [ constraints.txt -nt "$stamp" ]; then
  pip=(.venv/bin/python -m pip)
  "${pip[@]}" install -q --upgrade pip >/dev/null
  if [ "${SMA_INSTALLER:-uv}" = uv ] && "${pip[@]}" install -q uv >/dev/null 2>&1; then
    args=(--index-strategy unsafe-best-match)
    # pip's find-links and extra indexes (config file, then environment), the missing
    # file:// locations dropped (pip only warns about them, uv stops)
    conf() { "${pip[@]}" config get "global.$1" 2>/dev/null || true; }
    for loc in $(printf '%s\n' $(conf find-links) ${PIP_FIND_LINKS:-} | sort -u); do
      if [ -e "${loc#file://}" ]; then args+=(--find-links "$loc"); fi
    done
    for url in $(printf '%s\n' $(conf extra-index-url) ${PIP_EXTRA_INDEX_URL:-} | sort -u); do
      case "$url" in file://*) [ -e "${url#file://}" ] || continue ;; esac
      args+=(--extra-index-url "$url")
    done
    index="$(conf index-url)"
    index="${PIP_INDEX_URL:-$index}"
    [ -n "$index" ] && args+=(--index-url "$index")
    .venv/bin/uv pip install -q -p .venv/bin/python "${args[@]}" -c constraints.txt -e ".[dev]"
  else
    "${pip[@]}" install -q -c constraints.txt -e ".[dev]"
  fi
  touch "$stamp"
fi
