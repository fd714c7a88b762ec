#!/usr/bin/env bash
# Off-policy BGAIL's grid (bgail-sac and gail-sac under Figure 2's protocol, into
# results/<task>/<algo>-s<seed>/ beside the on-policy cells), on one build
# (results/offpolicy-BUILD, see scripts/grid-build.sh), JOBS cells at a time (default 1, beside
# Table 1's grid) at the lowest priority: 3 seeds of each on Hopper and HalfCheetah, then on
# Walker2d and Ant, then one of each on Humanoid. On each task, two seeds of both algorithms
# come before the third, so that K = 5 can be set against K = 1 as soon as possible. Each cell
# runs its preset's budget.
#
#   scripts/offpolicy-grid.sh
#
# Stop it with SIGTERM; running this again, on any machine, resumes it (each cell's replay file
# is kept beside its checkpoint, and carried between machines packed).
#
# A task whose preset changed after the grid began has its own build, in
# results/<task>/offpolicy-BUILD (Hopper: its SAC takes two gradient steps per env step); the
# others run on the grid's, results/offpolicy-BUILD.
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$root"
# An unfinished cell carried here from another machine has its replay buffer as a pack
# (scripts/grid-snapshot.sh): rebuild its replay.bin, checked against the packed sha256.
for pack in results/*/*/replay.actions.safetensors; do
  cell=$(dirname "$pack")
  [ -f "$pack" ] && [ ! -f "$cell/eval.json" ] && [ ! -f "$cell/replay.bin" ] || continue
  cargo build --release -q --bin zoo
  target/release/zoo buffer unpack --run "$cell"
done
grid() {
  local env=$1
  shift
  local steps
  steps=$(awk -F' = ' '/^\[/ {in_section = ($0 == "[bgail-sac]")} in_section && /^total_steps/ {print $2; exit}' "models/$env.toml")
  [ -n "$steps" ] || { echo "error: models/$env.toml's [bgail-sac] has no total_steps" >&2; exit 1; }
  local record=results/offpolicy-BUILD bin
  [ -f "results/$env/offpolicy-BUILD" ] && record=results/$env/offpolicy-BUILD
  bin=$(scripts/grid-build.sh "$record")
  nice -n 19 "$bin" experiment --env "$env" --algo bgail-sac,gail-sac --steps "$steps" --jobs "${JOBS:-1}" "$@"
}
# One grid a line: under `set -e` a stopped grid (exit 143) ends the script, where in an `&&` list
# it would go on to the next task.
for env in hopper halfcheetah walker2d ant; do
  grid "$env" --seeds 2
  grid "$env" --seeds 3
done
grid humanoid --seeds 1
