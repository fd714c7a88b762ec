#!/usr/bin/env bash
# Installs the MuJoCo 3.17.0 shared library that mujoco-rs links against.
#
# The library comes from the official PyPI wheel `mujoco==3.17.0`, which ships
# `mujoco/libmujoco.so.3.17.0` (it needs only libc/libm/libdl). It lands in the
# git-ignored `vendor/mujoco/lib/`, with a `libmujoco.so` symlink beside it, where
# `.cargo/config.toml` points mujoco-rs and where `build.rs` sets the rpath.
set -euo pipefail

version=3.17.0
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
dest="$root/vendor/mujoco/lib"
lib="libmujoco.so.$version"
sha256=23496b023ee80fb61ab71167e94bc649f9941710fde96b18bb8204fb332523ad

if [ -f "$dest/$lib" ] && [ -L "$dest/libmujoco.so" ]; then
  exit 0
fi

python=${PYTHON:-python3}
if ! "$python" -m pip --version >/dev/null 2>&1; then
  echo "error: '$python -m pip' is needed to fetch the MuJoCo wheel; install python3-pip or set PYTHON" >&2
  exit 1
fi

tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
echo "fetching MuJoCo $version from the PyPI wheel ..." >&2
"$python" -m pip download --quiet --no-deps --only-binary=:all: -d "$tmp" "mujoco==$version"
wheel=$(ls "$tmp"/mujoco-"$version"-*.whl)

mkdir -p "$dest"
"$python" - "$wheel" "$dest" "$lib" <<'PY'
import shutil, sys, zipfile
wheel, dest, lib = sys.argv[1:]
with zipfile.ZipFile(wheel) as zf:
    with zf.open(f"mujoco/{lib}") as src, open(f"{dest}/{lib}.part", "wb") as out:
        shutil.copyfileobj(src, out)
PY
if ! echo "$sha256  $dest/$lib.part" | sha256sum --check --status; then
  rm -f "$dest/$lib.part"
  echo "error: $lib from the wheel does not have the expected sha256 $sha256" >&2
  exit 1
fi
mv "$dest/$lib.part" "$dest/$lib"
ln -sfn "$lib" "$dest/libmujoco.so"
echo "MuJoCo $version installed in $dest" >&2
