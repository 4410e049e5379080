#!/usr/bin/env bash
# Throughput of jaxquad.evaluate at several git revisions, on this machine, alternated:
#   bash benchmarks/compare_revisions.sh [--rounds R] REV [REV ...] [-- throughput.py flags]
# Each revision's src/ is checked out into a temporary worktree and probed by this
# checkout's benchmarks/throughput.py with the project's virtual environment (jaxquad alone;
# the full benchmark against the peers is python -m benchmarks.bench, for this checkout).
# The revisions run in turn, R rounds (default 3), so a change in the machine's load hits
# every revision alike; the summary gives each measurement's median over the rounds and
# the load average before each round.
set -euo pipefail
cd "$(dirname "$0")/.."
rounds=3
if [ "${1:-}" = "--rounds" ]; then rounds=$2; shift 2; fi
revs=()
while [ $# -gt 0 ] && [ "$1" != "--" ]; do revs+=("$1"); shift; done
[ "${1:-}" = "--" ] && shift
[ ${#revs[@]} -gt 0 ] || { echo "usage: $0 [--rounds R] REV [REV ...] [-- flags]" >&2; exit 2; }
py=${PYTHON:-.venv/bin/python}
log=$(mktemp)
dirs=()
for rev in "${revs[@]}"; do
  dir=$(mktemp -d)
  git worktree add -q --detach "$dir" "$rev"
  dirs+=("$dir")
done
trap 'for d in "${dirs[@]}"; do git worktree remove --force "$d"; done; rm -f "$log"' EXIT
for ((r = 1; r <= rounds; r++)); do
  for i in "${!revs[@]}"; do
    echo "== round $r, ${revs[$i]}: load $(cut -d' ' -f1 /proc/loadavg)"
    PYTHONPATH="${dirs[$i]}/src" "$py" benchmarks/throughput.py "$@" | grep -E "^(batch|grad|jacfwd)" \
      | sed "s|^|${revs[$i]} |" | tee -a "$log" || echo "(failed)"
  done
done
echo "== medians over $rounds rounds"
for rev in "${revs[@]}"; do
  echo "$rev: $(git log -1 --format=%s "$rev")"
  grep "^$rev " "$log" | "$py" benchmarks/_medians.py
done
