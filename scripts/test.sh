#!/usr/bin/env bash
# Runs every test of the workspace: unit, golden, property, CLI, closed-loop and multi-process
# tests, with two CPU-bound processes beside them (a timing test that only passes on an idle
# machine fails here, not on a user's busy laptop), and checks the docs' generated tables
# against the code. This is the command README.md gives and .ci/run calls.
#
#   scripts/test.sh            everything, hogs on
#   CANJOINT_HOGS=0 scripts/test.sh   without the CPU hogs (to tell load problems apart)
set -euo pipefail
cd "$(dirname "$0")/.."

echo "== cargo fmt --check"
cargo fmt --all -- --check

echo "== cargo clippy (all targets, -D warnings; default features and without the simulator)"
cargo clippy --workspace --all-targets -- -D warnings
cargo clippy -p canjoint-gateway -p canjoint-gateway-cli --no-default-features --all-targets -- -D warnings

# The clippy run above compiled the gateway without the simulator (a full build of it would
# compile every dependency once more, about 15 minutes on a cold CI machine, for no new check).
echo "== the gateway without the simulator contains none of it"
if cargo tree -p canjoint-gateway --no-default-features --prefix none | grep -q '^canjoint-sim '; then
    echo "canjoint-sim is in the dependency tree of canjoint-gateway --no-default-features" >&2
    exit 1
fi

echo "== python clients and references (python-can, mcap, eclipse-zenoh, rosbags, damiao-motor, odrive-can with cantools, moteus, robstride-dynamics, CyberGearDriver) in a venv under target/"
venv=target/test-venv
if [ ! -x "$venv/bin/python" ]; then
    python3 -m venv "$venv"
fi
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check python-can mcap rosbags \
    damiao-motor==1.0.6 odrive-can==2.1.0 cantools==45.1.0 \
    moteus==1.1.1 robstride-dynamics==0.0.1 CyberGearDriver==0.2.0 -r scripts/requirements-zenoh.txt
export CANJOINT_PYTHON="$PWD/$venv/bin/python"

echo "== the Foxglove test client's npm packages (@foxglove/ws-protocol, ws, ajv) under target/"
node_dir="${CARGO_TARGET_DIR:-target}/foxglove-node"
case "$node_dir" in /*) ;; *) node_dir="$PWD/$node_dir" ;; esac
if command -v node >/dev/null && command -v npm >/dev/null; then
    mkdir -p "$node_dir"
    cp tests/node/package.json "$node_dir/package.json"
    npm install --prefix "$node_dir" --no-audit --no-fund --loglevel=error
    export CANJOINT_NODE_MODULES="$node_dir"
else
    echo "node or npm is missing: the Foxglove system test (tests/tests/foxglove.rs) will be skipped" >&2
fi

echo "== build every test and binary first (not under load)"
cargo test --workspace --no-run
# The system tests start the binaries built per package, as tests/src/lib.rs does (feature
# unification differs from a workspace build, and a build under the hogs would be slow).
cargo build -p canjoint-gateway-cli --bin gateway
cargo build -p canjoint-sim --bin sim-node
# The Python package: its wheel built by maturin in the venv (the dev profile shares the
# workspace's build), installed there for the pytest suite below.
echo "== the canjoint wheel (maturin, dev profile), installed in $venv"
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check maturin pytest numpy
rm -rf target/wheels
(cd gateway/python && "../../$venv/bin/maturin" build --quiet --profile dev --out ../../target/wheels)
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check --force-reinstall --no-deps target/wheels/canjoint-*.whl

# Virtual time: the same numbers on every machine, so a table that differs is a stale doc.
echo "== the docs' generated tables are what the code produces (scripts/docs/tables.py --check)"
GATEWAY="${CARGO_TARGET_DIR:-target}/debug/gateway" python3 scripts/docs/tables.py --check

hogs=()
stop_hogs() {
    for pid in "${hogs[@]}"; do
        kill "$pid" 2>/dev/null || true
    done
    for pid in "${hogs[@]}"; do
        wait "$pid" 2>/dev/null || true
    done
    hogs=()
}
trap stop_hogs EXIT
if [ "${CANJOINT_HOGS:-1}" != 0 ]; then
    for _ in 1 2; do
        ( while :; do :; done ) &
        hogs+=("$!")
    done
    echo "== cargo test --workspace, with two CPU hogs beside it (PIDs ${hogs[*]})"
else
    echo "== cargo test --workspace (no CPU hogs: CANJOINT_HOGS=0)"
fi
cargo test --workspace --no-fail-fast
echo "== pytest gateway/python/tests (the Python package, against the gateway binary), hogs still on"
CANJOINT_GATEWAY="${CARGO_TARGET_DIR:-target}/debug/gateway" "$venv/bin/python" -m pytest -q gateway/python/tests
stop_hogs

# Real SocketCAN: natively where this kernel has vcan, else in a VM.
vcan_native() {
    command -v ip >/dev/null || return 1
    ip -details link show vcan0 2>/dev/null | grep -qw vcan && return 0
    [ "$(id -u)" -eq 0 ] || return 1
    command -v modprobe >/dev/null && modprobe vcan 2>/dev/null
    ip link add dev vcantest type vcan 2>/dev/null || return 1
    ip link del dev vcantest
}
if vcan_native; then
    echo "== vcan tests on this kernel's vcan0"
    ip link show vcan0 2>/dev/null | grep -q '[<,]UP[,>]' || scripts/vcan-up.sh vcan0
    cargo test --workspace --features canjoint-system-tests/vcan_tests,canjoint-gateway/vcan_tests
else
    echo "== vcan end-to-end test in a VM (this kernel has no usable vcan)"
    scripts/vm-vcan-test.sh
fi
