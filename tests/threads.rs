//! The force kernel and both explicit integrators give the same bits on 1, 2, 3 and 4
//! threads (3 and 4 oversubscribe the 2-core machines), at a size where every parallel
//! loop splits (6400 grains = 100 chunks of 64, at least 24 a task, so up to four tasks),
//! with the step loop alternating lean and full force evaluations; and a lean evaluation
//! gives the bits of a full one in everything it computes. tests/determinism.rs checks the
//! same through the CLI (FIRE, SLLOD, resume) with full evaluations at every step; this
//! file covers the LAMMPS-order integrator and the lean kernel variant. On several threads
//! every run is made twice, with the hot loops on fixed domains (the default, `md::par`)
//! and with work stealing, and each is checked to have run as named: 6400 grains make two
//! to four domains, so the exchanges between domains run in both directions. Two threads
//! also run as a team (`par::on_team_in`: the domain loops handed to a spinning thread
//! instead of one `rayon::broadcast` each), checked to have broadcast no loop.

use granshear::md::contact::Normal;
use granshear::md::engine::{DashpotVelocity, Engine};
use granshear::md::forces::{Detail, ForceField, PairSums};
use granshear::md::integrate::{LammpsVerlet, SllodLeapfrog, Stepper};
use granshear::md::order::Reorder;
use granshear::md::par;
use granshear::prep::random_system;
use granshear::shear::protocol::{Schedule, StageSpec, Waveform};

const N: usize = 6400;
const STEPS: u64 = 40;

fn start() -> Engine {
    // Random placement at φ = 0.64 (overlaps up to ~a diameter), small Δt and strong
    // damping so that the first steps stay finite.
    let sys = random_system(N, 0.64, &[0.7, 0.8, 0.9, 1.0], 5);
    let sorted = Reorder::spatial(&sys).system_to_internal(&sys);
    Engine::new(sorted, ForceField::paper(Normal::Hooke, 1.0, 2.0), 0.2)
}

fn sched() -> Schedule {
    Schedule::new(
        0.02,
        &[StageSpec {
            waveform: Waveform::Cosine,
            gamma0: 0.5,
            omega: 0.5,
            cycles: 1,
            warmup: 0,
        }],
    )
}

/// Everything a run reads from the MD core, as bits: per-step sums and the final state;
/// the pool threads that ran chunks, and whether a loop ran on domains.
fn fingerprint(mk: fn() -> Stepper) -> (Vec<u64>, u32, bool) {
    let mut eng = start();
    let sched = sched();
    let mut st = mk();
    if let Stepper::Lammps(_) = st {
        LammpsVerlet::to_lab_frame(&mut eng, &sched);
    }
    let mut bits = Vec::new();
    par::reset_workers_seen();
    par::on_pool(|| {
        for n in 0..STEPS {
            eng.detail = if n % 3 == 0 {
                Detail::Full
            } else {
                Detail::Lean
            };
            let o = st.step(&mut eng, &sched, n).expect("step");
            let p = o.pair;
            assert!(p.energy.is_finite() && o.kinetic[0].is_finite(), "step {n}");
            let shown = if eng.detail == Detail::Full { 6 } else { 4 };
            bits.extend(p.virial[..shown].iter().map(|v| v.to_bits()));
            bits.extend([p.energy.to_bits(), p.contacts, p.max_overlap.to_bits()]);
            bits.extend(o.kinetic.iter().map(|v| v.to_bits()));
            if eng.detail == Detail::Full {
                bits.extend(eng.last_contacts().iter().map(|&(i, j)| (i * N + j) as u64));
            }
        }
    });
    for v in eng.sys.pos.iter().chain(&eng.sys.mom).chain(&eng.force) {
        bits.extend(v.iter().map(|x| x.to_bits()));
    }
    bits.push(eng.nl.builds);
    (bits, par::workers_seen(), par::domains_seen())
}

/// One test function: the worker counter is process-wide, so no other test may run force
/// loops beside it.
#[test]
fn one_to_four_threads_give_identical_bits_and_lean_equals_full() {
    lean_evaluation_gives_the_bits_of_a_full_one();
    for (name, mk) in [
        (
            "sllod",
            (|| Stepper::Sllod(SllodLeapfrog::new())) as fn() -> Stepper,
        ),
        ("lammps", || Stepper::Lammps(LammpsVerlet::new(true))),
    ] {
        let mut reference = None;
        // (threads, domains, team): a team (`par::on_team_in`) needs a CPU per thread.
        let cpus = std::thread::available_parallelism().map_or(1, |n| n.get());
        let mut runs = vec![
            (1, true, false),
            (2, true, false),
            (2, false, false),
            (3, true, false),
            (3, false, false),
            (4, true, false),
            (4, false, false),
        ];
        if cpus >= 2 {
            runs.insert(1, (2, true, true));
        }
        for (threads, domains, team) in runs {
            par::set_domain_mode(Some(if domains {
                par::DomainMode::Always
            } else {
                par::DomainMode::Never
            }));
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            let run = || {
                if team {
                    par::on_team_in(&pool, || fingerprint(mk))
                } else {
                    pool.install(|| fingerprint(mk))
                }
            };
            let (mut bits, mut seen, mut on_domains) = run();
            // On a loaded machine a pool thread may not be scheduled during a whole
            // (short) run, so that another one steals every task: such a run proves
            // nothing about the split, and is repeated (its bits are checked too).
            let mut tries = 1;
            while threads > 1 && seen < 2 && tries < 10 {
                let (b, s, d) = run();
                assert!(b == bits, "{name}: {threads} threads, two runs differ");
                (bits, seen, on_domains) = (b, s, d);
                tries += 1;
            }
            let broadcasts = par::broadcast_loops();
            par::set_domain_mode(None);
            let how = match (domains, team) {
                (true, true) => "domains in a team",
                (true, false) => "domains",
                _ => "work stealing",
            };
            if team {
                assert_eq!(broadcasts, 0, "{name}: the team ran every domain loop");
            } else if domains && threads > 1 {
                assert!(broadcasts > 0, "{name}: {threads} threads, broadcasts ran");
            }
            println!(
                "{name}, {threads} threads, {how}: {seen} pool threads ran chunks ({tries} runs)"
            );
            if threads > 1 {
                assert!(
                    seen >= 2,
                    "{name}: {threads} threads, only {seen} ran chunks in {tries} runs"
                );
                assert_eq!(
                    on_domains, domains,
                    "{name}: {threads} threads, {how} not run"
                );
            } else {
                assert_eq!(seen, 1, "{name}: one thread, but {seen} ran chunks");
                assert!(!on_domains, "{name}: one thread ran on domains");
            }
            match &reference {
                None => reference = Some(bits),
                Some(r) => assert!(
                    *r == bits,
                    "{name}: {threads} threads ({how}) differ from 1"
                ),
            }
        }
    }
}

fn lean_evaluation_gives_the_bits_of_a_full_one() {
    let mut eng = start();
    eng.refresh_neighbors().unwrap();
    let dash = DashpotVelocity::Peculiar { rate: 0.3 };
    eng.sys
        .mom
        .iter_mut()
        .enumerate()
        .for_each(|(i, p)| *p = [(i % 7) as f64 * 0.01, -((i % 5) as f64) * 0.02, 0.003]);
    let full: PairSums = eng.compute_forces(dash);
    let f_full = eng.force.clone();
    let contacts = eng.last_contacts();
    eng.detail = Detail::Lean;
    let lean = eng.compute_forces(dash);
    assert_eq!(eng.force, f_full, "forces differ");
    assert_eq!(lean.virial[..4], full.virial[..4]);
    assert!(lean.virial[4].is_nan() && lean.virial[5].is_nan());
    assert!(full.virial[4].is_finite() && full.virial[5].is_finite());
    assert_eq!(
        (lean.energy, lean.contacts, lean.max_overlap),
        (full.energy, full.contacts, full.max_overlap)
    );
    assert_eq!(contacts.len() as u64, full.contacts);
    assert!(full.contacts > N as u64, "{} contacts", full.contacts);
}
