//! Pass 2 of the SIMD force evaluation: each grain sums its force from the pair-force
//! slots, minus its column slots then plus its row slots, each in ascending partner id
//! (`neighbor` module docs), with no data-dependent branch.
//!
//! **Why not a loop per grain.** The number of slots a grain adds varies from grain to
//! grain (9.4 on average at φ = 0.66, skin 0.1), so a loop per grain ends at an
//! unpredictable trip count: two such loops per grain (columns, rows) cost about 20 ns per
//! atom-step at N = 16000 on the AMD VM, more than the pair forces themselves, and dropping
//! either loop saved 7–8 ns (throw-away phase timers, BENCHMARKS.md §1, "AMD B, afternoon
//! of 2026-12-24"). Here the adds of a chunk are one stream of
//! entries, fixed per neighbour build ([`GatherPlan`]): each entry names a slot, whether
//! it is subtracted and whether it is the grain's last. The chunk's grains are dealt into
//! [`STREAMS`] streams of consecutive grains, advanced side by side (one entry of each per
//! turn, the shorter ones padded with a zero slot), so that four independent add chains
//! are in flight and the loop's only branch is its end.
//!
//! **Why the bits are the per-grain loop's.** Per grain the adds are the same IEEE
//! operations on the same operands in the same order: `s − f` is written `s + (f ^ sign)`,
//! which IEEE defines as the same operation; the running sum of a new grain starts at
//! `+0.0` (the previous grain's sum masked to all-zero bits); a grain with no slot adds one
//! `+0.0` to `+0.0`. The running sum is stored after every entry, to the grain's own
//! scratch row, so the last store is the grain's force; padding writes a spare row. The one
//! thing that can differ is the sign of a NaN (a pair at zero separation): `s − f` passes
//! `f`'s NaN on as it is, `s + (−f)` with its sign flipped. Rust (LLVM) does not keep NaN
//! signs in any case (it compiled a select between `s + f` and `s − f` into this very
//! form), so tests/simd.rs compares NaNs as NaNs and every other value bit for bit.

#![cfg(target_arch = "x86_64")]

use std::arch::x86_64::*;
use std::ops::Range;

use rayon::prelude::*;

use crate::md::neighbor::{NeighborList, CHUNK, MIN_TASK_CHUNKS};

/// Streams of a chunk, each of `CHUNK / STREAMS` consecutive grains.
pub(super) const STREAMS: usize = 4;
const PER_STREAM: usize = CHUNK / STREAMS;
/// Scratch rows of a chunk: each stream's grains and one spare row for its padding.
const ROWS: usize = STREAMS * (PER_STREAM + 1);

/// Entry bits: the slot's offset in `pair_f` in doubles is `entry >> 2`.
const SUB: u32 = 2;
const LAST: u32 = 1;

/// The gather's entries of every chunk for one neighbour list (module docs).
#[derive(Debug, Default, Clone)]
pub(super) struct GatherPlan {
    entries: Vec<u32>,
    /// Chunk `c`'s entries are `entries[start[c]..start[c + 1]]`, `STREAMS` per turn.
    start: Vec<usize>,
}

impl GatherPlan {
    /// The plan of `nl` for `n` grains; `zero` is the offset (in doubles) of a slot of
    /// `pair_f` that holds zeros and has four readable doubles.
    pub(super) fn fill(&mut self, nl: &NeighborList, n: usize, zero: usize) {
        let (col_start, col_slot) = (nl.col_start(), nl.col_slots());
        let (row_start, counts) = (nl.row_starts(), nl.counts());
        assert!(
            (zero + 4) as u64 <= (u32::MAX >> 2) as u64,
            "pair-force offsets exceed the gather's 30 bits"
        );
        let grain_len = |i: usize| {
            let m = (col_start[i + 1] - col_start[i] + counts[i]) as usize;
            m.max(1)
        };
        let stream = |c: usize, k: usize| {
            let lo = (c * CHUNK + k * PER_STREAM).min(n);
            lo..(lo + PER_STREAM).min(n)
        };
        let nchunks = n.div_ceil(CHUNK);
        let turns: Vec<usize> = (0..nchunks)
            .into_par_iter()
            .with_min_len(MIN_TASK_CHUNKS)
            .map(|c| {
                (0..STREAMS)
                    .map(|k| stream(c, k).map(grain_len).sum::<usize>())
                    .max()
                    .unwrap_or(0)
            })
            .collect();
        self.start.clear();
        self.start.push(0);
        for t in &turns {
            self.start
                .push(self.start.last().copied().unwrap_or(0) + STREAMS * t);
        }
        let pad = (zero as u32) << 2;
        self.entries.clear();
        self.entries.resize(*self.start.last().unwrap_or(&0), pad);
        let mut parts = Vec::with_capacity(nchunks);
        let mut rest = &mut self.entries[..];
        for c in 0..nchunks {
            let (a, b) = rest.split_at_mut(self.start[c + 1] - self.start[c]);
            parts.push(a);
            rest = b;
        }
        parts
            .into_par_iter()
            .enumerate()
            .with_min_len(MIN_TASK_CHUNKS)
            .for_each(|(c, out)| {
                for k in 0..STREAMS {
                    let mut q = k;
                    for i in stream(c, k) {
                        let first = q;
                        for &s in &col_slot[col_start[i] as usize..col_start[i + 1] as usize] {
                            out[q] = (3 * s) << 2 | SUB;
                            q += STREAMS;
                        }
                        let b = row_start[i];
                        for s in b..b + counts[i] {
                            out[q] = (3 * s) << 2;
                            q += STREAMS;
                        }
                        if q == first {
                            out[q] = pad;
                            q += STREAMS;
                        }
                        out[q - STREAMS] |= LAST;
                    }
                }
            });
    }

    /// Whether the plan has the chunk count of `n` grains.
    pub(super) fn covers(&self, n: usize) -> bool {
        self.start.len() == n.div_ceil(CHUNK) + 1
    }

    /// Chunk `c`'s entries.
    pub(super) fn chunk(&self, c: usize) -> &[u32] {
        &self.entries[self.start[c]..self.start[c + 1]]
    }

    /// The entries of the chunks `cs`, in the order the gather reads them.
    pub(super) fn entries(&self, cs: Range<usize>) -> &[u32] {
        &self.entries[self.start[cs.start]..self.start[cs.end]]
    }

    /// [`Self::entries`], to point some at other slots ([`with_slot`]).
    pub(super) fn entries_mut(&mut self, cs: Range<usize>) -> &mut [u32] {
        &mut self.entries[self.start[cs.start]..self.start[cs.end]]
    }
}

/// The slot an entry reads (padding reads the first zero slot past the rows).
#[inline]
pub(super) fn slot_of(entry: u32) -> usize {
    (entry >> 2) as usize / 3
}

/// `entry` reading slot `slot` instead, its flags kept.
///
/// # Panics
/// If the slot's offset does not fit the entry's 30 bits.
pub(super) fn with_slot(entry: u32, slot: usize) -> u32 {
    let off = u32::try_from(3 * slot)
        .ok()
        .filter(|&o| o <= u32::MAX >> 2)
        .expect("pair-force offsets exceed the gather's 30 bits");
    off << 2 | (entry & (SUB | LAST))
}

/// The forces of one chunk's grains into `out` from `pair_f` (as doubles), by its plan
/// entries (module docs).
///
/// # Safety
/// AVX2; every entry's offset names four readable doubles of `pair_f`, and `entries`
/// is the plan of a chunk of `out.len()` grains.
#[target_feature(enable = "avx2")]
pub(super) unsafe fn chunk(out: &mut [[f64; 3]], entries: &[u32], pair_f: &[f64]) {
    let mut rows = [[0.0f64; 4]; ROWS];
    let r = rows.as_mut_ptr() as *mut f64;
    let p = pair_f.as_ptr();
    let zero = _mm256_setzero_pd();
    let sign = [zero, _mm256_set1_pd(-0.0)];
    let keep = [_mm256_castsi256_pd(_mm256_set1_epi64x(-1)), zero];
    let mut s = [zero; STREAMS];
    let mut t: [usize; STREAMS] = std::array::from_fn(|k| 4 * k * (PER_STREAM + 1));
    debug_assert_eq!(entries.len() % STREAMS, 0);
    for turn in entries.chunks_exact(STREAMS) {
        for k in 0..STREAMS {
            let e = *turn.get_unchecked(k);
            let v = _mm256_loadu_pd(p.add((e >> 2) as usize));
            let v = _mm256_xor_pd(v, *sign.get_unchecked(((e & SUB) >> 1) as usize));
            s[k] = _mm256_add_pd(s[k], v);
            _mm256_storeu_pd(r.add(t[k]), s[k]);
            s[k] = _mm256_and_pd(s[k], *keep.get_unchecked((e & LAST) as usize));
            t[k] += 4 * (e & LAST) as usize;
        }
    }
    for (kk, f) in out.iter_mut().enumerate() {
        let row = &rows[kk / PER_STREAM * (PER_STREAM + 1) + kk % PER_STREAM];
        *f = [row[0], row[1], row[2]];
    }
}
