//! Time shear steps of both integrators on one stored packing, interleaved: block k of
//! `sllod` is followed at once by block k of the `lammps` integrator, each integrator
//! carrying its own trajectory on from block to block, so that both sample the same state
//! of a shared, drifting host. The ratio of the two is taken block pair by block pair,
//! which is steadier than the ratio of two medians measured minutes apart. Usage:
//! `cargo run --release --example step_timing -- PACKING.data [STEPS] [BLOCKS] [SKIN]`
//! (STEPS per block, default 500; BLOCKS 20; skin 0.1). The shear is the benchmarks'
//! cosine, γ0 = 1e-2, ω = 2π/(2000 Δt), Δt = 0.2 τ, Hooke, with full force detail on
//! every 100th step and lean evaluations between, as a run takes them; the packing,
//! N = 4000 at φ = 0.66 from damped MD, is written first if absent (`benches/integrators.sh`
//! runs it on the benchmarks' packing). Prints, per integrator, the
//! median time per step and atom-steps/s, the list builds per 1000 steps (and the
//! `lammps` integrator's re-neighbourings, on LAMMPS' schedule), and the median
//! and range of the per-block ratio `sllod` time / `lammps` time (the issue's
//! "`lammps` integrator within 15 % of `sllod`" is this ratio ≥ 0.87).
use std::path::Path;
use std::time::Instant;

use granshear::io::data::write_data;
use granshear::md::engine::Engine;
use granshear::md::forces::Detail;
use granshear::md::integrate::{LammpsVerlet, SllodLeapfrog, Stepper};
use granshear::md::order::Reorder;
use granshear::md::par::on_pool;
use granshear::run::scene::Scene;
use granshear::shear::protocol::{Schedule, StageSpec, Waveform};

const STAGE: &str = "[[stage]]\ngamma0 = 1e-2\nomega = 1e-4\ncycles = 1\n";

/// One step as a run takes it: full force detail on sample steps (every 100), lean ones
/// between (`run::pipeline`).
fn step(st: &mut Stepper, eng: &mut Engine, sched: &Schedule, k: u64) {
    eng.detail = if k.is_multiple_of(100) {
        Detail::Full
    } else {
        Detail::Lean
    };
    st.step(eng, sched, k).expect("step");
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let path = Path::new(a.get(1).map_or("packing4000.data", |s| s.as_str())).to_path_buf();
    let steps: u64 = a.get(2).map_or(500, |s| s.parse().expect("STEPS"));
    let blocks: usize = a.get(3).map_or(20, |s| s.parse().expect("BLOCKS"));
    let skin: f64 = a.get(4).map_or(0.1, |s| s.parse().expect("SKIN"));
    if !path.exists() {
        let text = format!(
            "n = 4000\nphi = 0.66\n[preparation]\nmethod = \"damped\"\ndrag = 0.01\n{STAGE}"
        );
        let scene = Scene::from_toml(&text, Path::new("step_timing.toml")).expect("scene");
        let (eng, _) = granshear::run::prepare(&scene, &mut |_| {}).expect("prepare");
        write_data(&path, &eng.sys, None, "step_timing packing").expect("write");
    }
    let text = format!(
        "[preparation]\nmethod = \"file\"\nfile = {:?}\n{STAGE}",
        std::fs::canonicalize(&path).unwrap()
    );
    let scene = Scene::from_toml(&text, Path::new("step_timing.toml")).expect("scene");
    let (eng0, _) = granshear::run::initial_engine(&scene).expect("engine");
    let sorted = Reorder::spatial(&eng0.sys).system_to_internal(&eng0.sys);
    let base = Engine::new(sorted, eng0.ff.clone(), skin);
    let dt = 0.2;
    let sched = Schedule::new(
        dt,
        &[StageSpec {
            waveform: Waveform::Cosine,
            gamma0: 1e-2,
            omega: 2.0 * std::f64::consts::PI / (2000.0 * dt),
            cycles: 1_000_000,
            warmup: 0,
        }],
    );
    let n = base.sys.n() as f64;
    let mut eng_s = base.clone();
    let mut st_s = Stepper::Sllod(SllodLeapfrog::new());
    let mut eng_l = base.clone();
    LammpsVerlet::to_lab_frame(&mut eng_l, &sched);
    let mut st_l = Stepper::Lammps(LammpsVerlet::new(true));
    let (mut ts, mut tl, mut ratio) = (Vec::new(), Vec::new(), Vec::new());
    let (b_s0, b_l0, k0) = (eng_s.nl.builds, eng_l.nl.builds, 20);
    on_pool(|| {
        for k in 0..k0 {
            step(&mut st_s, &mut eng_s, &sched, k);
            step(&mut st_l, &mut eng_l, &sched, k);
        }
        let mut k = k0;
        for _ in 0..blocks {
            let t = Instant::now();
            for s in k..k + steps {
                step(&mut st_s, &mut eng_s, &sched, s);
            }
            let a = t.elapsed().as_secs_f64() / steps as f64;
            let t = Instant::now();
            for s in k..k + steps {
                step(&mut st_l, &mut eng_l, &sched, s);
            }
            let b = t.elapsed().as_secs_f64() / steps as f64;
            k += steps;
            ts.push(a);
            tl.push(b);
            ratio.push(a / b);
        }
    });
    let total = (k0 + blocks as u64 * steps) as f64;
    let threads = rayon::current_num_threads();
    println!("N = {n}, skin {skin}, {threads} thread(s), {blocks} blocks of {steps} steps");
    for (name, t, b) in [
        ("sllod", &mut ts, eng_s.nl.builds - b_s0),
        ("lammps", &mut tl, eng_l.nl.builds - b_l0),
    ] {
        let med = median(t);
        println!(
            "{name}: median {:.1} us/step ({:.2} ns/atom-step), {:.3e} atom-steps/s, {:.1} rebuilds/1000 steps",
            med * 1e6,
            med * 1e9 / n,
            n / med,
            1000.0 * b as f64 / total
        );
    }
    if let Stepper::Lammps(lv) = &st_l {
        // LAMMPS' own schedule, which fixes the wraps; the list builds above are the list's.
        println!(
            "lammps: {:.1} re-neighbourings/1000 steps, {:.1} of them keeping the list, {:.1} list builds between",
            1000.0 * lv.reneighbors as f64 / total,
            1000.0 * lv.kept as f64 / total,
            1000.0 * lv.between as f64 / total
        );
    }
    let med = median(&mut ratio);
    println!(
        "sllod / lammps time per block: median {med:.3}, range {:.3} - {:.3}",
        ratio[0],
        ratio[ratio.len() - 1]
    );
}
