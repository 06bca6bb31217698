//! The SIMD force evaluation on fixed domains (`md::par`, "Domains"): each pool thread
//! packs and gathers the grains of its own domain and evaluates the pairs of its own rows,
//! and what domains share crosses once per evaluation through buffers written and read in
//! order.
//!
//! **Two partitions.** The grain domains (`par::domains`: equal chunk counts) own the
//! packing, the gather and the integrator's sweeps. The pair pass splits the same chunks
//! at other boundaries, into ranges of equal slot counts: the list is a half list (a pair
//! sits in the row of its smaller id) and domains are ascending id ranges, so every pair
//! between two domains sits in the earlier one's rows — at N = 16000 on two threads the
//! first domain's rows held 40.7k slots against 34.6k. Thread `d` runs grain domain `d`
//! and pair range `d`; the chunks between the two boundaries are the only ones whose rows
//! one thread evaluates and another gathers.
//!
//! **What crosses.** Two exchanges per evaluation:
//! - *Positions and momenta* of the grains a thread's pair range names (its rows' grains
//!   and their partners) that another thread packs (its ghosts, ascending id): their owner
//!   writes them into an export buffer, in that order, while it packs its own grains; the
//!   reader copies them into its private packed arrays before its pair pass.
//! - *Pair forces* of the slots a thread's gather reads in rows another thread evaluated:
//!   the evaluating thread copies them, after its pair pass, into a region of `pair_f` past
//!   the rows, laid out in the order the reader's gather plan consumes them, and the
//!   reader's plan entries point there instead of at the rows.
//!
//! Each thread keeps private packed arrays, so no thread reads a line that another writes
//! in the same evaluation except through these buffers, which are streamed.
//! **The bits are those of the work-stealing evaluation:** every grain and pair is
//! computed by the same operations from the same values (copies are exact), the gather
//! adds the same values in the same order, and the partials are combined in chunk order.

#![cfg(target_arch = "x86_64")]

use std::ops::Range;

use super::gather::{self, GatherPlan};
use super::{avx2, avx512, PairSums};
use crate::md::neighbor::{slot_parts, NeighborList, CHUNK};
use crate::md::par::{self, Parts};
use crate::md::system::System;

/// One domain's packed `[x, y, z, 0]` positions and momenta: its own grains and its ghosts
/// are current after an evaluation's import; the other entries are whatever they were.
#[derive(Debug, Default, Clone)]
struct Packed {
    pos4: Vec<[f64; 4]>,
    mom4: Vec<[f64; 4]>,
}

/// The exchange plan of one neighbour list on one set of domains, and the buffers.
#[derive(Debug, Default, Clone)]
pub(super) struct DomainPlan {
    /// The list (`NeighborList::generation`) and the grain domains (chunk ranges) planned for.
    generation: u64,
    doms: Vec<Range<usize>>,
    /// The pair ranges (module docs): chunk ranges of about equal slot counts.
    pairs: Vec<Range<usize>>,
    /// `ghosts[p][o]`: the grains of domain `o ≠ p` that pair range `p` names, ascending.
    ghosts: Vec<Vec<Vec<u32>>>,
    /// `exports[o][p]`: owner `o`'s copy of `ghosts[p][o]`'s `[x, y, z, 0, px, py, pz, 0]`.
    exports: Vec<Vec<Vec<[f64; 8]>>>,
    /// `pf_src[d][e]`: the slots of pair range `d` whose pair force grain domain `e ≠ d`
    /// gathers, in the order it reads them; copied to `pair_f` from slot `pf_base[d][e]` on.
    pf_src: Vec<Vec<Vec<u32>>>,
    pf_base: Vec<Vec<usize>>,
    /// Writer `d`'s regions are the slots `writers[d]..writers[d + 1]`.
    writers: Vec<usize>,
    /// Slots of `pair_f` past the rows and the two zero slots: the regions, each padded to
    /// 8 slots, and one more so that the gather's four-double load of the last is in range.
    ghost_slots: usize,
    packed: Vec<Packed>,
}

/// `nd` contiguous chunk ranges covering `weight` with about equal sums of it: range `k`
/// starts at the first chunk where the sum before it reaches `k/nd` of the total (never
/// empty but for the last ones when there are fewer chunks than ranges).
fn balanced(weight: &[usize], nd: usize) -> Vec<Range<usize>> {
    let total: usize = weight.iter().sum();
    let mut cuts = vec![0];
    let mut acc = 0;
    for (c, &w) in weight.iter().enumerate() {
        let k = cuts.len();
        if k < nd && acc * nd >= total * k && c > cuts[k - 1] {
            cuts.push(c);
        }
        acc += w;
    }
    cuts.resize(nd + 1, weight.len());
    cuts.windows(2).map(|w| w[0]..w[1]).collect()
}

impl DomainPlan {
    /// Whether this plan describes list `nl` on domains `doms`.
    pub(super) fn is_for(&self, nl: &NeighborList, doms: &[Range<usize>]) -> bool {
        self.generation == nl.generation() && nl.generation() != 0 && self.doms == doms
    }

    /// Slots `pair_f` needs past the rows and the zero slots.
    pub(super) fn ghost_slots(&self) -> usize {
        self.ghost_slots
    }

    /// Plan the exchanges of `nl` on grain domains `doms` and point the gather plan's
    /// entries that read another thread's rows at the regions (`plan` must be freshly
    /// filled for `nl`). `chunk_total[c]` is chunk `c`'s slot count.
    pub(super) fn make(
        &mut self,
        nl: &NeighborList,
        n: usize,
        doms: &[Range<usize>],
        chunk_total: &[usize],
        plan: &mut GatherPlan,
    ) {
        let nd = doms.len();
        let cw = nl.chunk_width();
        let nchunks = n.div_ceil(CHUNK);
        let label = |ranges: &[Range<usize>]| -> Vec<usize> {
            ranges
                .iter()
                .enumerate()
                .flat_map(|(d, r)| r.clone().map(move |_| d))
                .collect()
        };
        let owner_of_chunk = label(doms);
        let pairs = balanced(chunk_total, nd);
        debug_assert_eq!(owner_of_chunk.len(), nchunks);
        // Ghosts: the grains each pair range names (rows' grains and partners) that
        // another domain packs.
        let mut seen = vec![false; n];
        self.ghosts = vec![vec![Vec::new(); nd]; nd];
        for (p, r) in pairs.iter().enumerate() {
            let mut note = |j: usize| {
                let o = owner_of_chunk[j / CHUNK];
                if o != p && !seen[j] {
                    seen[j] = true;
                    self.ghosts[p][o].push(j as u32);
                }
            };
            for c in r.clone() {
                for i in c * CHUNK..((c + 1) * CHUNK).min(n) {
                    note(i);
                }
                for &v in &nl.slots()[c * cw..c * cw + chunk_total[c]] {
                    note(slot_parts(v).0);
                }
            }
            for g in &mut self.ghosts[p] {
                g.sort_unstable();
                for &j in g.iter() {
                    seen[j as usize] = false;
                }
            }
        }
        self.exports = (0..nd)
            .map(|o| {
                (0..nd)
                    .map(|p| vec![[0.0; 8]; self.ghosts[p][o].len()])
                    .collect()
            })
            .collect();
        // Pair forces: each grain domain's entries into rows another thread evaluates, in
        // the order its plan consumes them.
        self.pf_src = vec![vec![Vec::new(); nd]; nd];
        let rows = nchunks * cw;
        // Slot ranges of the pair ranges, to test entries without a division.
        let bounds: Vec<Range<usize>> = pairs.iter().map(|r| r.start * cw..r.end * cw).collect();
        let mut cross = Vec::new();
        for (e, r) in doms.iter().enumerate() {
            for (q, &entry) in plan.entries(r.clone()).iter().enumerate() {
                let s = gather::slot_of(entry);
                if s < rows && !bounds[e].contains(&s) {
                    let d = bounds.iter().position(|b| b.contains(&s)).unwrap_or(e);
                    cross.push((e, q, d, self.pf_src[d][e].len()));
                    self.pf_src[d][e].push(s as u32);
                }
            }
        }
        let first = rows + 2;
        let mut at = first;
        self.pf_base = vec![vec![0; nd]; nd];
        self.writers.clear();
        for d in 0..nd {
            self.writers.push(at);
            for e in (0..nd).filter(|&e| e != d) {
                self.pf_base[d][e] = at;
                at += self.pf_src[d][e].len().div_ceil(8) * 8;
            }
        }
        self.writers.push(at + 1);
        self.ghost_slots = at + 1 - first;
        for (e, q, d, k) in cross {
            let entries = plan.entries_mut(doms[e].clone());
            entries[q] = gather::with_slot(entries[q], self.pf_base[d][e] + k);
        }
        self.packed.resize_with(nd, Packed::default);
        for p in &mut self.packed {
            if p.pos4.len() != n {
                p.pos4 = vec![[0.0; 4]; n];
                p.mom4 = vec![[0.0; 4]; n];
            }
        }
        self.generation = nl.generation();
        self.doms = doms.to_vec();
        self.pairs = pairs;
    }
}

/// What the three passes read besides the plan (`super::compute_avx2`'s arguments).
pub(super) struct Inputs<'a> {
    pub sys: &'a System,
    pub mom: &'a [[f64; 3]],
    pub nl: &'a NeighborList,
    pub owner: &'a [u32],
    pub pair_d: &'a [f64],
    pub chunk_total: &'a [usize],
    pub img: &'a [[f64; 4]; 32],
    pub k: f64,
    pub c: f64,
    pub inv_m: f64,
    pub srate: f64,
    pub wide: bool,
}

/// The three passes of one evaluation on the domains of `dp`: pack and export, pair
/// forces and their export, gather. `pair_f` has the rows, two zero slots and
/// `dp.ghost_slots()` more; `touch` and `partials` are per slot and per chunk.
///
/// # Safety
/// AVX2, and AVX-512 where `a.wide`; `dp` is made for this list and these domains, and
/// `owner`, `pair_d`, `chunk_total` and `plan` are the list's (`super::label_slots`).
#[allow(clippy::too_many_arguments)]
pub(super) unsafe fn evaluate<
    const HERTZ: bool,
    const SUMS: bool,
    const FULL: bool,
    const DAMP: bool,
>(
    dp: &mut DomainPlan,
    a: &Inputs<'_>,
    plan: &GatherPlan,
    pair_f: &mut [[f64; 3]],
    touch: &mut [bool],
    partials: &mut [PairSums],
    force: &mut [[f64; 3]],
) {
    let DomainPlan {
        doms,
        pairs,
        ghosts,
        exports,
        pf_src,
        pf_base,
        writers,
        packed,
        ..
    } = dp;
    let (doms, pairs) = (&doms[..], &pairs[..]);
    let n = a.sys.n();
    let nd = doms.len();
    let cw = a.nl.chunk_width();
    let (pos, mom) = (&a.sys.pos, a.mom);
    // Pass 0: each domain packs its grains and exports those other threads' rows name.
    {
        let ghosts = &*ghosts;
        let parts = Parts::new(packed.iter_mut().zip(exports.iter_mut()));
        par::on_domains(nd, |o| {
            let (pk, ex) = parts.take(o);
            for i in par::grains(&doms[o], n) {
                let (r, p) = (pos[i], mom[i]);
                pk.pos4[i] = [r[0], r[1], r[2], 0.0];
                if DAMP {
                    pk.mom4[i] = [p[0], p[1], p[2], 0.0];
                }
            }
            for (reader, buf) in ex.iter_mut().enumerate() {
                for (b, &j) in buf.iter_mut().zip(&ghosts[reader][o]) {
                    let (r, p) = (pos[j as usize], mom[j as usize]);
                    *b = if DAMP {
                        [r[0], r[1], r[2], 0.0, p[0], p[1], p[2], 0.0]
                    } else {
                        [r[0], r[1], r[2], 0.0, 0.0, 0.0, 0.0, 0.0]
                    };
                }
            }
        });
    }
    // Pass 1: import the ghosts, pair forces of the thread's pair range, export the slots
    // other threads gather.
    {
        let rows = n.div_ceil(CHUNK) * cw;
        let (row_f, tail) = pair_f.split_at_mut(rows);
        let mut rest = &mut tail[2..];
        let blocks = (0..nd).map(|d| {
            let (blk, r) = std::mem::take(&mut rest).split_at_mut(writers[d + 1] - writers[d]);
            rest = r;
            blk
        });
        let parts = Parts::new(
            packed
                .iter_mut()
                .zip(par::split_mut(row_f, cw, pairs))
                .zip(par::split_mut(touch, cw, pairs))
                .zip(par::split_mut(partials, 1, pairs))
                .zip(blocks),
        );
        let (ghosts, exports, pf_src) = (&*ghosts, &*exports, &*pf_src);
        let (pf_base, writers) = (&*pf_base, &*writers);
        par::on_domains(nd, |d| {
            let ((((pk, pf), tf), part), blk) = parts.take(d);
            for o in (0..nd).filter(|&o| o != d) {
                for (x, &j) in exports[o][d].iter().zip(&ghosts[d][o]) {
                    pk.pos4[j as usize] = [x[0], x[1], x[2], x[3]];
                    if DAMP {
                        pk.mom4[j as usize] = [x[4], x[5], x[6], x[7]];
                    }
                }
            }
            for (k, c) in pairs[d].clone().enumerate() {
                let inp = avx2::ChunkIn {
                    total: a.chunk_total[c],
                    slots: &a.nl.slots()[c * cw..(c + 1) * cw],
                    owner: &a.owner[c * cw..(c + 1) * cw],
                    dij: &a.pair_d[c * cw..(c + 1) * cw],
                    pos4: &pk.pos4,
                    mom4: &pk.mom4,
                    img: a.img,
                    k: a.k,
                    c: a.c,
                    inv_m: a.inv_m,
                    srate: a.srate,
                };
                let pfc = &mut pf[k * cw..(k + 1) * cw];
                let tfc = &mut tf[k * cw..(k + 1) * cw];
                // SAFETY: the caller's contract (`evaluate`), chunk by chunk as
                // `super::compute_avx2` calls these.
                part[k] = unsafe {
                    if a.wide {
                        avx512::chunk::<HERTZ, SUMS, FULL, DAMP>(&inp, pfc, tfc)
                    } else {
                        avx2::chunk::<HERTZ, SUMS, FULL, DAMP>(&inp, pfc, tfc)
                    }
                };
            }
            let base = pairs[d].start * cw;
            for e in (0..nd).filter(|&e| e != d) {
                let off = pf_base[d][e] - writers[d];
                for (g, &s) in blk[off..].iter_mut().zip(&pf_src[d][e]) {
                    *g = pf[s as usize - base];
                }
            }
        });
    }
    // Pass 2: each domain gathers its grains' forces.
    {
        let pf = pair_f.as_flattened();
        let parts = Parts::new(par::split_mut(force, CHUNK, doms));
        par::on_domains(nd, |d| {
            let out = parts.take(d);
            for (fch, c) in out.chunks_mut(CHUNK).zip(doms[d].clone()) {
                // SAFETY: the caller's contract; the plan's entries name slots of the rows,
                // the zero slots or the regions just written, each with four readable doubles.
                unsafe { gather::chunk(fch, plan.chunk(c), pf) };
            }
        });
    }
}

#[cfg(test)]
mod tests {
    use crate::md::engine::{DashpotVelocity, Engine};
    use crate::md::forces::ForceField;
    use crate::md::order::Reorder;
    use crate::prep::random_system;

    #[test]
    fn balanced_ranges_cover_the_chunks_with_near_equal_weights() {
        let w = [5, 1, 1, 1, 1, 1, 1, 1, 1, 5];
        let r = super::balanced(&w, 2);
        assert_eq!(r, vec![0..5, 5..10]);
        let r = super::balanced(&[1; 10], 3);
        assert_eq!(r, vec![0..4, 4..7, 7..10]);
        // Fewer chunks than ranges: the last ones are empty, all chunks covered.
        assert_eq!(super::balanced(&[1, 1], 3), vec![0..1, 1..2, 2..2]);
    }

    /// On two domains of a dense packing both exchanges run both ways: the first
    /// domain's rows name grains of the second, the pair ranges (split by slots) end
    /// before the grain domains do, so each thread gathers slots the other evaluated; and
    /// the forces are the work-stealing evaluation's bits.
    #[test]
    fn two_domains_exchange_both_ways_and_give_the_stealing_bits() {
        let sys = random_system(6400, 0.64, &[0.7, 0.8, 0.9, 1.0], 3);
        let sorted = Reorder::spatial(&sys).system_to_internal(&sys);
        let mut eng = Engine::new(
            sorted,
            ForceField::paper(crate::md::contact::Normal::Hooke, 1.0, 2.0),
            0.2,
        );
        for (i, p) in eng.sys.mom.iter_mut().enumerate() {
            *p = [(i % 7) as f64 * 0.01, -((i % 5) as f64) * 0.02, 0.003];
        }
        eng.refresh_neighbors().unwrap();
        let dash = DashpotVelocity::Peculiar { rate: 0.3 };
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(2)
            .build()
            .unwrap();
        crate::md::par::set_domain_mode(Some(crate::md::par::DomainMode::Always));
        let (a, fa, plan) = pool.install(|| {
            let s = eng.compute_forces(dash);
            (s, eng.force.clone(), eng.ws.domains.clone())
        });
        assert_eq!(plan.doms.len(), 2, "two domains");
        assert!(
            plan.pairs[0].end < plan.doms[0].end,
            "{:?} {:?}",
            plan.pairs,
            plan.doms
        );
        for (d, e) in [(0, 1), (1, 0)] {
            assert!(!plan.ghosts[d][e].is_empty(), "no ghosts of {e} in {d}");
            assert!(
                !plan.pf_src[d][e].is_empty(),
                "no pair forces from {d} to {e}"
            );
        }
        let mut other = eng.clone();
        crate::md::par::set_domain_mode(Some(crate::md::par::DomainMode::Never));
        let b = pool.install(|| other.compute_forces(dash));
        crate::md::par::set_domain_mode(None);
        assert_eq!(fa, other.force, "forces");
        assert_eq!(
            (a.virial, a.energy, a.contacts, a.max_overlap),
            (b.virial, b.energy, b.contacts, b.max_overlap)
        );
    }
}
