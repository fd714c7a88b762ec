#!/usr/bin/env bash
# Table 1's grid under its own protocol (50 000 pairs per iteration, 501 iterations, 1501 on
# Humanoid), on one build (results/table1/BUILD, see scripts/grid-build.sh), JOBS cells at a
# time (default 2) at the lowest priority, in the order that gives medians soonest: seed 0 of
# every column on the four smaller tasks, then seeds 1 and 2, then Humanoid's seed 0, then seeds
# 3 and 4 of BGAIL and tuned GAIL.
#
#   scripts/table1-grid.sh
#
# Stop it with SIGTERM (each running cell checkpoints and exits 143); running this again, on any
# machine, resumes it.
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$root"
results=results/table1
bin=$(scripts/grid-build.sh "$results/BUILD")
grid() {
  nice -n 19 "$bin" experiment --protocol table1 --results "$results" --jobs "${JOBS:-2}" "$@"
}
small=hopper,walker2d,halfcheetah,ant
grid --env "$small" --algo bgail,gail,gail-vanilla --seeds 1
grid --env "$small" --algo bgail,gail,gail-vanilla --seeds 3
grid --env humanoid --algo bgail,gail,gail-vanilla --seeds 1
grid --env "$small" --algo bgail,gail --seeds 5
