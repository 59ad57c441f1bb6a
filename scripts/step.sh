#!/usr/bin/env bash
# Velocity step from rest on any bus: a thin wrapper over `gateway step` that writes the
# CSV, SVG, JSON and candump outputs into one folder.
set -euo pipefail
# shellcheck source=common.sh
. "$(dirname "$0")/common.sh"

usage() {
    cat <<'EOF2'
Usage: step.sh --velocity RAD_S [--duration S] [--ramp S] [common options]

Velocity step from rest to RAD_S (link side, rad/s) for S seconds (default 3), optionally
ramped over --ramp seconds. Writes into the output folder:
  step.json (parameters, metrics, loop timing), step.csv (one row per cycle),
  step.svg (commanded vs actual, estimated vs true friction), step.candump.log (bus traffic)

Examples:
  scripts/step.sh --velocity 0.5
  scripts/step.sh --bus vcan0 --protocol mit --node 1 --velocity 0.2 --rate 250 --out out/mit-step
EOF2
    cj_common_help
}

motion=()
velocity=""
while [ $# -gt 0 ]; do
    cj_option "$@"
    if [ "$cj_used" -gt 0 ]; then
        shift "$cj_used"
        continue
    fi
    case $1 in
    -h | --help)
        usage
        exit 0
        ;;
    --velocity | --duration | --ramp)
        [ $# -ge 2 ] || cj_die "$1 needs a value (see --help)"
        [ "$1" != --velocity ] || velocity=$2
        motion+=("$1" "$2")
        shift 2
        ;;
    *) cj_die "unknown argument '$1' (see --help)" ;;
    esac
done
[ -n "$velocity" ] || cj_die "--velocity RAD_S is required, e.g. --velocity 0.5 (see --help)"

cj_run step all step "${motion[@]}"
