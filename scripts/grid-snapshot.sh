#!/usr/bin/env bash
# Stages what the running grids need to resume on another machine: each unfinished cell's
# last.safetensors (and, off-policy, its replay.bin) is force-added past .gitignore, beside the
# metrics, logs' absence and evaluations git tracks anyway. Finished cells' resumable state is
# unstaged, so it leaves the tree once committed. Commit afterwards.
#
#   scripts/grid-snapshot.sh [RESULTS...]    (default: results)
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$root"
for results in "${@:-results}"; do
  while IFS= read -r -d '' last; do
    cell=$(dirname "$last")
    if [ -f "$cell/eval.json" ]; then
      git rm -q --cached --ignore-unmatch "$cell/last.safetensors" "$cell/replay.bin"
    else
      git add -f "$last"
      [ -f "$cell/replay.bin" ] && git add -f "$cell/replay.bin"
    fi
  done < <(find "$results" -name last.safetensors -print0)
  git add "$results"
done
git status --short "${@:-results}" | head -20
