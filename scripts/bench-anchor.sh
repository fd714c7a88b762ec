#!/usr/bin/env bash
# zoo against an independent anchor: imitation 1.0.1's GAIL with an sb3-contrib TRPO generator
# on Hopper-v5 (1000 steps per round, one torch thread), alternated with `zoo bench iteration`
# for GAIL (K = 1) and BGAIL (K = 5), in one sitting. Prints seconds per 1000 env steps and
# the ratios, with the CPU they ran on.
#
#   scripts/bench-anchor.sh [SITTINGS]    (default 3; run it with the machine otherwise quiet)
#
# With BASE=path/to/zoo, an earlier build is timed too, in every sitting (after this one in odd
# sittings, before it in even ones), so that a change can be shown not to slow the 1000-pair
# iteration (ratios in one sitting).
#
# It builds .venv-anchor (git-ignored) with the pinned packages, several GB with torch.
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$root"
sittings=${1:-3}
venv=.venv-anchor
if [ ! -x "$venv/bin/python" ]; then
  python3 -m venv "$venv"
  "$venv/bin/pip" install --quiet "gymnasium[mujoco]==1.4.0" mujoco==3.17.0 sb3-contrib==2.9.2 \
    tensorboard==2.22.0 tqdm==4.70.1 safetensors==0.8.0
  # imitation pins an older stable-baselines3; without its pins it runs on 2.9.2.
  "$venv/bin/pip" install --quiet --no-deps imitation==1.0.1
fi
make mujoco >/dev/null
cargo build --release -q
demos=checkpoints/experts/hopper-demos.safetensors
per1000() { python3 -c "import json,sys; d=json.loads(sys.stdin.read().strip().splitlines()[-1]); print(d['iteration_s']/d['batch']*1000, d['cpu_s_per_1000_steps'])"; }
# Wall and CPU seconds per 1000 steps of BUILD's iteration for ALGO.
bench() { "$1" bench iteration --env hopper --algo "$2" --repeats 9 --json | per1000; }
base=${BASE:-}
[ -z "$base" ] || [ -x "$base" ] || { echo "BASE=$base is not an executable zoo build" >&2; exit 2; }
time_base() {
  read -r og ogc < <(bench "$base" gail)
  read -r ob obc < <(bench "$base" bgail)
}
declare -a anchor gail bgail gail_cpu bgail_cpu base_gail base_bgail base_gail_cpu base_bgail_cpu
for i in $(seq "$sittings"); do
  a=$("$venv/bin/python" scripts/anchor/imitation_gail.py "$demos" 10 2>/dev/null | tail -1 |
    python3 -c "import json,sys; print(json.load(sys.stdin)['seconds_per_1000_steps'])")
  # The base goes first in even sittings, so that neither build always follows imitation.
  [ -n "$base" ] && [ $((i % 2)) -eq 0 ] && time_base
  read -r g gc < <(bench target/release/zoo gail)
  read -r b bc < <(bench target/release/zoo bgail)
  [ -n "$base" ] && [ $((i % 2)) -eq 1 ] && time_base
  anchor+=("$a"); gail+=("$g"); bgail+=("$b"); gail_cpu+=("$gc"); bgail_cpu+=("$bc")
  if [ -n "$base" ]; then
    base_gail+=("$og"); base_bgail+=("$ob"); base_gail_cpu+=("$ogc"); base_bgail_cpu+=("$obc")
    printf '  base build: GAIL %.3f s (CPU %.3f, this build %.3f), BGAIL %.3f s (CPU %.3f, this build %.3f)\n' \
      "$og" "$ogc" "$gc" "$ob" "$obc" "$bc"
  fi
  printf 'sitting %d: imitation %.3f s, zoo GAIL %.3f s (%.1fx), zoo BGAIL %.3f s (%.1fx) per 1000 steps\n' \
    "$i" "$a" "$g" "$(python3 -c "print($a/$g)")" "$b" "$(python3 -c "print($a/$b)")"
done
median() { printf '%s\n' "$@" | sort -g | awk '{v[NR]=$1} END {print v[int((NR+1)/2)]}'; }
A=$(median "${anchor[@]}"); G=$(median "${gail[@]}"); B=$(median "${bgail[@]}")
GC=$(median "${gail_cpu[@]}"); BC=$(median "${bgail_cpu[@]}")
cpu=$(grep -m1 "model name" /proc/cpuinfo | cut -d: -f2 | sed 's/^ //')
echo
echo "Hopper-v5, 1000 steps per iteration, medians of $sittings alternating sittings on $cpu ($(nproc) cores):"
echo
echo "| | wall s per 1000 steps | imitation / zoo | zoo CPU s per 1000 steps |"
echo "|---|---|---|---|"
printf '| imitation 1.0.1 GAIL (sb3-contrib TRPO, 1 torch thread) | %.3f | 1 | |\n' "$A"
printf '| zoo GAIL (K = 1) | %.3f | %.1fx | %.3f |\n' "$G" "$(python3 -c "print($A/$G)")" "$GC"
printf '| zoo BGAIL (K = 5) | %.3f | %.1fx | %.3f |\n' "$B" "$(python3 -c "print($A/$B)")" "$BC"
if [ -n "$base" ]; then
  OG=$(median "${base_gail[@]}"); OB=$(median "${base_bgail[@]}")
  OGC=$(median "${base_gail_cpu[@]}"); OBC=$(median "${base_bgail_cpu[@]}")
  printf '| zoo GAIL, base build %s | %.3f | %.1fx | %.3f |\n' "$base" "$OG" "$(python3 -c "print($A/$OG)")" "$OGC"
  printf '| zoo BGAIL, base build %s | %.3f | %.1fx | %.3f |\n' "$base" "$OB" "$(python3 -c "print($A/$OB)")" "$OBC"
fi
