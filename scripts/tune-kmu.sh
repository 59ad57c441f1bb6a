#!/usr/bin/env bash
# Chooses the observer gain K_mu on any bus (`gateway tune`: the paper's rule over a ladder of
# velocity steps), then runs one confirmation step with the chosen K_mu whose CSV, SVG,
# JSON and candump outputs go into the same folder.
set -euo pipefail
# shellcheck source=common.sh
. "$(dirname "$0")/common.sh"

usage() {
    cat <<'EOF2'
Usage: tune-kmu.sh [--velocity RAD_S] [--duration S] [--ladder K1,K2,…] [common options]

Runs one velocity step of RAD_S (default 0.1) for S seconds (default 2) per K_mu of the
ladder (1/s, ascending; default the gateway's 10,20,50,100,150,200,300), picks K_mu by the
paper's rule, then repeats the step once with the chosen K_mu. Writes into the output folder:
  tune.json (the ladder: rise time, estimate noise, admissible, and chosen_k_mu_per_s),
  step-kmu.json, step-kmu.csv, step-kmu.svg, step-kmu.candump.log (the confirmation step)

Examples:
  scripts/tune-kmu.sh
  scripts/tune-kmu.sh --bus vcan0 --node 1 --ladder 20,50,100,200 --rate 250 --out out/tune
EOF2
    cj_common_help
}

motion=()
while [ $# -gt 0 ]; do
    [ "$1" != --k-mu ] || cj_die "--k-mu: tune-kmu.sh chooses K_mu itself; give the candidates with --ladder"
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
    --velocity | --duration | --ladder)
        [ $# -ge 2 ] || cj_die "$1 needs a value (see --help)"
        motion+=("$1" "$2")
        shift 2
        ;;
    *) cj_die "unknown argument '$1' (see --help)" ;;
    esac
done

cj_run tune json tune "${motion[@]}"
k_mu=$(sed -n 's/.*"chosen_k_mu_per_s":\([-0-9.eE+]*\).*/\1/p' "$cj_out/tune.json")
[ -n "$k_mu" ] || cj_die "no chosen_k_mu_per_s in $cj_out/tune.json: no K_mu of the ladder was admissible"
echo "tune-kmu.sh: chosen K_mu = $k_mu 1/s; confirmation step:" >&2
step_motion=()
set -- "${motion[@]}"
while [ $# -gt 0 ]; do
    [ "$1" = --ladder ] || step_motion+=("$1" "$2")
    shift 2
done
[[ " ${step_motion[*]} " == *" --velocity "* ]] || step_motion+=(--velocity 0.1)
cj_run step-kmu all step "${step_motion[@]}" --k-mu "$k_mu"
echo "tune-kmu.sh: K_mu = $k_mu 1/s (ladder in $cj_out/tune.json)"
