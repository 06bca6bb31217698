//! One-way core-to-core latency of this machine, in ns: two threads hand a cache line
//! back and forth (each waits for the other's write, then writes), and half a round trip
//! is printed (the median of 7 bursts).
//!
//! Why the benchmarks record it: on the 2-vCPU VMs the host places the two vCPUs on cores
//! that share a cache or on cores that do not, and moves them while a run goes on. Two
//! independent one-thread runs do not notice (they share no data), but a two-thread run
//! passes cache lines between its workers every step, and its speed follows this number
//! (BENCHMARKS.md, "Two threads are bimodal"). `benches/vs_lammps.sh` measures it before
//! and after every timed run, so that each two-worker result says where it ran.
//!
//!     cargo run --release --example core_latency [ROUND_TRIPS_PER_BURST]
//!
//! Prints `n/a` where fewer than two CPUs are available (the hand-off would then measure
//! the scheduler, not the caches). Threads are not pinned: two spinning threads on two
//! idle CPUs run on both. The probe stops after about a second whatever it has measured
//! (on a busy machine a hand-off can wait for a time slice).

use std::hint::spin_loop;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Instant;

/// The shared word, alone on its cache line so that nothing else moves with it.
#[repr(align(128))]
struct Line(AtomicU64);

fn main() {
    let trips: u64 = match std::env::args().nth(1) {
        None => 20_000,
        Some(a) => {
            match a.parse() {
                Ok(v) if (1..=100_000_000).contains(&v) => v,
                _ => {
                    eprintln!("error: ROUND_TRIPS_PER_BURST must be an integer in 1..=100000000, got {a:?}");
                    std::process::exit(2);
                }
            }
        }
    };
    if std::thread::available_parallelism().map_or(1, |n| n.get()) < 2 {
        println!("n/a");
        return;
    }
    let line = Arc::new(Line(AtomicU64::new(0)));
    const BURSTS: u64 = 7;
    const DONE: u64 = u64::MAX;
    let other = {
        let line = Arc::clone(&line);
        std::thread::spawn(move || {
            // Answers every odd value v with v + 1, until DONE.
            loop {
                let v = line.0.load(Ordering::Acquire);
                if v == DONE {
                    return;
                }
                if v % 2 == 1 {
                    line.0.store(v + 1, Ordering::Release);
                }
                spin_loop();
            }
        })
    };
    // A busy machine (both threads on one CPU) makes each hand-off wait for a time slice:
    // stop after a second and report what the bursts so far measured.
    let start = Instant::now();
    let mut ns = Vec::with_capacity(BURSTS as usize);
    let mut k = 0u64;
    for _ in 0..BURSTS {
        let t0 = Instant::now();
        let mut done = 0u64;
        while done < trips {
            line.0.store(2 * k + 1, Ordering::Release);
            while line.0.load(Ordering::Acquire) != 2 * k + 2 {
                spin_loop();
            }
            k += 1;
            done += 1;
            if done.is_multiple_of(64) && start.elapsed().as_secs_f64() > 1.0 {
                break;
            }
        }
        ns.push(t0.elapsed().as_secs_f64() * 1e9 / (2 * done) as f64);
        if start.elapsed().as_secs_f64() > 1.0 {
            break;
        }
    }
    line.0.store(DONE, Ordering::Release);
    other.join().expect("the answering thread panicked");
    ns.sort_by(f64::total_cmp);
    println!("{:.0}", ns[ns.len() / 2]);
}
