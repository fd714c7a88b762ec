#!/usr/bin/env bash
# What the commits after BASE carry: the bytes of every file version they add, and of every one
# they replace or delete (a replaced binary counts whole, old and new). Grid state commits add
# checkpoints each time, so check this before pushing many of them.
#
#   scripts/push-size.sh BASE
set -euo pipefail
base=${1:?usage: scripts/push-size.sh BASE}
git rev-list --reverse "$base..HEAD" | while read -r commit; do
  git diff-tree -r --no-commit-id "$commit^" "$commit" | awk '{print $3; print $4}'
done | grep -v '^0\{40\}$' | git cat-file --batch-check='%(objectsize)' |
  awk '{ total += $1 } END { printf "%.1f MiB in the diffs of the commits after the base\n", total / 1048576 }'
