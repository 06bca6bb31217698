#!/usr/bin/env bash
# Regenerate BENCHMARKS.md: run the measurements and paste their tables between the
# <!-- BEGIN name --> / <!-- END name --> markers of BENCHMARKS.md (the prose around them
# is kept). The measurements:
#   benches/vs_lammps.sh                   -> benches/results/vs_lammps.md   (~25 min)
#   benches/vs_base.sh base=... head=...   -> benches/results/vs_base.md     (~5 min)
#   benches/profile.sh  base=... head=...  -> benches/results/profile.md     (~4 min)
#   N=4000 benches/fire_vs_lammps.sh       -> benches/results/fire_vs_lammps.md (~10 min)
#   benches/fire_vs_lammps.sh (N = 16000)  -> benches/results/fire_vs_lammps_16000.md (~50 min)
#   benches/cache.sh                       -> benches/results/cache.md       (~8 min)
#   benches/integrators.sh                 -> benches/results/integrators_16000.md (~2 min)
# Pasted too when present (made by hand, the commands are in BENCHMARKS.md §2):
#   profile_build.md, profile_build_16000.md, vs_base_build.md (the neighbour build of 64e8f99)
#   profile_slots.md, profile_slots_16000.md, vs_base_slots.md (the per-build slot data of
#   7e23ebe), vs_lammps_amd_16000.md, vs_lammps_amd_16000_omp.md, vs_lammps_amd_small.md,
#   fire_vs_lammps_amd_4000.md,
#   fire_vs_lammps_amd_16000.md (the AMD EPYC reruns; the FIRE ones after e923141),
#   vs_base_avx512_16000.md, vs_base_avx512_4000.md, vs_lammps_avx512_16000.md,
#   vs_lammps_avx512_16000_rerun.md, fire_vs_lammps_avx512_16000.md (the AVX-512 loop of
#   6101811 on the AMD EPYC VM "B"), vs_lammps_placement_16000.md and _rerun.md (the
#   core-to-core latency runs of 2f768a2 on "B"), vs_lammps_gather_16000.md, _rerun.md and _third.md,
#   profile_gather_16000.md (the branch-free gather and neighbour fill of 111c4ab on "B"),
#   vs_lammps_scan_16000.md, vs_lammps_scan_small.md (the neighbour scan of fcda659 on "B"),
#   vs_lammps_sort_16000.md, integrators_sort_16000.md (the row sort of 3cce589 on "B"),
#   vs_base_follow_16000.md, vs_lammps_follow_16000.md, vs_lammps_follow_big_16000.md (the
#   lammps integrator's list following LAMMPS' wraps, 13a40b7 and 01348f1, on "B"),
#   vs_lammps_hertz_16000.md, vs_lammps_follow_small.md (01348f1 on "B"); vs_lammps_domains_16000.md and _rerun.md,
#   domain_timing_16000.md (the fixed domains of 756be3c/bb6967a on "B"); vs_lammps_final.md, vs_lammps_final_far_16000.md, vs_lammps_final_hertz_16000.md, vs_lammps_final_hertz2_16000.md,
#   profile_final_16000.md, fire_vs_lammps_final_16000.md (every target with the final code
#   a1b7998 on "B", §1 "Latest"); profile_follow_4000.md
#   (INTEGRATORS=lammps benches/profile.sh 3cce589=... aad34e9=..., quoted in §4, not pasted)
# usage: benches/make_benchmarks.sh [--paste-only] BASE_BINARY [PRE_BINARY]
#   BASE_BINARY: granshear built from 742f740 (before the contact models of issue 9),
#   PRE_BINARY: granshear built from the commit this branch started from (9853536);
#   e.g. git worktree add /tmp/gs-base 742f740 && (cd /tmp/gs-base && cargo build --release)
set -euo pipefail
cd "$(dirname "$0")/.."
paste_only=no
if [[ ${1:-} == --paste-only ]]; then paste_only=yes; shift; fi
if [[ $paste_only == no ]]; then
    base=$1
    pre=${2:-}
    cargo build --release --quiet
    head=$(pwd)/target/release/granshear
    specs=("742f740=$base")
    [[ -n $pre ]] && specs+=("9853536=$pre")
    specs+=("head=$head")
    benches/vs_lammps.sh
    benches/vs_base.sh "${specs[@]}"
    benches/profile.sh "${specs[@]}"
    N=4000 benches/fire_vs_lammps.sh
    OUT=benches/results/fire_vs_lammps_16000.md benches/fire_vs_lammps.sh
    benches/cache.sh "$head"
    benches/integrators.sh
fi
for name in vs_lammps vs_lammps_16000_rerun vs_lammps_amd_16000 vs_lammps_amd_16000_omp vs_lammps_amd_small vs_base vs_base_build vs_base_slots profile profile_build profile_build_16000 profile_slots profile_slots_16000 fire_vs_lammps fire_vs_lammps_16000 fire_vs_lammps_amd_4000 fire_vs_lammps_amd_16000 vs_base_avx512_16000 vs_base_avx512_4000 vs_lammps_avx512_16000 vs_lammps_avx512_16000_rerun vs_lammps_placement_16000 vs_lammps_placement_16000_rerun vs_lammps_gather_16000 vs_lammps_gather_16000_rerun vs_lammps_gather_16000_third vs_lammps_scan_16000 vs_lammps_scan_small vs_lammps_sort_16000 integrators_sort_16000 vs_base_follow_16000 vs_lammps_follow_16000 vs_lammps_follow_big_16000 vs_lammps_hertz_16000 vs_lammps_follow_small vs_lammps_domains_16000 vs_lammps_domains_16000_rerun domain_timing_16000 vs_lammps_far_16000 vs_lammps_far_16000_rerun domain_timing_team_16000 vs_lammps_team_16000 vs_lammps_team_16000_rerun vs_lammps_final vs_lammps_final_far_16000 vs_lammps_final_hertz_16000 vs_lammps_final_hertz2_16000 profile_final_16000 fire_vs_lammps_final_16000 integrators_16000 profile_gather_16000 fire_vs_lammps_avx512_16000 cache; do
    f=benches/results/$name.md
    [[ -f $f ]] || continue
    awk -v name="$name" -v file="$f" '
        $0 == "<!-- BEGIN " name " -->" { print; while ((getline line < file) > 0) print line; skip = 1; next }
        $0 == "<!-- END " name " -->" { skip = 0 }
        !skip' BENCHMARKS.md >BENCHMARKS.md.new
    mv BENCHMARKS.md.new BENCHMARKS.md
done
echo "BENCHMARKS.md updated" >&2
