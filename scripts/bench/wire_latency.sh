#!/usr/bin/env bash
# Wire benchmark: the feedback->command reaction time of the gateway, of a plain python-can
# loop (peer_loop.py) and of a bare receive->send echo (the wire_floor example), measured on the
# wire with tcpdump on lo against one sim-node process, idle and beside a CPU hog; the ratios of
# their p99s (python / gateway against the team's targets, gateway / floor).
set -euo pipefail
# shellcheck source=scripts/bench/lib.sh
. "$(dirname "$0")/lib.sh"

usage() {
    cat <<'EOF'
Usage: scripts/bench/wire_latency.sh [options] [-- further gateway sine options]

For each scheduling class, one sim-node process (fw 0.6 ODrive, node 0) serves, one after the
other: the gateway (`gateway sine`), scripts/bench/peer_loop.py (python-can) and the floor
(gateway/examples/wire_floor.rs: the gateway's socketcand adapter answering each cycle at once
with a constant torque, no control law), idle and with CPU hogs beside them. Each run is captured with `tcpdump -i lo` on the sim-node's port only;
wire_latency.py reassembles the TCP streams and times each cycle from the packet carrying the
cycle's last feedback frame (encoder 0x009 or Iq 0x014, whichever came later) to the packet
carrying the next Set_Input_Torque (0x00E). Every cycle counts: one the loop did not answer
before the next cycle's feedback counts at the time to the next command, and the count of
those is printed as "unanswered N of M". Prints p50/p99/max per run, the ratios
python p99 / gateway p99 against the targets (>= 4 idle, >= 2 with hogs) and
gateway p99 / floor p99; exits 1 if a target is missed or a run gave no data. Writes
OUT/wire_latency.json (and the pcaps).

Scheduling classes (--sched):
  rt      gateway --rt on (control thread SCHED_FIFO 80 + mlockall), python and floor under
          `chrt -f 80`,
          sim-node --rt (SCHED_FIFO 50)
  normal  all four SCHED_OTHER (gateway --rt off: its default, auto, is SCHED_FIFO as root)
  both    rt, then normal (default)

Options:
  --duration S     seconds per run (default 20)
  --sched MODE     rt, normal or both (default both)
  --hogs N         CPU hogs in the loaded runs (default 1)
  --loops LIST     which loops, comma separated: gateway,python,floor (default all three)
  --amplitude RAD  sine amplitude for the gateway and python loops (default 0.5)
  --frequency HZ   sine frequency (default 1)
  --out DIR        output folder (default target/bench/wire-YYYYmmdd-HHMMSS)
  -h, --help       this text
Needs tcpdump (apt-get install tcpdump) and root; creates target/bench-venv (python-can, dpkt).
Environment: GATEWAY=, SIM_NODE=, BENCH_NO_BUILD=1, BENCH_PORT= as for load.sh; FLOOR= a
built wire_floor example (else built with the others).
EOF
}

duration=20 sched=both hogs=1 loops=gateway,python,floor amplitude=0.5 frequency=1 out="" extra=()
while [ $# -gt 0 ]; do
    case $1 in
    -h | --help) usage; exit 0 ;;
    --duration | --sched | --hogs | --loops | --amplitude | --frequency | --out)
        [ $# -ge 2 ] || bench_die "$1 needs a value (see --help)"
        case $1 in
        --duration) duration=$2 ;; --sched) sched=$2 ;; --hogs) hogs=$2 ;; --loops) loops=$2 ;;
        --amplitude) amplitude=$2 ;; --frequency) frequency=$2 ;; --out) out=$2 ;;
        esac
        shift 2 ;;
    --) extra=("${@:2}"); break ;;
    *) bench_die "unknown argument '$1' (see --help)" ;;
    esac
done
case $sched in rt) scheds=(rt) ;; normal) scheds=(normal) ;; both) scheds=(rt normal) ;;
*) bench_die "--sched is rt, normal or both, not '$sched'" ;; esac
IFS=, read -r -a loop_list <<<"$loops"
for l in "${loop_list[@]}"; do
    case $l in gateway | python | floor) ;; *) bench_die "--loops takes gateway, python and/or floor, not '$l'" ;; esac
done

bench_need_tcpdump
python3 "$bench_dir/wire_latency.py" --self-test >/dev/null || bench_die "wire_latency.py --self-test failed"
bench_trap
floor=()
[[ ,$loops, != *,floor,* ]] || floor=(floor)
bench_binaries "${floor[@]}"
bench_python_env
out=${out:-$bench_root/target/bench/wire-$(date +%Y%m%d-%H%M%S)}
mkdir -p "$out"
manifest=$out/runs.jsonl
: >"$manifest"

# capture_start PCAP: tcpdump on lo, the sim-node's port only; waits until it listens.
capture_start() {
    tcpdump -i lo -n -U --immediate-mode -B 16384 --time-stamp-precision=nano \
        -w "$1" "tcp port $bench_port" 2>"$1.log" &
    tcpdump_pid=$!
    bench_pids+=("$tcpdump_pid")
    local i
    for ((i = 0; i < 50; i++)); do
        grep -q "listening on" "$1.log" 2>/dev/null && return 0
        sleep 0.1
    done
    bench_die "tcpdump did not start: $(cat "$1.log")"
}

capture_stop() {
    sleep 0.2 # the stop frames
    kill -INT "$tcpdump_pid" 2>/dev/null || true
    wait "$tcpdump_pid" 2>/dev/null || true
    bench_forget "$tcpdump_pid"
}

for s in "${scheds[@]}"; do
    # The gateway's default is --rt auto (SCHED_FIFO where permitted, so always as root): the
    # normal class says off.
    rt=() chrt=() gateway_rt=(--rt off)
    if [ "$s" = rt ]; then rt=(--rt); chrt=(chrt -f 80); gateway_rt=(--rt on); fi
    # One sim-node for every run of this class.
    bench_start_sim "$out/$s.sim.log" "${rt[@]}"
    for load in idle hog; do
        hog_kind=none
        if [ "$load" = hog ]; then bench_hogs "$hogs"; hog_kind=$bench_hog_kind; fi
        for loop in "${loop_list[@]}"; do
            name=$s-$load-$loop
            load1=$(bench_load)
            bench_log "run $name (${duration}s, hogs: $hog_kind, load before: $load1)"
            capture_start "$out/$name.pcap"
            rc=0
            loop_sched=${chrt[*]:-SCHED_OTHER}
            if [ "$loop" = gateway ]; then
                loop_sched="gateway ${gateway_rt[*]}"
                "$bench_gateway" --bus "socketcand://127.0.0.1:$bench_port/vcan0" sine \
                    --amplitude "$amplitude" --frequency "$frequency" --duration "$duration" \
                    --json --quiet "${gateway_rt[@]}" "${extra[@]}" >"$out/$name.loop.json" 2>"$out/$name.stderr" || rc=$?
            elif [ "$loop" = floor ]; then
                "${chrt[@]}" "$bench_floor" "$bench_port" "$duration" \
                    >"$out/$name.loop.json" 2>"$out/$name.stderr" || rc=$?
            else
                "${chrt[@]}" "$bench_python" "$bench_dir/peer_loop.py" --port "$bench_port" \
                    --duration "$duration" --amplitude "$amplitude" --frequency "$frequency" \
                    --json "$out/$name.loop.json" >/dev/null 2>"$out/$name.stderr" || rc=$?
            fi
            capture_stop
            [ "$rc" -eq 0 ] || bench_log "$loop exited with $rc: $(tail -n1 "$out/$name.stderr")"
            "$bench_python" "$bench_dir/wire_latency.py" --port "$bench_port" --label "$name" \
                --json "$out/$name.wire.json" "$out/$name.pcap" >/dev/null || true
            printf '{"name":"%s","sched":"%s","load":"%s","loop":"%s","hogs":"%s","rc":%d,"load1_before":%s,"loop_sched":"%s"}\n' \
                "$name" "$s" "$load" "$loop" "$hog_kind" "$rc" "$load1" "$loop_sched" >>"$manifest"
        done
        bench_stop_hogs
    done
    bench_stop_sim
done

"$bench_python" "$bench_dir/wire_report.py" --dir "$out" \
    --info "$bench_binaries_info; ${duration}s per run, sine ${amplitude} rad ${frequency} Hz; $(nproc) CPUs" || exit $? # the report's verdict is the exit status
