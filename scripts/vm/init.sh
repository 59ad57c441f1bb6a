#!/bin/sh
# PID 1 of the vcan test VM (busybox ash). scripts/vm-vcan-test.sh copies this file into the
# initramfs as /init, next to /etc/canjoint/test.env (what to run) and the sim-node TOML.
#
# For each profile (ODrive fw 0.6 and 0.5, MIT, Damiao) it brings up vcan0 with scripts/vcan-up.sh, starts `sim-node --bus vcan0`,
# runs the gateway's step and sine over real SocketCAN while can-utils' candump records the
# bus, then sends one frame with can-utils' cansend and records the answer. Before the
# profiles, the system tests' vcan scenarios of the bring-up commands run (SYSTEM_TESTS).
#
# Everything goes back to the host on the serial console, one marker per line:
#   @@CANJOINT STATUS <name> <exit code>       after every command the host checks
#   @@CANJOINT BEGIN <file> … base64 … @@CANJOINT END <file>     every result file
#   @@CANJOINT DONE                            the last line: the run was complete
# The host decides pass or fail; this script never skips a step on an earlier failure.

export PATH=/bin
mount -t proc proc /proc
mount -t sysfs sysfs /sys
mount -t devtmpfs devtmpfs /dev
mount -t tmpfs tmpfs /tmp
exec </dev/console >/dev/console 2>&1
echo 1 >/proc/sys/kernel/printk

# shellcheck source=/dev/null # written by scripts/vm-vcan-test.sh
. /etc/canjoint/test.env

say() { echo "@@CANJOINT $*"; }

# run NAME COMMAND…: runs it, reports its exit code.
run() {
    name=$1
    shift
    "$@"
    rc=$?
    say STATUS "$name" "$rc"
    return "$rc"
}

# send FILE: the file, base64, between markers (named by its basename).
send() {
    say BEGIN "${1##*/}"
    base64 "$1"
    say END "${1##*/}"
}

# record LOG COMMAND…: runs COMMAND while candump -L records vcan0 into LOG.
record() {
    log=$1
    shift
    candump -L vcan0 >"$log" &
    dump=$!
    sleep 0.3
    "$@"
    rc=$?
    sleep 0.3
    kill "$dump"
    wait "$dump"
    return "$rc"
}

# gateway_run: the gateway experiment of the current profile, output to files.
gateway_run() {
    # shellcheck disable=SC2086 # the argument list is meant to split
    gateway --bus vcan0 --protocol "$profile" --node "$NODE" "$experiment" $args \
        --rate "$RATE_HZ" --json >"$out-$experiment.json" 2>"$out-$experiment.stderr.txt"
}

echo "== vm: kernel $(uname -r), $(nproc) CPUs, clocksource $(cat /sys/devices/system/clocksource/clocksource0/current_clocksource)"
for module in $MODULES; do
    run "insmod.${module%.ko}" insmod "/lib/modules/$module"
done

# The gateway's SocketCAN unit tests (built with its vcan_tests feature) on a real vcan0.
unit_tests() {
    gateway-unit-tests bus::socketcan >/tmp/unit-socketcan.txt 2>&1
}
echo "== vm: gateway SocketCAN unit tests (feature vcan_tests) on vcan0"
run vcan-up bash /scripts/vcan-up.sh vcan0
run unit-socketcan unit_tests
cat /tmp/unit-socketcan.txt
send /tmp/unit-socketcan.txt

# The bring-up commands (detection, enumerate, clear, reboot, calibrate, parameters by name,
# Damiao) through the system tests' vcan scenarios, against the gateway and sim-node.
system_tests() {
    # shellcheck disable=SC2086 # the test name filters are meant to split
    CANJOINT_BIN_DIR=/bin vcan-system-tests --test-threads=1 $SYSTEM_TESTS >/tmp/system-tests.txt 2>&1
}
echo "== vm: system tests over vcan0: $SYSTEM_TESTS"
run system-tests system_tests
cat /tmp/system-tests.txt
send /tmp/system-tests.txt

for item in $PROFILES; do
    profile=${item%%:*}
    frame=${item#*:}
    out=/tmp/$profile
    echo "== vm: profile $profile"
    ip link del vcan0 2>/dev/null
    run "$profile.vcan-up" bash /scripts/vcan-up.sh vcan0
    ip -d link show vcan0 >"$out.link.txt" 2>&1
    send "$out.link.txt"

    sim-node --bus vcan0 --protocol "$profile" --node "$NODE" \
        --config /etc/canjoint/sim-node.toml >"$out.sim-node.txt" 2>&1 &
    sim=$!
    sleep 0.5
    kill -0 "$sim"
    say STATUS "$profile.sim-node-started" "$?"

    for experiment in step sine; do
        if [ "$experiment" = step ]; then args=$STEP_ARGS; else args=$SINE_ARGS; fi
        echo "== vm: gateway --bus vcan0 --protocol $profile --node $NODE $experiment $args --rate $RATE_HZ --json"
        record "$out-$experiment.log" run "$profile.$experiment" gateway_run
        send "$out-$experiment.json"
        send "$out-$experiment.stderr.txt"
        send "$out-$experiment.log"
    done

    echo "== vm: cansend vcan0 $frame"
    record "$out-cansend.log" run "$profile.cansend" cansend vcan0 "$frame"
    grep " ${frame%%#*}#" "$out-cansend.log"
    send "$out-cansend.log"

    kill -0 "$sim"
    say STATUS "$profile.sim-node-alive" "$?"
    kill "$sim"
    wait "$sim"
    say STATUS "$profile.sim-node-exit" "$?"
    send "$out.sim-node.txt"
done

say DONE
poweroff -f
