//! A shear step allocates nothing on the heap between neighbour builds (and the `lammps`
//! integrator's re-neighbourings): every integrator,
//! both laws, lean and full force evaluations, on one thread, on two threads with work
//! stealing and on two fixed domains (`md::par`, "Domains"), inside a team
//! (`par::on_team_in`, how a run steps) and outside one. The one exception is rayon's,
//! outside a team: each loop run on domains is one `rayon::broadcast`, which collects its
//! per-thread jobs in a `Vec`; so on domains a step may allocate at most once per domain
//! loop (`par::domain_loops`), and any allocation of granshear's own pushes the count past
//! that; in a team a step must allocate nothing at all. Measured: 0 allocations per step
//! on one thread, with work stealing and in a team; on two domains outside a team exactly
//! one per domain loop (4 per `sllod` and `trapezoid` step, 5 per `lammps` step), all of
//! them rayon's.
//!
//! The counting allocator is this test binary's global allocator, so the file holds this
//! one test: another running beside it would be counted too.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicU64, Ordering};

use granshear::md::contact::Normal;
use granshear::md::engine::Engine;
use granshear::md::forces::{Detail, ForceField};
use granshear::md::integrate::{LammpsVerlet, SllodLeapfrog, Stepper, TrapezoidLeapfrog};
use granshear::md::order::Reorder;
use granshear::md::par::{self, DomainMode};
use granshear::prep::random_system;
use granshear::shear::protocol::{Schedule, StageSpec, Waveform};

struct Counting;

static ALLOCS: AtomicU64 = AtomicU64::new(0);

// SAFETY: forwards to the system allocator; the count has no effect on the memory.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: the caller's contract, passed on.
        unsafe { System.alloc(l) }
    }
    unsafe fn alloc_zeroed(&self, l: Layout) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: as above.
        unsafe { System.alloc_zeroed(l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, size: usize) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: as above.
        unsafe { System.realloc(p, l, size) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        // SAFETY: as above.
        unsafe { System.dealloc(p, l) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// 6400 grains: 100 chunks, so two domains of 50 (and work stealing splits too).
const N: usize = 6400;
const WARM: u64 = 100;
const MEASURED: u64 = 150;

/// Neighbour builds, and the `lammps` integrator's re-neighbourings (LAMMPS' times, at
/// which it re-wraps the list it keeps: `NeighborList::rewrap`); both may allocate.
fn list_events(st: &Stepper, eng: &Engine) -> u64 {
    let renb = match st {
        Stepper::Lammps(l) => l.reneighbors,
        _ => 0,
    };
    eng.nl.builds + renb
}

/// Allocations and domain loops over the measured steps with no list event
/// ([`list_events`]), and how many such steps there were.
fn count(
    threads: usize,
    mode: DomainMode,
    team: bool,
    law: Normal,
    mk: fn() -> Stepper,
) -> (u64, u64, u64) {
    par::set_domain_mode(Some(mode));
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .expect("pool");
    let body = || {
        let sys = random_system(N, 0.64, &[0.7, 0.8, 0.9, 1.0], 5);
        let sorted = Reorder::spatial(&sys).system_to_internal(&sys);
        let mut eng = Engine::new(sorted, ForceField::paper(law, 1.0, 2.0), 0.2);
        let sched = Schedule::new(
            0.02,
            &[StageSpec {
                waveform: Waveform::Cosine,
                gamma0: 0.05,
                omega: 0.05,
                cycles: 1,
                warmup: 0,
            }],
        );
        let mut st = mk();
        if let Stepper::Lammps(_) = st {
            LammpsVerlet::to_lab_frame(&mut eng, &sched);
        }
        for n in 0..WARM {
            st.step(&mut eng, &sched, n).expect("warm-up step");
        }
        let (mut allocs, mut loops, mut steps) = (0, 0, 0);
        for n in WARM..WARM + MEASURED {
            // As the step loop asks: a full evaluation on sample steps, lean between.
            eng.detail = if n % 10 == 0 {
                Detail::Full
            } else {
                Detail::Lean
            };
            let events = list_events(&st, &eng);
            par::reset_workers_seen();
            let a0 = ALLOCS.load(Ordering::Relaxed);
            let o = st.step(&mut eng, &sched, n).expect("step");
            let a = ALLOCS.load(Ordering::Relaxed) - a0;
            assert!(o.pair.energy.is_finite(), "step {n}");
            if list_events(&st, &eng) == events {
                allocs += a;
                loops += par::domain_loops();
                steps += 1;
            }
        }
        par::set_domain_mode(None);
        (allocs, loops, steps)
    };
    if team {
        par::on_team_in(&pool, body)
    } else {
        pool.install(body)
    }
}

#[test]
fn a_step_between_builds_allocates_nothing_but_rayons_broadcast_jobs() {
    type Make = fn() -> Stepper;
    let steppers: [(&str, Make); 3] = [
        ("sllod", || Stepper::Sllod(SllodLeapfrog::new())),
        ("lammps", || Stepper::Lammps(LammpsVerlet::new(true))),
        ("trapezoid", || Stepper::Trapezoid(TrapezoidLeapfrog::new())),
    ];
    for (name, mk) in steppers {
        for law in [Normal::Hooke, Normal::Hertz] {
            let cpus = std::thread::available_parallelism().map_or(1, |n| n.get());
            let mut cases = vec![
                (1, DomainMode::Auto, false),
                (2, DomainMode::Never, false),
                (2, DomainMode::Always, false),
            ];
            if cpus >= 2 {
                cases.push((2, DomainMode::Always, true));
            }
            for (threads, mode, team) in cases {
                let (allocs, loops, steps) = count(threads, mode, team, law, mk);
                let how = if team { " in a team" } else { "" };
                eprintln!(
                    "{name} {law:?}, {threads} threads {mode:?}{how}: {allocs} allocations, \
                     {loops} domain loops in {steps} steps without a list event"
                );
                if team {
                    assert_eq!(allocs, 0, "{name} {law:?}: a team step allocated");
                }
                assert!(
                    steps >= MEASURED / 2,
                    "{name}: only {steps} steps without a list event"
                );
                if mode == DomainMode::Always {
                    assert!(loops >= steps, "{name}: the domains ran ({loops} loops)");
                } else {
                    assert_eq!(loops, 0, "{name}: no domain loops with {mode:?}");
                }
                assert!(
                    allocs <= loops,
                    "{name} {law:?}, {threads} threads {mode:?}: {allocs} heap allocations in \
                     {steps} steps, more than the {loops} of rayon's broadcasts"
                );
            }
        }
    }
}
