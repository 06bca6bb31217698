//! Running the step loop on the thread pool.
//!
//! A parallel loop started from a thread outside rayon's pool is injected into the pool
//! and the caller blocks on a latch until it is done: a round trip through the kernel for
//! every parallel region, several per step. Running the whole step loop on a worker
//! thread instead makes each region a cheap work-stealing `join`, and a region too small
//! to split (`neighbor::MIN_TASK_CHUNKS`) runs inline. Results do not depend on where the
//! loop runs: every reduction is combined in a fixed chunk order.

/// Run `f` on a worker thread of the global pool (inline if already on one).
pub fn on_pool<R: Send>(f: impl FnOnce() -> R + Send) -> R {
    rayon::scope(|_| f())
}
