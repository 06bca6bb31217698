//! Time `sllod` shear steps with the hot loops on fixed domains (`md::par`, "Domains")
//! against work stealing, block by block in one process, and say for every block where
//! the host had put the vCPUs: the core-to-core latency is probed before each block
//! (`examples/core_latency.rs`' hand-off, shorter). Two-thread speed on the 2-vCPU VMs
//! follows that placement, which the guest cannot choose and which changes from minute to
//! minute, so the two schemes are compared pair of blocks by pair of blocks, within each
//! placement. Usage:
//! `RAYON_NUM_THREADS=2 cargo run --release --example domain_timing -- PACKING.data [STEPS] [BLOCKS]`
//! (STEPS per block, default 200; BLOCKS pairs, default 100). The shear is the
//! benchmarks' (cosine, γ0 = 1e-2, ω = 2π/(2000 Δt), Δt = 0.2 τ, skin 0.1), full force
//! detail every 100th step. Prints one line per block (`block scheme latency_ns
//! us_per_step`) and, per placement (near: latency < 100 ns, far: 150 ns to 100 µs; a
//! longer reading is a probe the host preempted, counted in neither), the (upper) median
//! µs per step of each scheme and the median ratio work-stealing / domains over the pairs
//! whose two probes agree. Both schemes give the same bits; the example checks that the
//! two trajectories end with the same positions.
//!
//! With a fourth argument `team`, the two schemes are instead domains in a team
//! (`par::on_team`: the other pool thread spins and takes each domain loop from thread 0)
//! against domains with one `rayon::broadcast` per loop (`par::on_pool`), printed in the
//! same columns ("team" first, then "broadcast").
use std::hint::spin_loop;
use std::path::Path;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Instant;

use granshear::md::engine::Engine;
use granshear::md::forces::Detail;
use granshear::md::integrate::{SllodLeapfrog, Stepper};
use granshear::md::order::Reorder;
use granshear::md::par::{self, on_pool};
use granshear::run::scene::Scene;
use granshear::shear::protocol::{Schedule, StageSpec, Waveform};

/// The probe's shared word, alone on its cache line.
#[repr(align(128))]
struct Line(AtomicU64);

/// One-way core-to-core latency in ns (median of up to 5 bursts of 5000 round trips).
fn probe() -> f64 {
    let line = Arc::new(Line(AtomicU64::new(0)));
    let other = Arc::clone(&line);
    let h = std::thread::spawn(move || loop {
        let v = other.0.load(Ordering::Acquire);
        if v == u64::MAX {
            return;
        }
        if v % 2 == 1 {
            other.0.store(v + 1, Ordering::Release);
        }
        spin_loop();
    });
    let (mut ns, mut k, start) = (Vec::new(), 0u64, Instant::now());
    for _ in 0..5 {
        let t0 = Instant::now();
        const TRIPS: u64 = 5000;
        for _ in 0..TRIPS {
            line.0.store(2 * k + 1, Ordering::Release);
            while line.0.load(Ordering::Acquire) != 2 * k + 2 {
                spin_loop();
            }
            k += 1;
        }
        ns.push(t0.elapsed().as_secs_f64() * 1e9 / (2 * TRIPS) as f64);
        if start.elapsed().as_secs_f64() > 0.5 {
            break;
        }
    }
    line.0.store(u64::MAX, Ordering::Release);
    h.join().expect("the answering thread panicked");
    ns.sort_by(f64::total_cmp);
    ns[ns.len() / 2]
}

fn median(mut v: Vec<f64>) -> Option<f64> {
    v.sort_by(f64::total_cmp);
    (!v.is_empty()).then(|| v[v.len() / 2])
}

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let Some(path) = a.get(1).map(Path::new) else {
        eprintln!("usage: domain_timing PACKING.data [STEPS] [BLOCKS]");
        std::process::exit(2);
    };
    let steps: u64 = a.get(2).map_or(200, |s| s.parse().expect("STEPS"));
    let blocks: usize = a.get(3).map_or(100, |s| s.parse().expect("BLOCKS"));
    let team = match a.get(4).map(String::as_str) {
        None => false,
        Some("team") => true,
        Some(other) => {
            eprintln!("domain_timing: the fourth argument may only be `team`, not {other:?}");
            std::process::exit(2);
        }
    };
    let text = format!(
        "[preparation]\nmethod = \"file\"\nfile = {:?}\n[[stage]]\ngamma0 = 1e-2\nomega = 1e-4\ncycles = 1\n",
        std::fs::canonicalize(path).expect("packing")
    );
    let scene = Scene::from_toml(&text, Path::new("domain_timing.toml")).expect("scene");
    let (eng0, _) = granshear::run::initial_engine(&scene).expect("engine");
    let sorted = Reorder::spatial(&eng0.sys).system_to_internal(&eng0.sys);
    let base = Engine::new(sorted, eng0.ff.clone(), 0.1);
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
    // [domains, work stealing]
    let mut engs = [base.clone(), base];
    let mut sts = [
        Stepper::Sllod(SllodLeapfrog::new()),
        Stepper::Sllod(SllodLeapfrog::new()),
    ];
    let names = if team {
        ["team", "broadcast"]
    } else {
        ["domains", "stealing"]
    };
    let mut k = 0u64;
    let mut rows: Vec<([f64; 2], [f64; 2])> = Vec::new();
    for b in 0..blocks {
        let mut lat = [0.0; 2];
        let mut us = [0.0; 2];
        for v in 0..2 {
            lat[v] = probe();
            par::set_domain_mode(Some(if v == 0 || team {
                par::DomainMode::Always
            } else {
                par::DomainMode::Never
            }));
            let (eng, st) = (&mut engs[v], &mut sts[v]);
            let t = Instant::now();
            let body = || {
                for s in k..k + steps {
                    eng.detail = if s % 100 == 0 {
                        Detail::Full
                    } else {
                        Detail::Lean
                    };
                    st.step(eng, &sched, s).expect("step");
                }
            };
            if team && v == 0 {
                par::on_team(body);
            } else {
                on_pool(body);
            }
            us[v] = t.elapsed().as_secs_f64() * 1e6 / steps as f64;
            println!("{b} {} {:.0} {:.1}", names[v], lat[v], us[v]);
        }
        k += steps;
        rows.push((lat, us));
    }
    par::set_domain_mode(None);
    assert!(
        engs[0].sys.pos == engs[1].sys.pos,
        "the two schemes' trajectories differ"
    );
    let threads = rayon::current_num_threads();
    println!(
        "N = {}, {threads} thread(s), {blocks} pairs of blocks of {steps} steps; same positions at the end",
        engs[0].sys.n()
    );
    for (class, lo, hi) in [("near", 0.0, 100.0), ("far", 150.0, 1e5)] {
        let inside = |l: f64| (lo..hi).contains(&l);
        let pick = |v: usize| {
            median(
                rows.iter()
                    .filter(|r| inside(r.0[v]))
                    .map(|r| r.1[v])
                    .collect(),
            )
        };
        let ratio = median(
            rows.iter()
                .filter(|r| inside(r.0[0]) && inside(r.0[1]))
                .map(|r| r.1[1] / r.1[0])
                .collect(),
        );
        let pairs = rows
            .iter()
            .filter(|r| inside(r.0[0]) && inside(r.0[1]))
            .count();
        let f = |x: Option<f64>| x.map_or("-".to_string(), |x| format!("{x:.1}"));
        println!(
            "{class}: {} {} us/step, {} {} us/step, {}/{} over {pairs} pairs {}",
            names[0],
            f(pick(0)),
            names[1],
            f(pick(1)),
            names[1],
            names[0],
            ratio.map_or("-".to_string(), |x| format!("{x:.3}"))
        );
    }
}
