#!/usr/bin/env bash
# Speed of granshear binaries built from different commits, on one packing, alternating:
#   benches/vs_base.sh LABEL=BINARY LABEL=BINARY ...
# e.g. base=/tmp/gs-742f740 head=target/release/granshear. Each binary shears the same
# packing (N, phi = 0.66, Hooke, skin 0.1, cosine gamma0 = 1e-2, omega = 2 pi/(2000 dt),
# CYCLES cycles, sllod on THREADS threads; INTEGRATOR=lammps for the LAMMPS-order mode)
# REPEAT times, alternating; prints the median shear_s of each, its spread, the load average
# before each run and the ratio of every median to the first. Writes benches/results/vs_base.md
# (OUT) for BENCHMARKS.md. With THREADS > 1 the core-to-core latency before and after each
# run is listed too (examples/core_latency.rs: two-thread speed follows where the host puts
# the vCPUs, BENCHMARKS.md "Why: where the host puts the two vCPUs").
set -euo pipefail
cd "$(dirname "$0")/.."
# shellcheck source=benches/common.sh
source benches/common.sh
N=${N:-16000}
CYCLES=${CYCLES:-4}
REPEAT=${REPEAT:-5}
THREADS=${THREADS:-1}
INTEGRATOR=${INTEGRATOR:-sllod}
OUT=${OUT:-benches/results/vs_base.md}
work=${WORK:-$(mktemp -d)}
mkdir -p "$work" "$(dirname "$OUT")"
omega=$(awk 'BEGIN { printf "%.17g", 2 * 3.14159265358979323846 / (2000 * 0.2) }')
first=${1%%=*}
first_bin=${1#*=}
bench_packing "$first_bin" "$N" "$work" "$omega"
bench_scene "$work/run.toml" bench "$INTEGRATOR" 1e-2 "$CYCLES" 1 "$omega"
declare -A t=() ld=() lat=()
if ((THREADS > 1)); then
    cargo build --release --quiet --example core_latency
    probe=$(pwd)/target/release/examples/core_latency
fi
for r in $(seq "$REPEAT"); do
    for spec in "$@"; do
        label=${spec%%=*} bin=${spec#*=}
        l0=$(cut -d' ' -f1 /proc/loadavg)
        [[ -n ${probe:-} ]] && a=$("$probe")
        rm -rf "$work/out_$label"
        RAYON_NUM_THREADS=$THREADS "$bin" run "$work/run.toml" --out "$work/out_$label" >/dev/null 2>&1
        s=$(grep -m1 '"shear_s"' "$work/out_$label/summary.json" | sed -E 's/.*: *([0-9.eE+-]+),?.*/\1/')
        t[$label]+="$s "
        ld[$label]+="$l0 "
        [[ -n ${probe:-} ]] && lat[$label]+="$a/$("$probe") "
        echo "  $label run $r: $s s (load $l0)" >&2
    done
    # the outputs must be the same bits (same results), whatever the commit
    for spec in "${@:2}"; do
        label=${spec%%=*}
        cmp -s <(grep -v '^#' "$work/out_$first/trace.csv") <(grep -v '^#' "$work/out_$label/trace.csv") ||
            echo "  note: trace.csv of $label differs from $first" >&2
    done
done
median() { tr ' ' '\n' | grep . | sort -g | awk '{ a[NR] = $1 } END { print (NR % 2) ? a[(NR + 1) / 2] : (a[NR / 2] + a[NR / 2 + 1]) / 2 }'; }
minmax() { tr ' ' '\n' | grep . | sort -g | awk 'NR == 1 { lo = $1 } { hi = $1 } END { print lo, hi }'; }
ref=$(echo "${t[$first]}" | median)
{
    echo "<!-- written by benches/vs_base.sh; do not edit by hand -->"
    echo "N = $N, $INTEGRATOR, $THREADS thread(s), $CYCLES cycles of 2000 steps, $REPEAT alternating runs each; $(date -u '+%Y-%m-%d %H:%M UTC'), $(nproc) cores ($(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs))."
    echo
    if [[ -n ${probe:-} ]]; then
        echo "| build | median shear s | min – max s | M atom-steps/s | load before each run | core-to-core ns before/after each run | time / time of $first |"
        echo "|---|---|---|---|---|---|---|"
    else
        echo "| build | median shear s | min – max s | M atom-steps/s | load before each run | time / time of $first |"
        echo "|---|---|---|---|---|---|"
    fi
    for spec in "$@"; do
        label=${spec%%=*}
        m=$(echo "${t[$label]}" | median)
        read -r lo hi < <(echo "${t[$label]}" | minmax)
        steps=$(grep -m1 '"shear_steps"' "$work/out_$label/summary.json" | sed -E 's/.*: *([0-9]+),?.*/\1/')
        awk -v l="$label" -v m="$m" -v lo="$lo" -v hi="$hi" -v n="$N" -v s="$steps" -v ld="${ld[$label]}" -v ref="$ref" \
            -v lat="${lat[$label]:-}" \
            'BEGIN { printf "| %s | %.2f | %.2f – %.2f | %.3f | %s |%s %.3f |\n", l, m, lo, hi, n * s / m / 1e6, ld, (lat == "") ? "" : " " lat " |", m / ref }'
    done
} >"$OUT"
cat "$OUT"
