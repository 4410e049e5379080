#!/usr/bin/env bash
# Throughput of jaxquad.evaluate at several git revisions, same machine, one after another:
#   bash benchmarks/compare_revisions.sh REV [REV ...] [-- throughput.py flags]
# Each revision's src/ is checked out into a temporary worktree and probed by this
# checkout's benchmarks/throughput.py with the project's virtual environment (jaxquad alone;
# the full benchmark against the peers is python -m benchmarks.bench, for this checkout).
set -euo pipefail
cd "$(dirname "$0")/.."
revs=()
while [ $# -gt 0 ] && [ "$1" != "--" ]; do revs+=("$1"); shift; done
[ "${1:-}" = "--" ] && shift
[ ${#revs[@]} -gt 0 ] || { echo "usage: $0 REV [REV ...] [-- flags]" >&2; exit 2; }
py=${PYTHON:-.venv/bin/python}
for rev in "${revs[@]}"; do
  dir=$(mktemp -d)
  git worktree add -q --detach "$dir" "$rev"
  echo "== $rev: $(git log -1 --format=%s "$rev")"
  PYTHONPATH="$dir/src" "$py" benchmarks/throughput.py "$@" || echo "(failed)"
  git worktree remove --force "$dir"
done
