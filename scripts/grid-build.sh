#!/usr/bin/env bash
# The binary a long grid runs on: the build of the commit its BUILD file records (written with
# this checkout's HEAD the first time), so that later code never mixes into its results.
#
#   scripts/grid-build.sh BUILD_FILE      prints the binary's path, building it if it is missing
#
# A checkout at that commit uses its own release build; any other builds the commit in a git
# worktree under target/grid/ (git-ignored).
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$root"
record=${1:?usage: scripts/grid-build.sh BUILD_FILE}
clean() { git diff --quiet HEAD -- src models Cargo.toml Cargo.lock build.rs; }
if [ ! -f "$record" ]; then
  clean || { echo "error: commit the tree first: the grid records the commit it is built from" >&2; exit 1; }
  mkdir -p "$(dirname "$record")"
  git rev-parse HEAD > "$record"
fi
build=$(cat "$record")
short=${build:0:7}
bin=$root/target/grid/zoo-$short
make mujoco >/dev/null
mkdir -p "$root/target/grid"
if [ ! -x "$bin" ] && git diff --quiet "$build" HEAD -- src models Cargo.toml Cargo.lock build.rs && clean; then
  # This checkout's code is the grid's commit's: its own build is the grid's.
  cargo build --release -q --bin zoo
  cp target/release/zoo "$bin"
fi
if [ ! -x "$bin" ]; then
  tree=$root/target/grid/tree-$short
  [ -d "$tree" ] || git worktree add --detach "$tree" "$build" >/dev/null
  ln -sfn "$root/vendor" "$tree/vendor"
  # The worktree builds into a target directory of its own, shared by every grid's worktree, so
  # that the dependencies two grids' commits have in common are compiled once.
  shared=$root/target/grid/target
  (cd "$tree" && CARGO_TARGET_DIR=$shared cargo build --release -q --bin zoo)
  cp "$shared/release/zoo" "$bin"
fi
echo "$bin"
