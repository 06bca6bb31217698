#!/usr/bin/env bash
# The `lammps` integrator against `sllod` (issue 13: "within 15 %"), block by block: both
# shear the benchmarks' packing (benches/common.sh) in alternating blocks of STEPS steps,
# each carrying its own trajectory on (examples/step_timing.rs), so that both see the same
# state of a shared, drifting host; the ratio is taken per block pair. Runs at 1 and 2
# threads (THREADS_LIST), BLOCKS blocks each (default 40 x 500 steps: ≥ 10 s per
# integrator at N = 16000), and writes benches/results/integrators_$N.md (OUT).
#   N=16000 benches/integrators.sh
set -euo pipefail
cd "$(dirname "$0")/.."
source benches/common.sh
N=${N:-16000}
STEPS=${STEPS:-500}
BLOCKS=${BLOCKS:-40}
THREADS_LIST=${THREADS_LIST:-"1 2"}
OUT=${OUT:-benches/results/integrators_$N.md}
work=${WORK:-$(mktemp -d)}
mkdir -p "$work" "$(dirname "$OUT")"
cargo build --release --quiet --bin granshear --example step_timing
omega=$(awk 'BEGIN { printf "%.17g", 2 * 3.14159265358979323846 / (2000 * 0.2) }')
bench_packing target/release/granshear "$N" "$work" "$omega"
# Provenance before anything is written (the output file may be tracked).
prov="granshear $(git rev-parse --short HEAD)$(git diff --quiet || echo ', uncommitted changes')"
rows=()
for t in $THREADS_LIST; do
    load=$(cut -d' ' -f1 /proc/loadavg)
    res=$(RAYON_NUM_THREADS=$t target/release/examples/step_timing "$work/lmp/packing.data" "$STEPS" "$BLOCKS" 0.1)
    echo "$res" >&2
    s=$(echo "$res" | awk '/^sllod:/ { print $3, $5, $9 }')
    l=$(echo "$res" | awk '/^lammps:/ { print $3, $5, $9 }')
    r=$(echo "$res" | awk '/^sllod \/ lammps/ { gsub(",", ""); print $8, $10, $12 }')
    read -r s_us s_ns s_rb <<<"$s"
    read -r l_us l_ns l_rb <<<"$l"
    read -r r_med r_lo r_hi <<<"$r"
    s_ns=${s_ns#(}
    l_ns=${l_ns#(}
    rows+=("| $t | $s_us | $l_us | ${s_ns} | ${l_ns} | $s_rb | $l_rb | **$r_med** | $r_lo – $r_hi | $load |")
done
{
    echo "<!-- written by benches/integrators.sh; do not edit by hand -->"
    echo "N = $N, φ = 0.66, Hooke, skin 0.1, cosine γ0 = 1e-2, ω = 2π/(2000 Δt); $BLOCKS alternating blocks of $STEPS steps per integrator; $(date -u '+%Y-%m-%d %H:%M UTC'), $(nproc) cores ($(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs)), $prov."
    echo
    echo "| threads | sllod µs/step (median block) | lammps µs/step | sllod ns/atom-step | lammps ns/atom-step | sllod rebuilds / 1000 steps | lammps rebuilds / 1000 steps | sllod time / lammps time, median of block pairs (target ≥ 0.87) | range over block pairs | load before |"
    echo "|---|---|---|---|---|---|---|---|---|---|"
    printf '%s\n' "${rows[@]}"
} >"$OUT"
echo "wrote $OUT" >&2
