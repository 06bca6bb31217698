//! Time neighbour-list builds on one stored packing, for before/after comparisons of the
//! build (the `lammps` integrator rebuilds about 1.6× as often as `sllod`, so its ratio to
//! `sllod` moves with the cost of a build). Usage:
//! `cargo run --release --example build_timing -- PACKING.data [BUILDS] [REPS] [SKIN]`.
//! Prints the median wall time of one build per grain (ns), and the pairs listed.
use std::path::Path;
use std::time::Instant;

use granshear::io::data::read_data;
use granshear::md::neighbor::NeighborList;
use granshear::md::order::Reorder;
use granshear::md::par::on_pool;

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let path = Path::new(a.get(1).expect("PACKING.data")).to_path_buf();
    let builds: usize = a.get(2).map_or(50, |s| s.parse().expect("BUILDS"));
    let reps: usize = a.get(3).map_or(7, |s| s.parse().expect("REPS"));
    let skin: f64 = a.get(4).map_or(0.1, |s| s.parse().expect("SKIN"));
    let sys0 = read_data(&path).expect("data file").system;
    let mut sys = Reorder::spatial(&sys0).system_to_internal(&sys0);
    let n = sys.n() as f64;
    let mut nl = NeighborList::new(skin);
    let mut times = Vec::new();
    on_pool(|| {
        nl.build(&mut sys).expect("build");
        for _ in 0..reps {
            let t = Instant::now();
            for _ in 0..builds {
                nl.build(&mut sys).expect("build");
            }
            times.push(t.elapsed().as_secs_f64() / builds as f64);
        }
    });
    times.sort_by(f64::total_cmp);
    let med = times[times.len() / 2];
    println!(
        "build: median {:.1} ns/grain (min {:.1}, max {:.1}; reps {reps} x {builds}), {} pairs, {:.2} per grain",
        med * 1e9 / n,
        times[0] * 1e9 / n,
        times[times.len() - 1] * 1e9 / n,
        nl.len(),
        nl.len() as f64 / n
    );
}
