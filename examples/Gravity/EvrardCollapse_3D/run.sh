#!/usr/bin/env bash
# Run the Evrard collapse with SSPH and DISPH, each with the 128 +- 8 neighbour count and
# with the smoothed neighbour number (the "(S)" runs).
# Usage: bash run.sh [OUTPUT_ROOT]   (default: ./output)
# Environment: DISPH (the command, default "disph"), EXTRA (extra arguments for every run,
# e.g. EXTRA="--resolution 49" for 61,565 particles or EXTRA="--set time.fast=true").
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
out="${1:-$here/output}"
disph_cmd="${DISPH:-disph}"
for scheme in ssph disph; do
    $disph_cmd run --params "$here/params.toml" --scheme "$scheme" --output "$out/$scheme" --quiet ${EXTRA:-}
    $disph_cmd run --params "$here/params.toml" --scheme "$scheme" --output "$out/${scheme}_s" --quiet \
        --set neighbours.mode=smoothed --set neighbours.tolerance=0.128 ${EXTRA:-}
done
python3 "$here/plot_solution.py" "$out"
