#!/usr/bin/env bash
# Re-runs a Figure 2 cell whose final checkpoint was not kept, checks it bit-identical to the
# committed record (every metrics.csv column but wall_s, and eval.json byte for byte), and only
# then ships its checkpoint as checkpoints/<task>-<algo>.safetensors.
#
#   scripts/shelf-rerun.sh ZOO_BINARY TASK ALGO SEED
#
# The run goes to results/<task>/runs-scratch/ (git-ignored), with the grid's own flags.
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$root"
zoo=$1 task=$2 algo=$3 seed=$4
cell=results/$task/$algo-s$seed
scratch=results/$task/runs-scratch/$algo-s$seed
iters=$(tail -1 "$cell/metrics.csv" | cut -d, -f1)
mkdir -p "$(dirname "$scratch")"
flags=(train --env "$task" --algo "$algo" --seed "$seed" --iters "$iters" --workers 1
       --demos "checkpoints/experts/$task-demos.safetensors" --out "$scratch")
if [ -f "$scratch/last.safetensors" ]; then "$zoo" "${flags[@]}" --resume; else "$zoo" "${flags[@]}" --overwrite; fi
"$zoo" eval --checkpoint "$scratch/last.safetensors" --episodes 50 --workers 1 --json | tail -1 > "$scratch/eval.json"
strip() { cut -d, -f1,2,4- "$1"; }
if ! cmp -s <(strip "$cell/metrics.csv") <(strip "$scratch/metrics.csv"); then
  echo "$task $algo s$seed: metrics differ from the committed run; not shipped" >&2
  exit 1
fi
if ! cmp -s "$cell/eval.json" "$scratch/eval.json"; then
  echo "$task $algo s$seed: eval.json differs from the committed run; not shipped" >&2
  exit 1
fi
cp "$scratch/last.safetensors" "checkpoints/$task-$algo.safetensors"
echo "$task $algo s$seed: $iters iterations, every metrics column but wall_s and eval.json equal to the committed run; shipped as checkpoints/$task-$algo.safetensors"
