#!/usr/bin/env bash
# Checks that this tree trains bit-identically to an earlier commit: both builds run the same
# short trainings (BGAIL and tuned GAIL on Hopper, 6 iterations each, at each batch size given),
# and every tensor of their final checkpoints and every metrics column but wall_s must be equal.
#
#   scripts/bit-identity.sh BASE_COMMIT [BATCH...]     (default batches: 1000 50000)
#
# The base is built in a git worktree under target/bit-identity/ (git-ignored), sharing this
# tree's cargo target folder, so only the zoo crate is compiled twice. Needs the Python of
# `make test` (.venv-interop, with numpy and safetensors).
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$root"
base=${1:?usage: scripts/bit-identity.sh BASE_COMMIT [BATCH...]}
shift
batches=("${@:-1000}")
[ $# -eq 0 ] && batches=(1000 50000)
python=${ZOO_PYTHON:-$root/.venv-interop/bin/python}
sha=$(git rev-parse --short "$base")
work=$root/target/bit-identity
mkdir -p "$work"
make mujoco >/dev/null

if [ ! -x "$work/zoo-$sha" ]; then
  tree=$work/tree-$sha
  [ -d "$tree" ] || git worktree add --detach "$tree" "$sha" >/dev/null
  ln -sfn "$root/vendor" "$tree/vendor"
  (cd "$tree" && CARGO_TARGET_DIR=$root/target cargo build --release -q --bin zoo)
  cp "$root/target/release/zoo" "$work/zoo-$sha"
fi
cargo build --release -q --bin zoo
cp target/release/zoo "$work/zoo-current"

status=0
for batch in "${batches[@]}"; do
  for algo in bgail gail; do
    for build in "$sha" current; do
      out=$work/runs/$algo-$batch-$build
      rm -rf "$out"
      "$work/zoo-$build" train --env hopper --algo "$algo" --batch "$batch" --iters 6 --seed 1 --out "$out" >/dev/null 2>&1
    done
    "$python" - "$work/runs/$algo-$batch-$sha" "$work/runs/$algo-$batch-current" "$algo at batch $batch" <<'EOF' || status=1
import sys
from safetensors.numpy import load_file
a_dir, b_dir, what = sys.argv[1:4]
a, b = load_file(f"{a_dir}/last.safetensors"), load_file(f"{b_dir}/last.safetensors")
names = sorted(a)
equal = [n for n in names if n in b and a[n].shape == b[n].shape and (a[n] == b[n]).all()]
def rows(d):
    return [",".join(v for i, v in enumerate(line.split(",")) if i != 2) for line in open(f"{d}/metrics.csv")]
same_rows = rows(a_dir) == rows(b_dir)
ok = len(equal) == len(names) == len(b) and same_rows
print(f"{what}: {len(equal)}/{len(names)} tensors equal, metrics (wall_s aside) {'equal' if same_rows else 'DIFFER'}"
      + ("" if ok else "  <- NOT bit-identical"))
sys.exit(0 if ok else 1)
EOF
  done
done
exit $status
