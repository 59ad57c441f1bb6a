#!/usr/bin/env bash
# An arm over socketcand in one command: sim-node serves the arm of an arm file with every
# joint's drive on a channel of its own (can0, can1, …) on 127.0.0.1, and the gateway runs
# `compare --arm` (or the gateway command given after --) across all of them.
set -euo pipefail

usage() {
    cat <<'EOF'
Usage: arm-over-socketcand.sh [ARM_FILE] [-- GATEWAY_COMMAND…]

ARM_FILE     an arm file (default gateway/arms/arm3.toml); its joints' own `bus` keys are
             replaced: joint k goes on channel can<k> of a sim-node on 127.0.0.1
GATEWAY_COMMAND
             what the gateway runs (default: compare); e.g. -- sine --amplitude 0.2 --frequency 0.4

The runs use `[limits] max_feedback_age_s = 0.1`: sim-node and the gateway share this
machine's cores, and a late wake-up of either is not a fault of the arm.

Examples:
  scripts/arm-over-socketcand.sh
  scripts/arm-over-socketcand.sh gateway/arms/planar2.toml -- compare --json
EOF
}

root=$(cd "$(dirname "$0")/.." && pwd)
arm=$root/gateway/arms/arm3.toml
command=(compare)
while [ $# -gt 0 ]; do
    case $1 in
    -h | --help) usage; exit 0 ;;
    --) shift; command=("$@"); break ;;
    *) arm=$1; shift ;;
    esac
done
[ -f "$arm" ] || { echo "arm-over-socketcand.sh: no arm file $arm" >&2; exit 1; }

(cd "$root" && cargo build --release --quiet -p canjoint-gateway-cli -p canjoint-sim)
work=$(mktemp -d)
sim_pid=""
cleanup() {
    if [ -n "$sim_pid" ]; then kill "$sim_pid" 2>/dev/null || true; wait "$sim_pid" 2>/dev/null || true; fi
    rm -rf "$work"
}
trap cleanup EXIT

# The arm file with joint k on channel can<k> of PORT, and its URDF path made absolute.
arm_dir=$(cd "$(dirname "$arm")" && pwd)
on_channels() {
    awk -v port="$1" -v dir="$arm_dir" '
        /^bus *=/ { next }
        /^urdf *=/ { match($0, /"[^"]*"/); path = substr($0, RSTART + 1, RLENGTH - 2);
                     if (path !~ /^\//) path = dir "/" path; print "urdf = \"" path "\""; next }
        { print }
        /^name *=/ { printf "bus = \"socketcand://127.0.0.1:%s/can%d\"\n", port, joint++ }
    ' "$arm"
}

on_channels 0 >"$work/sim-arm.toml"
"$root/target/release/sim-node" --arm "$work/sim-arm.toml" --listen 127.0.0.1:0 \
    >"$work/sim-node.out" 2>"$work/sim-node.log" &
sim_pid=$!
for _ in $(seq 50); do
    grep -q '^listening ' "$work/sim-node.out" 2>/dev/null && break
    kill -0 "$sim_pid" 2>/dev/null || { cat "$work/sim-node.log" >&2; exit 1; }
    sleep 0.1
done
port=$(sed -n 's/^listening 127\.0\.0\.1:\([0-9]*\)$/\1/p' "$work/sim-node.out")
[ -n "$port" ] || { echo "arm-over-socketcand.sh: sim-node did not listen" >&2; exit 1; }
on_channels "$port" >"$work/arm.toml"
printf '[limits]\nmax_feedback_age_s = 0.1\n' >"$work/gateway.toml"
echo "sim-node (PID $sim_pid) serves $(basename "$arm") on 127.0.0.1:$port, one channel per joint" >&2
"$root/target/release/gateway" --config "$work/gateway.toml" --arm "$work/arm.toml" "${command[@]}"
