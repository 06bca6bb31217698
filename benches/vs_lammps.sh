#!/usr/bin/env bash
# Speed of granshear against LAMMPS on the same packings, measured side by side in one run:
# for each N, one packing (granshear, damped relaxation) is sheared for STEPS steps by
#   - LAMMPS (the project's deck, pair granular hooke, 1 MPI rank and 2 ranks),
#   - granshear's SLLOD leapfrog and its LAMMPS-order mode (1 and 2 threads),
# REPEAT times each, alternating, and the median loop times and their ratios are printed.
# LAMMPS time: its "Loop time" (setup excluded); granshear time: the shear wall time of
# summary.json (preparation and file output excluded).
#
# usage: benches/vs_lammps.sh [N ...]        (default 1000 4000 16000; STEPS=2000 REPEAT=3)
set -euo pipefail
cd "$(dirname "$0")/.."
STEPS=${STEPS:-2000}
REPEAT=${REPEAT:-3}
SIZES=${*:-1000 4000 16000}
scripts/install-lammps >/dev/null
cargo build --release --quiet
GS=target/release/granshear
LMP=$(pwd)/.venv/bin/lmp
MPI=$(pwd)/.venv/bin/mpirun
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
omega=$(awk -v s="$STEPS" 'BEGIN { printf "%.17g", 2 * 3.14159265358979323846 / (s * 0.2) }')
median() { sort -g | awk '{ a[NR] = $1 } END { print (NR % 2) ? a[(NR + 1) / 2] : (a[NR / 2] + a[NR / 2 + 1]) / 2 }'; }
echo "# granshear vs LAMMPS, $(date -u '+%Y-%m-%d %H:%M UTC'), $(nproc) cores ($(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs))"
echo "# phi = 0.66, Delta = 1, dt = 0.2, cosine gamma0 = 1e-2, $STEPS steps, skin 0.1; median of $REPEAT; atom-steps/s = N * steps / loop time"
printf "%-7s %-28s %12s %14s %10s\n" N code loop_s atom_steps/s vs_lammps1
for n in $SIZES; do
    d="$work/n$n"; mkdir -p "$d"
    cat > "$d/prep.toml" <<TOML
name = "bench"
n = $n
phi = 0.66
seed = 1
[preparation]
method = "damped"
drag = 0.01
[neighbor]
skin = 0.1
[[stage]]
gamma0 = 1e-2
omega = $omega
TOML
    "$GS" lammps export "$d/prep.toml" --out "$d/lmp" >/dev/null
    for mode in sllod lammps; do
        cat > "$d/$mode.toml" <<TOML
name = "bench_$mode"
integrator = "$mode"
[preparation]
method = "file"
file = "lmp/packing.data"
[neighbor]
skin = 0.1
[[stage]]
gamma0 = 1e-2
omega = $omega
[output]
sample_every = 100
plots = false
TOML
    done
    declare -A t=()
    for r in $(seq "$REPEAT"); do
        for np in 1 2; do
            (cd "$d/lmp" && "$MPI" -np $np "$LMP" -in in.oscillatory_shear -var data packing.data -var coeffs coeffs.in \
                -var gamma0 1e-2 -var omega "$omega" -var steps "$STEPS" -var every 100 -var out trace.txt \
                -var skin 0.1 -var flip no -var hook hook_none.in -log log.$np -screen none)
            t[lammps_np$np]+="$(awk '/^Loop time/ { print $4 }' "$d/lmp/log.$np") "
        done
        for mode in sllod lammps; do
            for th in 1 2; do
                RAYON_NUM_THREADS=$th "$GS" run "$d/$mode.toml" --out "$d/out_${mode}_$th" >/dev/null
                t[granshear_${mode}_t$th]+="$(grep -m1 '"shear_s"' "$d/out_${mode}_$th/summary.json" | sed -E 's/.*: *([0-9.eE+-]+),?.*/\1/') "
            done
        done
    done
    ref=$(echo ${t[lammps_np1]} | tr ' ' '\n' | median)
    for k in lammps_np1 lammps_np2 granshear_sllod_t1 granshear_sllod_t2 granshear_lammps_t1 granshear_lammps_t2; do
        m=$(echo ${t[$k]} | tr ' ' '\n' | median)
        awk -v n="$n" -v k="$k" -v m="$m" -v s="$STEPS" -v ref="$ref" \
            'BEGIN { printf "%-7d %-28s %12.3f %14.3e %10.2f\n", n, k, m, n * s / m, ref / m }'
    done
    unset t
done
