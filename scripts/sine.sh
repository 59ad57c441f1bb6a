#!/usr/bin/env bash
# Position sinusoid tracking on any bus: a thin wrapper over `gateway sine` that writes the
# CSV, SVG, JSON and candump outputs into one folder.
set -euo pipefail
# shellcheck source=common.sh
. "$(dirname "$0")/common.sh"

usage() {
    cat <<'EOF2'
Usage: sine.sh --amplitude RAD --frequency HZ [--duration S] [common options]

Tracks q_d = A sin(2 pi f t) at the link (velocity amplitude 2 pi f A) for S seconds
(default: the gateway's; the metrics skip the first second). Writes into the output folder:
  sine.json (parameters, metrics, loop timing), sine.csv (one row per cycle),
  sine.svg (commanded vs actual, estimated vs true friction), sine.candump.log (bus traffic)

Examples:
  scripts/sine.sh --amplitude 0.5 --frequency 0.5 --duration 6
  scripts/sine.sh --bus vcan0 --node 1 --amplitude 0.1 --frequency 1 --duration 3 --rate 250
EOF2
    cj_common_help
}

motion=()
amplitude=""
frequency=""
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
    --amplitude | --frequency | --duration)
        [ $# -ge 2 ] || cj_die "$1 needs a value (see --help)"
        case $1 in --amplitude) amplitude=$2 ;; --frequency) frequency=$2 ;; esac
        motion+=("$1" "$2")
        shift 2
        ;;
    *) cj_die "unknown argument '$1' (see --help)" ;;
    esac
done
[ -n "$amplitude" ] || cj_die "--amplitude RAD is required, e.g. --amplitude 0.5 (see --help)"
[ -n "$frequency" ] || cj_die "--frequency HZ is required, e.g. --frequency 0.5 (see --help)"

cj_run sine all sine "${motion[@]}"
