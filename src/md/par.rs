//! Running the step loop on the thread pool.
//!
//! A parallel loop started from a thread outside rayon's pool is injected into the pool
//! and the caller blocks on a latch until it is done: a round trip through the kernel for
//! every parallel region, several per step. Running the whole step loop on a worker
//! thread instead makes each region a cheap work-stealing `join`, and a region too small
//! to split (`neighbor::MIN_TASK_CHUNKS`) runs inline. Results do not depend on where the
//! loop runs: every reduction is combined in a fixed chunk order.
//!
//! **Domains.** The hot loops of a step (the SIMD force evaluation, `sllod`'s kick and
//! drift, which also measures the next rebuild test's displacement, the rebuild test's own
//! sweep where an integrator needs one, the `lammps` integrator's two sweeps; not the
//! neighbour build)
//! do not use work stealing when the pool has several threads:
//! each thread owns a fixed, contiguous range of chunks (its *domain*) in every one of them
//! ([`domains`], [`on_domains`]), so that what it writes it reads again itself, from its
//! own caches. With stealing, the chunks a thread runs change from loop to loop, and every
//! line another thread wrote last is a transfer between cores; where the host puts the two
//! vCPUs on cores that share no cache (about 200 ns core to core), those transfers made a
//! two-thread step about twice as long as at near placement, every loop slowed alike
//! (BENCHMARKS.md §1, "Domains"). What one domain needs of another's grains (positions and
//! momenta of the partners across the boundary, pair forces of the pairs it shares) is
//! copied once per step through buffers written and read in order (`forces::domain`),
//! as LAMMPS' MPI ranks exchange their ghost atoms. Results do not change: the same
//! operations on the same values, partials combined in chunk order.
//!
//! **Teams.** A domain loop is one `rayon::broadcast`, between which rayon's idle threads
//! sleep; a run instead holds the pool's threads for its whole length ([`on_team`]), the
//! other threads spinning for the loops thread 0 hands them, as MPI ranks poll.

use std::ops::Range;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Mutex, OnceLock};

use rayon::iter::MinLen;
use rayon::prelude::*;
use rayon::slice::{Chunks, ChunksMut};

/// Grains per chunk: the unit of every parallel loop over grains and of every partial sum.
/// Fixed, so that the work split never depends on the thread count.
pub const CHUNK: usize = 64;

/// Fewest chunks a parallel task takes: small systems then run inline on the calling
/// thread, where waking a second thread would cost more than the work. Splitting never
/// changes results, since chunk partials are always combined in chunk order.
pub const MIN_TASK_CHUNKS: usize = 24;

/// The one chunking policy of the engine: `v` in chunks of [`CHUNK`] grains as a parallel
/// iterator whose tasks take at least [`MIN_TASK_CHUNKS`] chunks. Zip further per-grain
/// arrays onto it (`.zip(par::chunks(&b))`, `.zip(partials.par_iter_mut())`): a zip keeps
/// the larger minimum length of its parts, so the policy holds for the whole loop.
pub fn chunks<T: Sync>(v: &[T]) -> MinLen<Chunks<'_, T>> {
    v.par_chunks(CHUNK).with_min_len(MIN_TASK_CHUNKS)
}

/// [`chunks`] of a mutable array.
pub fn chunks_mut<T: Send>(v: &mut [T]) -> MinLen<ChunksMut<'_, T>> {
    v.par_chunks_mut(CHUNK).with_min_len(MIN_TASK_CHUNKS)
}

/// Rows of `width` slots per grain, [`CHUNK`] grains' rows at a time (the neighbour list's
/// layout), with the same policy.
pub fn rows<T: Sync>(v: &[T], width: usize) -> MinLen<Chunks<'_, T>> {
    v.par_chunks(CHUNK * width).with_min_len(MIN_TASK_CHUNKS)
}

/// [`rows`] of a mutable array.
pub fn rows_mut<T: Send>(v: &mut [T], width: usize) -> MinLen<ChunksMut<'_, T>> {
    v.par_chunks_mut(CHUNK * width)
        .with_min_len(MIN_TASK_CHUNKS)
}

/// One bit per pool thread (index mod 64) that has run a chunk of a split parallel loop.
static WORKERS: AtomicU64 = AtomicU64::new(0);

/// Record that the calling pool thread ran a chunk (a read of a shared word after the
/// first time, so no cache-line traffic in the hot loop).
#[inline]
pub fn mark_worker() {
    if let Some(i) = rayon::current_thread_index() {
        let bit = 1u64 << (i % 64);
        if WORKERS.load(Ordering::Relaxed) & bit == 0 {
            WORKERS.fetch_or(bit, Ordering::Relaxed);
        }
    }
}

/// How many distinct pool threads have run chunks of the integrator's loops in this
/// process: the evidence, for the thread-identity tests, that the work really split.
pub fn workers_seen() -> u32 {
    WORKERS.load(Ordering::Relaxed).count_ones()
}

/// Forget the threads seen so far, so that a test can ask about one pool at a time.
pub fn reset_workers_seen() {
    WORKERS.store(0, Ordering::Relaxed);
    DOMAIN_LOOPS.store(0, Ordering::Relaxed);
    BROADCAST_LOOPS.store(0, Ordering::Relaxed);
}

/// Run `f` on a worker thread of the global pool (inline if already on one).
pub fn on_pool<R: Send>(f: impl FnOnce() -> R + Send) -> R {
    rayon::scope(|_| f())
}

/// When the hot loops run on fixed domains (module docs). The results are the same bits
/// in every mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DomainMode {
    /// Domains when the pool has several threads and no more than the CPUs available to
    /// the process; work stealing when it has more. A domain waits for its own thread,
    /// and an oversubscribed thread waits for a time slice: 4 threads on the 2-core VM took
    /// 4.2–5.3 s on domains against 3.2–3.3 s with work stealing (N = 16000, 4 cycles).
    Auto,
    /// Domains whenever the pool has several threads (the tests use it to run three and
    /// four domains on two cores).
    Always,
    /// Work stealing always.
    Never,
}

/// 0: as the environment says; else `DomainMode` + 1.
static MODE: AtomicU64 = AtomicU64::new(0);

/// The mode in force: [`set_domain_mode`]'s, else the environment variable
/// `GRANSHEAR_DOMAINS` (`on`: `Always`, `off`: `Never`, anything else or unset: `Auto`;
/// read once).
pub fn domain_mode() -> DomainMode {
    static FROM_ENV: OnceLock<DomainMode> = OnceLock::new();
    match MODE.load(Ordering::Relaxed) {
        1 => DomainMode::Auto,
        2 => DomainMode::Always,
        3 => DomainMode::Never,
        _ => *FROM_ENV.get_or_init(|| match std::env::var("GRANSHEAR_DOMAINS") {
            Ok(v) if v.eq_ignore_ascii_case("on") => DomainMode::Always,
            Ok(v) if v.eq_ignore_ascii_case("off") => DomainMode::Never,
            _ => DomainMode::Auto,
        }),
    }
}

/// Set the mode for this process (`None`: back to the environment's): for benchmarks that
/// time one scheme against the other in one run, and the tests that compare their bits.
pub fn set_domain_mode(mode: Option<DomainMode>) {
    let v = match mode {
        None => 0,
        Some(DomainMode::Auto) => 1,
        Some(DomainMode::Always) => 2,
        Some(DomainMode::Never) => 3,
    };
    MODE.store(v, Ordering::Relaxed);
}

/// The CPUs available to the process (read once).
fn cpus() -> usize {
    static CPUS: OnceLock<usize> = OnceLock::new();
    *CPUS.get_or_init(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
}

/// Most domains a loop runs on: a larger pool runs this many, the other threads idle in
/// those loops. Fixed, so that the per-step domain lists ([`Domains`], [`Parts`]) live on
/// the stack: a step allocates nothing (tests/allocation.rs).
pub const MAX_DOMAINS: usize = 64;

/// The chunk ranges of the domains of one loop (at most [`MAX_DOMAINS`]), a slice by
/// `Deref`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Domains {
    ranges: [Range<usize>; MAX_DOMAINS],
    len: usize,
}

impl std::ops::Deref for Domains {
    type Target = [Range<usize>];
    fn deref(&self) -> &[Range<usize>] {
        &self.ranges[..self.len]
    }
}

/// The domains of `nchunks` chunks on the current pool: one contiguous chunk range per
/// thread, each at least [`MIN_TASK_CHUNKS`] chunks, as equal as chunk counts allow. A
/// single domain (one thread, a small system, an oversubscribed pool under
/// [`DomainMode::Auto`], or [`DomainMode::Never`]) means the loops keep work stealing, or
/// run inline where too small to split.
pub fn domains(nchunks: usize) -> Domains {
    let threads = rayon::current_num_threads();
    let wanted = match domain_mode() {
        DomainMode::Always => threads,
        DomainMode::Auto if threads <= cpus() => threads,
        _ => 1,
    };
    let nd = wanted.min(nchunks / MIN_TASK_CHUNKS).clamp(1, MAX_DOMAINS);
    Domains {
        ranges: std::array::from_fn(|d| {
            if d < nd {
                nchunks * d / nd..nchunks * (d + 1) / nd
            } else {
                0..0
            }
        }),
        len: nd,
    }
}

/// Run `f(d)` for every domain `d < nd` on pool thread `d`, all at once; returns when all
/// are done. The same thread runs the same domain every time, which is the point. Inside
/// [`on_team`] the loop is handed to the team's spinning threads; else it is one
/// `rayon::broadcast`.
pub fn on_domains(nd: usize, f: impl Fn(usize) + Sync) {
    debug_assert!(nd <= rayon::current_num_threads());
    DOMAIN_LOOPS.fetch_add(1, Ordering::Relaxed);
    if let Some(team) = Team::current() {
        if nd <= team.size && !team.busy.swap(true, Ordering::Relaxed) {
            team.run(nd, &f);
            team.busy.store(false, Ordering::Relaxed);
            return;
        }
    }
    BROADCAST_LOOPS.fetch_add(1, Ordering::Relaxed);
    rayon::broadcast(|ctx| {
        if ctx.index() < nd {
            mark_worker();
            f(ctx.index())
        }
    });
}

/// Domain loops run by `rayon::broadcast` (not by a team) since the last
/// [`reset_workers_seen`].
static BROADCAST_LOOPS: AtomicU64 = AtomicU64::new(0);

/// How many domain loops since the last [`reset_workers_seen`] were one `rayon::broadcast`
/// each, not handed to a team ([`on_team`]): for the tests.
pub fn broadcast_loops() -> u64 {
    BROADCAST_LOOPS.load(Ordering::Relaxed)
}

// ---------------------------------------------------------------------------- teams

/// The pool's threads held for one long region ([`on_team`]): pool thread 0 runs the
/// region, the others spin, run the domain loops it hands them ([`on_domains`]) and, in
/// between, whatever work-stealing jobs the pool has (`rayon::yield_now`: the neighbour
/// build still splits). Why: between two `rayon::broadcast`s an idle rayon thread spins a
/// little and then sleeps on a futex, and waking it is an inter-processor interrupt to a
/// halted vCPU: a two-thread `sllod` run at N = 16000 made 1.2 voluntary context switches
/// per step at near placement and 2.9 where it started far, and in a team a two-thread
/// step was 1.07–1.12× as fast at near placement and 1.07–1.23× at far (BENCHMARKS.md §1,
/// "far placement throughout, and teams"). LAMMPS' MPI ranks never sleep: they poll. A
/// team does the same, so it is used only where no thread waits for a time slice (as the
/// domains: [`domains`]).
struct Team {
    size: usize,
    /// Bumped once per handed loop; a helper runs each value once.
    epoch: AtomicU64,
    /// The loop handed out: its domain count and `f`, valid while `done < size − 1`.
    nd: AtomicUsize,
    job: std::cell::UnsafeCell<Option<JobPtr>>,
    /// Helpers that finished the current loop.
    done: AtomicUsize,
    /// Set while thread 0 hands a loop out, so that a loop started inside it (by a job it
    /// runs while it waits) goes to `rayon::broadcast` instead of overwriting `job`.
    busy: AtomicBool,
    stop: AtomicBool,
    panic: Mutex<Option<Box<dyn std::any::Any + Send>>>,
}

/// A handed-out loop body with its lifetime erased: [`Team::run`] does not return before
/// every helper is done with it.
#[derive(Clone, Copy)]
struct JobPtr(*const (dyn Fn(usize) + Sync + 'static));

// SAFETY: `job` is written by thread 0 only while no helper reads it (before the epoch is
// bumped with Release, after every helper acknowledged the previous loop with Release), and
// read by helpers only between seeing the new epoch (Acquire) and acknowledging; the
// pointee is `Sync`.
unsafe impl Sync for Team {}
unsafe impl Send for JobPtr {}

thread_local! {
    /// The team whose thread 0 this thread is, while it runs the region.
    static CURRENT: std::cell::Cell<*const Team> = const { std::cell::Cell::new(std::ptr::null()) };
}

impl Team {
    fn current() -> Option<&'static Team> {
        let p = CURRENT.with(|c| c.get());
        // SAFETY: set only while `on_team_in`'s region runs on this thread, which outlives
        // every use inside it; cleared before the team is dropped.
        (!p.is_null()).then(|| unsafe { &*p })
    }

    /// Hand `f` to the helpers, run domain 0 here, wait for all.
    fn run(&self, nd: usize, f: &(dyn Fn(usize) + Sync)) {
        // SAFETY: only the lifetime is erased; `run` returns after every helper
        // acknowledged this loop, and no helper touches `job` after that.
        let ptr: *const (dyn Fn(usize) + Sync + 'static) =
            unsafe { std::mem::transmute(f as *const (dyn Fn(usize) + Sync)) };
        // SAFETY: no helper reads `job` now (all acknowledged the previous loop).
        unsafe { *self.job.get() = Some(JobPtr(ptr)) };
        self.nd.store(nd, Ordering::Relaxed);
        self.done.store(0, Ordering::Relaxed);
        self.epoch.fetch_add(1, Ordering::Release);
        mark_worker();
        let mine = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| f(0)));
        let mut idle = Backoff::default();
        while self.done.load(Ordering::Acquire) < self.size - 1 {
            if rayon::yield_now() == Some(rayon::Yield::Executed) {
                idle = Backoff::default();
            } else {
                idle.wait();
            }
        }
        if let Some(p) = self.panic.lock().unwrap_or_else(|e| e.into_inner()).take() {
            std::panic::resume_unwind(p);
        }
        if let Err(p) = mine {
            std::panic::resume_unwind(p);
        }
    }

    /// A helper's life: run every handed loop once, steal work in between, until stopped.
    fn help(&self, d: usize) {
        let mut seen = 0u64;
        let mut idle = Backoff::default();
        loop {
            let e = self.epoch.load(Ordering::Acquire);
            if e != seen {
                seen = e;
                idle = Backoff::default();
                if d < self.nd.load(Ordering::Relaxed) {
                    // SAFETY: the epoch was bumped after `job` was written (Acquire above);
                    // thread 0 waits for this helper's acknowledgement below.
                    let JobPtr(f) = unsafe { (*self.job.get()).expect("a handed loop") };
                    mark_worker();
                    // SAFETY: valid until acknowledged (`run`).
                    let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| unsafe {
                        (*f)(d)
                    }));
                    if let Err(p) = r {
                        *self.panic.lock().unwrap_or_else(|e| e.into_inner()) = Some(p);
                    }
                }
                self.done.fetch_add(1, Ordering::Release);
            } else if self.stop.load(Ordering::Acquire) {
                return;
            } else if rayon::yield_now() == Some(rayon::Yield::Executed) {
                idle = Backoff::default();
            } else {
                idle.wait();
            }
        }
    }
}

/// How a team thread waits: it spins 4096 turns (meant for the short gaps between the
/// loops of a step; how long the turns take was not measured), then offers its CPU to the
/// OS at every turn, in case something
/// else on the machine needs it (the test suite runs several runs at once), and after a
/// long idle (a run writing its outputs) sleeps 50 µs a turn.
#[derive(Default)]
struct Backoff(u32);

impl Backoff {
    fn wait(&mut self) {
        self.0 = self.0.saturating_add(1);
        if self.0 < 1 << 12 {
            std::hint::spin_loop();
        } else if self.0 < 1 << 16 {
            std::thread::yield_now();
        } else {
            std::thread::sleep(std::time::Duration::from_micros(50));
        }
    }
}

/// Whether a pool of `threads` may hold a team: several threads, no more than the CPUs,
/// and domains not switched off.
fn team_fits(threads: usize) -> bool {
    threads > 1 && threads <= cpus() && domain_mode() != DomainMode::Never
}

/// Run `f` as a team on the global pool ([`Team`]) when called from outside it and the
/// pool fits ([`team_fits`]); else as [`on_pool`]. For long regions of stepping (a run's
/// preparation and shear): the other threads spin for its whole length.
pub fn on_team<R: Send>(f: impl FnOnce() -> R + Send) -> R {
    if rayon::current_thread_index().is_some() || !team_fits(rayon::current_num_threads()) {
        return on_pool(f);
    }
    team_region(rayon::current_num_threads(), f, |op| {
        rayon::broadcast(op);
    })
}

/// [`on_team`] on `pool` (called from outside it): for the tests and benchmarks that run
/// pools of their own size.
pub fn on_team_in<R: Send>(pool: &rayon::ThreadPool, f: impl FnOnce() -> R + Send) -> R {
    if !team_fits(pool.current_num_threads()) {
        return pool.install(f);
    }
    team_region(pool.current_num_threads(), f, |op| {
        pool.broadcast(op);
    })
}

fn team_region<R: Send, F: FnOnce() -> R + Send>(
    size: usize,
    f: F,
    broadcast: impl FnOnce(&(dyn Fn(rayon::BroadcastContext<'_>) + Sync)),
) -> R {
    let team = Team {
        size,
        epoch: AtomicU64::new(0),
        nd: AtomicUsize::new(0),
        job: std::cell::UnsafeCell::new(None),
        done: AtomicUsize::new(0),
        busy: AtomicBool::new(false),
        stop: AtomicBool::new(false),
        panic: Mutex::new(None),
    };
    let body = Mutex::new(Some(f));
    let out = Mutex::new(None);
    broadcast(&|ctx| {
        if ctx.index() == 0 {
            let f = body
                .lock()
                .unwrap_or_else(|e| e.into_inner())
                .take()
                .expect("run once");
            let prev = CURRENT.with(|c| c.replace(&team));
            let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(f));
            CURRENT.with(|c| c.set(prev));
            team.stop.store(true, Ordering::Release);
            *out.lock().unwrap_or_else(|e| e.into_inner()) = Some(r);
        } else {
            team.help(ctx.index());
        }
    });
    match out
        .into_inner()
        .unwrap_or_else(|e| e.into_inner())
        .expect("thread 0 ran")
    {
        Ok(r) => r,
        Err(p) => std::panic::resume_unwind(p),
    }
}

/// Loops run on domains since the last [`reset_workers_seen`] (one uncontended atomic add
/// per loop, on the calling thread).
static DOMAIN_LOOPS: AtomicU64 = AtomicU64::new(0);

/// Whether a loop ran on domains since the last [`reset_workers_seen`]: for the tests that
/// compare domains with work stealing, which must know that each ran.
pub fn domains_seen() -> bool {
    domain_loops() != 0
}

/// How many loops ran on domains since the last [`reset_workers_seen`], in a team or not.
/// Outside a team each is one `rayon::broadcast`, whose list of per-thread jobs is the one
/// heap allocation a step on domains makes there (tests/allocation.rs).
pub fn domain_loops() -> u64 {
    DOMAIN_LOOPS.load(Ordering::Relaxed)
}

/// Per-domain pieces of mutable data, each handed to the one domain that owns it
/// ([`Parts::take`]): how a loop on [`on_domains`] gets disjoint `&mut` slices without
/// unsafe code. The lock is taken once per domain and loop, uncontended.
pub struct Parts<T>([Mutex<Option<T>>; MAX_DOMAINS]);

impl<T> Parts<T> {
    /// The pieces of domains 0, 1, … in order (at most [`MAX_DOMAINS`]; more are dropped).
    pub fn new(pieces: impl IntoIterator<Item = T>) -> Self {
        let mut it = pieces.into_iter();
        Self(std::array::from_fn(|_| Mutex::new(it.next())))
    }

    /// Domain `d`'s piece.
    ///
    /// # Panics
    /// If it was taken already (each domain takes its own piece once), or there was none.
    pub fn take(&self, d: usize) -> T {
        self.0[d]
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .take()
            .expect("a domain's piece is taken once")
    }
}

/// The grains of the chunk range `chunks` among `n` grains (the last chunk may be short).
pub fn grains(chunks: &Range<usize>, n: usize) -> Range<usize> {
    (chunks.start * CHUNK).min(n)..(chunks.end * CHUNK).min(n)
}

/// `v` (`per` elements per chunk, the last chunk possibly short) cut at the chunk
/// boundaries of the consecutive ranges `doms`, one mutable piece per range, in order: an
/// iterator, so that cutting allocates nothing.
pub fn split_mut<'a, 'r, T>(
    v: &'a mut [T],
    per: usize,
    doms: &'r [Range<usize>],
) -> SplitMut<'a, 'r, T> {
    SplitMut {
        rest: v,
        per,
        doms: doms.iter(),
    }
}

/// The iterator of [`split_mut`].
pub struct SplitMut<'a, 'r, T> {
    rest: &'a mut [T],
    per: usize,
    doms: std::slice::Iter<'r, Range<usize>>,
}

impl<'a, T> Iterator for SplitMut<'a, '_, T> {
    type Item = &'a mut [T];
    fn next(&mut self) -> Option<&'a mut [T]> {
        let r = self.doms.next()?;
        let rest = std::mem::take(&mut self.rest);
        let len = if self.doms.len() == 0 {
            rest.len()
        } else {
            ((r.end - r.start) * self.per).min(rest.len())
        };
        let (a, b) = rest.split_at_mut(len);
        self.rest = b;
        Some(a)
    }
}
