#!/usr/bin/env bash
# Speed of granshear against LAMMPS, side by side in one run, on the same packings; writes
# benches/results/vs_lammps.md (the tables BENCHMARKS.md quotes; benches/make_benchmarks.sh
# assembles BENCHMARKS.md from it).
#
# For each N, one packing (granshear damped relaxation, phi = 0.66, Hooke, seed 1) is sheared
# (cosine, gamma0 = 1e-2, dt = 0.2, skin 0.1, omega = 2 pi/(2000 dt): one cycle per 2000
# steps, whole cycles only) by
#   LAMMPS "lean"          fix nve + fix deform ... remap v, no fix addforce (Newtonian
#                          Lees-Edwards, not SLLOD), with
#                            pair granular hooke            (1 and 2 MPI ranks)
#                            gran/hooke, gamma_n = 2        (1 and 2 MPI ranks; m_eff = 1/2,
#                                                           so m_eff gamma_n = eta = 1)
#                            gran/hooke/omp (-sf omp)       (1 rank x 1 and 2 threads)
#   LAMMPS "same-physics"  the project's deck (pair granular + fix addforce SLLOD body force)
#   granshear              sllod and lammps integrators, 1 and 2 threads,
# and, at the largest N, Hertz (pair granular hertz, lean and same-physics, against granshear
# sllod) and a large-strain case (gamma0 = 1, LAMMPS flip yes) with neighbour rebuild counts.
# REPEAT runs of every code, alternating; every timed run lasts at least MIN_S seconds (the
# number of cycles is raised for later repeats when a run was shorter, and the short run is
# not counted). LAMMPS time: its "Loop time" (setup excluded); granshear time: shear_s of
# summary.json (preparation and file output excluded). The 1-minute load average before
# each run is recorded: the machine is shared. So is the core-to-core latency before and
# after each run (examples/core_latency.rs): the host moves the two vCPUs between cores
# that share a cache (about 25-90 ns here) and cores that do not (about 175-250 ns), and
# two-worker runs are sorted by it in the report ("near": both probes below NEAR_NS).
#
# Before a ratio against the lean deck is quoted, G' and P of the first cycle of the lean
# LAMMPS run (granshear analyze of its trace) and of granshear's sllod run are compared.
#
# usage: benches/vs_lammps.sh            (SIZES="1000 4000 16000" REPEAT=3 MIN_S=10)
#        FULL_AT=16000: the size that gets every code (others: a subset, see below)
#        WAIT_FAR=S: before each two-worker run, probe every 2 s for up to S seconds until
#        the vCPUs sit far apart (a probe >= NEAR_NS), to collect runs at far placement;
#        the report then has more runs that start far (where a run ends is still the
#        host's choice, and both probes are what classes it)
#        TIMEOUT=150: a LAMMPS run still going after this many seconds is killed and recorded
#        as a timeout (2 ranks or 2 OpenMP threads on a loaded 2-core machine can spin-wait
#        for orders of magnitude longer than the work)
set -euo pipefail
cd "$(dirname "$0")/.."
# shellcheck source=benches/common.sh
source benches/common.sh
REPEAT=${REPEAT:-3}
MIN_S=${MIN_S:-10}
SIZES=${SIZES:-1000 4000 16000}
FULL_AT=${FULL_AT:-16000}
TIMEOUT=${TIMEOUT:-150}
NEAR_NS=${NEAR_NS:-100}
OUT=${OUT:-benches/results/vs_lammps.md}
scripts/install-lammps >/dev/null
cargo build --release --quiet --bin granshear --example core_latency
GS=$(pwd)/target/release/granshear
LAT=$(pwd)/target/release/examples/core_latency
LMP=$(pwd)/.venv/bin/lmp
MPI=$(pwd)/.venv/bin/mpirun
HERTZ_COEFFS=$(pwd)/lammps_inputs/coeffs/hertz_4species.in
work=${WORK:-$(mktemp -d)}
mkdir -p "$work" "$(dirname "$OUT")"
raw="$work/raw.tsv"
# REPORT_ONLY=1: no timed runs, only the checks still missing and the report, from the
# raw.tsv already in WORK (to finish a run that was stopped).
[[ -z ${REPORT_ONLY:-} ]] && : >"$raw"
cyc=2000
omega=$(awk -v s="$cyc" 'BEGIN { printf "%.17g", 2 * 3.14159265358979323846 / (s * 0.2) }')
load() { cut -d' ' -f1 /proc/loadavg; }

# Expected speed (atom-steps/s) of each code on this machine, to choose the cycles of the
# first repeat; a run that comes out shorter than MIN_S is repeated longer.
declare -A est=(
    [granular_np1]=3.0e6 [granular_np2]=5.5e6 [granhooke_np1]=5e6 [granhooke_np2]=9e6
    [granhooke_omp1]=5e6 [granhooke_omp2]=9e6 [same_np1]=2.8e6 [same_np2]=5e6
    [hertz_granular_np1]=2.5e6 [hertz_granular_np2]=4.5e6 [hertz_same_np1]=2.3e6
    [gs_sllod_t1]=9e6 [gs_sllod_t2]=14e6 [gs_lammps_t1]=8e6 [gs_lammps_t2]=12e6
    [gs_hertz_sllod_t1]=7e6 [gs_hertz_sllod_t2]=11e6
    [big_granular_np1]=2.5e6 [big_granhooke_np1]=4e6 [big_gs_sllod_t1]=7e6 [big_gs_lammps_t1]=6e6
    [big_gs_sllod_t2]=11e6
)
declare -A cycles=()


# run_one N KEY: one timed run of code KEY on the packing of N; appends to $raw.
run_one() {
    local n=$1 key=$2 d="$work/n$1"
    local c=${cycles[$n.$key]:-}
    if [[ -z $c ]]; then
        c=$(awk -v r="${est[$key]}" -v n="$n" -v s="$cyc" -v m="$MIN_S" \
            'BEGIN { c = int(1.25 * m * r / (n * s)) + 1; print c }')
        cycles[$n.$key]=$c
    fi
    local steps=$((c * cyc)) g0=1e-2 flip=no law=hooke
    [[ $key == big_* ]] && g0=1 && flip=yes
    [[ $key == *hertz* ]] && law=hertz
    local l0 t builds lat0 lat1
    if [[ -n ${WAIT_FAR:-} && $key =~ (np2|omp2|_t2)$ ]]; then
        local waited=0
        while (($("$LAT" | awk '{ print int($1) }') < NEAR_NS && waited < WAIT_FAR)); do
            sleep 2
            waited=$((waited + 2))
        done
    fi
    l0=$(load)
    lat0=$("$LAT")
    case $key in
    *granular_np* | *granhooke_np* | granhooke_omp* | *same_np*)
        local np=${key##*np} sf="" coeffs=coeffs.in body=no
        [[ $key == *omp* ]] && np=1
        [[ $key == *same_* ]] && body=yes
        [[ $key == *granhooke* ]] && coeffs=coeffs_granhooke.in
        [[ $law == hertz ]] && coeffs=$HERTZ_COEFFS
        local threads=1
        if [[ $key == granhooke_omp* ]]; then
            threads=${key##*omp}
            sf="-sf omp -pk omp $threads"
        fi
        (cd "$d/lmp" && OMP_NUM_THREADS=$threads timeout "$TIMEOUT" "$MPI" -np "$np" "$LMP" $sf -in in.oscillatory_shear \
            -var data packing.data -var coeffs "$coeffs" -var gamma0 $g0 -var omega "$omega" \
            -var steps $steps -var every 100 -var out "trace_$key.txt" -var skin 0.1 \
            -var flip $flip -var sllod_force $body -var hook hook_none.in -log "log.$key" -screen none) || true
        t=$(awk '/^Loop time/ { print $4 }' "$d/lmp/log.$key")
        if [[ -z $t ]]; then # killed by the timeout: recorded as such, not rerun
            lat1=$("$LAT")
            printf "%s\t%s\t%s\t%s\t%s\t%s\t%s\t%s\n" "$n" "$key" "$steps" "timeout>$TIMEOUT" "-" "$l0" "$lat0" "$lat1" >>"$raw"
            echo "  N=$n $key: $steps steps, timed out after $TIMEOUT s, load $l0, core-to-core $lat0/$lat1 ns" >&2
            return
        fi
        builds=$(awk '/^Neighbor list builds/ { print $NF }' "$d/lmp/log.$key")
        ;;
    *gs_*)
        local mode=sllod th=${key##*_t} delta=1
        [[ $key == *gs_lammps* ]] && mode=lammps
        [[ $law == hertz ]] && delta=1.5
        bench_scene "$d/$key.toml" "bench_$key" "$mode" $g0 "$c" $delta "$omega"
        rm -rf "$d/out_$key"
        RAYON_NUM_THREADS=$th "$GS" run "$d/$key.toml" --out "$d/out_$key" >/dev/null
        t=$(grep -m1 '"shear_s"' "$d/out_$key/summary.json" | sed -E 's/.*: *([0-9.eE+-]+),?.*/\1/')
        # the last neighbor_builds of summary.json is the shear's (the first the preparation's)
        builds=$(grep '"neighbor_builds"' "$d/out_$key/summary.json" | tail -1 | sed -E 's/.*: *([0-9]+),?.*/\1/')
        ;;
    esac
    lat1=$("$LAT")
    if awk -v t="$t" -v m="$MIN_S" 'BEGIN { exit !(t < m) }'; then
        cycles[$n.$key]=$(awk -v c="$c" -v t="$t" -v m="$MIN_S" 'BEGIN { print int(c * 1.2 * m / t) + 1 }')
        echo "  $key at N=$n ran $t s < $MIN_S s: rerun with ${cycles[$n.$key]} cycles" >&2
        run_one "$n" "$key"
        return
    fi
    printf "%s\t%s\t%s\t%s\t%s\t%s\t%s\t%s\n" "$n" "$key" "$steps" "$t" "$builds" "$l0" "$lat0" "$lat1" >>"$raw"
    echo "  N=$n $key: $steps steps, $t s, $builds builds, load $l0, core-to-core $lat0/$lat1 ns" >&2
}

for n in $SIZES; do
    d="$work/n$n"
    mkdir -p "$d"
    if [[ ! -f $d/lmp/packing.data ]]; then
        bench_packing "$GS" "$n" "$d" "$omega"
        # gran/hooke with the same law: kn = 1, no tangential force, m_eff gamma_n = 1.
        { grep -E '^set type' "$d/lmp/coeffs.in"
          echo "pair_style gran/hooke 1.0 0.0 2.0 0.0 0.0 0"
          echo "pair_coeff * *"; } >"$d/lmp/coeffs_granhooke.in"
    fi
    keys=${KEYS_SMALL:-granular_np1 granhooke_np1 gs_sllod_t1 gs_sllod_t2 gs_lammps_t1}
    if [[ $n == "$FULL_AT" ]]; then
        keys=${KEYS_FULL:-granular_np1 granular_np2 granhooke_np1 granhooke_np2 granhooke_omp1 granhooke_omp2
              same_np1 gs_sllod_t1 gs_sllod_t2 gs_lammps_t1
              hertz_granular_np1 hertz_granular_np2 hertz_same_np1 gs_hertz_sllod_t1 gs_hertz_sllod_t2
              big_granular_np1 big_granhooke_np1 big_gs_sllod_t1 big_gs_lammps_t1}
    fi
    if [[ -z ${REPORT_ONLY:-} ]]; then
        for r in $(seq "$REPEAT"); do
            for k in $keys; do run_one "$n" "$k"; done
        done
    fi
    [[ -f $d/an_granhooke_np1/cycles.csv && -f $d/out_check/cycles.csv ]] && continue
    # G' and P of the first cycle: lean LAMMPS (pair granular, gran/hooke) against granshear
    # (sllod: the timed run; lammps integrator without body force: one untimed cycle).
    # The timed runs sample every 100 steps, too coarse for the G' integral: one untimed cycle
    # of each lean LAMMPS style sampled every step.
    for k in granular_np1 granhooke_np1; do
        coeffs=coeffs.in
        [[ $k == granhooke* ]] && coeffs=coeffs_granhooke.in
        (cd "$d/lmp" && "$MPI" -np 1 "$LMP" -in in.oscillatory_shear -var data packing.data \
            -var coeffs $coeffs -var gamma0 1e-2 -var omega "$omega" -var steps $cyc -var every 1 \
            -var out "check_$k.txt" -var skin 0.1 -var flip no -var sllod_force no \
            -var hook hook_none.in -log "log.check_$k" -screen none)
        rm -rf "$d/an_$k"
        "$GS" analyze "$d/lmp/check_$k.txt" --out "$d/an_$k" >/dev/null
    done
    bench_scene "$d/check.toml" check lammps 1e-2 1 1 "$omega" "lammps_body_force = false"
    rm -rf "$d/out_check"
    "$GS" run "$d/check.toml" --out "$d/out_check" >/dev/null
done

# ---------------------------------------------------------------- report
{
    echo "<!-- written by benches/vs_lammps.sh; do not edit by hand -->"
    echo "Measured $(date -u '+%Y-%m-%d %H:%M UTC') on $(nproc) cores ($(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs)),"
    # (awk reads to the end: an early exit would break lmp's pipe under pipefail)
    echo "LAMMPS ($("$LMP" -h | awk '/^Large-scale/ && !d { sub(/.*Simulator - /, ""); print; d = 1 }')), granshear $("$GS" --version | awk '{print $2}') ($(git rev-parse --short HEAD)$(git diff --quiet || echo ', uncommitted changes'))."
    echo "Median of the alternating runs (the steps column lists each run), each ≥ $MIN_S s; spread = (max − min)/median; load = 1-min load average before each run (2 cores, shared); core-to-core = one-way latency in ns before/after each run (examples/core_latency.rs), a two-worker run is *near* when both are below $NEAR_NS ns, *far* when both are at or above it, *mixed* otherwise.${WAIT_FAR:+ Each two-worker run waited up to $WAIT_FAR s for far placement before it started (WAIT_FAR).}"
    echo
    awk -F'\t' -v full="$FULL_AT" -v near_ns="$NEAR_NS" '
    function label(k) {
        if (k == "granular_np1") return "LAMMPS lean, pair granular hooke, 1 rank"
        if (k == "granular_np2") return "LAMMPS lean, pair granular hooke, 2 ranks"
        if (k == "granhooke_np1") return "LAMMPS lean, gran/hooke, 1 rank"
        if (k == "granhooke_np2") return "LAMMPS lean, gran/hooke, 2 ranks"
        if (k == "granhooke_omp1") return "LAMMPS lean, gran/hooke/omp, 1 rank x 1 thread"
        if (k == "granhooke_omp2") return "LAMMPS lean, gran/hooke/omp, 1 rank x 2 threads"
        if (k == "same_np1") return "LAMMPS same-physics deck, 1 rank"
        if (k == "same_np2") return "LAMMPS same-physics deck, 2 ranks"
        if (k == "gs_sllod_t1") return "granshear sllod, 1 thread"
        if (k == "gs_sllod_t2") return "granshear sllod, 2 threads"
        if (k == "gs_lammps_t1") return "granshear lammps integrator, 1 thread"
        if (k == "gs_lammps_t2") return "granshear lammps integrator, 2 threads"
        if (k == "hertz_granular_np1") return "Hertz: LAMMPS lean, pair granular hertz, 1 rank"
        if (k == "hertz_granular_np2") return "Hertz: LAMMPS lean, pair granular hertz, 2 ranks"
        if (k == "hertz_same_np1") return "Hertz: LAMMPS same-physics deck, 1 rank"
        if (k == "gs_hertz_sllod_t1") return "Hertz: granshear sllod, 1 thread"
        if (k == "gs_hertz_sllod_t2") return "Hertz: granshear sllod, 2 threads"
        if (k == "big_granular_np1") return "gamma0 = 1: LAMMPS lean, pair granular, 1 rank"
        if (k == "big_granhooke_np1") return "gamma0 = 1: LAMMPS lean, gran/hooke, 1 rank"
        if (k == "big_gs_sllod_t1") return "gamma0 = 1: granshear sllod, 1 thread"
        if (k == "big_gs_sllod_t2") return "gamma0 = 1: granshear sllod, 2 threads"
        if (k == "big_gs_lammps_t1") return "gamma0 = 1: granshear lammps integrator, 1 thread"
        return k
    }
    # a / b to two decimals, or "– (not in this run)" when either code was not run.
    function ratio(a, b) {
        return (a + 0 > 0 && b + 0 > 0) ? sprintf("%.2f", a / b) : "– (not in this run)"
    }
    function median(s,   a, m, i, j, t) {
        m = split(s, a, " ")
        for (i = 1; i <= m; i++) for (j = i + 1; j <= m; j++) if (a[j] + 0 < a[i] + 0) { t = a[i]; a[i] = a[j]; a[j] = t }
        return (m % 2) ? a[(m + 1) / 2] : (a[m / 2] + a[m / 2 + 1]) / 2
    }
    function spread(s, med,   a, m, i, lo, hi) {
        m = split(s, a, " "); lo = a[1]; hi = a[1]
        for (i = 2; i <= m; i++) { if (a[i] + 0 < lo + 0) lo = a[i]; if (a[i] + 0 > hi + 0) hi = a[i] }
        return (hi - lo) / med
    }
    {
        id = $1 SUBSEP $2
        if (!(id in seen)) { seen[id] = 1; order[++nk] = id; ns[$1] = 1 }
        ld[id] = ld[id] " " $6; st[id] = st[id] " " $3; lat[id] = lat[id] " " $7 "/" $8
        if ($4 ~ /^timeout/) { tout[id] = tout[id] + 1; tlim = $4; next }
        # rate per run (steps may differ between repeats)
        rate[id] = rate[id] " " ($1 * $3 / $4); secs[id] = secs[id] " " $4
        # two-worker runs by placement: near when both latency probes are below near_ns,
        # far when both are at or above it, mixed when the host moved the vCPUs between
        if ($2 ~ /(np2|omp2|_t2)$/ && $7 ~ /^[0-9]/ && $8 ~ /^[0-9]/) {
            if ($7 + 0 < near_ns && $8 + 0 < near_ns) nrate[id] = nrate[id] " " ($1 * $3 / $4)
            else if ($7 + 0 >= near_ns && $8 + 0 >= near_ns) frate[id] = frate[id] " " ($1 * $3 / $4)
            else mrate[id] = mrate[id] " " ($1 * $3 / $4)
        }
        builds[id] = builds[id] " " $5 / ($3 / 1000)
    }
    END {
        for (i = 1; i <= nk; i++) {
            split(order[i], p, SUBSEP); n = p[1]; k = p[2]
            if (rate[order[i]] != "") med[n, k] = median(rate[order[i]])
        }
        for (i = 1; i <= nk; i++) {
            split(order[i], p, SUBSEP); n = p[1]; k = p[2]
            if (n != last) {
                printf "\n### N = %d\n\n", n
                printf "| code | steps | median loop s | M atom-steps/s (median) | spread | rebuilds / 1000 steps | load | core-to-core ns | × pair granular 1 rank | × gran/hooke 1 rank |\n"
                printf "|---|---|---|---|---|---|---|---|---|---|\n"
                last = n
            }
            ref1 = (k ~ /^hertz_|_hertz_/) ? med[n, "hertz_granular_np1"] : (k ~ /^big_/ ? med[n, "big_granular_np1"] : med[n, "granular_np1"])
            ref2 = (k ~ /^big_/) ? med[n, "big_granhooke_np1"] : ((k ~ /hertz/) ? "" : med[n, "granhooke_np1"])
            r1 = (ref1 > 0) ? sprintf("%.2f", med[n, k] / ref1) : "–"
            r2 = (ref2 > 0) ? sprintf("%.2f", med[n, k] / ref2) : "–"
            if (rate[order[i]] == "") {
                printf "| %s | %s | all %d runs %s s | – | – | – | %s | %s | – | – |\n", label(k), st[order[i]], tout[order[i]], tlim, ld[order[i]], lat[order[i]]
                continue
            }
            tnote = (order[i] in tout) ? sprintf(" (%d more runs %s s)", tout[order[i]], tlim) : ""
            printf "| %s%s | %s | %.1f | %.3f | %.1f%% | %.2f | %s | %s | %s | %s |\n", label(k), tnote, st[order[i]], median(secs[order[i]]), med[n, k] / 1e6, 100 * spread(rate[order[i]], med[n, k]), median(builds[order[i]]), ld[order[i]], lat[order[i]], r1, r2
        }
        n = full
        if (((n, "gs_sllod_t2") in med) || ((n, "gs_hertz_sllod_t2") in med)) {
            best = med[n, "granular_np2"] + 0; bk = "pair granular, 2 ranks"
            if (med[n, "granhooke_np2"] > best) { best = med[n, "granhooke_np2"]; bk = "gran/hooke, 2 ranks" }
            if (med[n, "granhooke_omp2"] > best) { best = med[n, "granhooke_omp2"]; bk = "gran/hooke/omp, 1 rank x 2 threads" }
            printf "\n**Targets at N = %d (lean LAMMPS):** 1 thread / pair granular 1 rank = %s (target ≥ 5); 1 thread / gran/hooke 1 rank = %s (target ≥ 3); 2 threads / best LAMMPS on 2 (%s) = %s (target ≥ 3); Hertz 1 thread / pair granular hertz 1 rank = %s (target ≥ 5); Hertz 2 threads / pair granular hertz 2 ranks = %s (target ≥ 3); lammps integrator / sllod (1 thread) = %s (target ≥ 0.87); granshear 2-thread scaling %s, LAMMPS pair granular 2-rank scaling %s, gran/hooke %s.\n", n, ratio(med[n, "gs_sllod_t1"], med[n, "granular_np1"]), ratio(med[n, "gs_sllod_t1"], med[n, "granhooke_np1"]), bk, ratio(med[n, "gs_sllod_t2"], best), ratio(med[n, "gs_hertz_sllod_t1"], med[n, "hertz_granular_np1"]), ratio(med[n, "gs_hertz_sllod_t2"], med[n, "hertz_granular_np2"]), ratio(med[n, "gs_lammps_t1"], med[n, "gs_sllod_t1"]), ratio(med[n, "gs_sllod_t2"], med[n, "gs_sllod_t1"]), ratio(med[n, "granular_np2"], med[n, "granular_np1"]), ratio(med[n, "granhooke_np2"], med[n, "granhooke_np1"])
        }
        # two-worker medians by placement, and the 2-thread target within each placement
        line = ""
        for (i = 1; i <= nk; i++) {
            split(order[i], p, SUBSEP)
            if (p[1] != full || p[2] !~ /(np2|omp2|_t2)$/) continue
            nm = split(nrate[order[i]], tmp, " "); fm = split(frate[order[i]], tmp, " "); mm = split(mrate[order[i]], tmp, " ")
            nmed[p[2]] = nm ? median(nrate[order[i]]) : 0; fmed[p[2]] = fm ? median(frate[order[i]]) : 0; mmed[p[2]] = mm ? median(mrate[order[i]]) : 0
            line = line sprintf("%s%s: near %s (%d run%s), far %s (%d run%s), mixed %s (%d run%s)", line == "" ? "" : "; ", label(p[2]), nm ? sprintf("%.2f M", nmed[p[2]] / 1e6) : "–", nm, nm == 1 ? "" : "s", fm ? sprintf("%.2f M", fmed[p[2]] / 1e6) : "–", fm, fm == 1 ? "" : "s", mm ? sprintf("%.2f M", mmed[p[2]] / 1e6) : "–", mm, mm == 1 ? "" : "s")
        }
        if (line != "") {
            printf "\n**Two workers by placement at N = %d** (median M atom-steps/s of the runs whose core-to-core latency was below %d ns before and after, *near*; at or above it before and after, *far*; and of the others, *mixed*): %s.", full, near_ns, line
            for (pl = 1; pl <= 3; pl++) {
                best = 0; bk = ""
                split("granular_np2 granhooke_np2 granhooke_omp2", cand, " ")
                for (c = 1; c <= 3; c++) { v = (pl == 1) ? nmed[cand[c]] : (pl == 2 ? fmed[cand[c]] : mmed[cand[c]]); if (v > best) { best = v; bk = label(cand[c]) } }
                g = (pl == 1) ? nmed["gs_sllod_t2"] : (pl == 2 ? fmed["gs_sllod_t2"] : mmed["gs_sllod_t2"])
                printf " %s: granshear sllod 2 threads / best LAMMPS on 2 (%s) = %s (target ≥ 3).", (pl == 1) ? "Near" : (pl == 2 ? "Far" : "Mixed"), bk == "" ? "none" : bk, ratio(g, best)
            }
            # granshear far against the best LAMMPS at any placement: the harder comparison
            best = 0; bk = ""
            for (c = 1; c <= 3; c++) { v = med[full, cand[c]]; if (v > best) { best = v; bk = label(cand[c]) } }
            printf " Far granshear against all runs of the best LAMMPS on 2 (%s) = %s (target ≥ 3).", bk == "" ? "none" : bk, ratio(fmed["gs_sllod_t2"], best)
            printf "\n"
        }
    }' "$raw"
    echo
    echo "### Same physics? G′ and P of the first cycle"
    echo
    echo "Lean LAMMPS integrates Newtonian Lees–Edwards (no SLLOD body force); granshear's lammps"
    echo "integrator without the body force (\`lammps_body_force = false\`) integrates the same equations"
    echo "in LAMMPS' order, and granshear sllod integrates SLLOD (G′ differs physically at these rates)."
    echo
    echo "| N | code | G′ | P | rel. diff G′ vs LAMMPS pair granular | rel. diff P |"
    echo "|---|---|---|---|---|---|"
    gp() { # cycles.csv -> "G P" of the first cycle
        grep -v '^#' "$1" | awk -F, 'NR == 1 { for (i = 1; i <= NF; i++) { if ($i ~ /^G_storage/) g = i; if ($i ~ /^P_mean/) p = i } }
                                     NR == 2 { print $g, $p }'
    }
    for n in $SIZES; do
        d="$work/n$n"
        read -r g0 p0 < <(gp "$d/an_granular_np1/cycles.csv")
        for pair in "LAMMPS lean pair granular:$d/an_granular_np1/cycles.csv" \
            "LAMMPS lean gran/hooke:$d/an_granhooke_np1/cycles.csv" \
            "granshear lammps integrator, no body force:$d/out_check/cycles.csv" \
            "granshear sllod:$d/out_gs_sllod_t1/cycles.csv"; do
            if [[ ! -f ${pair#*:} ]]; then # a run with fewer keys (KEYS_FULL) has no such row
                echo "| $n | ${pair%%:*} | – (not in this run) | – | – | – |"
                continue
            fi
            read -r g p < <(gp "${pair#*:}")
            awk -v n="$n" -v c="${pair%%:*}" -v g="$g" -v p="$p" -v g0="$g0" -v p0="$p0" \
                'function a(x) { return x < 0 ? -x : x }
                 BEGIN { printf "| %d | %s | %.10g | %.10g | %.1e | %.1e |\n", n, c, g, p, a(g - g0) / a(g0), a(p - p0) / a(p0) }'
        done
    done
} >"$OUT"
cp "$raw" "${OUT%.md}.tsv"
echo "wrote $OUT" >&2
