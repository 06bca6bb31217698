//! Criterion benchmark of one shear step (forces, kick, drift, neighbour test) of both
//! integrators on relaxed packings at φ = 0.66, Δ = 1, in the spatial memory order a run
//! uses. Report atom-steps/s = N / (time per step). Run: `cargo bench --bench step` (add
//! `-- --quick` for a short run; RAYON_NUM_THREADS=1 for one core).
use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};

use granshear::md::contact::Normal;
use granshear::md::engine::Engine;
use granshear::md::forces::ForceField;
use granshear::md::integrate::{LammpsVerlet, SllodLeapfrog, Stepper};
use granshear::md::order::Reorder;
use granshear::md::par::on_pool;
use granshear::prep::{random_system, relax, Relaxer};
use granshear::run::scene::Preparation;
use granshear::shear::protocol::{Schedule, StageSpec, Waveform};

fn packing(n: usize) -> Engine {
    let sys = random_system(n, 0.66, &[0.7, 0.8, 0.9, 1.0], 1);
    let mut eng = Engine::new(sys, ForceField::paper(Normal::Hooke, 1.0, 1.0), 0.2);
    let prep = Preparation {
        drag: 0.01,
        ..Preparation::default()
    };
    on_pool(|| relax(&mut eng, Relaxer::Damped, &prep, 0.2, |_, _| {})).expect("packing relaxes");
    // As a run does before shearing: grains renumbered in spatial order (src/order.rs).
    let sorted = Reorder::spatial(&eng.sys).system_to_internal(&eng.sys);
    Engine::new(sorted, eng.ff.clone(), 0.2)
}

fn bench(c: &mut Criterion) {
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
    let mut g = c.benchmark_group("shear_step");
    for n in [1000usize, 4000, 16000] {
        let base = packing(n);
        g.throughput(Throughput::Elements(n as u64));
        for (name, mk) in [
            (
                "sllod",
                (|| Stepper::Sllod(SllodLeapfrog::new())) as fn() -> Stepper,
            ),
            ("lammps_order", || Stepper::Lammps(LammpsVerlet::new(true))),
        ] {
            g.bench_with_input(BenchmarkId::new(name, n), &n, |b, _| {
                let mut eng = base.clone();
                let mut st = mk();
                if let Stepper::Lammps(_) = st {
                    LammpsVerlet::to_lab_frame(&mut eng, &sched);
                }
                let mut k = 0u64;
                on_pool(|| {
                    b.iter(|| {
                        st.step(&mut eng, &sched, k).expect("step");
                        k += 1;
                    })
                });
            });
        }
    }
    g.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20);
    targets = bench
}
criterion_main!(benches);
