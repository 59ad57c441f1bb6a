#!/usr/bin/env bash
# End-to-end test of the gateway and sim-node over real SocketCAN (vcan0), in a small VM,
# for kernels without SocketCAN in the host. See --help.
set -euo pipefail

usage() {
    cat <<'EOF'
Usage: scripts/vm-vcan-test.sh [--timeout S] [--profiles "odrive odrive-v3 mit damiao"] [--no-build]

Runs gateway and sim-node over real SocketCAN in a VM, with can-utils, for each profile:
  1. host: builds the binaries (the dev profile, optimised; the same build the system
     tests use, so nothing is built twice); installs qemu-system-x86, busybox-static, can-utils
     and cpio with apt-get when they are missing; downloads the Debian kernel package behind
     linux-image-amd64 into target/vm-cache (kept between runs) and unpacks it;
  2. host: assembles a busybox initramfs (the binaries, the libraries ldd names, candump,
     cansend, bash, scripts/vcan-up.sh, the CAN modules) and boots it under qemu TCG, with
     no network device, within a timeout;
  3. VM: brings up vcan0; runs the gateway's SocketCAN unit tests and the system tests'
     vcan scenarios of the bring-up commands (firmware detection, enumerate, clear, reboot,
     calibrate, param and config backup/restore, Damiao) against those binaries; then
     per profile starts `sim-node --bus vcan0`, runs `gateway --bus vcan0 step` and
     `sine` at a reduced loop rate while `candump -L vcan0` records, sends one frame with
     cansend, and prints everything on the serial console;
  4. host: compares the metrics with an in-process run at the same rate, decodes the candump
     logs with `gateway decode` and checks start-up, streaming, safe stop and the answer to
     cansend (scripts/vm/check_results.py).
Any missing step fails the run (non-zero exit); nothing is skipped.

Options:
  --timeout S      host timeout of the VM run, s (default 900)
  --profiles LIST  protocol profiles to test (default "odrive odrive-v3 mit damiao")
  --no-build       use target/debug/{gateway,sim-node} as they are
  -h, --help       this text

Outputs in target/vm: serial.log (the whole console), results/ (files from the VM),
reference/ (the in-process runs), and the checks' table on stdout.
EOF
}

die() {
    echo "vm-vcan-test: FAIL: $*" >&2
    exit 1
}

cd "$(dirname "$0")/.."
root=$PWD
cache=$root/target/vm-cache
bindir=$root/target/debug
work=$root/target/vm
timeout_s=900
profiles="odrive odrive-v3 mit damiao"
build=1
while [ $# -gt 0 ]; do
    case $1 in
    -h | --help)
        usage
        exit 0
        ;;
    --timeout)
        [ $# -ge 2 ] || die "--timeout needs a number of seconds"
        timeout_s=$2
        shift 2
        ;;
    --profiles)
        [ $# -ge 2 ] || die "--profiles needs a list, e.g. \"odrive mit\""
        profiles=$2
        shift 2
        ;;
    --no-build)
        build=0
        shift
        ;;
    *) die "unknown argument '$1' (see --help)" ;;
    esac
done
case $timeout_s in '' | *[!0-9]*) die "--timeout '$timeout_s' is not a whole number of seconds" ;; esac
[ -n "${profiles// /}" ] || die "--profiles is empty"
for profile in $profiles; do
    case $profile in odrive | odrive-v3 | mit | damiao) ;; *) die "unknown profile '$profile' (odrive, odrive-v3, mit, damiao)" ;; esac
done

# The test plan, shared by the VM run and the in-process reference.
node=1
rate_hz=250
step_args="--velocity 0.1 --duration 1"
# The system tests run in the VM (tests/tests/vcan.rs, by name): the bring-up commands and a
# Damiao motor's error state, a bus-off, each against a sim-node on vcan0.
system_tests="clear_names reboot_waits enumerate_finds detection_picks calibrate_reports a_damiao_error backup_change restore_with_save other_firmware a_bus_off"
sine_args="--amplitude 0.1 --frequency 1 --duration 2"
# Cyclic feedback every 4 ms = one message per 250 Hz cycle. Temperature and bus voltage are
# off so that the answer to cansend's Get_Bus_Voltage_Current request is unambiguous.
feedback_period_s=0.004
cyclic="heartbeat_s = 0.1
encoder_s = $feedback_period_s
iq_s = $feedback_period_s
torques_s = $feedback_period_s
temperature_s = 0.0
bus_voltage_s = 0.0"
# The frame cansend sends per profile: ODrive Get_Bus_Voltage_Current RTR for node 1
# (id 1<<5 | 0x17), MIT enter-motor-mode (Damiao: enable) for motor 1.
cansend_frame() {
    case $1 in
    mit | damiao) echo "001#FFFFFFFFFFFFFFFC" ;;
    *) echo "037#R" ;;
    esac
}
modules="can can-raw can-dev vcan"

step() { echo "== vm-vcan-test: $*"; }

# --- host tools ------------------------------------------------------------------------
apt_updated=0
apt_install() {
    if [ "$apt_updated" = 0 ]; then
        step "apt-get update"
        apt-get update -qq || die "apt-get update failed"
        apt_updated=1
    fi
    step "apt-get install $*"
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "$@" >/dev/null ||
        die "apt-get install $* failed"
}

ensure_tools() {
    command -v apt-get >/dev/null || die "needs apt-get (a Debian machine) to install its tools"
    local missing=()
    command -v qemu-system-x86_64 >/dev/null || missing+=(qemu-system-x86)
    command -v busybox >/dev/null || missing+=(busybox-static)
    command -v candump >/dev/null && command -v cansend >/dev/null || missing+=(can-utils)
    command -v cpio >/dev/null || missing+=(cpio)
    if [ ${#missing[@]} -gt 0 ]; then
        [ "$(id -u)" -eq 0 ] || die "missing ${missing[*]}: run as root, or apt-get install them"
        apt_install "${missing[@]}"
    fi
    local tool
    for tool in qemu-system-x86_64 busybox candump cansend cpio dpkg-deb apt-cache python3 timeout gzip; do
        command -v "$tool" >/dev/null || die "'$tool' is still missing"
    done
}

# --- gateway unit tests -----------------------------------------------------------------
# Sets unit_tests: the gateway's library test binary built with its vcan_tests feature, so
# that its SocketCAN tests (vcan0 loopback) run in the VM on a real vcan0.
build_unit_tests() {
    step "cargo test -p canjoint-gateway --features vcan_tests --lib --no-run"
    unit_tests=$(cargo test -p canjoint-gateway --features vcan_tests --lib --no-run --message-format=json |
        python3 -c 'import json, sys
for line in sys.stdin:
    m = json.loads(line)
    if m.get("reason") == "compiler-artifact" and m.get("executable") and m["target"]["kind"] == ["lib"]:
        print(m["executable"])') || die "cannot build the gateway unit tests with --features vcan_tests"
    [ -x "$unit_tests" ] || die "no gateway unit test binary came out of cargo test --no-run"
}

# Sets system_test_binary: the system tests' vcan test binary (tests/tests/vcan.rs, feature
# vcan_tests), which the VM runs for the bring-up commands against the gateway and sim-node.
build_system_tests() {
    step "cargo test -p canjoint-system-tests --features vcan_tests --test vcan --no-run"
    system_test_binary=$(cargo test -p canjoint-system-tests --features vcan_tests --test vcan --no-run --message-format=json |
        python3 -c 'import json, sys
for line in sys.stdin:
    m = json.loads(line)
    if m.get("reason") == "compiler-artifact" and m.get("executable") and m["target"]["name"] == "vcan":
        print(m["executable"])') || die "cannot build the vcan system tests"
    [ -x "$system_test_binary" ] || die "no vcan system test binary came out of cargo test --no-run"
}

# --- kernel ----------------------------------------------------------------------------
# Sets kernel_dir: vmlinuz and modules/*.ko of the Debian kernel behind linux-image-amd64.
fetch_kernel() {
    local package
    package=$(apt-cache depends linux-image-amd64 2>/dev/null | awk '/Depends: linux-image-/ { print $2; exit }')
    if [ -z "$package" ]; then
        [ "$apt_updated" = 1 ] || { apt-get update -qq || die "apt-get update failed"; apt_updated=1; }
        package=$(apt-cache depends linux-image-amd64 2>/dev/null | awk '/Depends: linux-image-/ { print $2; exit }')
    fi
    [ -n "$package" ] || die "apt-cache finds no kernel package behind linux-image-amd64"
    kernel_dir=$cache/$package
    if [ -f "$kernel_dir/vmlinuz" ]; then
        step "kernel $package (cached in ${kernel_dir#"$root"/})"
        return
    fi
    mkdir -p "$cache"
    local deb
    deb=$(find "$cache" -maxdepth 1 -name "${package}_*.deb" | head -n 1)
    if [ -z "$deb" ]; then
        # A newer kernel ABI replaces the cached one.
        find "$cache" -maxdepth 1 -name 'linux-image-*' ! -name "${package}_*" -exec rm -rf {} +
        step "apt-get download $package"
        (cd "$cache" && apt-get download "$package" 2>&1 | grep -v 'unsandboxed as root') ||
            die "apt-get download $package failed"
        deb=$(find "$cache" -maxdepth 1 -name "${package}_*.deb" | head -n 1)
        [ -n "$deb" ] || die "apt-get download $package left no .deb in $cache"
    fi
    step "unpack ${deb##*/}"
    local unpacked
    unpacked=$(mktemp -d "$cache/unpack.XXXXXX")
    dpkg-deb -x "$deb" "$unpacked" || die "dpkg-deb -x $deb failed"
    rm -rf "$kernel_dir.partial"
    mkdir -p "$kernel_dir.partial/modules"
    local vmlinuz
    vmlinuz=$(find "$unpacked/boot" -name 'vmlinuz-*' | head -n 1)
    [ -n "$vmlinuz" ] || die "no boot/vmlinuz-* in $deb"
    cp "$vmlinuz" "$kernel_dir.partial/vmlinuz"
    local module file
    for module in $modules; do
        file=$(find "$unpacked" -path '*/kernel/*' \( -name "$module.ko" -o -name "$module.ko.xz" -o -name "$module.ko.zst" \) | head -n 1)
        [ -n "$file" ] || die "module $module not found in $deb"
        case $file in
        *.xz) xz -dc "$file" >"$kernel_dir.partial/modules/$module.ko" ;;
        *.zst) zstd -qdc "$file" >"$kernel_dir.partial/modules/$module.ko" ;;
        *) cp "$file" "$kernel_dir.partial/modules/$module.ko" ;;
        esac
    done
    rm -rf "$unpacked"
    mv "$kernel_dir.partial" "$kernel_dir"
}

# Each module's depends= (from its .modinfo) must be loaded before it, in $modules order.
check_module_order() {
    local loaded=" " module depends dep
    for module in $modules; do
        depends=$(tr '\0' '\n' <"$kernel_dir/modules/$module.ko" | sed -n 's/^depends=//p' | head -n 1)
        for dep in ${depends//,/ }; do
            case $loaded in *" $dep "*) ;; *) die "module $module needs $dep, which is not loaded before it" ;; esac
        done
        loaded="$loaded$module "
    done
}

# --- initramfs -------------------------------------------------------------------------
# install_binary SRC DEST: SRC (stripped when it is one of ours) at DEST in the initramfs,
# with every shared library ldd names, at the same paths as on the host.
install_binary() {
    local src=$1 dest=$initramfs/$2
    mkdir -p "$(dirname "$dest")"
    if [ "${3:-}" = strip ] && command -v strip >/dev/null; then
        strip -o "$dest" "$src"
    else
        cp "$src" "$dest"
    fi
    chmod 755 "$dest"
    local libs lib
    if ! libs=$(ldd "$src" 2>&1); then
        case $libs in *"not a dynamic executable"*) return ;; *) die "ldd $src: $libs" ;; esac
    fi
    for lib in $(echo "$libs" | awk '$2 == "=>" && $3 ~ /^\// { print $3 } $1 ~ /^\// { print $1 }'); do
        [ -e "$initramfs$lib" ] && continue
        mkdir -p "$initramfs$(dirname "$lib")"
        cp -L "$lib" "$initramfs$lib"
    done
    if echo "$libs" | grep -q 'not found'; then
        die "ldd $src: a library is missing: $libs"
    fi
}

assemble_initramfs() {
    initramfs=$work/initramfs
    rm -rf "$initramfs"
    mkdir -p "$initramfs"/{bin,dev,proc,sys,tmp,etc/canjoint,lib/modules,scripts}
    local busybox applet
    busybox=$(command -v busybox)
    install_binary "$busybox" bin/busybox
    for applet in $("$busybox" --list); do
        [ -e "$initramfs/bin/$applet" ] || ln -s busybox "$initramfs/bin/$applet"
    done
    rm -f "$initramfs/bin/bash"
    install_binary "$(command -v bash)" bin/bash
    install_binary "$(command -v candump)" bin/candump
    install_binary "$(command -v cansend)" bin/cansend
    install_binary "$bindir/gateway" bin/gateway strip
    install_binary "$bindir/sim-node" bin/sim-node strip
    install_binary "$unit_tests" bin/gateway-unit-tests strip
    install_binary "$system_test_binary" bin/vcan-system-tests strip
    cp "$root/scripts/vcan-up.sh" "$initramfs/scripts/vcan-up.sh"
    cp "$root/scripts/vm/init.sh" "$initramfs/init"
    chmod 755 "$initramfs/init" "$initramfs/scripts/vcan-up.sh"
    local module module_files=""
    for module in $modules; do
        cp "$kernel_dir/modules/$module.ko" "$initramfs/lib/modules/"
        module_files="$module_files $module.ko"
    done
    local profile profile_list=""
    for profile in $profiles; do
        profile_list="$profile_list $profile:$(cansend_frame "$profile")"
    done
    cat >"$initramfs/etc/canjoint/test.env" <<EOF
MODULES="${module_files# }"
PROFILES="${profile_list# }"
NODE=$node
RATE_HZ=$rate_hz
STEP_ARGS="$step_args"
SINE_ARGS="$sine_args"
SYSTEM_TESTS="$system_tests"
EOF
    printf '[node.cyclic]\n%s\n' "$cyclic" >"$initramfs/etc/canjoint/sim-node.toml"
    (cd "$initramfs" && find . -print0 | cpio --null --create --format=newc --quiet | gzip -1) >"$work/initrd.gz" ||
        die "cannot pack the initramfs"
    step "initramfs $(du -h "$work/initrd.gz" | cut -f1) (${work#"$root"/}/initrd.gz)"
}

# --- VM run --------------------------------------------------------------------------
# Why `-icount shift=0,sleep=off -smp 1` rather than plain TCG with 2 CPUs (measured here):
# plain TCG's guest clock is the host's, so the guest's CPU looks 5-10x slower than real and
# its speed follows the host's load; the sim-node's 4 kHz runner alone then takes 30-55 % of
# a vCPU and a 250 Hz gateway loop missed 40-80 % of its deadlines (period jitter p99
# 15-50 ms), in runs minutes apart, idle host or not. With -icount the guest's clock counts
# executed instructions (1 ns each: a 1 GHz CPU that never stalls), and sleep=off skips idle
# time, so the guest's timing no longer depends on the host at all: the same loop missed
# 1 of 500 deadlines, jitter p99 43 us. -icount does not boot SMP guests (the second CPU
# never comes up: seen with qemu 7.2), hence one CPU. Never -enable-kvm (hangs here).
# The console, less the base64 payloads, goes to stdout as it comes.
boot_vm() {
    step "boot qemu-system-x86_64 (TCG, -icount, 1 CPU, no network), timeout ${timeout_s} s"
    local started=$SECONDS rc
    set +e
    timeout --kill-after=10 "$timeout_s" qemu-system-x86_64 -accel tcg \
        -icount shift=0,sleep=off -smp 1 -m 512 \
        -nographic -serial stdio -monitor none -nic none -no-reboot \
        -kernel "$kernel_dir/vmlinuz" -initrd "$work/initrd.gz" \
        -append "console=ttyS0 panic=-1 quiet" </dev/null |
        tr -d '\r' | tee "$work/serial.log" | sed -u 's/\x1b\[[0-9;?]*[A-Za-z]//g; s/\x1bc//g' |
        awk '/^@@CANJOINT BEGIN/ { hide = 1; next } /^@@CANJOINT END/ { hide = 0; next } !hide { print "   vm| " $0; fflush() }'
    rc=${PIPESTATUS[0]}
    set -e
    vm_seconds=$((SECONDS - started))
    case $rc in
    0) ;;
    124 | 137) die "the VM did not finish within ${timeout_s} s (serial log: ${work#"$root"/}/serial.log)" ;;
    *) die "qemu exited with $rc (serial log: ${work#"$root"/}/serial.log)" ;;
    esac
    step "VM run took ${vm_seconds} s"
    grep -qx '@@CANJOINT DONE' "$work/serial.log" ||
        die "the VM's init did not reach its end (no @@CANJOINT DONE; see ${work#"$root"/}/serial.log)"
}

# Writes the files between BEGIN/END markers into results/ and the STATUS lines to status.txt.
extract_results() {
    local results=$work/results
    rm -rf "$results"
    mkdir -p "$results"
    awk -v dir="$results" '
        /^@@CANJOINT BEGIN / { file = dir "/" $3; printf "" > file; next }
        /^@@CANJOINT END /   { close(file); file = ""; next }
        /^@@CANJOINT STATUS / { print $3, $4 > (dir "/status.txt"); next }
        file != "" { print > (file ".b64") }
    ' "$work/serial.log"
    local encoded
    for encoded in "$results"/*.b64; do
        [ -e "$encoded" ] || break
        base64 -d "$encoded" >"${encoded%.b64}" || die "corrupt base64 block ${encoded##*/} in the serial log"
        rm "$encoded"
    done
    [ -s "$results/status.txt" ] || die "no STATUS lines in the serial log"
}

# --- host checks -----------------------------------------------------------------------
reference_runs() {
    local reference=$work/reference profile experiment args
    rm -rf "$reference"
    mkdir -p "$reference"
    printf '[sim.node.cyclic]\n%s\n' "$cyclic" >"$reference/gateway.toml"
    for profile in $profiles; do
        for experiment in step sine; do
            if [ "$experiment" = step ]; then args=$step_args; else args=$sine_args; fi
            # shellcheck disable=SC2086 # the argument list is meant to split
            "$bindir/gateway" --bus sim --protocol "$profile" --node "$node" \
                --config "$reference/gateway.toml" "$experiment" $args --rate "$rate_hz" \
                --json --quiet >"$reference/$profile-$experiment.json" ||
                die "in-process reference run $profile $experiment failed"
        done
    done
}

decode_logs() {
    local results=$work/results profile log
    for profile in $profiles; do
        for log in step sine cansend; do
            [ -f "$results/$profile-$log.log" ] || die "no candump log $profile-$log.log came back from the VM"
            "$bindir/gateway" --protocol "$profile" --node "$node" \
                decode "$results/$profile-$log.log" >"$results/$profile-$log.decoded.jsonl" ||
                die "gateway decode $profile-$log.log failed"
        done
    done
}

main() {
    local started=$SECONDS
    mkdir -p "$root/target"
    exec 9>"$root/target/vm.lock"
    if ! flock -n 9; then
        step "waiting for another vm-vcan-test.sh (lock target/vm.lock)"
        flock 9
    fi
    ensure_tools
    if [ "$build" = 1 ]; then
        # Per package, as scripts/test.sh and the system tests build them (one feature set,
        # so neither build undoes the other). The dev profile optimises the workspace
        # (Cargo.toml): a second, release build of every dependency would take longer than
        # the whole VM run.
        step "cargo build -p canjoint-gateway-cli --bin gateway; cargo build -p canjoint-sim --bin sim-node"
        cargo build -p canjoint-gateway-cli --bin gateway || die "gateway build failed"
        cargo build -p canjoint-sim --bin sim-node || die "sim-node build failed"
    fi
    local binary
    for binary in gateway sim-node; do
        [ -x "$bindir/$binary" ] || die "${bindir#"$root"/}/$binary is missing (run without --no-build)"
    done
    build_unit_tests
    build_system_tests
    mkdir -p "$work"
    fetch_kernel
    check_module_order
    assemble_initramfs
    boot_vm
    extract_results
    reference_runs
    decode_logs
    step "checks"
    # shellcheck disable=SC2086 # the lists are meant to split
    python3 "$root/scripts/vm/check_results.py" --results "$work/results" \
        --reference "$work/reference" --profiles $profiles --modules $modules \
        --system-tests $system_tests \
        --node "$node" --rate-hz "$rate_hz" --feedback-period-s "$feedback_period_s" \
        --summary "$work/summary.json" ||
        die "the vcan end-to-end checks failed (details above; files in ${work#"$root"/})"
    echo "vm-vcan-test: PASS (${profiles// /, } over vcan0 with can-utils; VM ${vm_seconds} s, total $((SECONDS - started)) s)"
}

main
