# Shared by the benchmark scripts (sourced, not run).

# bench_packing BIN N DIR OMEGA: the benchmarks' packing (damped relaxation with the
# scenes' drag 0.01, φ = 0.66, Hooke, seed 1, skin 0.1) exported for LAMMPS into DIR/lmp,
# unless it is already there.
bench_packing() {
    local bin=$1 n=$2 dir=$3 omega=$4
    [[ -f $dir/lmp/packing.data ]] && return 0
    mkdir -p "$dir"
    cat >"$dir/prep.toml" <<TOML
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
    "$bin" lammps export "$dir/prep.toml" --out "$dir/lmp" >/dev/null
}

# bench_scene FILE NAME INTEGRATOR GAMMA0 CYCLES DELTA OMEGA [TOP-LEVEL LINE]: the benchmarks'
# shear scene on the packing of bench_packing (DIR/lmp/packing.data, relative to FILE's
# folder): skin 0.1, cosine stage, samples every 100 steps, no plots.
bench_scene() {
    cat >"$1" <<TOML
name = "$2"
integrator = "$3"
delta = $6
${8:-}
[preparation]
method = "file"
file = "lmp/packing.data"
[neighbor]
skin = 0.1
[[stage]]
gamma0 = $4
omega = $7
cycles = $5
[output]
sample_every = 100
plots = false
TOML
}
