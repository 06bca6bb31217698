#!/usr/bin/env bash
# Instruction counts of the step loop (callgrind, stable on a shared machine where wall
# times are not): benches/profile.sh LABEL=BINARY ...  Each binary shears one N = 4000
# packing (phi = 0.66, Hooke, skin 0.1, cosine gamma0 = 1e-2, one cycle of 2000 steps) on
# one thread with both integrators under
#   valgrind --tool=callgrind --toggle-collect='*Stepper*step*'
# (only the step calls are counted: no preparation, no output), and the instructions per
# atom-step are written to benches/results/profile.md (OUT), with the share of the force
# evaluation, the neighbour builds and the rebuild test. Needs valgrind (apt install valgrind).
# INTEGRATORS (default "sllod lammps") picks the integrators, N the size.
set -euo pipefail
cd "$(dirname "$0")/.."
# shellcheck source=benches/common.sh
source benches/common.sh
N=${N:-4000}
INTEGRATORS=${INTEGRATORS:-sllod lammps}
OUT=${OUT:-benches/results/profile.md}
work=${WORK:-$(mktemp -d)}
mkdir -p "$work" "$(dirname "$OUT")"
omega=$(awk 'BEGIN { printf "%.17g", 2 * 3.14159265358979323846 / (2000 * 0.2) }')
first_bin=${1#*=}
bench_packing "$first_bin" "$N" "$work" "$omega"
for integ in $INTEGRATORS; do
    bench_scene "$work/$integ.toml" profile "$integ" 1e-2 1 1 "$omega"
done
{
    echo "<!-- written by benches/profile.sh; do not edit by hand -->"
    echo "callgrind $(valgrind --version | sed 's/valgrind-//'), N = $N, one thread, 2000 steps (one cycle, samples every 100), instructions inside \`Stepper::step\` only."
    echo
    echo "| build | integrator | instructions / atom-step | force evaluation | neighbour builds | rebuild test | builds |"
    echo "|---|---|---|---|---|---|---|"
    for spec in "$@"; do
        label=${spec%%=*} bin=${spec#*=}
        for integ in $INTEGRATORS; do
            f="$work/cg.$label.$integ"
            rm -rf "$work/out.$label.$integ"
            RAYON_NUM_THREADS=1 valgrind --tool=callgrind --callgrind-out-file="$f" \
                --toggle-collect='*Stepper*step*' "$bin" run "$work/$integ.toml" \
                --out "$work/out.$label.$integ" >/dev/null 2>"$f.log"
            total=$(awk '/Collected/ { print $NF }' "$f.log")
            steps=$(grep -m1 '"shear_steps"' "$work/out.$label.$integ/summary.json" | sed -E 's/.*: *([0-9]+),?.*/\1/')
            builds=$(grep '"neighbor_builds"' "$work/out.$label.$integ/summary.json" | tail -1 | sed -E 's/.*: *([0-9]+),?.*/\1/')
            # The first line whose function name ends in NAME (then the end of the line or the
            # object in brackets: the layout differs on and off a terminal); a function the
            # compiler inlined has no line, and its share is then 0.
            ann=$(callgrind_annotate --inclusive=yes "$f" 2>/dev/null)
            incl() { { printf '%s\n' "$ann" | grep -E -m1 -- "^ *[0-9,]+ .*:[^ ]*$1( \[.*)?\$" || true; } | awk '{ gsub(",", "", $1); print $1 }'; }
            fv=$(incl 'ContactModel::visit')
            nb=$(incl 'NeighborList::build')
            # The rebuild test: NeighborList::needs_rebuild where it is a function of its
            # own, else refresh_neighbors (test + build) less the build; "–" where the
            # compiler inlined both into the step, and 0 for the `lammps` integrator,
            # which does its test inside its own drift sweep.
            nr=$(incl 'NeighborList::needs_rebuild')
            rf=$(incl 'Engine::refresh_neighbors')
            awk -v l="$label" -v i="$integ" -v t="$total" -v s="$steps" -v n="$N" -v fv="${fv:-0}" -v nb="${nb:-0}" -v nr="$nr" -v rf="$rf" -v b="$builds" \
                'BEGIN { if (nr != "") r = sprintf("%.1f%%", 100 * nr / t); else if (rf != "") r = sprintf("%.1f%%", 100 * ((rf > nb) ? rf - nb : 0) / t); else r = (i == "lammps") ? "0.0%" : "–"; printf "| %s | %s | %.1f | %.1f%% | %.1f%% | %s | %s |\n", l, i, t / (s * n), 100 * fv / t, 100 * nb / t, r, b }'
        done
    done
} >"$OUT"
cat "$OUT"
