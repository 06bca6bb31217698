//! Running the step loop on the thread pool.
//!
//! A parallel loop started from a thread outside rayon's pool is injected into the pool
//! and the caller blocks on a latch until it is done: a round trip through the kernel for
//! every parallel region, several per step. Running the whole step loop on a worker
//! thread instead makes each region a cheap work-stealing `join`, and a region too small
//! to split (`neighbor::MIN_TASK_CHUNKS`) runs inline. Results do not depend on where the
//! loop runs: every reduction is combined in a fixed chunk order.

use std::sync::atomic::{AtomicU64, Ordering};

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
}

/// Run `f` on a worker thread of the global pool (inline if already on one).
pub fn on_pool<R: Send>(f: impl FnOnce() -> R + Send) -> R {
    rayon::scope(|_| f())
}
