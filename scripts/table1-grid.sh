#!/usr/bin/env bash
# Table 1's grid under its own protocol (50 000 pairs per iteration, 501 iterations, 1501 on
# Humanoid), on one build, two cells at a time at the lowest priority, in the order that gives
# medians soonest: seed 0 of every column on the four smaller tasks, then seeds 1 and 2, then
# Humanoid's seed 0, then seeds 3 and 4 of BGAIL and tuned GAIL.
#
#   scripts/table1-grid.sh            run (or resume) the grid in the background's foreground
#   scripts/table1-grid.sh --build    only build the grid's binary
#
# The build is the commit in results/table1/BUILD: the first run writes this checkout's HEAD
# there, and every later run (on any machine) builds that commit in a git worktree under
# target/grid/ and runs its binary, so later code never mixes into the grid's results. Stop it
# with SIGTERM (each running cell checkpoints and exits 143); running this again resumes it.
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$root"
results=results/table1
mkdir -p "$results"
if [ ! -f "$results/BUILD" ]; then
  git diff --quiet HEAD -- src models Cargo.toml Cargo.lock build.rs ||
    { echo "error: commit the tree first: the grid records the commit it is built from" >&2; exit 1; }
  git rev-parse HEAD > "$results/BUILD"
fi
build=$(cat "$results/BUILD")
short=${build:0:7}
bin=$root/target/grid/zoo-$short
make mujoco >/dev/null
mkdir -p "$root/target/grid"
if [ ! -x "$bin" ] && [ "$(git rev-parse HEAD)" = "$build" ] && git diff --quiet HEAD -- src models Cargo.toml Cargo.lock build.rs; then
  # This checkout is the grid's commit: its own build is the grid's.
  cargo build --release -q --bin zoo
  cp target/release/zoo "$bin"
fi
if [ ! -x "$bin" ]; then
  tree=$root/target/grid/tree-$short
  [ -d "$tree" ] || git worktree add --detach "$tree" "$build" >/dev/null
  ln -sfn "$root/vendor" "$tree/vendor"
  (cd "$tree" && cargo build --release -q --bin zoo)
  cp "$tree/target/release/zoo" "$bin"
fi
[ "${1:-}" = "--build" ] && { echo "$bin"; exit 0; }

grid() {
  nice -n 19 "$bin" experiment --protocol table1 --results "$results" --jobs 2 "$@"
}
small=hopper,walker2d,halfcheetah,ant
grid --env "$small" --algo bgail,gail,gail-vanilla --seeds 1
grid --env "$small" --algo bgail,gail,gail-vanilla --seeds 3
grid --env humanoid --algo bgail,gail,gail-vanilla --seeds 1
grid --env "$small" --algo bgail,gail --seeds 5
