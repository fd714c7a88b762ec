#!/usr/bin/env bash
# Stages what the running grids need to resume on another machine: each unfinished cell's
# last.safetensors and, off-policy, its replay buffer packed as the actions that made it
# (`zoo buffer pack`: about a tenth of replay.bin, which stays local; its full chunks of 100 000
# actions each are written once and left as they are by later packs), force-added past
# .gitignore beside the metrics and evaluations git tracks anyway. Finished cells' resumable
# state is unstaged, so it leaves the tree once committed. Commit afterwards.
#
#   scripts/grid-snapshot.sh [RESULTS...]    (default: results)
#
# scripts/offpolicy-grid.sh unpacks the buffers again (`zoo buffer unpack`) where they are missing.
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$root"
zoo=
for results in "${@:-results}"; do
  while IFS= read -r -d '' last; do
    cell=$(dirname "$last")
    state=("$cell/last.safetensors" "$cell/replay.bin" "$cell/replay.actions.safetensors")
    if [ -f "$cell/eval.json" ]; then
      git rm -q --cached --ignore-unmatch "${state[@]}"
      git ls-files -z -- "$cell/replay.actions.chunk-*.safetensors" | xargs -0 -r git rm -q --cached
      continue
    fi
    git add -f "$last"
    if [ -f "$cell/replay.bin" ]; then
      if [ -z "$zoo" ]; then
        cargo build --release -q --bin zoo
        zoo=$root/target/release/zoo
      fi
      "$zoo" buffer pack --run "$cell"
      git add -f "$cell/replay.actions.safetensors"
      # Chunks a shorter pack no longer uses were removed by it; git forgets them too.
      git ls-files -z -- "$cell/replay.actions.chunk-*.safetensors" | xargs -0 -r git rm -q --cached --ignore-unmatch
      find "$cell" -maxdepth 1 -name 'replay.actions.chunk-*.safetensors' -exec git add -f {} +
      git rm -q --cached --ignore-unmatch "$cell/replay.bin"
    fi
  done < <(find "$results" -name last.safetensors -print0)
  git add "$results"
done
git status --short "${@:-results}" | head -20
