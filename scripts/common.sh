# Shared by step.sh, sine.sh and tune-kmu.sh (sourced, not run): the bus/drive/loop/output
# options every experiment script takes, finding the gateway binary, and running it with its
# outputs in one folder.
# shellcheck shell=bash disable=SC2034 # the cj_ globals are read by the scripts that source this

cj_root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cj_bus=sim
cj_protocol=odrive
cj_out=""
cj_global=()     # gateway options before the command (--node, --config)
cj_loop=()       # experiment options (--rate, --compensation, --k-mu, --payload, --seed, -- …)

cj_die() {
    echo "$(basename "$0"): $*" >&2
    exit 1
}

cj_common_help() {
    cat <<'EOF'
Bus and drive:
  --bus BUS           sim (default: the embedded simulated joint, no hardware), a SocketCAN
                      interface (vcan0, can0: see vcan-up.sh) or socketcand://HOST:PORT/CHANNEL
  --protocol P        odrive (ODrive, firmware detected; default), odrive-0.6, odrive-0.5 (alias odrive-v3) or mit
  --node N            node id: ODrive axis node id, MIT motor id (gateway default 0)
  --config FILE       gateway configuration file (TOML)
Loop:
  --rate HZ           control loop rate (default 1000)
  --compensation M    none, observer (default) or model
  --k-mu K            observer gain K_mu, 1/s
  --payload KG        payload of the simulated joint (--bus sim only)
  --seed S            seed of the simulated joint (--bus sim only)
  -- ARGS…            further gateway options, passed on as they are
Output:
  --out DIR           output folder (default out/NAME-YYYYmmdd-HHMMSS)
Environment:
  GATEWAY=PATH        the gateway binary to use (default: built with cargo when run from the
                      canjoint repository, else `gateway` on PATH)
EOF
}

# cj_option ARGS…: takes one common option from the front of ARGS; sets cj_used to the number
# of words it took (0: not a common option).
cj_option() {
    cj_used=0
    case $1 in
    --bus | --protocol | --node | --config | --rate | --compensation | --k-mu | --payload | --seed | --out)
        [ $# -ge 2 ] || cj_die "$1 needs a value (see --help)"
        cj_used=2
        ;;
    --)
        cj_loop+=("${@:2}")
        cj_used=$#
        return
        ;;
    *) return ;;
    esac
    case $1 in
    --bus) cj_bus=$2 ;;
    --protocol) cj_protocol=$2 ;;
    --out) cj_out=$2 ;;
    --node | --config) cj_global+=("$1" "$2") ;;
    *) cj_loop+=("$1" "$2") ;;
    esac
}

# Sets cj_gateway to the gateway binary.
cj_find_gateway() {
    if [ -n "${GATEWAY:-}" ]; then
        [ -x "$GATEWAY" ] || cj_die "GATEWAY=$GATEWAY is not an executable file"
        cj_gateway=$GATEWAY
    elif [ -f "$cj_root/Cargo.toml" ] && [ -d "$cj_root/gateway" ] && command -v cargo >/dev/null; then
        (cd "$cj_root" && cargo build --release --quiet -p canjoint-gateway-cli) ||
            cj_die "cargo build --release -p canjoint-gateway-cli failed"
        cj_gateway=$cj_root/target/release/gateway
    elif command -v gateway >/dev/null; then
        cj_gateway=$(command -v gateway)
    else
        cj_die "no gateway binary: set GATEWAY=/path/to/gateway or put gateway on PATH"
    fi
}

# cj_run NAME OUTPUTS COMMAND ARGS…: runs `gateway … COMMAND ARGS…` with the common options;
# the JSON result goes to DIR/NAME.json. OUTPUTS=all adds DIR/NAME.csv (--record), .svg
# (--plot) and .candump.log (--candump); OUTPUTS=json only the JSON.
cj_run() {
    local name=$1 outputs=$2
    shift 2
    [ -n "${cj_gateway:-}" ] || cj_find_gateway
    cj_out=${cj_out:-out/$name-$(date +%Y%m%d-%H%M%S)}
    mkdir -p "$cj_out" || cj_die "cannot create the output folder $cj_out"
    local files=("$cj_out/$name.json")
    local command=("$cj_gateway" --bus "$cj_bus" --protocol "$cj_protocol" "${cj_global[@]}" "$@" "${cj_loop[@]}")
    if [ "$outputs" = all ]; then
        command+=(--record "$cj_out/$name.csv" --plot "$cj_out/$name.svg" --candump "$cj_out/$name.candump.log")
        files+=("$cj_out/$name.csv" "$cj_out/$name.svg" "$cj_out/$name.candump.log")
    fi
    command+=(--json)
    echo "+ ${command[*]} > $cj_out/$name.json" >&2
    local rc=0
    "${command[@]}" >"$cj_out/$name.json" || rc=$?
    [ "$rc" -eq 0 ] || cj_die "the gateway exited with $rc (its reason is above); outputs so far in $cj_out"
    local file
    for file in "${files[@]}"; do
        [ -s "$file" ] || cj_die "the gateway did not write $file"
    done
    echo "wrote ${files[*]}" >&2
}
