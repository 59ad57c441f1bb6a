#!/usr/bin/env bash
# Runs every test of the workspace: unit, golden, property, CLI, closed-loop and
# multi-process tests. This is the command README.md gives and .ci/run calls.
set -euo pipefail
cd "$(dirname "$0")/.."
echo "== cargo fmt --check"
cargo fmt --all -- --check
echo "== cargo clippy (all targets, -D warnings)"
cargo clippy --workspace --all-targets -- -D warnings
echo "== cargo test --workspace"
cargo test --workspace
# Real SocketCAN (design.md §6): natively where this kernel has vcan, else in a VM.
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
