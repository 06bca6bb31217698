//! granshear's side of benches/fire_vs_lammps.sh (issue 13: FIRE preparation against
//! LAMMPS `min_style fire` from the same start).
//!
//! `fire_bench fire N PHI SEED FTOL START.data`: writes the random start of a scene with
//! these N, φ and seed (the 4-species mix, exactly the placement `granshear prepare` starts
//! from) as a LAMMPS data file, relaxes it with the engine's FIRE to a largest net force
//! per grain ≤ FTOL (no kinetic-energy criterion, which LAMMPS' minimiser does not have),
//! and prints one line: `steps wall_s P Z rattlers max_force` (and the number of neighbour
//! builds on stderr).
//!
//! `fire_bench report RELAXED.data`: the same line for a configuration relaxed elsewhere
//! (steps and wall time 0), with the engine's own P and rattler-free Z, so that both codes'
//! packings are measured by one code.
//!
//! Units: reduced (m = k = d0 = 1, τ = sqrt(m d0^(1−Δ)/k)); P in k d0^(Δ−2), forces in
//! k d0^Δ.
use std::path::Path;

use granshear::io::data::write_data;
use granshear::prep::{random_system, static_report};
use granshear::run::scene::Scene;

/// A scene is a run and needs a stage; only its preparation runs here.
const STAGE: &str = "[[stage]]\ngamma0 = 1e-4\nomega = 1e-3\n";

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let usage = "usage: fire_bench fire N PHI SEED FTOL START.data | fire_bench report DATA";
    match a.get(1).map(String::as_str) {
        Some("fire") if a.len() == 7 => {
            let n: usize = a[2].parse().expect("N: a positive integer");
            let phi: f64 = a[3].parse().expect("PHI: a number");
            let seed: u64 = a[4].parse().expect("SEED: a non-negative integer");
            let ftol: f64 = a[5].parse().expect("FTOL: a number");
            let text = format!(
                "n = {n}\nphi = {phi}\nseed = {seed}\n[preparation]\nmethod = \"fire\"\n\
                 force_tolerance = {ftol:e}\nke_threshold = 1.0\nmax_steps = 10000000\n\
                 [neighbor]\nskin = 0.1\n{STAGE}"
            );
            let scene = Scene::from_toml(&text, Path::new("fire_bench.toml")).expect("scene");
            let start = random_system(n, phi, &[0.7, 0.8, 0.9, 1.0], seed);
            write_data(Path::new(&a[6]), &start, None, "fire_bench random start")
                .expect("write the start");
            let (_, r) = granshear::run::prepare(&scene, &mut |_| {}).expect("FIRE");
            println!(
                "{} {:.6} {:.17e} {:.17e} {} {:.3e}",
                r.steps, r.wall_s, r.pressure, r.z, r.rattlers, r.max_force
            );
            eprintln!("neighbour builds: {}", r.neighbor_builds);
        }
        Some("report") if a.len() == 3 => {
            let text = format!(
                "[preparation]\nmethod = \"file\"\nfile = {:?}\n[neighbor]\nskin = 0.1\n{STAGE}",
                std::fs::canonicalize(&a[2]).expect("data file")
            );
            let scene = Scene::from_toml(&text, Path::new("fire_bench.toml")).expect("scene");
            let (mut eng, _) = granshear::run::initial_engine(&scene).expect("engine");
            let r = static_report(&mut eng).expect("neighbour list");
            println!(
                "0 0 {:.17e} {:.17e} {} {:.3e}",
                r.pressure, r.z, r.rattlers, r.max_force
            );
        }
        _ => {
            eprintln!("{usage}");
            std::process::exit(2);
        }
    }
}
