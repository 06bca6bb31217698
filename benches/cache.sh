#!/usr/bin/env bash
# Simulated cache misses of the step loop against N (issue 13: why N = 16000 runs slower per
# atom-step than N = 1000): benches/cache.sh [BINARY]   (default target/release/granshear)
# For each N in SIZES (default 1000 4000 16000) one packing (phi = 0.66, Hooke, skin 0.1,
# the benchmarks' damped preparation) is sheared for one cosine cycle of 2000 steps
# (gamma0 = 1e-2, dt = 0.2) on one thread under
#   valgrind --tool=callgrind --cache-sim=yes --D1=49152,12,64 --LL=2097152,16,64
#            --toggle-collect='*Stepper*step*'
# i.e. this CPU's 48 KiB L1d and, as the simulated last level, one core's 2 MiB L2 (the
# shared L3 is not simulated). Counts are exact and do not depend on the machine's load.
# Writes benches/results/cache.md (OUT).
set -euo pipefail
cd "$(dirname "$0")/.."
# shellcheck source=benches/common.sh
source benches/common.sh
bin=${1:-target/release/granshear}
SIZES=${SIZES:-1000 4000 16000}
OUT=${OUT:-benches/results/cache.md}
work=${WORK:-$(mktemp -d)}
mkdir -p "$work" "$(dirname "$OUT")"
omega=$(awk 'BEGIN { printf "%.17g", 2 * 3.14159265358979323846 / (2000 * 0.2) }')
commit=$(git rev-parse --short HEAD)
git diff --quiet HEAD -- src 2>/dev/null || commit="$commit, uncommitted changes"
{
    echo "<!-- written by benches/cache.sh; do not edit by hand -->"
    echo "callgrind $(valgrind --version | sed 's/valgrind-//') cache simulation (D1 48 KiB 12-way, last level = one core's L2, 2 MiB 16-way, 64-B lines), granshear $commit, sllod, one thread, one cycle of 2000 steps, inside \`Stepper::step\` only. Per atom-step: instructions (Ir), data reads + writes (D refs), L1d misses, L2 misses (reads + writes)."
    echo
    echo "| N | neighbour builds | Ir / atom-step | D refs / atom-step | L1d misses / atom-step | L2 misses / atom-step | L1d miss rate | L2 misses / L1d miss |"
    echo "|---|---|---|---|---|---|---|---|"
    for n in $SIZES; do
        d="$work/n$n"
        bench_packing "$bin" "$n" "$d" "$omega"
        bench_scene "$d/run.toml" cache sllod 1e-2 1 1 "$omega"
        f="$d/cg.out"
        rm -rf "$d/out"
        RAYON_NUM_THREADS=1 valgrind --tool=callgrind --cache-sim=yes --D1=49152,12,64 --LL=2097152,16,64 \
            --callgrind-out-file="$f" --toggle-collect='*Stepper*step*' "$bin" run "$d/run.toml" \
            --out "$d/out" >/dev/null 2>"$f.log"
        steps=$(grep -m1 '"shear_steps"' "$d/out/summary.json" | sed -E 's/.*: *([0-9]+),?.*/\1/')
        builds=$(grep '"neighbor_builds"' "$d/out/summary.json" | tail -1 | sed -E 's/.*: *([0-9]+),?.*/\1/')
        # events: Ir Dr Dw I1mr D1mr D1mw ILmr DLmr DLmw; "summary:" holds the collected totals.
        awk -v n="$n" -v s="$steps" -v b="$builds" '
            /^events:/ { for (k = 2; k <= NF; k++) name[k - 1] = $k }
            /^summary:/ { for (k = 2; k <= NF; k++) v[name[k - 1]] = $k }
            END {
                as = n * s; drefs = v["Dr"] + v["Dw"]; l1 = v["D1mr"] + v["D1mw"]; l2 = v["DLmr"] + v["DLmw"]
                printf "| %d | %s | %.1f | %.1f | %.2f | %.3f | %.2f%% | %.3f |\n", n, b, v["Ir"] / as, drefs / as, l1 / as, l2 / as, 100 * l1 / drefs, l2 / l1
            }' "$f"
    done
} >"$OUT"
cat "$OUT"
