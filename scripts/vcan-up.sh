#!/usr/bin/env bash
# Brings up a CAN interface for the gateway and sim-node: a virtual one (vcan, default vcan0),
# or a real SocketCAN adapter such as can0 at a given bitrate. Needs root.
set -euo pipefail

usage() {
    cat <<'EOF'
Usage: vcan-up.sh [NAME]                              create virtual CAN NAME (default vcan0)
       vcan-up.sh --can IFACE --bitrate BIT_S [--restart-ms MS]
                                                      bring a real adapter up at BIT_S bit/s

Virtual: loads the vcan kernel module (modprobe vcan) when needed, then
`ip link add NAME type vcan` (unless NAME exists) and `ip link set NAME up`.
Real: `ip link set IFACE down`, then `ip link set IFACE up type can bitrate BIT_S`
(plus `restart-ms MS`: automatic restart after bus-off).

Needs root (CAP_NET_ADMIN): run it with sudo. Needs `ip` (iproute2, or busybox).
A kernel without SocketCAN (CONFIG_CAN, CONFIG_CAN_VCAN) cannot do this; then use the
gateway's `--bus sim`, socketcand, or scripts/vm-vcan-test.sh (a VM with vcan).

Examples:
  sudo scripts/vcan-up.sh
  sudo scripts/vcan-up.sh --can can0 --bitrate 1000000 --restart-ms 100
EOF
}

die() {
    echo "vcan-up.sh: $*" >&2
    exit 1
}

invocation="$0 $*"
name=vcan0
can=""
bitrate=""
restart_ms=""
while [ $# -gt 0 ]; do
    case $1 in
    -h | --help)
        usage
        exit 0
        ;;
    --can)
        [ $# -ge 2 ] || die "--can needs an interface name, e.g. --can can0"
        can=$2
        shift 2
        ;;
    --bitrate)
        [ $# -ge 2 ] || die "--bitrate needs a value in bit/s, e.g. --bitrate 1000000"
        bitrate=$2
        shift 2
        ;;
    --restart-ms)
        [ $# -ge 2 ] || die "--restart-ms needs a value in ms, e.g. --restart-ms 100"
        restart_ms=$2
        shift 2
        ;;
    -*) die "unknown option '$1' (see --help)" ;;
    *)
        name=$1
        shift
        ;;
    esac
done

is_count() { case $1 in '' | *[!0-9]*) return 1 ;; *) return 0 ;; esac }

if [ -n "$can" ]; then
    [ -n "$bitrate" ] || die "--can $can needs --bitrate BIT_S, e.g. --bitrate 1000000"
    if ! is_count "$bitrate" || [ "$bitrate" -eq 0 ]; then
        die "--bitrate '$bitrate' is not a positive whole number of bit/s"
    fi
    [ -z "$restart_ms" ] || is_count "$restart_ms" ||
        die "--restart-ms '$restart_ms' is not a whole number of ms"
else
    [ -z "$bitrate$restart_ms" ] || die "--bitrate and --restart-ms are for a real adapter (--can IFACE)"
fi

[ "$(id -u)" -eq 0 ] ||
    die "needs root: configuring a network interface needs CAP_NET_ADMIN; run: sudo $invocation"
command -v ip >/dev/null || die "needs the 'ip' command (Debian: apt-get install iproute2)"

if [ -n "$can" ]; then
    ip link show "$can" >/dev/null 2>&1 ||
        die "no interface '$can': is the adapter plugged in and its driver loaded? (ip link shows the interfaces)"
    ip link set "$can" down || die "cannot take '$can' down"
    settings=(type can bitrate "$bitrate")
    [ -z "$restart_ms" ] || settings+=(restart-ms "$restart_ms")
    ip link set "$can" up "${settings[@]}" ||
        die "cannot bring '$can' up at $bitrate bit/s (is it a CAN adapter? does it support that bitrate?)"
    ip -details link show "$can" 2>/dev/null || ip link show "$can"
    echo "vcan-up.sh: $can is up at $bitrate bit/s"
    exit 0
fi

if ip link show "$name" >/dev/null 2>&1; then
    echo "vcan-up.sh: $name exists already"
else
    modprobe_error=""
    if [ ! -d /sys/module/vcan ]; then
        if command -v modprobe >/dev/null; then
            modprobe_error=$(modprobe vcan 2>&1) || true
        else
            modprobe_error="no modprobe command (Debian: apt-get install kmod)"
        fi
    fi
    ip link add "$name" type vcan 2>/dev/null ||
        die "cannot create $name: this kernel has no vcan support (CONFIG_CAN_VCAN)${modprobe_error:+; modprobe vcan said: $modprobe_error}. Use the gateway's --bus sim, socketcand, or scripts/vm-vcan-test.sh"
fi
ip link set "$name" up || die "cannot bring $name up"
ip -details link show "$name" 2>/dev/null || ip link show "$name"
echo "vcan-up.sh: $name is up"
