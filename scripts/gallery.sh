#!/usr/bin/env bash
# The README's gallery: each shipped BGAIL policy beside its expert, from the same reset seed,
# drawn by `zoo render` (MuJoCo's renderer through EGL), each GIF about 1 MB.
#
#   scripts/gallery.sh        (writes docs/gallery/<task>.gif)
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$root"
make mujoco >/dev/null
cargo build --release -q
render() {
  local task=$1
  shift
  [ -f "checkpoints/$task-bgail.safetensors" ] || { echo "no checkpoints/$task-bgail.safetensors: skipped"; return; }
  target/release/zoo render --checkpoint "checkpoints/$task-bgail.safetensors" \
    --side-by-side "checkpoints/experts/$task.safetensors" --out "docs/gallery/$task.gif" --width 150 --height 150 "$@"
}
mkdir -p docs/gallery
render hopper --stride 20
render walker2d --stride 20
render halfcheetah --stride 3 --max-steps 240
render ant --stride 3 --max-steps 240
render humanoid --stride 10 --max-steps 500
