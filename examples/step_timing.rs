//! Time shear steps of both integrators on one stored packing, for before/after
//! comparisons of the force kernel on a busy machine, where the criterion bench's own
//! preparation of three packings takes minutes per run. Usage:
//! `cargo run --release --example step_timing -- PACKING.data [STEPS] [REPS]`
//! (the packing, N = 4000 at φ = 0.66 from damped MD, is written first if absent).
//! Prints the median wall time per step and atom-steps/s of each integrator.
use std::path::Path;
use std::time::Instant;

use granshear::io::data::write_data;
use granshear::md::engine::Engine;
use granshear::md::integrate::{LammpsVerlet, SllodLeapfrog, Stepper};
use granshear::md::order::Reorder;
use granshear::md::par::on_pool;
use granshear::run::scene::Scene;
use granshear::shear::protocol::{Schedule, StageSpec, Waveform};

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let path = Path::new(a.get(1).map_or("packing4000.data", |s| s.as_str())).to_path_buf();
    let steps: u64 = a.get(2).map_or(400, |s| s.parse().expect("STEPS"));
    let reps: usize = a.get(3).map_or(5, |s| s.parse().expect("REPS"));
    if !path.exists() {
        let scene = Scene::from_toml(
            "n = 4000\nphi = 0.66\n[preparation]\nmethod = \"damped\"\ndrag = 0.01\n[[stage]]\ngamma0 = 1e-2\nomega = 1e-4\ncycles = 1\n",
            Path::new("step_timing.toml"),
        )
        .expect("scene");
        let (eng, _) = granshear::run::prepare(&scene, &mut |_| {}).expect("prepare");
        write_data(&path, &eng.sys, None, "step_timing packing").expect("write");
    }
    let text = format!(
        "[preparation]\nmethod = \"file\"\nfile = {:?}\n[[stage]]\ngamma0 = 1e-2\nomega = 1e-4\ncycles = 1\n",
        std::fs::canonicalize(&path).unwrap()
    );
    let scene = Scene::from_toml(&text, Path::new("step_timing.toml")).expect("scene");
    let (eng0, _) = granshear::run::initial_engine(&scene).expect("engine");
    let sorted = Reorder::spatial(&eng0.sys).system_to_internal(&eng0.sys);
    let base = Engine::new(sorted, eng0.ff.clone(), 0.2);
    let sched = Schedule::new(
        0.2,
        &[StageSpec {
            waveform: Waveform::Cosine,
            gamma0: 1e-2,
            omega: 1e-4,
            cycles: 1,
            warmup: 0,
        }],
    );
    let n = base.sys.n() as f64;
    for name in ["sllod", "lammps_order"] {
        let mut times = Vec::new();
        for _ in 0..reps {
            let mut eng = base.clone();
            let mut st = if name == "sllod" {
                Stepper::Sllod(SllodLeapfrog::new())
            } else {
                LammpsVerlet::to_lab_frame(&mut eng, &sched);
                Stepper::Lammps(LammpsVerlet::new(true))
            };
            on_pool(|| {
                for k in 0..20 {
                    st.step(&mut eng, &sched, k).expect("step");
                }
                let t = Instant::now();
                for k in 20..20 + steps {
                    st.step(&mut eng, &sched, k).expect("step");
                }
                times.push(t.elapsed().as_secs_f64() / steps as f64);
            });
        }
        times.sort_by(f64::total_cmp);
        let med = times[times.len() / 2];
        println!(
            "{name}: median {:.3} us/step, {:.4e} atom-steps/s (reps {reps} x {steps} steps)",
            med * 1e6,
            n / med
        );
    }
}
