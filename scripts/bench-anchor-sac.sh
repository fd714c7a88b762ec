#!/usr/bin/env bash
# zoo's off-policy loop against an independent anchor: Stable-Baselines3 2.x SAC with the same
# nets (2x256 ReLU), batch 256 and as many gradient steps per env step as zoo's preset takes
# (`updates_per_step`: two on Hopper, one elsewhere), one torch thread, alternated with
# `zoo bench offpolicy` (gail-sac, K = 1, and bgail-sac, K = 5) in one sitting. Prints seconds
# per 1000 env steps and the ratios, with the CPU they ran on.
#
#   scripts/bench-anchor-sac.sh [ENV] [SITTINGS]    (default hopper, 3; machine otherwise quiet)
#
# Uses .venv-anchor (git-ignored), which scripts/bench-anchor.sh builds (torch with SB3).
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$root"
env=${1:-hopper}
sittings=${2:-3}
venv=.venv-anchor
if [ ! -x "$venv/bin/python" ]; then
  python3 -m venv "$venv"
  "$venv/bin/pip" install --quiet "gymnasium[mujoco]==1.4.0" mujoco==3.17.0 sb3-contrib==2.9.2 \
    tensorboard==2.22.0 tqdm==4.70.1 safetensors==0.8.0
  "$venv/bin/pip" install --quiet --no-deps imitation==1.0.1
fi
make mujoco >/dev/null
cargo build --release -q
id=$(target/release/zoo env list | awk -v e="$env" 'tolower($0) ~ e {print $1; exit}')
per1000() { python3 -c "import json,sys; d=json.loads(sys.stdin.read().strip().splitlines()[-1]); print(1000/d['loop_steps_per_s'], d['update_ms'], d['updates_per_step'])"; }
declare -a anchor gail bgail
for i in $(seq "$sittings"); do
  read -r g gu updates < <(target/release/zoo bench offpolicy --env "$env" --algo gail-sac --json | per1000)
  read -r b bu _ < <(target/release/zoo bench offpolicy --env "$env" --algo bgail-sac --json | per1000)
  a=$("$venv/bin/python" scripts/anchor/sb3_sac.py "$id" 1000 "$updates" 2>/dev/null | tail -1 |
    python3 -c "import json,sys; print(json.load(sys.stdin)['seconds_per_1000_steps'])")
  anchor+=("$a"); gail+=("$g"); bgail+=("$b")
  printf 'sitting %d: SB3 SAC %.2f s, zoo gail-sac %.2f s (%.2fx; update %.1f ms), zoo bgail-sac %.2f s (%.2fx; update %.1f ms) per 1000 steps\n' \
    "$i" "$a" "$g" "$(python3 -c "print($a/$g)")" "$gu" "$b" "$(python3 -c "print($a/$b)")" "$bu"
done
median() { printf '%s\n' "$@" | sort -g | awk '{v[NR]=$1} END {print v[int((NR+1)/2)]}'; }
A=$(median "${anchor[@]}"); G=$(median "${gail[@]}"); B=$(median "${bgail[@]}")
cpu=$(grep -m1 "model name" /proc/cpuinfo | cut -d: -f2 | sed 's/^ //')
echo
echo "$id, SAC gradient steps per env step: $updates; medians of $sittings alternating sittings on $cpu:"
printf '| SB3 2.x SAC (1 torch thread) | %.2f s per 1000 steps | 1 |\n' "$A"
printf '| zoo gail-sac (K = 1) | %.2f | %.2fx faster |\n' "$G" "$(python3 -c "print($A/$G)")"
printf '| zoo bgail-sac (K = 5) | %.2f | %.2fx faster |\n' "$B" "$(python3 -c "print($A/$B)")"
