# Shared by the benchmarks in scripts/bench (sourced, not run): building and snapshotting the
# binaries, the Python venv, starting sim-node on a free loopback port, CPU hogs, and cleaning
# up every process these scripts started (by PID, from a trap).
# shellcheck shell=bash disable=SC2034 # the bench_ globals are read by the scripts that source this

bench_root=$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)
bench_dir=$bench_root/scripts/bench
bench_venv=${BENCH_VENV:-$bench_root/target/bench-venv}
bench_pids=()      # every background process we started, killed by bench_cleanup
bench_hog_pids=()  # the CPU hogs now running

bench_die() {
    echo "$(basename "$0"): $*" >&2
    exit 1
}

bench_log() { echo "[$(date +%H:%M:%S)] $*" >&2; }

# Kills the processes we started, newest first, by PID only; waits for them.
bench_cleanup() {
    local i pid
    for ((i = ${#bench_pids[@]} - 1; i >= 0; i--)); do
        pid=${bench_pids[i]}
        kill "$pid" 2>/dev/null || true
    done
    for pid in "${bench_pids[@]}"; do
        wait "$pid" 2>/dev/null || true
    done
    bench_pids=()
    bench_hog_pids=()
    [ -z "${bench_tmp:-}" ] || rm -rf "$bench_tmp"
}

# Installs the trap; call once, early.
bench_trap() {
    set -E # the ERR trap in functions and substitutions too
    trap 'echo "$(basename "$0"): line $LINENO: \"$BASH_COMMAND\" failed" >&2' ERR
    trap bench_cleanup EXIT
    trap 'exit 130' INT TERM
}

# bench_forget PID: the process ended (we waited for it); drop it from the cleanup list.
bench_forget() {
    local keep=() pid
    for pid in "${bench_pids[@]}"; do [ "$pid" = "$1" ] || keep+=("$pid"); done
    bench_pids=("${keep[@]}")
}

# Sets bench_gateway and bench_sim (with the argument `floor`, bench_floor too: the wire_floor
# example): builds them (unless GATEWAY and SIM_NODE, and FLOOR, are set, or BENCH_NO_BUILD=1)
# into CARGO_TARGET_DIR (default target/) and copies them into a private folder, so that
# another engineer's build replacing target/release mid-benchmark cannot mix two versions in
# one comparison.
bench_binaries() {
    bench_tmp=$(mktemp -d "${TMPDIR:-/tmp}/canjoint-bench.XXXXXX")
    local gw=${GATEWAY:-} sim=${SIM_NODE:-} floor=${FLOOR:-} want_floor=${1:-}
    local release=${CARGO_TARGET_DIR:-$bench_root/target}/release
    if [ -z "$gw" ] || [ -z "$sim" ] || { [ -n "$want_floor" ] && [ -z "$floor" ]; }; then
        if [ "${BENCH_NO_BUILD:-0}" != 1 ]; then
            # Two builds: one with the example would unify the gateway's dev-dependencies'
            # features into the binaries' dependencies and rebuild most of them.
            local builds=("-p canjoint-gateway-cli -p canjoint-sim") what
            [ -z "$want_floor" ] || builds+=("-p canjoint-gateway --example wire_floor")
            for what in "${builds[@]}"; do
                bench_log "cargo build --release $what"
                # shellcheck disable=SC2086 # $what is the list of cargo arguments
                (cd "$bench_root" && cargo build --release --quiet $what) ||
                    bench_die "the release build failed (or set GATEWAY=, SIM_NODE= and FLOOR= to built binaries)"
            done
        fi
        gw=${gw:-$release/gateway}
        sim=${sim:-$release/sim-node}
        floor=${floor:-$release/examples/wire_floor}
    fi
    [ -x "$gw" ] || bench_die "no gateway binary at $gw"
    [ -x "$sim" ] || bench_die "no sim-node binary at $sim"
    cp "$gw" "$bench_tmp/gateway" || bench_die "cannot copy $gw"
    cp "$sim" "$bench_tmp/sim-node" || bench_die "cannot copy $sim"
    bench_gateway=$bench_tmp/gateway
    bench_sim=$bench_tmp/sim-node
    if [ -n "$want_floor" ]; then
        [ -x "$floor" ] || bench_die "no wire_floor example at $floor"
        cp "$floor" "$bench_tmp/wire_floor" || bench_die "cannot copy $floor"
        bench_floor=$bench_tmp/wire_floor
    fi
    if [ -n "${GATEWAY:-}" ]; then
        bench_binaries_info="$("$bench_gateway" --version 2>/dev/null) from GATEWAY=$GATEWAY, SIM_NODE=$sim"
    else
        bench_binaries_info=$(printf '%s built from git %s%s' "$("$bench_gateway" --version 2>/dev/null)" \
            "$(git -C "$bench_root" rev-parse --short HEAD 2>/dev/null)" \
            "$(git -C "$bench_root" diff --quiet 2>/dev/null || echo ' + uncommitted changes')")
    fi
}

# Sets bench_python to the venv's python, creating the venv (python-can, dpkt) if needed.
bench_python_env() {
    if [ ! -x "$bench_venv/bin/python" ] ||
        ! "$bench_venv/bin/python" -c 'import can, dpkt' 2>/dev/null; then
        bench_log "creating the Python venv $bench_venv (python-can, dpkt)"
        python3 -m venv "$bench_venv" || bench_die "python3 -m venv failed (Debian: apt-get install python3-venv)"
        "$bench_venv/bin/pip" install --quiet 'python-can==4.6.1' 'dpkt==1.9.8' ||
            bench_die "pip install python-can dpkt failed"
    fi
    bench_python=$bench_venv/bin/python
}

# Exits with install advice when tcpdump is missing.
bench_need_tcpdump() {
    command -v tcpdump >/dev/null ||
        bench_die "tcpdump is not installed; install it with: apt-get update && apt-get install -y tcpdump"
    [ "$(id -u)" -eq 0 ] || bench_die "tcpdump on lo needs root (or CAP_NET_RAW): run as root"
}

# bench_start_sim LOG [sim-node options…]: starts sim-node on 127.0.0.1, port picked by
# sim-node itself (port 0) unless BENCH_PORT is set; sets bench_sim_pid and bench_port.
bench_start_sim() {
    local log=$1
    shift
    "$bench_sim" --listen "127.0.0.1:${BENCH_PORT:-0}" "$@" >"$log.stdout" 2>"$log" &
    bench_sim_pid=$!
    bench_pids+=("$bench_sim_pid")
    # Its first stdout line is `listening ADDR:PORT`.
    local line="" i
    for ((i = 0; i < 100; i++)); do
        line=$(head -n1 "$log.stdout" 2>/dev/null || true) # not there yet: a race with the fork
        [ -z "$line" ] || break
        kill -0 "$bench_sim_pid" 2>/dev/null || bench_die "sim-node exited at start: $(cat "$log")"
        sleep 0.1
    done
    bench_port=${line##*:}
    [[ $bench_port =~ ^[0-9]+$ ]] || bench_die "sim-node said '$line', not 'listening ADDR:PORT' (see $log)"
    bench_log "sim-node $* listening on 127.0.0.1:$bench_port (pid $bench_sim_pid)"
}

bench_stop_sim() {
    kill "$bench_sim_pid" 2>/dev/null || true
    wait "$bench_sim_pid" 2>/dev/null || true
    bench_forget "$bench_sim_pid"
}

# bench_hogs N: starts N busy loops (stress-ng --cpu N if installed, else N × `yes >/dev/null`).
bench_hogs() {
    local n=$1 i
    [ "$n" -gt 0 ] || return 0
    if command -v stress-ng >/dev/null; then
        stress-ng --cpu "$n" --quiet &
        bench_hog_pids+=("$!")
        bench_pids+=("$!")
        bench_hog_kind="stress-ng --cpu $n"
    else
        for ((i = 0; i < n; i++)); do
            yes >/dev/null &
            bench_hog_pids+=("$!")
            bench_pids+=("$!")
        done
        bench_hog_kind="$n x yes >/dev/null"
    fi
    sleep 0.5 # let them get going
}

bench_stop_hogs() {
    local pid
    for pid in "${bench_hog_pids[@]}"; do
        kill "$pid" 2>/dev/null || true
        wait "$pid" 2>/dev/null || true
        bench_forget "$pid"
    done
    bench_hog_pids=()
}

# The 1-minute load average (what `uptime` says), and the whole uptime line on stderr.
bench_load() {
    uptime >&2
    cut -d' ' -f1 /proc/loadavg
}
