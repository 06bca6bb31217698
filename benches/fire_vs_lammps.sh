#!/usr/bin/env bash
# FIRE preparation, granshear against LAMMPS `min_style fire`, from the same random starts
# (issue 13): benches/fire_vs_lammps.sh [SEEDS...]   (default seeds 1 2 3 4 5)
# For each seed, examples/fire_bench writes the random start of N grains at phi (the
# 4-species mix, as `granshear prepare` places them) and relaxes it with granshear's FIRE;
# LAMMPS relaxes the same file with lammps_inputs/tools/in.fire_relax (the same FIRE
# parameters, no dashpot, min_modify norm max, etol 0). granshear's time is its FIRE wall
# time, LAMMPS' the minimiser's "Loop time" (setup excluded in both), both on THREADS = 1.
# P and Z (rattlers removed) of both relaxed packings are measured by granshear's code
# (fire_bench report). Writes benches/results/fire_vs_lammps.md (OUT).
set -euo pipefail
cd "$(dirname "$0")/.."
N=${N:-16000}
PHI=${PHI:-0.66}
FTOL=${FTOL:-1e-10}
OUT=${OUT:-benches/results/fire_vs_lammps.md}
work=${WORK:-$(mktemp -d)}
seeds=("$@")
[[ ${#seeds[@]} -gt 0 ]] || seeds=(1 2 3 4 5)
# shellcheck disable=SC2034
mkdir -p "$work" "$(dirname "$OUT")"
cargo build --release --example fire_bench >/dev/null 2>&1
fb=target/release/examples/fire_bench
rows=$work/rows.tsv
# REPORT_ONLY=1: no runs, the report from the rows.tsv already in WORK.
[[ -n ${REPORT_ONLY:-} ]] && seeds=()
[[ -n ${REPORT_ONLY:-} ]] || : >"$rows"
for s in "${seeds[@]}"; do
    l0=$(cut -d' ' -f1 /proc/loadavg)
    read -r g_steps g_s g_p g_z g_rat g_f < <(RAYON_NUM_THREADS=1 "$fb" fire "$N" "$PHI" "$s" "$FTOL" "$work/start_$s.data")
    l1=$(cut -d' ' -f1 /proc/loadavg)
    OMP_NUM_THREADS=1 scripts/lmp -in lammps_inputs/tools/in.fire_relax -var data "$work/start_$s.data" \
        -var ftol "$FTOL" -var out "$work/lammps_$s.data" -log none -screen "$work/lammps_$s.screen" >/dev/null
    l_s=$(awk '/^Loop time of/ { print $4; exit }' "$work/lammps_$s.screen")
    l_steps=$(awk '/Iterations, force evaluations/ { print $5; exit }' "$work/lammps_$s.screen")
    l_stop=$(awk -F' = ' '/Stopping criterion/ { print $2; exit }' "$work/lammps_$s.screen")
    read -r _ _ l_p l_z l_rat l_f < <("$fb" report "$work/lammps_$s.data")
    printf '%s\t%s\t%s\t%s\t%s\t%s\t%s\t%s\t%s\t%s\t%s\t%s\t%s\t%s\t%s\n' "$s" "$g_steps" "$g_s" "$g_p" "$g_z" "$g_rat" "$g_f" \
        "$l_steps" "$l_s" "$l_p" "$l_z" "$l_rat" "$l_f" "$l0 $l1" "$l_stop" >>"$rows"
    echo "  seed $s: granshear $g_steps steps ${g_s} s, LAMMPS $l_steps steps ${l_s} s ($l_stop)" >&2
done
# (awk reads to the end: an early exit would break lmp's pipe under pipefail)
lver=$(scripts/lmp -h | awk '/^Large-scale/ && !d { sub(/.*Simulator - /, ""); print; d = 1 }')
commit=$(git rev-parse --short HEAD)
git diff --quiet HEAD -- src examples 2>/dev/null || commit="$commit, uncommitted changes"
python3 - "$rows" "$N" "$PHI" "$FTOL" "$lver" "$commit" "$(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | sed 's/^ //')" >"$OUT" <<'PY'
import sys, statistics as st, math, datetime
rows = [l.rstrip("\n").split("\t") for l in open(sys.argv[1]) if l.strip()]
n, phi, ftol, lver, commit, cpu = sys.argv[2:8]
def col(i): return [float(r[i]) for r in rows]
def mse(v):
    m = st.mean(v)
    return m, (st.stdev(v) / math.sqrt(len(v)) if len(v) > 1 else float("nan"))
print("<!-- written by benches/fire_vs_lammps.sh; do not edit by hand -->")
now = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
print(f"Measured {now} on 2 cores ({cpu}), LAMMPS ({lver}), granshear 0.1.0 ({commit}).")
print(f"N = {n}, phi = {phi}, Hooke k = 1, no dashpot, one thread / one rank; stop at the largest force "
      f"<= {ftol} k d0 (granshear: per-grain |F|; LAMMPS: min_modify norm max, the largest component). "
      "Times: granshear's FIRE wall time, LAMMPS' minimiser Loop time. P in k d0^(Delta-2), Z without rattlers "
      "(grains with < 4 contacts, removed repeatedly), both measured on each relaxed packing by granshear's code.")
print()
print("| seed | granshear steps | granshear s | LAMMPS steps | LAMMPS s | time ratio | P granshear | P LAMMPS | Z granshear | Z LAMMPS | rattlers g / L | load before g, L |")
print("|---|---|---|---|---|---|---|---|---|---|---|---|")
for r in rows:
    print(f"| {r[0]} | {r[1]} | {float(r[2]):.2f} | {r[7]} | {float(r[8]):.2f} | {float(r[8])/float(r[2]):.2f} | "
          f"{float(r[3]):.5e} | {float(r[9]):.5e} | {float(r[4]):.4f} | {float(r[10]):.4f} | {r[5]} / {r[11]} | {r[13]} |")
gt, lt = col(2), col(8)
gs, ls = col(1), col(7)
ratio = st.median(lt) / st.median(gt)
per_step = (st.median([l / s for l, s in zip(lt, ls)]) / st.median([g / s for g, s in zip(gt, gs)]))
print()
print(f"**Time:** median LAMMPS / median granshear = {ratio:.2f} (target >= 5); per FIRE step "
      f"(median of time/steps) {per_step:.2f}. Steps differ because the two FIRE codes take different paths "
      "from the same start (LAMMPS' FIRE 2.0 also delays its first time-step growth).")
print()
print("| quantity | granshear mean ± s.e. | LAMMPS mean ± s.e. | difference / combined s.e. | within 2 combined s.e. |")
print("|---|---|---|---|---|")
for name, gi, li in [("P", 3, 9), ("Z", 4, 10)]:
    (gm, ge), (lm, le) = mse(col(gi)), mse(col(li))
    comb = math.hypot(ge, le)
    z = abs(gm - lm) / comb if comb > 0 else float("inf")
    print(f"| {name} | {gm:.5e} ± {ge:.2e} | {lm:.5e} ± {le:.2e} | {z:.2f} | {'yes' if z <= 2 else 'no'} |")
stops = sorted(set(r[14] for r in rows))
print()
print(f"LAMMPS stopping criterion: {', '.join(stops)}; {len(rows)} seeds.")
PY
cat "$OUT"
